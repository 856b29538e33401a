//! The one error type of bag writing, reading and recovery; variants carry the path
//! and the offending detail so a user can tell which file and what was wrong.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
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
    InvalidOption(#[from] crate::writer::InvalidOption),
}
