//! Analysis tests: one module per behaviour, linked into one test binary so the suite
//! links once per package.

#[allow(dead_code)]
mod common;
mod paper_command;
mod recorded_bad_bags;
mod recorded_bag_command;
mod recorded_error_response;
mod recorded_from_bag;
mod recorded_gaps;
mod recorded_model_alignment;
mod recorded_noisy_demand;
mod recorded_over_dds;
mod recorded_split_model;
mod recorded_step_metrics;
mod recorded_sweep;
