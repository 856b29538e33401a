//! Experiments, metrics, plots and reports for the hydromechanically controlled railway
//! disc brake. The `brake_analysis` binary's `paper` command reproduces the paper's
//! figures 4, 5b, 9a, 9b and 10 and the delay margins from the pure model crates.

pub mod experiments;
pub mod metrics;
pub mod paper;
pub mod plot;
