//! Fixed-step classic Runge-Kutta (RK4). Explicit and deterministic; the plant's stiffest
//! modes (pad contact, hydraulic stiffness, end stops) bound the step to roughly 180 us.

use nalgebra::{Complex, SVector};

/// RK4's stability function R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24: one RK4 step of the
/// linear test equation x' = lambda x multiplies x by R(h lambda). A mode of step h is
/// stable (does not grow) only if |R(h lambda)| <= 1; the region crosses the real axis at
/// -2.7853 and the imaginary axis at +-2.8284 (2 sqrt 2).
#[inline]
pub fn rk4_stability(z: Complex<f64>) -> Complex<f64> {
    // Horner form of the Taylor polynomial.
    Complex::new(1.0, 0.0) + z * (1.0 + z * (0.5 + z * (1.0 / 6.0 + z * (1.0 / 24.0))))
}

/// |R(z)| of [`rk4_stability`]; NaN for non-finite z (callers treat anything not <= 1 as
/// unstable, so an overflowed eigenvalue is refused too).
#[inline]
pub fn rk4_amplification(z: Complex<f64>) -> f64 {
    if !(z.re.is_finite() && z.im.is_finite()) {
        return f64::NAN;
    }
    rk4_stability(z).norm()
}

/// One RK4 step of `x' = f(x)` over `dt` [s]. Inputs are held constant over the step
/// (zero-order hold), which is also what a sampled node loop does.
#[inline]
pub fn rk4_step<const N: usize>(
    x: &SVector<f64, N>,
    dt: f64,
    mut f: impl FnMut(&SVector<f64, N>) -> SVector<f64, N>,
) -> SVector<f64, N> {
    let k1 = f(x);
    let k2 = f(&(x + k1 * (0.5 * dt)));
    let k3 = f(&(x + k2 * (0.5 * dt)));
    let k4 = f(&(x + k3 * dt));
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Bisects |R(t d)| = 1 along the direction d, between 1 (stable) and 4 (unstable).
    fn boundary(d: Complex<f64>) -> f64 {
        let (mut lo, mut hi) = (1.0, 4.0);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if rk4_amplification(d * mid) <= 1.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// The textbook bounds of RK4's region: -2.7853 on the real axis, 2 sqrt 2 on the
    /// imaginary axis (where |R(iy)|^2 = 1 - y^6/72 + y^8/576).
    #[test]
    fn rk4_stability_region_meets_the_axes_at_the_known_bounds() {
        let real = boundary(Complex::new(-1.0, 0.0));
        assert!((real - 2.785_293).abs() < 1e-5, "real axis {real}");
        let imag = boundary(Complex::new(0.0, 1.0));
        assert!((imag - 8f64.sqrt()).abs() < 1e-9, "imaginary axis {imag}");
        // R is the RK4 step itself: one step of x' = lambda x multiplies x by R(h lambda).
        let (lambda, h) = (-3.0, 0.4);
        let x = rk4_step(&SVector::<f64, 1>::new(1.0), h, |x| x * lambda);
        let r = rk4_stability(Complex::new(lambda * h, 0.0));
        assert!((x[0] - r.re).abs() < 1e-15 && r.im == 0.0);
        assert!(rk4_amplification(Complex::new(f64::NEG_INFINITY, 0.0)).is_nan());
        assert!(rk4_amplification(Complex::new(0.0, 0.0)) == 1.0);
    }

    /// RK4 is fourth order: halving the step cuts the error of x' = -x by about 16.
    #[test]
    fn rk4_is_fourth_order_on_exponential_decay() {
        let err = |dt: f64| {
            let mut x = SVector::<f64, 1>::new(1.0);
            let n = (1.0 / dt).round() as usize;
            for _ in 0..n {
                x = rk4_step(&x, dt, |x| -x);
            }
            (x[0] - (-1.0f64).exp()).abs()
        };
        let ratio = err(0.1) / err(0.05);
        assert!((14.0..18.0).contains(&ratio), "error ratio {ratio}");
    }
}
