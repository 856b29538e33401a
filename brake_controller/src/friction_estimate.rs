//! The friction coefficient at the current operating point, estimated from the measured
//! brake pressure p and supporting force F_S.
//!
//! Quasi-static caliper (docs/model.md): the pads carry F_N = k_pad / (k_pad + k_ret)
//! (A p - k_ret s0 - preload) once the clearance is taken up, and the linkage turns the
//! friction force into F_S = n_pads mu alpha F_N. So
//!
//! `mu = F_S / (n_pads alpha0 F_N(p))`
//!
//! with the nominal pose's alpha0: the controller does not know the pose, so the estimate
//! is really of mu alpha / alpha0 — which is what the loop gain k_b = 2 mu alpha A k_pad /
//! (k_pad + k_ret) depends on, so the delay margin computed at this mu and alpha0 is the
//! margin of the loop as it is. Transients (pad damping, piston acceleration) bias it; the
//! result is clamped to a plausible range and is meant for the delay margin, not for
//! control. Pure: no I/O, no clock.

use crate::valve::OpenLoopCalibration;

/// Plausible friction coefficients of a railway brake pad on its disc [1]: organic and
/// sintered pads run 0.25-0.45 over speed and temperature (fig. 5b: 0.28-0.37); the range
/// is wider so a genuine rise is followed, narrow enough that a transient does not ask
/// for the margin of an absurd loop.
pub const PLAUSIBLE_FRICTION: (f64, f64) = (0.2, 0.6);

/// Smallest normal force an estimate is made from [N]: below it (clearance take-up, a
/// released brake) F_S is pad damping and noise, not friction. 1 kN is about 3 bar.
pub const MIN_NORMAL_FORCE: f64 = 1000.0;

/// The estimate, or `None` when the inputs say nothing about mu (not finite, brake not
/// applied, F_S of the wrong sign).
pub fn estimate_friction(
    cal: &OpenLoopCalibration,
    pressure: f64,
    supporting_force: f64,
) -> Option<f64> {
    if !pressure.is_finite() || !supporting_force.is_finite() {
        return None;
    }
    let normal_force =
        ((pressure * cal.piston_area - cal.clearance_force) * cal.contact_gain).max(0.0);
    if normal_force < MIN_NORMAL_FORCE || supporting_force <= 0.0 {
        return None;
    }
    let mu = supporting_force / (normal_force * cal.pad_count * cal.nominal_alpha);
    mu.is_finite()
        .then(|| mu.clamp(PLAUSIBLE_FRICTION.0, PLAUSIBLE_FRICTION.1))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The calibration's own forward law, inverted: the demand it computes for a pressure
    /// at mu gives mu back, at every pressure that loads the pads.
    #[test]
    fn inverts_the_quasi_static_caliper() {
        for mu in [0.25, 0.38, 0.45] {
            let cal = OpenLoopCalibration::from_plant(&Default::default(), mu);
            for bar in [10.0, 50.0, 100.0] {
                let p = bar * 1e5;
                let f_s = cal.demand_for(p);
                let est = estimate_friction(&OpenLoopCalibration::default(), p, f_s).unwrap();
                assert!((est - mu).abs() < 1e-12, "{mu} at {bar} bar: {est}");
            }
        }
    }

    #[test]
    fn refuses_what_says_nothing_and_clamps_the_rest() {
        let cal = OpenLoopCalibration::default();
        assert_eq!(estimate_friction(&cal, f64::NAN, 1000.0), None);
        assert_eq!(estimate_friction(&cal, 100e5, f64::INFINITY), None);
        // Released: pressure below the clearance force.
        assert_eq!(estimate_friction(&cal, 0.5e5, 10.0), None);
        assert_eq!(estimate_friction(&cal, 100e5, -5.0), None);
        assert_eq!(
            estimate_friction(&cal, 100e5, 1e6),
            Some(PLAUSIBLE_FRICTION.1)
        );
        assert_eq!(
            estimate_friction(&cal, 100e5, 1.0),
            Some(PLAUSIBLE_FRICTION.0)
        );
    }
}
