//! Loading parameters from ROS 2 style parameter files and scenarios from YAML.
//!
//! A ROS 2 parameter file maps a node name to `ros__parameters`:
//! ```yaml
//! brake_plant_sim:
//!   ros__parameters:
//!     hydraulics:
//!       supply_pressure: 1.0e7
//! ```
//! Nested maps become dotted ROS parameter names (`hydraulics.supply_pressure`). The node
//! key may be the bare node name, a fully qualified `/ns/node`, or the wildcard `/**`.
//! Every error names the file, the field path and the offending value.

use crate::rule::{ParamError, Validate};
use serde::de::DeserializeOwned;
use serde_yaml_ng::Value;

#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{source_name}: not valid YAML: {message}")]
    Syntax {
        source_name: String,
        message: String,
    },
    #[error("{source_name}: no entry for node `{node}` (found: {available:?}; expected `{node}:`, `/ns/{node}:` or `/**:`)")]
    NodeNotFound {
        source_name: String,
        node: String,
        available: Vec<String>,
    },
    #[error("{source_name}: node `{node}` has no `ros__parameters` map")]
    MissingRosParameters { source_name: String, node: String },
    #[error("{source_name}: field `{path}`: {message}")]
    Field {
        source_name: String,
        path: String,
        message: String,
    },
    #[error("{source_name}: more than {limit} YAML values (anchors and aliases count once per use); the limit keeps a small file from expanding without bound")]
    TooManyNodes { source_name: String, limit: usize },
    #[error(transparent)]
    Read(#[from] crate::file::ReadError),
    // The ParamError is shown inline, not as a source, so `{:#}` chains print it once.
    #[error("{source_name}: {error}")]
    Invalid {
        source_name: String,
        error: ParamError,
    },
}

/// Most YAML values (scalars, sequences, maps, each alias use counted again) a parameter or
/// scenario document may hold. A shipped scenario has a few hundred; a 100 000-point
/// profile has 300 000. serde_yaml_ng bounds alias replay only to 100x the document's
/// events, so an alias bomb in a 16 MiB file could still expand to billions of values.
pub const MAX_YAML_NODES: usize = 1_000_000;

/// Counts the values of a document without building them, failing past `limit`.
struct NodeBudget<'a> {
    left: &'a std::cell::Cell<usize>,
}

impl NodeBudget<'_> {
    fn spend<E: serde::de::Error>(&self) -> Result<(), E> {
        match self.left.get().checked_sub(1) {
            Some(n) => {
                self.left.set(n);
                Ok(())
            }
            None => Err(E::custom(BUDGET_EXCEEDED)),
        }
    }
}

const BUDGET_EXCEEDED: &str = "yaml node budget exceeded";

impl<'de> serde::de::DeserializeSeed<'de> for NodeBudget<'_> {
    type Value = ();
    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> serde::de::Visitor<'de> for NodeBudget<'_> {
    type Value = ();
    fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.write_str("any YAML value")
    }
    fn visit_bool<E: serde::de::Error>(self, _: bool) -> Result<(), E> {
        self.spend()
    }
    fn visit_i64<E: serde::de::Error>(self, _: i64) -> Result<(), E> {
        self.spend()
    }
    fn visit_u64<E: serde::de::Error>(self, _: u64) -> Result<(), E> {
        self.spend()
    }
    fn visit_f64<E: serde::de::Error>(self, _: f64) -> Result<(), E> {
        self.spend()
    }
    fn visit_str<E: serde::de::Error>(self, _: &str) -> Result<(), E> {
        self.spend()
    }
    fn visit_unit<E: serde::de::Error>(self) -> Result<(), E> {
        self.spend()
    }
    fn visit_none<E: serde::de::Error>(self) -> Result<(), E> {
        self.spend()
    }
    fn visit_some<D: serde::Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(self)
    }
    fn visit_seq<A: serde::de::SeqAccess<'de>>(self, mut a: A) -> Result<(), A::Error> {
        self.spend()?;
        while a
            .next_element_seed(NodeBudget { left: self.left })?
            .is_some()
        {}
        Ok(())
    }
    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut a: A) -> Result<(), A::Error> {
        self.spend()?;
        while a.next_key_seed(NodeBudget { left: self.left })?.is_some() {
            a.next_value_seed(NodeBudget { left: self.left })?;
        }
        Ok(())
    }
    fn visit_enum<A: serde::de::EnumAccess<'de>>(self, a: A) -> Result<(), A::Error> {
        use serde::de::VariantAccess;
        let ((), v) = a.variant_seed(NodeBudget { left: self.left })?;
        v.newtype_variant_seed(NodeBudget { left: self.left })
    }
}

/// Fails if the document holds more than [`MAX_YAML_NODES`] values. Walks the parser's
/// events without allocating values, so the check costs at most the budget.
fn check_node_budget(text: &str, source_name: &str) -> Result<(), ConfigError> {
    use serde::de::DeserializeSeed;
    let left = std::cell::Cell::new(MAX_YAML_NODES);
    match (NodeBudget { left: &left }).deserialize(serde_yaml_ng::Deserializer::from_str(text)) {
        Err(e) if left.get() == 0 && e.to_string().contains(BUDGET_EXCEEDED) => {
            Err(ConfigError::TooManyNodes {
                source_name: source_name.to_string(),
                limit: MAX_YAML_NODES,
            })
        }
        // Syntax errors are reported by the real parse, with its own wording.
        _ => Ok(()),
    }
}

/// Parses YAML text into a value after checking its size in values ([`MAX_YAML_NODES`]).
pub fn parse_value(text: &str, source_name: &str) -> Result<Value, ConfigError> {
    parse_yaml(text, source_name)
}

fn parse_yaml(text: &str, source_name: &str) -> Result<Value, ConfigError> {
    check_node_budget(text, source_name)?;
    serde_yaml_ng::from_str(text).map_err(|e| ConfigError::Syntax {
        source_name: source_name.to_string(),
        message: e.to_string(),
    })
}

/// Deserialises YAML text into `T`, tracking the dotted path of a bad field. Enums are read
/// as plain strings or single-key maps (`{ramp: {...}}`) rather than YAML `!tags`.
fn deserialize_text<T: DeserializeOwned>(text: &str, source_name: &str) -> Result<T, ConfigError> {
    let mut track = serde_path_to_error::Track::new();
    let de = serde_yaml_ng::Deserializer::from_str(text);
    let tracked = serde_path_to_error::Deserializer::new(de, &mut track);
    serde_yaml_ng::with::singleton_map_recursive::deserialize(tracked).map_err(
        |e: serde_yaml_ng::Error| {
            let path = track.path().to_string();
            let message = e.to_string();
            // The YAML error repeats the path in front; keep just its own words.
            let message = message
                .strip_prefix(&format!("{path}: "))
                .map(str::to_string)
                .unwrap_or(message);
            ConfigError::Field {
                source_name: source_name.to_string(),
                path: if path == "." {
                    "(top level)".into()
                } else {
                    path
                },
                message,
            }
        },
    )
}

/// Deserialises a YAML value into `T`, reporting the dotted path of a bad field. The value
/// goes back through text so enums read the same way as in a plain file.
pub fn from_value<T: DeserializeOwned>(value: Value, source_name: &str) -> Result<T, ConfigError> {
    let text = serde_yaml_ng::to_string(&value).map_err(|e| ConfigError::Syntax {
        source_name: source_name.to_string(),
        message: e.to_string(),
    })?;
    deserialize_text(&text, source_name)
}

/// Parses and validates a plain YAML document (for example a scenario file).
pub fn load_yaml<T: DeserializeOwned + Validate>(
    text: &str,
    source_name: &str,
) -> Result<T, ConfigError> {
    // Syntax first, so a broken file is reported as such rather than as a field error.
    parse_yaml(text, source_name)?;
    let t: T = deserialize_text(text, source_name)?;
    t.validate().map_err(|error| ConfigError::Invalid {
        source_name: source_name.to_string(),
        error,
    })?;
    Ok(t)
}

/// Whether the top-level key `key` of a parameter file applies to node `node`: the bare
/// node name, a fully qualified `/ns/node`, or the wildcard `/**`.
pub fn node_entry_applies(key: &str, node: &str) -> bool {
    key == node || key == "/**" || key.starts_with('/') && key.rsplit('/').next() == Some(node)
}

/// Finds the `ros__parameters` of `node` in a ROS 2 parameter file and deserialises and
/// validates them into `T`. Missing fields take their defaults.
pub fn load_ros_parameters<T: DeserializeOwned + Validate>(
    text: &str,
    node: &str,
    source_name: &str,
) -> Result<T, ConfigError> {
    let root = parse_yaml(text, source_name)?;
    let map = root.as_mapping().ok_or_else(|| ConfigError::Syntax {
        source_name: source_name.to_string(),
        message: "top level must be a map of node names".into(),
    })?;
    let keys: Vec<String> = map
        .keys()
        .filter_map(|k| k.as_str().map(str::to_string))
        .collect();
    let entry = map
        .iter()
        .find(|(k, _)| k.as_str() == Some(node))
        .or_else(|| {
            map.iter()
                .find(|(k, _)| k.as_str().is_some_and(|k| node_entry_applies(k, node)))
        })
        .ok_or_else(|| ConfigError::NodeNotFound {
            source_name: source_name.to_string(),
            node: node.to_string(),
            available: keys,
        })?;
    let params = entry
        .1
        .as_mapping()
        .and_then(|m| m.get("ros__parameters"))
        .cloned()
        .ok_or_else(|| ConfigError::MissingRosParameters {
            source_name: source_name.to_string(),
            node: node.to_string(),
        })?;
    let t: T = from_value(params, source_name)?;
    t.validate().map_err(|error| ConfigError::Invalid {
        source_name: source_name.to_string(),
        error,
    })?;
    Ok(t)
}

/// Reads a text input (parameter or scenario file) of at most
/// [`TEXT_FILE_CAP`](crate::file::TEXT_FILE_CAP); devices, FIFOs and directories are
/// refused before reading. The error names the path.
pub fn read_file(path: &std::path::Path) -> Result<String, ConfigError> {
    Ok(crate::file::read_text_capped(
        path,
        crate::file::TEXT_FILE_CAP,
    )?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_alias_bomb_is_refused_by_its_value_count() {
        // 10^8 values from 10 kB, with few enough alias jumps (about 10^5) that
        // serde_yaml_ng's own repetition limit (100 jumps per event) does not trip.
        let x = vec!["x"; 1000].join(", ");
        let a0 = vec!["*a0"; 1000].join(", ");
        let a1 = vec!["*a1"; 100].join(", ");
        let text = format!("a0: &a0 [{x}]\na1: &a1 [{a0}]\na2: [{a1}]\n");
        assert!(text.len() < 10_000);
        let e = parse_value(&text, "bomb.yaml").unwrap_err();
        assert!(
            matches!(
                e,
                ConfigError::TooManyNodes {
                    limit: MAX_YAML_NODES,
                    ..
                }
            ),
            "{e}"
        );
        assert!(
            e.to_string()
                .starts_with("bomb.yaml: more than 1000000 YAML values"),
            "{e}"
        );
    }

    #[test]
    fn a_document_within_the_budget_parses_and_syntax_errors_keep_their_wording() {
        let v = parse_value("a: &x [1, 2]\nb: *x\n", "ok.yaml").unwrap();
        assert_eq!(v["b"][1].as_u64(), Some(2));
        let e = parse_value("a: [1, 2\n", "bad.yaml").unwrap_err();
        assert!(matches!(e, ConfigError::Syntax { .. }), "{e}");
    }
}
