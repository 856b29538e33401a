//! Experiments, metrics, plots and reports for the hydromechanically controlled railway
//! disc brake. The `brake_analysis` binary's `paper` command reproduces the paper's
//! figures 4, 5b, 9a, 9b and 10 and the delay margins from the pure model crates, and adds
//! the stopping distances of a vehicle and the delay margin over the operating envelope
//! ([`stopping`], [`experiments::delay_margin_at`]); its `bag`
//! command analyses a recorded run with the same metrics, next to the model ([`recorded`]).

pub mod experiments;
pub mod metrics;
pub mod paper;
pub mod plot;
pub mod recorded;
pub mod stopping;
