//! Fixed-step classic Runge-Kutta (RK4). Explicit and deterministic; the plant's stiffest
//! modes (pad contact, hydraulic stiffness, end stops) bound the step to roughly 180 us.

use nalgebra::SVector;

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
