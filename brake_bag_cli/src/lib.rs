//! The `brake_bag` tools: `info`, `recover`, `play` and `regress`. The pure parts (topic
//! selection, remapping, the playback schedule, raw CDR pass-through and the regression
//! comparison) live here so tests drive them directly; `main.rs` only parses arguments.

pub mod info;
pub mod play;
pub mod regress;
