//! Strict decoding of CDR strings.
//!
//! A CDR string is a u32 length, the UTF-8 bytes and one NUL, the NUL counted in the
//! length. The CDR decoder RustDDS uses drops the last byte whether it is a NUL or not and
//! sets no bound on the length, so a sample without its terminator or with a 60 kB
//! `frame_id` would be accepted. Here a string field is read as its raw bytes instead
//! (the same wire layout as a byte sequence) and refused, which makes the whole sample
//! malformed, unless it ends in exactly one NUL, has no other NUL, is UTF-8 and fits its
//! limit. Human-readable formats (YAML, JSON) have no terminator and only get the limit.

use serde::de::{Deserializer, Error, Visitor};

/// Longest `header.frame_id` accepted [bytes, without the NUL]: ROS frame names are short
/// identifiers (`brake_unit_0`); 256 leaves room for any namespaced name.
pub const MAX_FRAME_ID_BYTES: usize = 256;

/// Longest other string field accepted (diagnostic names, messages, key/value pairs)
/// [bytes, without the NUL]: far above what the nodes write, small enough that one
/// sample cannot carry megabytes of text.
pub const MAX_TEXT_BYTES: usize = 64 << 10;

struct Strict<const MAX: usize>;

impl<const MAX: usize> Strict<MAX> {
    fn check_len<E: Error>(len: usize) -> Result<(), E> {
        if len > MAX {
            return Err(E::custom(format!(
                "string of {len} bytes is longer than the limit of {MAX} bytes"
            )));
        }
        Ok(())
    }
}

impl<'de, const MAX: usize> Visitor<'de> for Strict<MAX> {
    type Value = String;

    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(f, "a NUL-terminated UTF-8 string of at most {MAX} bytes")
    }

    fn visit_bytes<E: Error>(self, b: &[u8]) -> Result<String, E> {
        let Some((&0, text)) = b.split_last() else {
            return Err(E::custom(match b.last() {
                None => "string without its NUL terminator (length 0)".to_string(),
                Some(x) => format!("string without its NUL terminator (last byte {x:#04x})"),
            }));
        };
        Self::check_len(text.len())?;
        if let Some(i) = text.iter().position(|&c| c == 0) {
            return Err(E::custom(format!("string with a NUL inside, at byte {i}")));
        }
        std::str::from_utf8(text)
            .map(str::to_string)
            .map_err(|e| E::custom(format!("string is not UTF-8: {e}")))
    }

    fn visit_str<E: Error>(self, s: &str) -> Result<String, E> {
        Self::check_len(s.len())?;
        Ok(s.to_string())
    }
}

fn strict<'de, D: Deserializer<'de>, const MAX: usize>(d: D) -> Result<String, D::Error> {
    if d.is_human_readable() {
        d.deserialize_string(Strict::<MAX>)
    } else {
        d.deserialize_bytes(Strict::<MAX>)
    }
}

/// `deserialize_with` for `header.frame_id`.
pub fn frame_id<'de, D: Deserializer<'de>>(d: D) -> Result<String, D::Error> {
    strict::<D, MAX_FRAME_ID_BYTES>(d)
}

/// `deserialize_with` for the other string fields.
pub fn text<'de, D: Deserializer<'de>>(d: D) -> Result<String, D::Error> {
    strict::<D, MAX_TEXT_BYTES>(d)
}

#[cfg(test)]
mod tests {
    use crate::{ForceDemand, Header, Time};
    use byteorder::{LittleEndian, WriteBytesExt};

    /// CDR body of a ForceDemand whose frame_id is `len` (u32) then `bytes` as given.
    fn force_demand(len: u32, bytes: &[u8]) -> Vec<u8> {
        let mut b = Vec::new();
        b.write_i32::<LittleEndian>(1).unwrap();
        b.write_u32::<LittleEndian>(2).unwrap();
        b.write_u32::<LittleEndian>(len).unwrap();
        b.extend_from_slice(bytes);
        while b.len() % 8 != 0 {
            b.push(0);
        }
        b.write_f64::<LittleEndian>(1570.8).unwrap();
        b
    }

    fn decode(b: &[u8]) -> Result<ForceDemand, String> {
        cdr_encoding::from_bytes::<ForceDemand, LittleEndian>(b)
            .map(|(m, _)| m)
            .map_err(|e| e.to_string())
    }

    #[test]
    fn a_terminated_frame_id_round_trips() {
        let m = ForceDemand {
            header: Header {
                stamp: Time { sec: 1, nanosec: 2 },
                frame_id: "brake_unit_0".into(),
            },
            force: 1570.8,
        };
        let b = cdr_encoding::to_vec::<_, LittleEndian>(&m).unwrap();
        assert_eq!(b, force_demand(13, b"brake_unit_0\0"));
        assert_eq!(decode(&b).unwrap(), m);
    }

    #[test]
    fn a_frame_id_without_its_terminator_is_refused() {
        // RustDDS's decoder alone would return "brake_unit_" (the last byte dropped).
        let e = decode(&force_demand(12, b"brake_unit_0")).unwrap_err();
        assert!(
            e.contains("without its NUL terminator (last byte 0x30)"),
            "{e}"
        );
        let e = decode(&force_demand(0, b"")).unwrap_err();
        assert!(e.contains("without its NUL terminator (length 0)"), "{e}");
        let e = decode(&force_demand(4, b"a\0b\0")).unwrap_err();
        assert!(e.contains("NUL inside, at byte 1"), "{e}");
    }

    #[test]
    fn an_over_long_frame_id_is_refused_and_the_limit_itself_accepted() {
        let mut long = vec![b'f'; 60_000];
        long.push(0);
        let e = decode(&force_demand(long.len() as u32, &long)).unwrap_err();
        assert!(
            e.contains("string of 60000 bytes is longer than the limit of 256 bytes"),
            "{e}"
        );
        let mut max = vec![b'f'; super::MAX_FRAME_ID_BYTES];
        max.push(0);
        let m = decode(&force_demand(max.len() as u32, &max)).unwrap();
        assert_eq!(m.header.frame_id.len(), super::MAX_FRAME_ID_BYTES);
    }
}
