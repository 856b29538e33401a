//! Helpers for the tests and benchmarks only (never a dependency of a product crate):
//!
//! * [`netns`]: re-run a test inside a private network namespace with only loopback, so DDS
//!   discovery never reaches the machine's interfaces; the project's own test hosts
//!   (named namespaces joined by veth); the workspace's binaries next to the test.
//! * [`ros2_env`]: the Python ROS 2 environment (rclpy on Fast DDS, the Cyclone DDS
//!   binding, bag readers) that `scripts/setup_ros2_env.sh` installs.

pub mod netns;
pub mod ros2_env;
