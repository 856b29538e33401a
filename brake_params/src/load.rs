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
    #[error("{source_name}: cannot read: {message}")]
    Io {
        source_name: String,
        message: String,
    },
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
    // The ParamError is shown inline, not as a source, so `{:#}` chains print it once.
    #[error("{source_name}: {error}")]
    Invalid {
        source_name: String,
        error: ParamError,
    },
}

fn parse_yaml(text: &str, source_name: &str) -> Result<Value, ConfigError> {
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

/// Reads a file as text; the error names the path.
pub fn read_file(path: &std::path::Path) -> Result<String, ConfigError> {
    std::fs::read_to_string(path).map_err(|e| ConfigError::Io {
        source_name: path.display().to_string(),
        message: e.to_string(),
    })
}
