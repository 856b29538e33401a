//! RK4 at the default step (50 us) agrees with a 4x finer step within 0.5 % over the step
//! sequence of fig. 9a (measured: about 0.02 %), and stays stable at the largest step the
//! parameter validation accepts.

use brake_analysis::experiments::{Setup, STEP_END, STEP_SCHEDULE_BAR};
use brake_controller::valve::ControlMode;
use brake_system_tests::{run_schedule, setup};

fn trace(s: &Setup) -> brake_controller::Trace {
    let points = STEP_SCHEDULE_BAR
        .iter()
        .map(|&(t, bar)| [t, s.demand_for_bar(bar)])
        .collect();
    run_schedule(s, ControlMode::Hydromechanical, points, STEP_END)
}

#[test]
fn default_step_agrees_with_a_four_times_finer_step() {
    let coarse = setup();
    assert_eq!(coarse.plant.integration.rk4_step(), 50e-6);
    let mut fine = setup();
    fine.plant.integration.substeps = 4;
    let (a, b) = (trace(&coarse), trace(&fine));
    assert_eq!(a.len(), b.len());
    let full_scale = coarse.demand_for_bar(100.0);
    let worst = a
        .supporting_force
        .iter()
        .zip(&b.supporting_force)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(
        worst < 0.005 * full_scale,
        "max |F_S(50 us) - F_S(12.5 us)| = {worst} N"
    );
    let worst_p = a
        .pressure
        .iter()
        .zip(&b.pressure)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max);
    assert!(
        worst_p < 0.005 * 100e5,
        "max pressure difference {worst_p} Pa"
    );
}

#[test]
fn largest_accepted_step_is_still_stable() {
    let mut s = setup();
    s.plant.integration.step = brake_plant_sim::params::MAX_STABLE_RK4_STEP;
    let t = trace(&s);
    let d = s.demand_for_bar(100.0);
    let i = t.time.iter().position(|&x| x >= 0.79).unwrap();
    assert!(
        (t.supporting_force[i] - d).abs() < 0.02 * d,
        "F_S {} at 150 us",
        t.supporting_force[i]
    );
}
