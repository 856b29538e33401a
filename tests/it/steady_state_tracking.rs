//! Fig. 9a: after a step from released, F_S settles on the demand with < 2 % error at
//! 10, 50 and 100 bar set pressure, and the valve sits further open at higher pressure
//! to cover the pressure-dependent leakage and throttle flow.

use brake_controller::valve::ControlMode;
use brake_system_tests::{mean_between, run_schedule, setup};

#[test]
fn supporting_force_settles_on_the_demand_within_two_percent() {
    let s = setup();
    let mut spool = Vec::new();
    for bar in [10.0, 50.0, 100.0] {
        let demand = s.demand_for_bar(bar);
        let tr = run_schedule(
            &s,
            ControlMode::Hydromechanical,
            vec![[0.0, 0.0], [0.01, demand]],
            0.4,
        );
        let fs = mean_between(&tr.time, &tr.supporting_force, 0.35, 0.4);
        let err = (fs - demand) / demand;
        assert!(
            err.abs() < 0.02,
            "{bar} bar: F_S {fs} N vs demand {demand} N ({:.3} %)",
            err * 100.0
        );
        // Settled, not still drifting: the last 50 ms stay within 0.1 % of the demand.
        let late: Vec<f64> = tr
            .time
            .iter()
            .zip(&tr.supporting_force)
            .filter(|(t, _)| **t >= 0.35)
            .map(|(_, f)| *f)
            .collect();
        let spread = late.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
            - late.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(spread < 1e-3 * demand, "{bar} bar still moving: {spread} N");
        spool.push(mean_between(&tr.time, &tr.spool_position, 0.35, 0.4));
    }
    assert!(
        spool[0] < spool[1] && spool[1] < spool[2],
        "valve opening should grow with pressure: {spool:?}"
    );
}

#[test]
fn zero_demand_releases_the_brake() {
    let s = setup();
    let demand = s.demand_for_bar(50.0);
    let tr = run_schedule(
        &s,
        ControlMode::Hydromechanical,
        vec![[0.0, demand], [0.2, 0.0]],
        2.5,
    );
    let fs = mean_between(&tr.time, &tr.supporting_force, 0.5, 0.6);
    let p = mean_between(&tr.time, &tr.pressure, 0.5, 0.6);
    assert!(fs.abs() < 1e-6, "F_S {fs} N after release");
    // While the piston travels back, the pressure is what the return spring pushes with
    // over the clearance: at most (k_ret s0 + F_pre) / A.
    let k = &s.plant.caliper;
    let p_spring = (k.return_spring_stiffness * k.running_clearance + k.return_spring_preload)
        / k.piston_area();
    assert!(
        p < p_spring,
        "pressure {p} Pa after release, spring {p_spring} Pa"
    );
    // The preload drives the last of the oil out: the piston reaches its rear stop, which
    // then takes the spring, and the chamber goes to tank pressure.
    let x_end = mean_between(&tr.time, &tr.piston_position, 2.4, 2.5);
    let p_end = mean_between(&tr.time, &tr.pressure, 2.4, 2.5);
    assert!(
        x_end <= 0.0,
        "piston {x_end} m from its rear stop 2.3 s after release"
    );
    assert!(p_end < 0.01e5, "pressure {p_end} Pa 2.3 s after release");
}
