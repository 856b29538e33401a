//! Holes in a recording are found and counted, and measurements away from them are not
//! disturbed. The case is the one seen in a real three-process lockstep run recorded over
//! DDS: 35 consecutive `brake_state` samples (1.75 ms) missing 50 ms after the step to
//! 100 bar, while the plant published them.

use brake_analysis::experiments::{steps, Setup};
use brake_analysis::recorded::{analyze, RecordedRun};

#[test]
fn a_hole_of_35_samples_is_reported_and_leaves_the_step_metrics() {
    let setup = Setup::default();
    let paper = steps(&setup).unwrap();
    let full = RecordedRun::from_trace("fig9a", &paper.trace);
    let mut holed = full.clone();
    let first = full.t.partition_point(|&t| t < 0.59975) + 1;
    let cols = [
        &mut holed.t,
        &mut holed.demand,
        &mut holed.supporting_force,
        &mut holed.pressure,
        &mut holed.friction_coefficient,
        &mut holed.brake_torque,
        &mut holed.spool_position,
    ];
    for c in cols {
        c.drain(first..first + 35);
    }
    let a = analyze(&holed, &setup).unwrap();
    let b = analyze(&full, &setup).unwrap();
    assert!(b.gaps.is_empty() && b.missing_samples == 0);
    assert_eq!(a.gaps.len(), 1, "{:?}", a.gaps);
    assert_eq!(a.missing_samples, 35);
    assert!((a.gaps[0].start - 0.59975).abs() < 1e-9, "{:?}", a.gaps);
    assert!((a.gaps[0].end - a.gaps[0].start - 36.0 * 50e-6).abs() < 1e-9);
    // The step to 100 bar settled at 0.577 s and its final value is the mean of the last
    // 10 % of its window: nothing reads the hole, except that the shorter window moves the
    // start of that last 10 % by a few samples of a settled signal (the final value, and so
    // overshoot and ss error, move by 1e-14).
    assert_eq!(a.steps.len(), b.steps.len());
    for (x, y) in a.steps.iter().zip(&b.steps) {
        let (x, y) = (&x.metrics, &y.metrics);
        assert_eq!((x.rise_ms, x.settling_ms), (y.rise_ms, y.settling_ms));
        assert!(
            (x.overshoot_pct - y.overshoot_pct).abs() < 1e-9,
            "{x:?} {y:?}"
        );
        assert!(
            (x.ss_error_pct - y.ss_error_pct).abs() < 1e-9,
            "{x:?} {y:?}"
        );
    }
}
