//! Standstill: a held brake holds on a 40 per-mille gradient without creeping. At rest F_S
//! is the torque the pads transmit, not the clamping force, so the loop holds whenever
//! the demand asks for more than the gradient needs.

use crate::common::{closed_loop, stop, DEMAND};
use brake_plant_sim::PlantParams;
use brake_vehicle::StopScenario;

fn on(gradient: f64, demand: f64) -> StopScenario {
    StopScenario {
        initial_speed: 8.0,
        gradient,
        demand,
        hold_duration: 20.0,
        ..StopScenario::default()
    }
}

#[test]
fn a_held_brake_does_not_creep_on_40_per_mille() {
    let supply = PlantParams::default().hydraulics.supply_pressure;
    for g in [-0.04, 0.04] {
        let r = stop(closed_loop(), &on(g, DEMAND));
        assert!(r.stopping_time.is_some(), "gradient {g}: never stopped");
        assert!(
            r.creep_after_stop < 1e-6,
            "gradient {g}: crept {} m in 20 s",
            r.creep_after_stop
        );
        assert_eq!(r.final_speed, 0.0);
        // At rest the gradient needs less F_S than demanded: the valve opens to the supply,
        // bounded by it.
        assert!(
            r.final_pressure <= supply * 1.001,
            "{} Pa",
            r.final_pressure
        );
        assert!(r.final_pressure > 0.9 * supply, "{} Pa", r.final_pressure);
        assert!(
            r.final_supporting_force < DEMAND,
            "{} N",
            r.final_supporting_force
        );
        // ... and the spool by its stroke: it sits on the stop, not past it.
        let stroke = brake_controller::valve::ControllerParams::default()
            .spool
            .stroke;
        assert_eq!(r.max_spool_travel, stroke);
    }
}

#[test]
fn a_demand_below_the_gradient_force_cannot_stop_the_vehicle_downhill() {
    // 40 per mille of 6 250 kg is 2.45 kN at the rail; 300 N of F_S makes about 1.2 kN.
    let r = stop(
        closed_loop(),
        &StopScenario {
            max_duration: 10.0,
            ..on(-0.04, 300.0)
        },
    );
    assert!(r.stopping_time.is_none(), "stopped with too little brake");
    assert!(
        r.final_speed > 8.0,
        "did not accelerate: {} m/s",
        r.final_speed
    );
}
