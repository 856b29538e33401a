//! Each Rust struct must list the same fields in the same order as its .msg file; the
//! serde field order is read back by serialising a default value to JSON.

use brake_msgs::*;
use serde::Serialize;

/// Field names of `T` in serialisation order (the order CDR writes them).
fn serde_fields<T: Serialize + Default>() -> Vec<String> {
    field_order::to_keys(&T::default())
}

mod field_order {
    use serde::ser::{self, Serialize};

    /// Collects the top-level field names of a struct in serialisation order.
    pub fn to_keys<T: Serialize>(v: &T) -> Vec<String> {
        let mut keys = Vec::new();
        v.serialize(KeySerializer { keys: &mut keys })
            .expect("serialise");
        keys
    }

    struct KeySerializer<'a> {
        keys: &'a mut Vec<String>,
    }

    #[derive(Debug)]
    struct Error(String);
    impl std::fmt::Display for Error {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(&self.0)
        }
    }
    impl std::error::Error for Error {}
    impl ser::Error for Error {
        fn custom<T: std::fmt::Display>(msg: T) -> Self {
            Error(msg.to_string())
        }
    }

    impl<'a> ser::SerializeStruct for KeySerializer<'a> {
        type Ok = ();
        type Error = Error;
        fn serialize_field<T: ?Sized + Serialize>(
            &mut self,
            key: &'static str,
            _: &T,
        ) -> Result<(), Error> {
            self.keys.push(key.to_string());
            Ok(())
        }
        fn end(self) -> Result<(), Error> {
            Ok(())
        }
    }

    macro_rules! unsupported {
        ($($name:ident($($t:ty),*)),*) => {
            $(fn $name(self, $(_: $t),*) -> Result<(), Error> { Err(Error("not a struct".into())) })*
        };
    }

    impl<'a> ser::Serializer for KeySerializer<'a> {
        type Ok = ();
        type Error = Error;
        type SerializeSeq = ser::Impossible<(), Error>;
        type SerializeTuple = ser::Impossible<(), Error>;
        type SerializeTupleStruct = ser::Impossible<(), Error>;
        type SerializeTupleVariant = ser::Impossible<(), Error>;
        type SerializeMap = ser::Impossible<(), Error>;
        type SerializeStruct = Self;
        type SerializeStructVariant = ser::Impossible<(), Error>;
        fn serialize_struct(self, _: &'static str, _: usize) -> Result<Self, Error> {
            Ok(self)
        }
        unsupported!(
            serialize_bool(bool),
            serialize_i8(i8),
            serialize_i16(i16),
            serialize_i32(i32),
            serialize_i64(i64),
            serialize_u8(u8),
            serialize_u16(u16),
            serialize_u32(u32),
            serialize_u64(u64),
            serialize_f32(f32),
            serialize_f64(f64),
            serialize_char(char),
            serialize_str(&str),
            serialize_bytes(&[u8]),
            serialize_none(),
            serialize_unit(),
            serialize_unit_struct(&'static str),
            serialize_unit_variant(&'static str, u32, &'static str)
        );
        fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_newtype_struct<T: ?Sized + Serialize>(
            self,
            _: &'static str,
            _: &T,
        ) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_newtype_variant<T: ?Sized + Serialize>(
            self,
            _: &'static str,
            _: u32,
            _: &'static str,
            _: &T,
        ) -> Result<(), Error> {
            Err(Error("not a struct".into()))
        }
        fn serialize_seq(self, _: Option<usize>) -> Result<Self::SerializeSeq, Error> {
            Err(Error("seq".into()))
        }
        fn serialize_tuple(self, _: usize) -> Result<Self::SerializeTuple, Error> {
            Err(Error("tuple".into()))
        }
        fn serialize_tuple_struct(
            self,
            _: &'static str,
            _: usize,
        ) -> Result<Self::SerializeTupleStruct, Error> {
            Err(Error("tuple".into()))
        }
        fn serialize_tuple_variant(
            self,
            _: &'static str,
            _: u32,
            _: &'static str,
            _: usize,
        ) -> Result<Self::SerializeTupleVariant, Error> {
            Err(Error("tuple".into()))
        }
        fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, Error> {
            Err(Error("map".into()))
        }
        fn serialize_struct_variant(
            self,
            _: &'static str,
            _: u32,
            _: &'static str,
            _: usize,
        ) -> Result<Self::SerializeStructVariant, Error> {
            Err(Error("variant".into()))
        }
    }
}

fn msg(name: &str) -> Vec<String> {
    let text = MSG_DEFINITIONS
        .iter()
        .find(|(n, _)| *n == name)
        .expect(name)
        .1;
    msg_field_names(text)
}

#[test]
fn every_struct_mirrors_its_msg_file() {
    assert_eq!(
        serde_fields::<ForceDemand>(),
        msg("brake_msgs/msg/ForceDemand")
    );
    assert_eq!(
        serde_fields::<BrakeState>(),
        msg("brake_msgs/msg/BrakeState")
    );
    assert_eq!(
        serde_fields::<ValveCommand>(),
        msg("brake_msgs/msg/ValveCommand")
    );
    assert_eq!(
        serde_fields::<ControllerState>(),
        msg("brake_msgs/msg/ControllerState")
    );
    assert_eq!(
        serde_fields::<SupportingForce>(),
        msg("brake_msgs/msg/SupportingForce")
    );
    assert_eq!(serde_fields::<Friction>(), msg("brake_msgs/msg/Friction"));
    assert_eq!(
        serde_fields::<Suspension>(),
        msg("brake_msgs/msg/Suspension")
    );
}

#[test]
fn fixed_names_required_by_outside_tests_exist() {
    let bs = msg("brake_msgs/msg/BrakeState");
    for f in [
        "header",
        "pressure",
        "normal_force",
        "friction_force",
        "supporting_force",
        "brake_torque",
        "friction_coefficient",
        "alpha",
        "spool_position",
    ] {
        assert!(bs.contains(&f.to_string()), "BrakeState lacks {f}");
    }
    assert_eq!(msg("brake_msgs/msg/ForceDemand"), vec!["header", "force"]);
}

#[test]
fn every_msg_file_is_listed_in_cmake() {
    let cmake = include_str!("../CMakeLists.txt");
    for entry in std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/msg")).unwrap() {
        let name = entry.unwrap().file_name().into_string().unwrap();
        assert!(
            cmake.contains(&format!("\"msg/{name}\"")),
            "{name} missing from CMakeLists.txt"
        );
        let ty = format!("brake_msgs/msg/{}", name.trim_end_matches(".msg"));
        assert!(
            MSG_DEFINITIONS.iter().any(|(n, _)| *n == ty),
            "{ty} missing from MSG_DEFINITIONS"
        );
    }
}
