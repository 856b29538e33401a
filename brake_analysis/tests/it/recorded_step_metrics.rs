//! Bag analysis finds the demand steps of a run by itself and measures them with the same
//! `step_metrics` as the reproduction: on the reproduction's own fig. 9a trace it recovers
//! the paper's table, and on the shipped scenario recorded at a tenth of the rate (what a
//! decimated or slower recording gives) it stays within the sampling's resolution.

use brake_analysis::experiments::{steps, Setup, STEP_SCHEDULE_BAR};
use brake_analysis::recorded::{analyze, RecordedRun};

#[test]
fn fig9a_trace_gives_the_papers_step_table() {
    let setup = Setup::default();
    let paper = steps(&setup).unwrap();
    let run = RecordedRun::from_trace("fig9a", &paper.trace);
    let a = analyze(&run, &setup).unwrap();
    assert_eq!(a.steps.len(), paper.steps.len(), "{:#?}", a.steps);
    for ((got, want), sched) in a
        .steps
        .iter()
        .zip(&paper.steps)
        .zip(&STEP_SCHEDULE_BAR[1..])
    {
        // The step is found at the first sample of the new demand: the scheduled time.
        assert!((got.time - sched.0).abs() < 1e-9, "{got:?}");
        let m = &got.metrics;
        // Same samples, same window: only the step time differs, by float rounding of k dt.
        for (g, w) in [
            (m.from_bar, want.from_bar),
            (m.to_bar, want.to_bar),
            (m.rise_ms, want.rise_ms),
            (m.overshoot_pct, want.overshoot_pct),
            (m.settling_ms, want.settling_ms),
            (m.ss_error_pct, want.ss_error_pct),
        ] {
            assert!((g - w).abs() < 1e-6, "{m:?} vs {want:?}");
        }
    }
}

#[test]
fn shipped_step_scenario_at_a_coarser_rate_matches_within_sampling() {
    let setup = Setup::default();
    let paper = steps(&setup).unwrap();
    let sc = crate::common::scenario("paper_steps.yaml");
    // 0.5 ms: ten times the loop's 50 us period.
    let dt = 0.5e-3;
    let run = crate::common::model_run(&setup, &sc, dt);
    let a = analyze(&run, &setup).unwrap();
    assert_eq!(a.steps.len(), 8, "{:#?}", a.steps);
    for (got, want) in a.steps.iter().zip(&paper.steps) {
        let m = &got.metrics;
        // The file's demands are rounded to 1 mN: set pressures agree to 1e-4 bar.
        assert!((m.from_bar - want.from_bar).abs() < 1e-4 && (m.to_bar - want.to_bar).abs() < 1e-4);
        // Each 10/90 % crossing and the last exit from the band is found one sample late at
        // worst: rise within two samples, settling within one.
        assert!(
            (m.rise_ms - want.rise_ms).abs() <= 2.0 * dt * 1e3 + 1e-9,
            "{m:?} vs {want:?}"
        );
        assert!(
            (m.settling_ms - want.settling_ms).abs() <= dt * 1e3 + 1e-9,
            "{m:?} vs {want:?}"
        );
        // The sampled peak misses the true one by at most the change over half a sample
        // near the peak (slope ~0 there). The sharpest is the overshoot from released to
        // 10 bar, the chamber over-filled as the pads touch: half a 0.5 ms sample there
        // moves it by 0.16 % of the step (measured), so a quarter of a percent.
        assert!(
            (m.overshoot_pct - want.overshoot_pct).abs() < 0.25,
            "{m:?} vs {want:?}"
        );
        // The final value is a mean over the last 10 % of the window on either grid.
        assert!(
            (m.ss_error_pct - want.ss_error_pct).abs() < 0.01,
            "{m:?} vs {want:?}"
        );
    }
    // Steady periods: one per held positive demand (10, 50, 100, 50, 10, 100 bar). Settled,
    // F_S sits at the step's steady-state error (the paper's 0.3-0.4 %) and stays there: the
    // window's mean error equals the step's final-value error and its largest error exceeds
    // it by less than 0.01 % of the demand (mu is constant, nothing disturbs the loop).
    assert_eq!(a.error_windows.len(), 6, "{:#?}", a.error_windows);
    let held: Vec<_> = a.steps.iter().filter(|s| s.to > 1.0).collect();
    for (w, st) in a.error_windows.iter().zip(held) {
        assert!(
            w.start > st.time && w.end < st.end && !w.mu_varies,
            "{w:?} {st:?}"
        );
        let ss = st.metrics.ss_error_pct;
        assert!((w.mean_error_pct - ss).abs() < 0.01, "{w:?} vs {ss}");
        assert!(w.max_error_pct < ss.abs() + 0.01, "{w:?} vs {ss}");
        assert!(w.max_drift_pct < 0.01, "{w:?}");
    }
    assert!(a.sweeps.is_empty() && a.unclassified.is_empty());
}
