//! The plant simulator's node: `plant` (sans-I/O core and drivers, a pure-ish
//! `run(config, io)` driven through channels, so tests exercise the node logic without DDS),
//! `fallback` (the pure valve driver that takes over when the controller is lost, real
//! time) and `plant_shell` (the thin DDS shell its binary runs).

pub mod container;
mod container_shell;
pub mod fallback;
pub mod plant;
pub mod plant_shell;
pub mod unit;
