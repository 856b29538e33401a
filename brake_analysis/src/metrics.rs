//! Response metrics shared by the offline reproduction and (later) bag analysis, so a
//! recorded run and the model are judged by the same arithmetic.

use serde::{Deserialize, Serialize};

/// serde_json writes a non-finite f64 as `null`; this reads `null` back as NaN, so a
/// metric that could not be measured survives a round trip through JSON.
pub fn nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Step-response metrics of one step in a recorded signal (NaN where not measurable).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepMetrics {
    /// Demand before the step, as set pressure [bar].
    pub from_bar: f64,
    /// Demand after the step, as set pressure [bar].
    pub to_bar: f64,
    /// 10 %-90 % rise time of the step [ms].
    #[serde(deserialize_with = "nan_from_null")]
    pub rise_ms: f64,
    /// Peak beyond the final value in % of the step size.
    #[serde(deserialize_with = "nan_from_null")]
    pub overshoot_pct: f64,
    /// Time from the step until the signal stays within 2 % of the step size of its final value [ms].
    #[serde(deserialize_with = "nan_from_null")]
    pub settling_ms: f64,
    /// Steady-state error: (final - demand) / demand in %; for a step to zero, in % of the step size.
    #[serde(deserialize_with = "nan_from_null")]
    pub ss_error_pct: f64,
}

/// Measures one step of `y` at time `t_step` [s] from demand `r0` to `r1` (same unit as
/// y), using samples up to `t_end` [s]. The final value is the mean over the last 10 % of
/// the window. `bar_per_unit` converts demands to set pressure for the report.
pub fn step_metrics(
    t: &[f64],
    y: &[f64],
    t_step: f64,
    t_end: f64,
    r0: f64,
    r1: f64,
    bar_per_unit: f64,
) -> StepMetrics {
    let idx: Vec<usize> = (0..t.len())
        .filter(|&i| t[i] >= t_step && t[i] <= t_end)
        .collect();
    let nan = f64::NAN;
    if idx.len() < 10 {
        return StepMetrics {
            from_bar: r0 * bar_per_unit,
            to_bar: r1 * bar_per_unit,
            rise_ms: nan,
            overshoot_pct: nan,
            settling_ms: nan,
            ss_error_pct: nan,
        };
    }
    let tail = &idx[idx.len() - idx.len() / 10..];
    let y_final = tail.iter().map(|&i| y[i]).sum::<f64>() / tail.len() as f64;
    let y0 = y[idx[0]];
    let delta = r1 - r0;
    let dir = delta.signum();
    let size = delta.abs();
    let crossing = |frac: f64| {
        let level = y0 + frac * (y_final - y0);
        idx.iter()
            .find(|&&i| (y[i] - level) * dir >= 0.0)
            .map(|&i| t[i])
    };
    let rise_ms = match (crossing(0.1), crossing(0.9)) {
        (Some(a), Some(b)) => (b - a) * 1e3,
        _ => nan,
    };
    let peak = idx
        .iter()
        .map(|&i| (y[i] - y_final) * dir)
        .fold(0.0f64, f64::max);
    let band = 0.02 * size;
    let last_out = idx
        .iter()
        .rev()
        .find(|&&i| (y[i] - y_final).abs() > band)
        .map(|&i| t[i]);
    let settling_ms = last_out.map_or(0.0, |tl| (tl - t_step) * 1e3);
    let ss_error_pct = if r1 > 0.0 {
        (y_final - r1) / r1 * 100.0
    } else {
        (y_final - r1) / size * 100.0
    };
    StepMetrics {
        from_bar: r0 * bar_per_unit,
        to_bar: r1 * bar_per_unit,
        rise_ms,
        overshoot_pct: peak / size * 100.0,
        settling_ms,
        ss_error_pct,
    }
}

/// Fundamental of a sampled signal at frequency `f` [Hz]: amplitude and phase [rad]
/// relative to sin(2 pi f t), by a least-squares fit of `m + a sin + b cos`. Fitting the
/// mean too keeps a large DC level from leaking into a small sine when the window is not
/// a whole number of sample periods.
#[derive(Debug, Clone)]
pub struct Demodulator {
    f: f64,
    offset: Option<f64>,
    normal: nalgebra::Matrix3<f64>,
    rhs: nalgebra::Vector3<f64>,
}

impl Demodulator {
    pub fn new(f: f64) -> Self {
        Self {
            f,
            offset: None,
            normal: nalgebra::Matrix3::zeros(),
            rhs: nalgebra::Vector3::zeros(),
        }
    }

    pub fn add(&mut self, t: f64, y: f64) {
        let w = std::f64::consts::TAU * self.f * t;
        let offset = *self.offset.get_or_insert(y);
        let basis = nalgebra::Vector3::new(1.0, w.sin(), w.cos());
        self.normal += basis * basis.transpose();
        self.rhs += basis * (y - offset);
    }

    /// (amplitude, phase [rad]) of the fundamental.
    pub fn result(&self) -> (f64, f64) {
        match self.normal.lu().solve(&self.rhs) {
            Some(x) => (x[1].hypot(x[2]), x[2].atan2(x[1])),
            None => (f64::NAN, f64::NAN),
        }
    }
}

/// Mean and coefficient of variation (std / |mean|) of a slice.
pub fn mean_and_cv(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt() / mean.abs())
}

/// Least-squares line through (x, y): (slope, intercept, max |residual|).
pub fn linear_fit(x: &[f64], y: &[f64]) -> (f64, f64, f64) {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let sxy: f64 = x.iter().zip(y).map(|(a, b)| (a - mx) * (b - my)).sum();
    let sxx: f64 = x.iter().map(|a| (a - mx).powi(2)).sum();
    let slope = sxy / sxx;
    let icpt = my - slope * mx;
    let worst = x
        .iter()
        .zip(y)
        .map(|(a, b)| (b - (slope * a + icpt)).abs())
        .fold(0.0, f64::max);
    (slope, icpt, worst)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_order_step_has_textbook_metrics() {
        // y = 1 - exp(-t / tau): rise 10-90 % = tau ln 9, settling 2 % = tau ln 50, no overshoot.
        let tau = 0.01;
        let t: Vec<f64> = (0..=20000).map(|i| i as f64 * 1e-5).collect();
        let y: Vec<f64> = t.iter().map(|&t| 1.0 - (-t / tau).exp()).collect();
        let m = step_metrics(&t, &y, 0.0, 0.2, 0.0, 1.0, 1.0);
        assert!((m.rise_ms - tau * 9f64.ln() * 1e3).abs() < 0.02, "{m:?}");
        assert!(
            (m.settling_ms - tau * 50f64.ln() * 1e3).abs() < 0.05,
            "{m:?}"
        );
        // The final value is the mean of the last 10 %: exp(-18) short of 1, i.e. 1.5e-6 %.
        assert!(
            m.overshoot_pct < 1e-4 && m.ss_error_pct.abs() < 1e-4,
            "{m:?}"
        );
    }

    #[test]
    fn unmeasurable_step_metrics_round_trip_through_json() {
        // Too few samples in the window: everything but the demands is NaN.
        let m = step_metrics(&[0.0, 1.0], &[0.0, 1.0], 0.0, 1.0, 0.0, 1.0, 1.0);
        assert!(m.rise_ms.is_nan());
        let json = serde_json::to_string(&m).unwrap();
        assert!(json.contains("\"rise_ms\":null"), "{json}");
        let back: StepMetrics = serde_json::from_str(&json).unwrap();
        assert!(back.rise_ms.is_nan() && back.ss_error_pct.is_nan() && back.to_bar == 1.0);
    }

    #[test]
    fn demodulator_recovers_amplitude_and_phase() {
        // A 0.002 amplitude on a 3000 offset over a window of 3.37 periods.
        let mut d = Demodulator::new(7.0);
        let n = 10_000;
        for i in 0..n {
            let t = i as f64 / (7.0 * n as f64) * 3.37;
            d.add(
                t,
                3000.0 + 0.002 * (std::f64::consts::TAU * 7.0 * t - 0.5).sin(),
            );
        }
        let (a, ph) = d.result();
        assert!(
            (a - 0.002).abs() < 1e-9 && (ph + 0.5).abs() < 1e-6,
            "{a} {ph}"
        );
    }
}
