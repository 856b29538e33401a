//! The small-signal nonlinear response agrees with the linear models: in magnitude with the
//! full Jacobian linearisation within 0.04 % from 3 to 150 Hz (0.5 N sine, inside the
//! linear range; measured at most 0.01 %, the rest is the sweep's own resolution), in phase
//! within 0.05 deg once the half-period hold lag is taken off; with the paper's reduced
//! third-order model (eq. 7, corrected) within 8 % up to 40 Hz (measured 7.0 % at 100 bar)
//! and 15 % up to 150 Hz (measured 14.3 %): it neglects the piston mass, the pad damping
//! that F_S carries, and the volume change with piston travel.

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
                full.abs() < 4e-4,
                "{bar} bar {f} Hz: nonlinear vs full linearisation {:.3} %",
                full * 100.0
            );
            // The sampled nonlinear response lags the continuous linear one by half an
            // exchange period (the spool command is held over each period): 360 f dt / 2.
            let hold_lag = -360.0 * f * 0.5 * s.plant.integration.step;
            let phase = (p.nonlinear_deg - p.full_deg + 540.0).rem_euclid(360.0) - 180.0;
            assert!(
                (phase - hold_lag).abs() < 0.05,
                "{bar} bar {f} Hz: phase differs by {phase} deg (hold lag {hold_lag} deg)"
            );
            let reduced = ratio(p.nonlinear_db, p.reduced_db);
            let bound = if f <= 40.0 { 0.08 } else { 0.15 };
            assert!(
                reduced.abs() < bound,
                "{bar} bar {f} Hz: nonlinear vs eq. 7 {:.3} %",
                reduced * 100.0
            );
        }
    }
}
