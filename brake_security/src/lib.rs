//! SROS2 for the brake suite: the ROS 2 security environment (`ROS_SECURITY_*`,
//! `--enclave`), checks of an enclave's files before a node starts, and a keystore writer
//! in the layout of `ros2 security` with the suite's own access policy.
//!
//! The DDS side (authentication, access control, encryption) is RustDDS's implementation
//! of DDS Security, reached through `ros2-client`'s `security` feature.

pub mod check;
pub mod decide;
pub mod documents;
pub mod env;
pub mod keystore;
pub mod policy;
pub mod product;

pub use check::{check_enclave, CheckedEnclave, FileError, Problem};
pub use decide::{decide, Decision, Refused};
pub use env::{SecurityEnv, Strategy};
pub use keystore::{Keystore, KeystoreError};
