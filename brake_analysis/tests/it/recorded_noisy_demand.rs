//! A measured (noisy) demand signal: with the demand tolerance set to cover the noise, the
//! steps are found and measured as on the clean signal; without it, the analysis finds no
//! holds and says the demand moved without forming steps, instead of inventing some.

use brake_analysis::experiments::{steps, Setup};
use brake_analysis::recorded::{analyze, analyze_with, AnalysisOptions, RecordedRun};

#[test]
fn noise_within_the_tolerance_keeps_the_steps() {
    let setup = Setup::default();
    let paper = steps(&setup).unwrap();
    let mut run = RecordedRun::from_trace("fig9a noisy", &paper.trace);
    // Uniform noise of +-0.05 N from a fixed LCG: a demand measured to 0.1 N.
    let mut x: u64 = 12345;
    for d in &mut run.demand {
        x = x
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        *d += ((x >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 0.1;
    }
    let plain = analyze(&run, &setup).unwrap();
    assert!(
        plain.steps.is_empty() && !plain.unclassified.is_empty(),
        "{:?}",
        plain.steps
    );
    let options = AnalysisOptions {
        demand_tolerance: 0.2,
        ..AnalysisOptions::default()
    };
    let a = analyze_with(&run, &setup, &options).unwrap();
    assert_eq!(a.steps.len(), paper.steps.len(), "{:#?}", a.steps);
    for (got, want) in a.steps.iter().zip(&paper.steps) {
        let (g, w) = (&got.metrics, &want);
        // The levels are hold means: within 0.05 N / sqrt(n) of the clean demand. The
        // percentages move by that over the demand (< 1e-3 %), the times not at all (but
        // for the rounding of the sample times they are computed from, 1e-12 ms).
        assert!(
            (g.rise_ms - w.rise_ms).abs() < 1e-9 && (g.settling_ms - w.settling_ms).abs() < 1e-9,
            "{g:?} {w:?}"
        );
        assert!(
            (g.ss_error_pct - w.ss_error_pct).abs() < 1e-3,
            "{g:?} {w:?}"
        );
        assert!(
            (g.overshoot_pct - w.overshoot_pct).abs() < 1e-2,
            "{g:?} {w:?}"
        );
    }
}
