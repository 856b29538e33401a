//! Helpers for the tests and benchmarks only (never a dependency of a product crate):
//!
//! * [`netns`]: re-run a test inside a private network namespace with only loopback, so DDS
//!   discovery never reaches the machine's interfaces; the project's own test hosts
//!   (named namespaces joined by veth); the workspace's binaries next to the test.
//! * [`netfault`]: loss, duplication, partitions, delay and reordering (iptables and an
//!   NFQUEUE queue program) inside the test's own namespace, and a plain UDP probe that
//!   measures them (loss, duplicates, reordered share, one-way delay quantiles).
//! * [`nodes`]: node processes stopped (SIGINT, then SIGKILL) and reaped on drop, started with their log in a
//!   scratch directory that is kept when the test fails.
//! * [`peer`]: Cyclone DDS's `ddsperf` ping/pong as the benchmarks' peer, per-second latency
//!   windows cut the same way for both stacks, and a process's CPU share.
//! * [`dds`] (feature `dds`): the runtime and the test's own ros2-client node.
//! * [`ros2_env`]: the Python ROS 2 environment (rclpy on Fast DDS, the Cyclone DDS
//!   binding, bag readers) that `scripts/setup_ros2_env.sh` installs.
//! * [`capture`]: a packet capture of loopback, for tests of what crosses the wire.

pub mod capture;
#[cfg(feature = "dds")]
pub mod dds;
pub mod netfault;
pub mod netns;
pub mod nodes;
pub mod peer;
pub mod ros2_env;
