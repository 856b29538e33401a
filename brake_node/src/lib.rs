//! Shared ROS 2 plumbing for every brake node. Pure parts (argument parsing, names,
//! environment, input validation) are here; the DDS-facing parts build on `ros2-client`.

pub mod cli;
pub mod diagnostics;
pub mod driver;
pub mod env;
pub mod ingress;
pub mod input_guard;
pub mod layout;
pub mod names;
pub mod param_tree;
pub mod polled_readers;
pub mod ros;
pub mod ros_args;
pub mod rt;
pub mod static_peers;
pub mod timing;
