//! Orifice flow: turbulent `Q = Cd A sqrt(2 |dp| / rho) sign(dp)` above a transition
//! pressure difference, a cubic laminar branch below it. The cubic matches value and slope
//! at the transition (C1), so the flow gain dQ/d(dp) stays finite at dp = 0 and the
//! Jacobian used by the linear analysis exists everywhere.

/// Volume flow through an orifice [m^3/s].
///
/// * `cd_area`: discharge coefficient times open area, Cd A [m^2] (>= 0)
/// * `dp`: pressure difference upstream - downstream [Pa]
/// * `rho`: oil density [kg/m^3]
/// * `dp_laminar`: transition pressure difference [Pa] (> 0)
#[inline]
pub fn flow(cd_area: f64, dp: f64, rho: f64, dp_laminar: f64) -> f64 {
    if cd_area <= 0.0 {
        return 0.0;
    }
    let a = dp.abs();
    if a >= dp_laminar {
        cd_area * (2.0 * a / rho).sqrt() * dp.signum()
    } else {
        // Q = K (1.25 r - 0.25 r^3), r = dp / dp_laminar, K the turbulent flow at the
        // transition: equal value and equal slope (K / (2 dp_laminar)) at |r| = 1.
        let k = cd_area * (2.0 * dp_laminar / rho).sqrt();
        let r = dp / dp_laminar;
        k * r * (1.25 - 0.25 * r * r)
    }
}

/// [`flow`] with the square root of |dp| and sqrt(2 / rho) supplied by the caller, so
/// several orifices across the same pressure difference share one square root.
#[inline]
pub fn flow_with_root(
    cd_area: f64,
    dp: f64,
    sqrt_abs_dp: f64,
    sqrt_2_over_rho: f64,
    dp_laminar: f64,
    sqrt_dp_laminar: f64,
) -> f64 {
    if cd_area <= 0.0 {
        return 0.0;
    }
    if dp.abs() >= dp_laminar {
        (cd_area * sqrt_2_over_rho * sqrt_abs_dp).copysign(dp)
    } else {
        let k = cd_area * sqrt_2_over_rho * sqrt_dp_laminar;
        let r = dp / dp_laminar;
        k * r * (1.25 - 0.25 * r * r)
    }
}

/// Flow gain dQ/d(dp) [m^3/(s Pa)], the analytic derivative of [`flow`].
#[inline]
pub fn flow_gain(cd_area: f64, dp: f64, rho: f64, dp_laminar: f64) -> f64 {
    if cd_area <= 0.0 {
        return 0.0;
    }
    let a = dp.abs();
    if a >= dp_laminar {
        cd_area * (2.0 / rho).sqrt() / (2.0 * a.sqrt())
    } else {
        let k = cd_area * (2.0 * dp_laminar / rho).sqrt();
        let r = dp / dp_laminar;
        k * (1.25 - 0.75 * r * r) / dp_laminar
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const RHO: f64 = 870.0;
    const DPL: f64 = 0.2e5;

    #[test]
    fn turbulent_value_matches_the_orifice_equation() {
        // 0.61 * 1e-6 m^2 at 50 bar: Q = 0.61e-6 * sqrt(2 * 5e6 / 870) = 6.540e-5 m^3/s.
        let q = flow(0.61e-6, 50e5, RHO, DPL);
        assert!((q - 6.5400e-5).abs() < 1e-8, "{q}");
    }

    #[test]
    fn continuous_in_value_and_slope_at_the_transition() {
        let ca = 1e-6;
        let below = flow(ca, DPL * (1.0 - 1e-9), RHO, DPL);
        let above = flow(ca, DPL * (1.0 + 1e-9), RHO, DPL);
        assert!((below - above).abs() < 1e-8 * above.abs());
        let gb = flow_gain(ca, DPL * (1.0 - 1e-9), RHO, DPL);
        let ga = flow_gain(ca, DPL * (1.0 + 1e-9), RHO, DPL);
        assert!((gb - ga).abs() / ga < 1e-6, "{gb} vs {ga}");
    }

    proptest! {
        /// The shared-root form gives the same flow as the plain one.
        #[test]
        fn shared_root_form_agrees(dp in -2e7f64..2e7, ca in 0.0f64..1e-5) {
            let a = flow(ca, dp, RHO, DPL);
            let b = flow_with_root(ca, dp, dp.abs().sqrt(), (2.0 / RHO).sqrt(), DPL, DPL.sqrt());
            prop_assert!((a - b).abs() <= 1e-12 * a.abs() + 1e-20, "{} vs {}", a, b);
        }

        /// Flow is odd in dp, monotone, and its gain is the derivative of the flow.
        #[test]
        fn odd_monotone_and_gain_is_derivative(dp in -2e7f64..2e7, ca in 1e-9f64..1e-5) {
            let q = flow(ca, dp, RHO, DPL);
            prop_assert_eq!(q, -flow(ca, -dp, RHO, DPL));
            let h = 1.0 + dp.abs() * 1e-6;
            prop_assert!(flow(ca, dp + h, RHO, DPL) > q);
            let numeric = (flow(ca, dp + h, RHO, DPL) - flow(ca, dp - h, RHO, DPL)) / (2.0 * h);
            let analytic = flow_gain(ca, dp, RHO, DPL);
            prop_assert!((numeric - analytic).abs() <= 1e-4 * analytic + 1e-18,
                "numeric {} analytic {}", numeric, analytic);
        }
    }
}
