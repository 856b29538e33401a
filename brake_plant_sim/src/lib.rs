//! Plant model of the railway disc brake with hydromechanically controlled brake torque
//! (Petry, Zaki, Murrenhoff, IFAS RWTH Aachen).
//!
//! Everything here is pure and deterministic: no I/O, no clock (parameter files are read by
//! the `brake_params` crate). Time enters as `t` and
//! `dt`. SI units throughout (m, kg, s, N, Pa, m^3/s, rad, K).
//!
//! * [`params`]: one serde struct per component, defaults from the design brief, validation.
//! * [`orifice`]: turbulent orifice flow with a laminar transition near dp = 0.
//! * [`linkage`]: 2-D linkage of caliper, pivot bearing and support arm: `alpha(dy, dx)`.
//! * [`plant`]: metering edges, pressure build-up, brake piston, pads, disc, thermal state.
//! * [`integrator`]: fixed-step RK4.
//! * [`disturbance`] and [`scenario`]: mu, dy, dx, demand and drive profiles, YAML scenarios.

pub mod disturbance;
pub mod integrator;
pub mod linkage;
pub mod orifice;
pub mod params;
pub mod plant;
pub mod rng;
pub mod scenario;

pub use params::{ParamError, PlantParams};
pub use plant::{Plant, PlantInputs, PlantOutputs, PlantState};
