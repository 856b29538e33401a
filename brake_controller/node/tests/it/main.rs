//! Controller node tests: one module per behaviour, linked into one test binary so the suite
//! links once per package.

mod bad_inputs;
mod bad_params;
mod latency_fallback;
mod over_the_wire;
mod quarantine;
mod ros2_interop;
mod sim_time;
