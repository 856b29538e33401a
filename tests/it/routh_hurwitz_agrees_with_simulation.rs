//! Routh-Hurwitz on the reduced model and the eigenvalues of the full linearisation give
//! the same verdict as the nonlinear simulation: a spool damping below the critical value
//! makes the loop limit-cycle, above it the loop settles. Likewise a transport delay in the
//! F_S feedback below the computed delay margin settles, above it oscillates.

use brake_analysis::experiments::{linear_row, Setup};
use brake_controller::closed_loop::LoopInputs;
use brake_controller::linear::{operating_point, FullLinearisation, ReducedModel};
use brake_controller::valve::ControlMode;
use brake_system_tests::{late_peak_to_peak, setup};

fn with_damping(d: f64) -> Setup {
    let mut s = setup();
    s.controller.spool.damping = d;
    s
}

fn verdicts(s: &Setup, demand: f64) -> (bool, bool) {
    let mut lp = s.build(ControlMode::Hydromechanical).unwrap();
    let op = operating_point(&mut lp, &LoopInputs::constant(demand, s.mu0)).unwrap();
    (
        ReducedModel::at(&lp, &op).routh_hurwitz_stable(),
        FullLinearisation::at(&lp, &op).stable(),
    )
}

#[test]
fn spool_damping_boundary_from_routh_hurwitz_holds_in_simulation() {
    let demand = setup().demand_for_bar(50.0);
    // Critical damping from Routh-Hurwitz by bisection.
    let (mut lo, mut hi) = (1.0, 1650.0);
    assert!(!verdicts(&with_damping(lo), demand).0 && verdicts(&with_damping(hi), demand).0);
    for _ in 0..40 {
        let mid = 0.5 * (lo + hi);
        if verdicts(&with_damping(mid), demand).0 {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    let d_crit = hi;
    assert!(
        (100.0..1000.0).contains(&d_crit),
        "critical damping {d_crit} N s/m"
    );
    for (factor, expect_stable) in [(0.6, false), (1.6, true)] {
        let s = with_damping(factor * d_crit);
        let (routh, full) = verdicts(&s, demand);
        assert_eq!(routh, expect_stable, "Routh at {factor} d_crit");
        assert_eq!(full, expect_stable, "full linearisation at {factor} d_crit");
        let ptp = late_peak_to_peak(&s, demand, 0.0, 0.8);
        if expect_stable {
            assert!(
                ptp < 0.01,
                "d = {factor} d_crit should settle, late peak-to-peak {ptp} N"
            );
        } else {
            assert!(
                ptp > 5.0,
                "d = {factor} d_crit should limit-cycle, late peak-to-peak {ptp} N"
            );
        }
    }
}

#[test]
fn delay_margin_separates_settling_from_oscillation() {
    let s = setup();
    for bar in [10.0, 50.0, 100.0] {
        let row = linear_row(&s, bar).unwrap();
        let margin = row.delay_margin_ms * 1e-3;
        assert!(
            margin > 0.5e-3 && margin < 10e-3,
            "{bar} bar delay margin {margin} s"
        );
        let demand = s.demand_for_bar(bar);
        let below = late_peak_to_peak(&s, demand, 0.7 * margin, 0.6);
        let above = late_peak_to_peak(&s, demand, 1.3 * margin, 0.6);
        assert!(
            below < 0.01,
            "{bar} bar, 0.7 x margin: late peak-to-peak {below} N"
        );
        assert!(
            above > 5.0,
            "{bar} bar, 1.3 x margin: late peak-to-peak {above} N"
        );
    }
}
