//! The vehicle's behaviours as physical assertions, one module per behaviour, linked into
//! one test binary.

mod common;
mod energy_balance;
mod holding_on_a_gradient;
mod stopping_distance;
mod wheel_slide;
