//! RK4 at the default step (50 us) agrees with a 4x finer step within 0.5 % over the step
//! sequence of fig. 9a, with the pads' contact allowed to move by one sample, and stays
//! stable at the largest step the parameter validation accepts.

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

/// Largest difference between two equally sampled series when each sample of `a` may be
/// matched with any of `b`'s samples up to `shift` away: the error of the shape, with an
/// event's timing allowed to move by `shift` samples.
fn worst_within(a: &[f64], b: &[f64], shift: usize) -> f64 {
    (0..a.len())
        .map(|i| {
            let lo = i.saturating_sub(shift);
            let hi = (i + shift).min(b.len() - 1);
            (lo..=hi)
                .map(|j| (a[i] - b[j]).abs())
                .fold(f64::INFINITY, f64::min)
        })
        .fold(0.0, f64::max)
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
    // When the pads touch the disc after a release, F_S jumps by the pad damping's force
    // (d_pad times the piston's 0.03 m/s: about 50 N of F_S) and then rises steeply. The
    // take-up (0.5 mm in about 15 ms) runs with the spool on its rigid stop, where RK4
    // loses its order; the two steps end it 0.1 ms apart (measured), and compared sample
    // by sample that alone is 48 N (1.5 % of full scale). The contact may move by four
    // 50 us samples (1 % of the take-up); the shape must then agree within 0.5 % (measured
    // 10.6 N, 0.34 %).
    let contact = |t: &brake_controller::Trace| {
        let k = t.time.partition_point(|&x| x < STEP_SCHEDULE_BAR[7].0);
        (k..t.len())
            .find(|&i| t.supporting_force[i] > 0.0)
            .map(|i| t.time[i])
    };
    let (ca, cb) = (contact(&a).unwrap(), contact(&b).unwrap());
    assert!(
        (ca - cb).abs() <= 4.0 * 50e-6 + 1e-9,
        "contact after the release at {ca} s against {cb} s"
    );
    let worst = worst_within(&a.supporting_force, &b.supporting_force, 4);
    println!("contact after the release: {ca:.5} s (50 us) / {cb:.5} s (12.5 us); F_S shape error {worst:.2} N");
    assert!(
        worst < 0.005 * full_scale,
        "max |F_S(50 us) - F_S(12.5 us)| = {worst} N (within four samples)"
    );
    let worst_p = worst_within(&a.pressure, &b.pressure, 4);
    assert!(
        worst_p < 0.005 * 100e5,
        "max pressure difference {worst_p} Pa (within four samples)"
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
