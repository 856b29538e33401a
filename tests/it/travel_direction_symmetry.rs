//! Figs. 11/12: the capture mechanism closes the supply edge on rising |F_S| whether F_S
//! pulls (forward travel) or pushes (backward travel), so both directions control the same:
//! F_S mirrors exactly and the valve moves identically.

use brake_analysis::experiments::Setup;
use brake_controller::valve::ControlMode;
use brake_system_tests::{mean_between, run_schedule, setup};

#[test]
fn pulling_and_pushing_supporting_force_control_the_same() {
    let forward = setup();
    let mut backward: Setup = setup();
    backward.plant.disc.initial_angular_velocity = -forward.plant.disc.initial_angular_velocity;
    let d = forward.demand_for_bar(50.0);
    let schedule = vec![[0.0, 0.0], [0.01, d], [0.2, 0.5 * d], [0.35, 2.0 * d]];
    let a = run_schedule(
        &forward,
        ControlMode::Hydromechanical,
        schedule.clone(),
        0.5,
    );
    let b = run_schedule(&backward, ControlMode::Hydromechanical, schedule, 0.5);
    assert!(
        a.supporting_force.iter().any(|f| *f > 0.5 * d),
        "forward travel should pull"
    );
    for i in 0..a.len() {
        let scale = a.supporting_force[i].abs().max(1.0);
        assert!(
            (a.supporting_force[i] + b.supporting_force[i]).abs() <= 1e-9 * scale,
            "F_S not mirrored at t = {}",
            a.time[i]
        );
        assert_eq!(
            a.spool_position[i], b.spool_position[i],
            "spool differs at t = {}",
            a.time[i]
        );
        assert_eq!(a.pressure[i], b.pressure[i]);
    }
    let pushed = mean_between(&b.time, &b.supporting_force, 0.45, 0.5);
    assert!(
        (pushed + 2.0 * d).abs() < 0.02 * 2.0 * d,
        "pushing F_S {pushed} N for demand {} N",
        2.0 * d
    );
}
