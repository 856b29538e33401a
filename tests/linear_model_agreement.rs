//! The small-signal nonlinear response agrees with the linear models: with the full
//! Jacobian linearisation within 2 % everywhere (0.5 N sine, inside the linear range);
//! with the paper's reduced third-order model (eq. 7, corrected) within 10 % up to 40 Hz.
//! Above that the reduced model errs by up to ~25 %: it neglects the piston mass, the
//! pad damping that F_S carries, and the volume change with piston travel.

use brake_analysis::experiments::bode_point;
use brake_system_tests::setup;

fn ratio(db_a: f64, db_b: f64) -> f64 {
    10f64.powf((db_a - db_b) / 20.0) - 1.0
}

#[test]
fn nonlinear_small_signal_matches_the_linearisations() {
    let s = setup();
    for bar in [10.0, 50.0, 100.0] {
        for f in [3.0, 15.0, 30.0, 40.0, 60.0, 90.0, 150.0] {
            let p = bode_point(&s, bar, 0.5, f).unwrap();
            let full = ratio(p.nonlinear_db, p.full_db);
            assert!(
                full.abs() < 0.02,
                "{bar} bar {f} Hz: nonlinear vs full linearisation {:.3} %",
                full * 100.0
            );
            let phase = (p.nonlinear_deg - p.full_deg + 540.0).rem_euclid(360.0) - 180.0;
            assert!(
                phase.abs() < 2.0,
                "{bar} bar {f} Hz: phase differs by {phase} deg"
            );
            let reduced = ratio(p.nonlinear_db, p.reduced_db);
            let bound = if f <= 40.0 { 0.10 } else { 0.30 };
            assert!(
                reduced.abs() < bound,
                "{bar} bar {f} Hz: nonlinear vs eq. 7 {:.3} %",
                reduced * 100.0
            );
        }
    }
}
