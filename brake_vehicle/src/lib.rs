//! The vehicle around one brake unit: what turns a controlled brake torque into a stopping
//! distance (docs/model.md, "Vehicle").
//!
//! A brake unit (one disc, its caliper and valve) carries a share of the vehicle's mass and
//! acts on one wheel. The wheel touches the rail through an adhesion law that depends on
//! speed, rail condition and slip; above the available adhesion the wheel slides, and a
//! wheel-slide protection vents the demand until the wheel turns again. The pads' friction
//! coefficient rises at low speed and fades with disc temperature. [`stop::run_stop`] drives
//! the coupled brake loop (`brake_controller::closed_loop::BrakeLoop`) with the wheel's
//! speed, steps the vehicle with the brake torque the loop produces, holds the vehicle once
//! it has stopped, and accounts for every joule.
//!
//! Like the plant and the controller, this crate does no I/O and reads no clock: time is
//! the step count times the exchange period, randomness is seeded.

pub mod adhesion;
pub mod pad_friction;
pub mod params;
pub mod stop;
pub mod wheel_slide_protection;

pub use params::{VehicleParams, GRAVITY};
pub use stop::{run_stop, StopError, StopResult, StopScenario};
