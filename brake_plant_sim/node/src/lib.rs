//! Node shells of the plant side: `plant` (the brake simulator) and `disturbance` (the
//! scenario player). Each has a pure-ish `run(config, io)` driven through channels, so tests
//! exercise the node logic without DDS, and a thin DDS shell in its binary.

pub mod disturbance;
pub mod disturbance_shell;
pub mod fallback;
pub mod plant;
pub mod plant_shell;
