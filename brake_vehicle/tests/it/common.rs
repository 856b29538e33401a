//! Shared set-up: a unit with the default plant, valve and vehicle, stopped by a scenario.

use brake_controller::valve::{ControlMode, ControllerParams};
use brake_plant_sim::PlantParams;
use brake_vehicle::{run_stop, StopResult, StopScenario, VehicleParams};

/// F_S demand of a 50 bar set pressure on the pilot (p_set A_valve) [N].
pub const DEMAND: f64 = 1_570.796;

pub fn closed_loop() -> ControllerParams {
    ControllerParams::default()
}

pub fn open_loop() -> ControllerParams {
    ControllerParams {
        mode: ControlMode::OpenLoop,
        ..ControllerParams::default()
    }
}

pub fn stop_with(
    controller: ControllerParams,
    vehicle: &VehicleParams,
    scenario: &StopScenario,
) -> StopResult {
    run_stop(PlantParams::default(), controller, vehicle, scenario).unwrap()
}

pub fn stop(controller: ControllerParams, scenario: &StopScenario) -> StopResult {
    stop_with(controller, &VehicleParams::default(), scenario)
}

pub fn distance(r: &StopResult) -> f64 {
    r.stopping_distance.expect("the vehicle did not stop")
}
