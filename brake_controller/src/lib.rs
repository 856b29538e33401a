//! Hydromechanical brake-torque controller of the railway disc brake.
//!
//! * [`admission`]: the checks a parameter set must pass before a node runs it (RK4
//!   stability of the spool, command range, pilot limit, closed-loop stability and delay margin).
//! * [`valve`]: the main-valve spool force balance (eq. 3, spring term corrected), the set
//!   force `F_S,set = p_set A_valve`, the bidirectional capture of F_S (figs. 11, 12) and
//!   the open-loop baseline (a conventional pressure-controlled brake).
//! * [`closed_loop`]: plant + valve as one coupled model, stepped with RK4, and the
//!   scenario runner that records time series.
//! * [`envelope`]: the supporting force the supply can deliver at a given mu and alpha, and
//!   the demand limit that follows from it.
//! * [`friction_estimate`]: mu at the operating point from the measured pressure and F_S
//!   (for the delay margin the real-time supervisor compares with).
//! * [`linear`]: operating points, numerical linearisation, the corrected third-order
//!   transfer function (docs/model.md, "Linearised loop"), Routh-Hurwitz, Bode, margins and delay margin.
//!
//! Pure and deterministic: no I/O, no clock; time enters as `t` and `dt`.

pub mod admission;
pub mod closed_loop;
pub mod envelope;
pub mod friction_estimate;
pub mod linear;
pub mod split_loop;
pub mod valve;

pub use closed_loop::{BrakeLoop, LoopState, SimError, Trace};
pub use valve::{ControlMode, ControllerParams, SpoolParams, SpoolState, ValveController};

/// Default emergency demand [N] of every node that applies one when the demand source or
/// the controller is lost (`node.emergency_demand`): 50 bar of set pressure on the 20 mm
/// pilot piston, a service application, a third of the pilot's 150 bar range. Loss of
/// control applies the brake, limited to a service application so that an uncontrolled
/// application does not risk wheel slide.
pub const DEFAULT_EMERGENCY_DEMAND: f64 = 1570.8;
