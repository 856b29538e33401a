//! Error response while mu varies (fig. 9b) measured by bag analysis on the reproduction's
//! mu-ramp runs: the closed loop's F_S drift and pressure rise come out as the
//! reproduction's numbers, and the open loop's loss of force shows as a large error; on the
//! shipped random-friction scenario the closed loop's error is a twentieth of the open
//! loop's.

use brake_analysis::experiments::{mu_ramp, Setup, MU_END, RAMP_START};
use brake_analysis::recorded::{analyze, RecordedRun};
use brake_controller::ControlMode;

#[test]
fn mu_ramp_drift_and_pressure_rise_match_fig9b() {
    let setup = Setup::default();
    for bar in [10.0, 50.0, 100.0] {
        let r = mu_ramp(&setup, bar, ControlMode::Hydromechanical).unwrap();
        let run = RecordedRun::from_trace("mu ramp", &r.trace);
        let a = analyze(&run, &setup).unwrap();
        // One step (released -> p_set at t = 0), one steady period to the end.
        assert_eq!(a.steps.len(), 1, "{:#?}", a.steps);
        assert_eq!(a.error_windows.len(), 1, "{:#?}", a.error_windows);
        let w = &a.error_windows[0];
        println!(
            "{bar} bar: {w:?} vs {} % {} bar",
            r.max_dev_pct, r.pressure_rise_bar
        );
        assert!(w.mu_varies && (w.mu_min - MU_END).abs() < 1e-9 && (w.mu_max - 0.38).abs() < 1e-9);
        // The reference is the last sample before mu moves: the ramp start, as in fig. 9b.
        assert!((w.reference_time - RAMP_START).abs() < 2.5e-3, "{w:?}");
        // fig. 9b's measure over the same samples from the same reference (one 2 ms
        // sample of difference at most where rounding puts t = 0.5 s).
        assert!(
            (w.max_drift_pct - r.max_dev_pct).abs() < 1e-3,
            "{w:?} vs {}",
            r.max_dev_pct
        );
        assert!(
            (w.pressure_change / 1e5 - r.pressure_rise_bar).abs() < 1e-3,
            "{w:?} vs {}",
            r.pressure_rise_bar
        );
        // Closed loop: F_S stays within 1 % of the demand (README: ss error 0.3-0.4 %, and
        // drift of at most 0.58 % at 100 bar, where both have the same sign) while p rises
        // by over a fifth (mu 0.38 -> 0.28 needs 36 % more normal force).
        assert!(w.max_error_pct < 1.0 && w.max_drift_pct < 0.6, "{w:?}");
        let p_rise_share = w.pressure_change / run.pressure[run.len() - 1];
        assert!(p_rise_share > 0.2, "{w:?}");
    }
}

#[test]
fn open_loop_loses_force_in_proportion_to_mu() {
    let setup = Setup::default();
    let r = mu_ramp(&setup, 50.0, ControlMode::OpenLoop).unwrap();
    let a = analyze(&RecordedRun::from_trace("open loop", &r.trace), &setup).unwrap();
    let w = &a.error_windows[0];
    // The open-loop step never settles while mu falls, so the window starts when mu starts
    // to move: the ramp start, fig. 9b's reference.
    assert!((w.reference_time - RAMP_START).abs() < 2.5e-3, "{w:?}");
    // At fixed pressure F_S ~ mu: a fall of 1 - 0.28 / 0.38 = 26.3 % (the reproduction's
    // open-loop number), with the pressure unchanged.
    let expected = (1.0 - MU_END / 0.38) * 100.0;
    assert!((w.max_drift_pct - expected).abs() < 0.1, "{w:?}");
    assert!(
        (w.max_drift_pct - r.end_dev_pct.abs()).abs() < 1e-3,
        "{w:?} vs {}",
        r.end_dev_pct
    );
    assert!(
        w.max_error_pct > 25.0 && w.pressure_change.abs() < 100.0,
        "{w:?}"
    );
}

#[test]
fn wet_rail_random_friction_is_held_after_the_ramp() {
    // The shipped scenario: demand ramps to 60 bar over 0.3 s (neither step nor sine), then
    // holds while mu wanders (0.25..0.42) and the suspension and support arm move.
    let setup = Setup::default();
    let sc = crate::common::scenario("wet_rail_random_friction.yaml");
    let run = crate::common::model_run(&setup, &sc, sc.record_period);
    let a = analyze(&run, &setup).unwrap();
    assert!(a.steps.is_empty(), "{:?}", a.steps);
    assert_eq!(a.unclassified.len(), 1);
    assert!(
        a.unclassified[0].end > 0.29 && a.unclassified[0].end < 0.31,
        "{:?}",
        a.unclassified
    );
    assert_eq!(a.error_windows.len(), 1);
    let w = &a.error_windows[0];
    assert!(w.mu_varies && w.mu_max - w.mu_min > 0.05, "{w:?}");
    let mut open = setup.clone();
    open.controller.mode = ControlMode::OpenLoop;
    let o = analyze(
        &crate::common::model_run(&open, &sc, sc.record_period),
        &open,
    )
    .unwrap();
    let wo = &o.error_windows[0];
    // The paper's claim on a rougher road: the hydromechanical loop holds F_S (measured: rms
    // 0.52 %, the 0.36 % steady-state error plus the lag behind the fast random walk, peaks
    // of 2.3 %) by moving the pressure with 1/mu; the conventional brake keeps its pressure
    // and its F_S follows mu (rms 10.5 %, up to 24 %).
    assert!(w.rms_error_pct < 1.0 && w.max_error_pct < 3.0, "{w:?}");
    assert!(wo.rms_error_pct > 10.0 * w.rms_error_pct, "{wo:?}");
    assert!(
        w.pressure_change.abs() > 1e5 && wo.pressure_change.abs() < 100.0,
        "{w:?} {wo:?}"
    );
}
