//! The one error type of bag writing, reading and recovery; variants carry the path
//! and the offending detail so a user can tell which file and what was wrong.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// A storage error on `path`. The message repeats the cause because callers log
    /// `to_string()` alone; `source` keeps it for those who need its kind (ENOSPC...).
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("MCAP: {0}")]
    Mcap(String),
    #[error("no schema for message type `{0}`")]
    UnknownType(String),
    #[error("topic `{0}` was not added to the bag")]
    UnknownTopic(String),
    #[error("encoding a message: {0}")]
    Encode(String),
    #[error("decoding a message: {0}")]
    Decode(String),
    #[error("metadata.yaml: {0}")]
    Metadata(#[source] serde_yaml_ng::Error),
    #[error("{path}: not an MCAP file (it does not start with the MCAP magic bytes)")]
    NotMcap { path: PathBuf },
    #[error("{path}: no bag here: {message}")]
    NotABag { path: PathBuf, message: String },
    #[error("{path} ({len} bytes): {message}; `brake_bag recover` rebuilds a complete bag from what is there")]
    Truncated {
        path: PathBuf,
        len: u64,
        message: String,
    },
    #[error("{path}: corrupt MCAP data: {message}")]
    Corrupt { path: PathBuf, message: String },
    #[error(transparent)]
    InvalidOption(#[from] crate::options::InvalidOption),
}

impl BagError {
    /// A storage error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Self::Io {
            path: path.into(),
            source,
        }
    }

    /// A refusal on `path` that is no OS error (the directory exists, the bag is closed),
    /// kept as an `io::Error` of `kind` so callers match on one variant.
    pub fn io_msg(path: impl Into<PathBuf>, kind: std::io::ErrorKind, message: String) -> Self {
        Self::io(path, std::io::Error::new(kind, message))
    }
}
