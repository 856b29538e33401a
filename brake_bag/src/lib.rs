//! Bags that `ros2 bag`, Foxglove, `rosbags` and `mcap-ros2-support` open: an MCAP file
//! with the `ros2` profile, one `ros2msg` schema per type (its .msg text, then each
//! dependency once after a line of 80 `=` and `MSG: pkg/Type`), `cdr` messages with their
//! encapsulation header, `offered_qos_profiles` and `topic_type_hash` channel metadata, a
//! `rosbag2` metadata record, and `metadata.yaml` beside it (rosbag2 version 8 layout).

pub mod error;
pub mod metadata;
pub mod options;
pub mod reader;
pub mod recover;
pub mod schema;
pub mod writer;

pub use error::BagError;
pub use metadata::{BagFile, Metadata};
pub use options::{Compression, InvalidOption, WriterOptions};
pub use reader::{BagInfo, BagMessage, BagReader, TopicInfo};
pub use recover::{recover, RecoverReport};
pub use writer::{BagSummary, BagWriter, Closed, TopicId};

/// CDR-encodes a message the way DDS sends it: the 4-byte encapsulation header
/// (CDR little endian) followed by the plain CDR body.
pub fn encode_cdr<T: serde::Serialize>(msg: &T) -> Result<Vec<u8>, BagError> {
    let mut out = vec![0x00, 0x01, 0x00, 0x00];
    cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut out, msg)
        .map_err(|e| BagError::Encode(e.to_string()))?;
    Ok(out)
}

/// Decodes what [`encode_cdr`] wrote (checks the encapsulation header).
pub fn decode_cdr<T: serde::de::DeserializeOwned>(data: &[u8]) -> Result<T, BagError> {
    match data {
        [0x00, 0x01, _, _, body @ ..] => {
            cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body)
                .map(|(v, _)| v)
                .map_err(|e| BagError::Decode(e.to_string()))
        }
        _ => Err(BagError::Decode(
            "not little-endian plain CDR (encapsulation 0x0001)".into(),
        )),
    }
}
