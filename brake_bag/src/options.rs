//! How a bag is written: chunk compression, chunk size and split limits, checked before
//! any file is created so a bad option never leaves a half-made bag behind.

use std::time::Duration;

/// MCAP chunk compression.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize, Hash,
)]
#[serde(rename_all = "snake_case")]
pub enum Compression {
    None,
    #[default]
    Zstd,
    Lz4,
}

impl Compression {
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Zstd => "zstd",
            Self::Lz4 => "lz4",
        }
    }

    pub(crate) fn to_mcap(self) -> Option<mcap::Compression> {
        match self {
            Self::None => None,
            Self::Zstd => Some(mcap::Compression::Zstd),
            Self::Lz4 => Some(mcap::Compression::Lz4),
        }
    }
}

impl std::str::FromStr for Compression {
    type Err = InvalidOption;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "none" | "" => Ok(Self::None),
            "zstd" => Ok(Self::Zstd),
            "lz4" => Ok(Self::Lz4),
            _ => Err(InvalidOption {
                name: "compression",
                value: s.to_string(),
                message: "must be none, zstd or lz4".into(),
            }),
        }
    }
}

/// A writer option outside its valid range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("writer option `{name}` = {value}: {message}")]
pub struct InvalidOption {
    pub name: &'static str,
    pub value: String,
    pub message: String,
}

/// How a bag is written.
#[derive(Debug, Clone, PartialEq)]
pub struct WriterOptions {
    pub compression: Compression,
    /// Uncompressed bytes a chunk collects before it is compressed and written [B].
    pub chunk_size: u64,
    /// Start the next file once the current one holds this many bytes [B]; `None`: never.
    /// A file can exceed it by one chunk (its size is checked before each message).
    pub max_file_size: Option<u64>,
    /// Start the next file once its messages span this long in log time; `None`: never.
    pub max_file_duration: Option<Duration>,
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Compression::Zstd,
            chunk_size: Self::DEFAULT_CHUNK_SIZE,
            max_file_size: None,
            max_file_duration: None,
        }
    }
}

impl WriterOptions {
    /// 1 MiB, as the mcap library and rosbag2's MCAP plugin default to.
    pub const DEFAULT_CHUNK_SIZE: u64 = 1 << 20;
    pub const MIN_CHUNK_SIZE: u64 = 1 << 10;
    pub const MAX_CHUNK_SIZE: u64 = 1 << 30;
    /// Smallest split size: a file must hold its header, schemas and channels [B].
    pub const MIN_FILE_SIZE: u64 = 16 << 10;

    pub fn validate(&self) -> Result<(), InvalidOption> {
        if !(Self::MIN_CHUNK_SIZE..=Self::MAX_CHUNK_SIZE).contains(&self.chunk_size) {
            return Err(InvalidOption {
                name: "chunk_size",
                value: format!("{} B", self.chunk_size),
                message: format!(
                    "must be within [{}, {}] B",
                    Self::MIN_CHUNK_SIZE,
                    Self::MAX_CHUNK_SIZE
                ),
            });
        }
        if let Some(s) = self.max_file_size {
            if s < Self::MIN_FILE_SIZE {
                return Err(InvalidOption {
                    name: "max_file_size",
                    value: format!("{s} B"),
                    message: format!("must be at least {} B", Self::MIN_FILE_SIZE),
                });
            }
        }
        if let Some(d) = self.max_file_duration {
            if d.is_zero() {
                return Err(InvalidOption {
                    name: "max_file_duration",
                    value: format!("{} s", d.as_secs_f64()),
                    message: "must be > 0 s".into(),
                });
            }
        }
        Ok(())
    }
}
