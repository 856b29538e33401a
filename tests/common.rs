//! Shared helpers for the behaviour tests: the default setup and small simulation drivers.

use brake_analysis::experiments::Setup;
use brake_controller::closed_loop::{run_scenario, LoopInputs};
use brake_controller::linear::operating_point;
use brake_controller::valve::ControlMode;
use brake_controller::Trace;
use brake_plant_sim::disturbance::Profile;
use brake_plant_sim::scenario::Scenario;

/// The default parameter set (docs/model.md, "Default parameter set"), mu0 = 0.38.
pub fn setup() -> Setup {
    Setup::default()
}

/// Runs the loop from released through a demand schedule `[t, F_S,set]` for `duration` s,
/// recording every step.
pub fn run_schedule(
    setup: &Setup,
    mode: ControlMode,
    points: Vec<[f64; 2]>,
    duration: f64,
) -> Trace {
    let mut lp = setup.build(mode).expect("valid setup");
    let mut sc = Scenario::with_demand("test", duration, Profile::Steps { points }, setup.mu0);
    sc.record_period = lp.step_period();
    let start = lp.initial_state();
    run_scenario(&mut lp, &sc, start).expect("run").0
}

/// Mean of `v` over samples whose time lies in [t0, t1].
pub fn mean_between(t: &[f64], v: &[f64], t0: f64, t1: f64) -> f64 {
    let sel: Vec<f64> = t
        .iter()
        .zip(v)
        .filter(|(t, _)| **t >= t0 && **t <= t1)
        .map(|(_, v)| *v)
        .collect();
    assert!(!sel.is_empty(), "no samples in [{t0}, {t1}]");
    sel.iter().sum::<f64>() / sel.len() as f64
}

/// Peak-to-peak F_S over the last 0.1 s of `duration` s, starting at the operating point
/// for `demand` and perturbed by a 1 N demand step.
pub fn late_peak_to_peak(setup: &Setup, demand: f64, delay: f64, duration: f64) -> f64 {
    let mut lp = setup
        .build(ControlMode::Hydromechanical)
        .expect("valid")
        .with_feedback_delay(delay);
    let base = LoopInputs::constant(demand, setup.mu0);
    let op = operating_point(&mut lp, &base).expect("operating point");
    let mut s = op.state(&lp);
    let stepped = LoopInputs {
        demand: demand + 1.0,
        ..base
    };
    let dt = lp.step_period();
    let n = (duration / dt).round() as usize;
    let late = (0.1 / dt).round() as usize;
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for k in 0..n {
        s = lp.step(&s, &stepped).expect("step");
        if k >= n - late {
            let f = lp.outputs(&s, &stepped).expect("outputs").supporting_force;
            lo = lo.min(f);
            hi = hi.max(f);
        }
    }
    hi - lo
}
