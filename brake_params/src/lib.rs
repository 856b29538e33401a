//! Parameter loading and validation shared by the model crates, the node shells, the
//! recorder and the tools.
//!
//! * [`file`]: capped reading of regular files ([`read_text_capped`], [`TEXT_FILE_CAP`]).
//! * [`rule`]: what a numeric parameter must satisfy ([`Rule`], [`check`]) and the error
//!   that names the dotted parameter and its value ([`ParamError`]); the [`Validate`] trait
//!   every config struct implements.
//! * [`load`]: ROS 2 parameter files (`node: ros__parameters: {...}`) and plain YAML
//!   documents (scenarios), with errors that name the file, the field path and the value.
//!
//! This is a leaf crate: it depends on no other brake crate, so the physics crates can
//! validate their parameters without depending on any ROS plumbing, and the plumbing can
//! load parameters without depending on the physics.

pub mod file;
pub mod load;
pub mod rule;

pub use file::{read_bytes_capped, read_text_capped, ReadError, TEXT_FILE_CAP};
pub use load::{
    from_value, load_ros_parameters, load_yaml, node_entry_applies, parse_value, read_file,
    ConfigError, MAX_YAML_NODES,
};
pub use rule::{check, check_all, join, ParamError, Rule, Validate};
