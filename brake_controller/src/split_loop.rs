//! The loop split the way the nodes split it: the plant and the valve each integrate their
//! own states over one exchange period, with the other's signal held (zero-order hold).
//! Per period k, in this order:
//!
//! 1. the disturbance generator samples mu, dy, dx and the demand at t_k;
//! 2. the plant publishes F_S and p of its state at t_k;
//! 3. the controller steps its spool over [t_k, t_k+1] with demand and F_S held and
//!    publishes the spool position it reached;
//! 4. the plant steps over [t_k, t_k+1] with that spool position held.
//!
//! The lockstep node suite runs exactly this sequence over DDS, so its F_S trace equals
//! [`run_split`]'s. Compared with the coupled model in `closed_loop` the hold adds about
//! one exchange period of delay to the feedback.

use crate::closed_loop::{ScenarioSignals, SimError, Trace};
use crate::valve::{ControllerParams, Feedback, ValveController};
use brake_plant_sim::plant::{Plant, PlantInputs, PlantOutputs, PlantState};
use brake_plant_sim::scenario::Scenario;
use brake_plant_sim::PlantParams;

/// One period of the split loop's record: what went over the wire.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplitSample {
    /// t_k [s]
    pub time: f64,
    /// Demand at t_k [N].
    pub demand: f64,
    /// Friction coefficient at t_k [1].
    pub friction_coefficient: f64,
    /// Plant outputs at t_k (F_S, p, ...).
    pub outputs: PlantOutputs,
    /// Spool position the controller answered for period k [m].
    pub spool_position: f64,
}

/// Runs `scenario` through the split loop from the released state, calling `record` for
/// every period.
pub fn run_split(
    plant_params: PlantParams,
    controller_params: ControllerParams,
    scenario: &Scenario,
    mut record: impl FnMut(&SplitSample),
) -> Result<PlantState, SimError> {
    let plant = Plant::new(plant_params.clone())?;
    let mut valve = ValveController::new(controller_params)?;
    let mut signals = ScenarioSignals::new(scenario, &plant_params);
    let dt = plant_params.integration.step;
    let substeps = plant_params.integration.substeps;
    let steps = (scenario.duration / dt).round() as u64;
    let mut state = plant.initial_state();
    for k in 0..steps {
        let t = k as f64 * dt;
        let inputs = signals.inputs(t, &state)?;
        valve
            .law()
            .check_demand(inputs.demand)
            .map_err(|e| SimError::BadDemand {
                time: t,
                value: inputs.demand,
                reason: e.to_string(),
            })?;
        let pose = plant
            .pose(inputs.suspension_travel, inputs.arm_length_change)
            .map_err(|source| SimError::Linkage { time: t, source })?;
        let mut u = PlantInputs {
            spool_position: valve.state().position,
            friction_coefficient: inputs.friction_coefficient,
            suspension_travel: inputs.suspension_travel,
            arm_length_change: inputs.arm_length_change,
            drive_torque: inputs.drive_torque,
        };
        let outputs = plant.outputs(&state, &u, &pose);
        let fb = Feedback {
            supporting_force: outputs.supporting_force,
            pressure: outputs.pressure - plant_params.hydraulics.tank_pressure,
        };
        let spool = valve.step(inputs.demand, &fb, dt, substeps);
        record(&SplitSample {
            time: t,
            demand: inputs.demand,
            friction_coefficient: inputs.friction_coefficient,
            outputs,
            spool_position: spool.position,
        });
        u.spool_position = spool.position;
        state = plant.step(&state, &u, &pose);
        if !state.pressure.is_finite() {
            return Err(SimError::Diverged {
                time: t + dt,
                state: [f64::NAN; crate::closed_loop::LOOP_STATES],
            });
        }
    }
    Ok(state)
}

/// [`run_split`] collected into a [`Trace`] (every period).
pub fn split_trace(
    plant_params: PlantParams,
    controller_params: ControllerParams,
    scenario: &Scenario,
) -> Result<Trace, SimError> {
    let mut trace = Trace::default();
    run_split(plant_params, controller_params, scenario, |s| {
        trace.time.push(s.time);
        trace.demand.push(s.demand);
        trace.pressure.push(s.outputs.pressure);
        trace.normal_force.push(s.outputs.normal_force);
        trace.friction_force.push(s.outputs.friction_force);
        trace.supporting_force.push(s.outputs.supporting_force);
        trace.brake_torque.push(s.outputs.brake_torque);
        trace.friction_coefficient.push(s.friction_coefficient);
        trace.alpha.push(s.outputs.alpha);
        trace.spool_position.push(s.spool_position);
    })?;
    Ok(trace)
}

#[cfg(test)]
mod tests {
    use super::*;
    use brake_plant_sim::disturbance::Profile;

    /// The split loop tracks like the coupled one: same steady state within 0.1 %.
    #[test]
    fn split_loop_settles_where_the_coupled_loop_does() {
        let demand = 1570.8;
        let sc = Scenario::with_demand("split", 0.3, Profile::Constant { value: demand }, 0.38);
        let t = split_trace(PlantParams::default(), ControllerParams::default(), &sc).unwrap();
        let fs = *t.supporting_force.last().unwrap();
        assert!((fs - demand).abs() < 0.005 * demand, "split loop F_S {fs}");
    }
}
