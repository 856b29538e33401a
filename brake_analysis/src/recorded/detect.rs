//! Finds what the demand did — held levels, steps between them, sine segments — and
//! measures the response with the reproduction's metric code.

use super::{DemandSource, RecordedError, RecordedRun};
use crate::experiments::{peak_and_bandwidth, Setup};
use crate::metrics::{step_metrics, Demodulator, StepMetrics};
use serde::{Deserialize, Serialize};

/// Thresholds of the detection. The defaults suit the brake's demands (F_S,set from
/// hundreds to thousands of N, sines of 0.5 N and up).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnalysisOptions {
    /// Smallest jump of a held demand counted as a step [N].
    pub step_threshold: f64,
    /// Shortest stretch of constant demand that counts as a hold [s] (and at least 10
    /// samples).
    pub min_hold: f64,
    /// Time from the settled step (2 % band) until the error counts as steady, and for a
    /// hold not entered by a measured step, from the hold's start [s]: the 2 % band is as
    /// wide as the steady-state error is small, so the tail of the transient is left out.
    pub settle_guard: f64,
    /// A change of mu larger than this means mu varies [1].
    pub mu_tolerance: f64,
    /// Relative change of the half period between zero crossings that starts a new sine
    /// segment [1].
    pub frequency_change: f64,
    /// Largest deviation between samples of one held demand [N]: 0 for a commanded demand
    /// (held exactly; rounding is allowed for), about twice the noise amplitude for a
    /// measured one. A hold's level is the mean of its samples.
    #[serde(default)]
    pub demand_tolerance: f64,
    /// The model a scenario runs on for the comparison.
    #[serde(default)]
    pub model: super::ModelKind,
}

impl Default for AnalysisOptions {
    fn default() -> Self {
        Self {
            step_threshold: 0.5,
            min_hold: 5e-3,
            settle_guard: 0.05,
            mu_tolerance: 1e-6,
            frequency_change: 0.1,
            demand_tolerance: 0.0,
            model: super::ModelKind::Coupled,
        }
    }
}

/// A stretch of time [s].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TimeSpan {
    /// [s]
    pub start: f64,
    /// [s]
    pub end: f64,
}

/// One demand step and its response metrics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DetectedStep {
    /// First sample with the new demand [s].
    pub time: f64,
    /// End of the window the metrics use: the next change of the demand, or the end [s].
    pub end: f64,
    /// Demand before and after [N].
    pub from: f64,
    pub to: f64,
    /// The reproduction's step metrics (demands shown as set pressure in bar, times in ms).
    pub metrics: StepMetrics,
}

/// Error response during one steady period (constant demand, step settled), the
/// recorded counterpart of fig. 9b.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorWindow {
    /// Window to the next change of the demand [s], from: the settled step + settle
    /// guard; or, when mu starts to move before the step has settled, from then (but not
    /// before the step + settle guard); or, for a hold not entered by a step, its start +
    /// settle guard.
    pub start: f64,
    pub end: f64,
    /// Held demand F_S,set [N].
    pub demand: f64,
    /// Range of mu in the window [1].
    pub mu_min: f64,
    pub mu_max: f64,
    /// Whether mu moved by more than the tolerance.
    pub mu_varies: bool,
    /// Last sample before mu starts to move (the window start if it never does) [s].
    pub reference_time: f64,
    /// Largest |F_S - F_S,set| / F_S,set over the window [%].
    pub max_error_pct: f64,
    /// RMS of (F_S - F_S,set) / F_S,set [%].
    pub rms_error_pct: f64,
    /// Mean of (F_S - F_S,set) / F_S,set [%] (the steady-state error).
    pub mean_error_pct: f64,
    /// Largest |F_S - F_S(reference)| / F_S(reference) from the reference on [%]: fig. 9b's
    /// measure of how well F_S holds while mu changes.
    pub max_drift_pct: f64,
    /// Pressure at the window end minus at the reference [Pa].
    pub pressure_change: f64,
}

/// One sine segment of the demand: the measured frequency response F_S / F_S,set.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SweepPoint {
    /// Frequency identified from the demand [Hz].
    pub frequency_hz: f64,
    /// Mean demand the sine rides on [N].
    pub offset: f64,
    /// The whole sine segment, zero crossing to zero crossing [s].
    pub segment: TimeSpan,
    /// Measurement window after discarding the transient (whole periods) [s].
    pub window: TimeSpan,
    /// Periods in the measurement window [1].
    pub periods: u32,
    /// Fundamental amplitude of the demand [N] and of F_S [N].
    pub demand_amplitude: f64,
    pub response_amplitude: f64,
    /// |F_S / F_S,set| [dB] and phase [deg] (unwrapped along frequency).
    #[serde(deserialize_with = "crate::metrics::nan_from_null")]
    pub gain_db: f64,
    #[serde(deserialize_with = "crate::metrics::nan_from_null")]
    pub phase_deg: f64,
}

/// The sine segments around one mean demand, sorted by frequency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepEstimate {
    /// Mean demand [N].
    pub offset: f64,
    pub points: Vec<SweepPoint>,
    /// Resonance (parabolic interpolation in log f) [Hz] and its height [dB].
    #[serde(deserialize_with = "crate::metrics::nan_from_null")]
    pub peak_hz: f64,
    #[serde(deserialize_with = "crate::metrics::nan_from_null")]
    pub peak_db: f64,
    /// First frequency above the peak 3 dB below the lowest frequency's gain [Hz]; None
    /// when the sweep does not reach it.
    pub bandwidth_hz: Option<f64>,
}

/// Everything [`analyze`] finds in a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedAnalysis {
    pub label: String,
    pub namespace: String,
    pub demand_source: DemandSource,
    /// Samples [1], time covered [s], median sample period [s].
    pub samples: usize,
    pub duration: f64,
    pub sample_period: f64,
    /// Set pressure per newton of demand (1 / A_valve) [bar/N], for the tables.
    pub bar_per_newton: f64,
    pub options: AnalysisOptions,
    pub steps: Vec<DetectedStep>,
    pub error_windows: Vec<ErrorWindow>,
    pub sweeps: Vec<SweepEstimate>,
    /// Stretches where the demand moves but is neither a step nor a sine (ramps, noise).
    pub unclassified: Vec<TimeSpan>,
    /// Holes in the recording: consecutive samples more than 1.5 median periods apart,
    /// from the last sample before to the first after [s].
    pub gaps: Vec<TimeSpan>,
    /// Samples missing in the gaps at the median period [1].
    pub missing_samples: u64,
}

/// [`analyze_with`] with the default options.
pub fn analyze(run: &RecordedRun, setup: &Setup) -> Result<RecordedAnalysis, RecordedError> {
    analyze_with(run, setup, &AnalysisOptions::default())
}

/// A stretch of constant demand: samples `start..end`.
#[derive(Debug, Clone, Copy)]
struct Hold {
    start: usize,
    end: usize,
    level: f64,
}

/// Detects steps, steady periods and sine segments in the demand of `run` and measures
/// F_S's response to each. `setup` gives A_valve (bar in the tables) and, for a demand read
/// from `valve_command.set_force`, the release bias to take out.
pub fn analyze_with(
    run: &RecordedRun,
    setup: &Setup,
    options: &AnalysisOptions,
) -> Result<RecordedAnalysis, RecordedError> {
    run.validate()?;
    let run = run.demand_from_set_force(setup);
    let n = run.len();
    let t = &run.t;
    let d = &run.demand;
    let y = &run.supporting_force;
    let bar_per_newton = setup.bar_per_newton();
    let scale = d.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    // Demands are held values: "constant" means equal up to rounding, or up to the
    // tolerance given for a noisy demand signal.
    let tol = (1e-9 * scale).max(options.demand_tolerance);

    let mut holds = Vec::new();
    let mut i = 0;
    while i < n {
        let mut j = i + 1;
        while j < n && (d[j] - d[i]).abs() <= tol {
            j += 1;
        }
        if j - i >= 10 && t[j - 1] - t[i] >= options.min_hold {
            let mean = d[i..j].iter().sum::<f64>() / (j - i) as f64;
            // Within the tolerance of zero is released (step metrics treat 0 specially).
            let level = if mean.abs() <= tol { 0.0 } else { mean };
            holds.push(Hold {
                start: i,
                end: j,
                level,
            });
        }
        i = j;
    }

    // Steps: a hold entered straight from another hold at a different level, or the first
    // hold when F_S starts away from it (a run that starts by braking from released).
    let mut steps = Vec::new();
    let mut step_into = vec![None; holds.len()];
    for (k, h) in holds.iter().enumerate() {
        let from = if k == 0 {
            (h.start == 0).then_some(y[0])
        } else {
            let p = holds[k - 1];
            (p.end == h.start).then_some(p.level)
        };
        let Some(from) = from else { continue };
        if (h.level - from).abs() <= options.step_threshold {
            continue;
        }
        let end = if h.end < n { t[h.end] } else { t[n - 1] };
        let metrics = step_metrics(t, y, t[h.start], end, from, h.level, bar_per_newton);
        step_into[k] = Some(steps.len());
        steps.push(DetectedStep {
            time: t[h.start],
            end,
            from,
            to: h.level,
            metrics,
        });
    }

    let mut error_windows = Vec::new();
    for (k, h) in holds.iter().enumerate() {
        if h.level <= options.step_threshold {
            continue;
        }
        // Steady once the step has settled; but a loop that cannot settle while mu moves
        // (the open-loop brake loses force with mu) is measured from when mu starts to move.
        let mu = &run.friction_coefficient;
        let mu_moves = (h.start..h.end)
            .find(|&i| (mu[i] - mu[h.start]).abs() > options.mu_tolerance)
            .map(|i| t[i - 1]);
        let entered = t[h.start] + options.settle_guard;
        let start = match step_into[k].map(|s| &steps[s]) {
            Some(s) if s.metrics.settling_ms.is_finite() => {
                let settled = s.time + s.metrics.settling_ms * 1e-3;
                match mu_moves {
                    Some(tm) if tm < settled => tm.max(entered),
                    _ => settled + options.settle_guard,
                }
            }
            _ => entered,
        };
        let i0 = h.start + t[h.start..h.end].partition_point(|&x| x < start);
        if h.end - i0 < 10 {
            continue;
        }
        error_windows.push(error_window(&run, i0, h.end, h.level, options));
    }

    // Between holds: sine segments (a sweep) or something else.
    let mut gaps = Vec::new();
    let mut prev_end = 0;
    for (k, h) in holds.iter().enumerate() {
        if h.start > prev_end {
            gaps.push((prev_end, h.start, k.checked_sub(1), Some(k)));
        }
        prev_end = h.end;
    }
    if prev_end < n {
        gaps.push((prev_end, n, holds.len().checked_sub(1), None));
    }
    let mut points = Vec::new();
    let mut unclassified = Vec::new();
    for (a, b, before, after) in gaps {
        let offset = match (before, after) {
            (Some(k), _) | (None, Some(k)) => holds[k].level,
            (None, None) => d[a..b].iter().sum::<f64>() / (b - a) as f64,
        };
        let found = sine_segments(&run, a, b, offset, tol, options);
        if found.is_empty() {
            unclassified.push(TimeSpan {
                start: t[a.saturating_sub(1)],
                end: t[b.min(n - 1)],
            });
        }
        points.extend(found);
    }

    let mut dts: Vec<f64> = t.windows(2).map(|w| w[1] - w[0]).collect();
    dts.sort_by(f64::total_cmp);
    let median = dts[dts.len() / 2];
    let mut gaps = Vec::new();
    let mut missing_samples = 0;
    for w in t.windows(2) {
        let dt = w[1] - w[0];
        if dt > 1.5 * median {
            gaps.push(TimeSpan {
                start: w[0],
                end: w[1],
            });
            missing_samples += ((dt / median).round() as u64).saturating_sub(1);
        }
    }
    Ok(RecordedAnalysis {
        label: run.label.clone(),
        namespace: run.namespace.clone(),
        demand_source: run.demand_source,
        samples: n,
        duration: t[n - 1] - t[0],
        sample_period: median,
        bar_per_newton,
        options: options.clone(),
        steps,
        error_windows,
        sweeps: group_sweeps(points),
        unclassified,
        gaps,
        missing_samples,
    })
}

fn error_window(
    run: &RecordedRun,
    i0: usize,
    end: usize,
    level: f64,
    options: &AnalysisOptions,
) -> ErrorWindow {
    let (t, y, mu, p) = (
        &run.t,
        &run.supporting_force,
        &run.friction_coefficient,
        &run.pressure,
    );
    let idx = i0..end;
    let mu_min = mu[idx.clone()]
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    let mu_max = mu[idx.clone()]
        .iter()
        .copied()
        .fold(f64::NEG_INFINITY, f64::max);
    let i_ref = idx
        .clone()
        .find(|&i| (mu[i] - mu[i0]).abs() > options.mu_tolerance)
        .map_or(i0, |i| (i - 1).max(i0));
    let e: Vec<f64> = idx
        .clone()
        .map(|i| (y[i] - level) / level * 100.0)
        .collect();
    let m = e.len() as f64;
    let f_ref = y[i_ref];
    let max_drift_pct = (i_ref..end)
        .map(|i| ((y[i] - f_ref) / f_ref * 100.0).abs())
        .fold(0.0, f64::max);
    ErrorWindow {
        start: t[i0],
        end: t[end - 1],
        demand: level,
        mu_min,
        mu_max,
        mu_varies: mu_max - mu_min > options.mu_tolerance,
        reference_time: t[i_ref],
        max_error_pct: e.iter().fold(0.0f64, |a, v| a.max(v.abs())),
        rms_error_pct: (e.iter().map(|v| v * v).sum::<f64>() / m).sqrt(),
        mean_error_pct: e.iter().sum::<f64>() / m,
        max_drift_pct,
        pressure_change: p[end - 1] - p[i_ref],
    }
}

/// Zero crossings of `x` on samples `lo..hi` with hysteresis `h`: a crossing counts once
/// the signal has gone beyond +-h on the other side, at the last sign change before that
/// (linearly interpolated). A final return to zero after the last excursion counts too.
fn crossings(t: &[f64], x: &[f64], h: f64) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    let mut state = 0i8;
    let mut last_zero: Option<f64> = None;
    let mut last_excursion = f64::NEG_INFINITY;
    for i in 0..x.len() {
        if i > 0 {
            let (x0, x1) = (x[i - 1], x[i]);
            if x0 * x1 < 0.0 {
                last_zero = Some(t[i - 1] + (t[i] - t[i - 1]) * x0 / (x0 - x1));
            } else if x0 == 0.0 && x1 != 0.0 {
                last_zero = Some(t[i - 1]);
            } else if x0 != 0.0 && x1 == 0.0 {
                last_zero = Some(t[i]);
            }
        }
        let s = if x[i] > h {
            1
        } else if x[i] < -h {
            -1
        } else {
            0
        };
        if s != 0 {
            last_excursion = t[i];
            if s != state {
                if let Some(z) = last_zero {
                    if out.last().is_none_or(|&l| z > l) {
                        out.push(z);
                    }
                }
                state = s;
            }
        }
    }
    if let Some(z) = last_zero {
        if z > last_excursion && out.last().is_some_and(|&l| z > l) {
            out.push(z);
        }
    }
    out
}

/// Amplitude and phase [rad] of the fundamental at `f` of `v` over samples `range`, time
/// measured from `t0`.
fn demodulate(t: &[f64], v: &[f64], range: std::ops::Range<usize>, t0: f64, f: f64) -> (f64, f64) {
    let mut dm = Demodulator::new(f);
    for i in range {
        dm.add(t[i] - t0, v[i]);
    }
    dm.result()
}

/// Sine segments of the demand on samples `a..b` (one boundary sample either side is
/// included so a sine that starts or ends on the held level is seen whole).
fn sine_segments(
    run: &RecordedRun,
    a: usize,
    b: usize,
    offset: f64,
    tol: f64,
    options: &AnalysisOptions,
) -> Vec<SweepPoint> {
    let n = run.len();
    let (lo, hi) = (a.saturating_sub(1), (b + 1).min(n));
    let t = &run.t[lo..hi];
    let x: Vec<f64> = run.demand[lo..hi]
        .iter()
        .map(|v| {
            let e = v - offset;
            if e.abs() <= tol {
                0.0
            } else {
                e
            }
        })
        .collect();
    let peak = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if peak == 0.0 {
        return Vec::new();
    }
    let c = crossings(t, &x, 0.3 * peak);
    if c.len() < 5 {
        return Vec::new();
    }
    // Runs of crossings with a steady half period; a jump in it starts a new segment.
    let mut groups: Vec<Vec<f64>> = vec![vec![c[0], c[1]]];
    for j in 1..c.len() - 1 {
        let (hp, hj) = (c[j] - c[j - 1], c[j + 1] - c[j]);
        if (hj / hp - 1.0).abs() > options.frequency_change {
            groups.push(vec![c[j], c[j + 1]]);
        } else if let Some(g) = groups.last_mut() {
            g.push(c[j + 1]);
        }
    }
    let mut out = Vec::new();
    for g in groups.into_iter().filter(|g| g.len() >= 5) {
        let (c0, c1) = (g[0], g[g.len() - 1]);
        let in_segment = |t0: f64, t1: f64| {
            let i = t.partition_point(|&v| v < t0);
            let j = t.partition_point(|&v| v < t1);
            i..j
        };
        let seg = in_segment(c0, c1);
        let f0 = (g.len() - 1) as f64 / (2.0 * (c1 - c0));
        let f = refine_frequency(t, &x, seg, c0, f0);
        let period = 1.0 / f;
        let total = ((c1 - c0) / period + 1e-3).floor() as u32;
        // The reproduction's discard (whole periods, at least two and 50 ms), shortened to a
        // third of the segment when the segment is too short for it.
        // (Rounded down by 1e-6 period first: an identified 100.0000001 Hz must not turn
        // 5 periods into 6.)
        let mut discard = (0.05f64.max(2.0 * period) / period - 1e-6).ceil() as u32;
        if total < discard + 2 {
            discard = total / 3;
        }
        let measured = total.saturating_sub(discard);
        if measured < 2 {
            continue;
        }
        let (w0, w1) = (c0 + discard as f64 * period, c0 + total as f64 * period);
        let win = in_segment(w0, w1);
        if win.len() < 8 {
            continue;
        }
        let (ad, pd) = demodulate(t, &run.demand[lo..hi], win.clone(), c0, f);
        let (ay, py) = demodulate(t, &run.supporting_force[lo..hi], win, c0, f);
        let mut phase = (py - pd).to_degrees();
        while phase > 180.0 {
            phase -= 360.0;
        }
        while phase <= -180.0 {
            phase += 360.0;
        }
        out.push(SweepPoint {
            frequency_hz: f,
            offset,
            segment: TimeSpan { start: c0, end: c1 },
            window: TimeSpan { start: w0, end: w1 },
            periods: measured,
            demand_amplitude: ad,
            response_amplitude: ay,
            gain_db: 20.0 * (ay / ad).log10(),
            phase_deg: phase,
        });
    }
    out
}

/// Share of the variance of `x` over samples `range` that a least-squares fit of
/// `m + a sin(2 pi f (t - t0)) + b cos(...)` explains, minus the mean's share: the
/// sine's share. Largest (1 for a clean sine) at the sine's frequency.
fn sine_share(t: &[f64], x: &[f64], range: std::ops::Range<usize>, t0: f64, f: f64) -> f64 {
    let mut normal = nalgebra::Matrix3::<f64>::zeros();
    let mut rhs = nalgebra::Vector3::<f64>::zeros();
    let (mut sum, mut sq, mut n) = (0.0, 0.0, 0.0);
    for i in range {
        let w = std::f64::consts::TAU * f * (t[i] - t0);
        let basis = nalgebra::Vector3::new(1.0, w.sin(), w.cos());
        normal += basis * basis.transpose();
        rhs += basis * x[i];
        sum += x[i];
        sq += x[i] * x[i];
        n += 1.0;
    }
    let var = sq - sum * sum / n;
    match normal.lu().solve(&rhs) {
        Some(c) if var > 0.0 => (rhs.dot(&c) - sum * sum / n) / var,
        _ => f64::NAN,
    }
}

/// The frequency near `f0` at which a sine fits `x` best (largest explained variance), by
/// golden-section search over +-2 %: inside the main lobe for segments of two or more
/// periods, which the crossing count already places within a fraction of a percent. (The
/// fitted amplitude is no criterion: with the mean fitted too it can peak off the true
/// frequency on a short window.)
fn refine_frequency(t: &[f64], x: &[f64], range: std::ops::Range<usize>, t0: f64, f0: f64) -> f64 {
    let amp = |f: f64| sine_share(t, x, range.clone(), t0, f);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut lo, mut hi) = (0.98 * f0, 1.02 * f0);
    let mut m1 = hi - g * (hi - lo);
    let mut m2 = lo + g * (hi - lo);
    let (mut a1, mut a2) = (amp(m1), amp(m2));
    for _ in 0..40 {
        if a1 >= a2 {
            hi = m2;
            m2 = m1;
            a2 = a1;
            m1 = hi - g * (hi - lo);
            a1 = amp(m1);
        } else {
            lo = m1;
            m1 = m2;
            a1 = a2;
            m2 = lo + g * (hi - lo);
            a2 = amp(m2);
        }
    }
    let f = 0.5 * (lo + hi);
    if f.is_finite() {
        f
    } else {
        f0
    }
}

/// Groups sine segments by the mean demand they ride on (within 1 % or 1 N) and
/// summarises each group like the reproduction's Bode sweeps.
fn group_sweeps(points: Vec<SweepPoint>) -> Vec<SweepEstimate> {
    let mut groups: Vec<Vec<SweepPoint>> = Vec::new();
    for p in points {
        let near = |q: &SweepPoint| (q.offset - p.offset).abs() <= (0.01 * p.offset.abs()).max(1.0);
        match groups.iter_mut().find(|g| near(&g[0])) {
            Some(g) => g.push(p),
            None => groups.push(vec![p]),
        }
    }
    groups
        .into_iter()
        .map(|mut pts| {
            pts.sort_by(|a, b| a.frequency_hz.total_cmp(&b.frequency_hz));
            let mut prev: Option<f64> = None;
            for p in &mut pts {
                if let Some(q) = prev {
                    while p.phase_deg - q > 180.0 {
                        p.phase_deg -= 360.0;
                    }
                    while p.phase_deg - q < -180.0 {
                        p.phase_deg += 360.0;
                    }
                }
                prev = Some(p.phase_deg);
            }
            let f: Vec<f64> = pts.iter().map(|p| p.frequency_hz).collect();
            let db: Vec<f64> = pts.iter().map(|p| p.gain_db).collect();
            let (peak_hz, peak_db, bw) = peak_and_bandwidth(&f, &db);
            SweepEstimate {
                offset: pts.iter().map(|p| p.offset).sum::<f64>() / pts.len() as f64,
                points: pts,
                peak_hz,
                peak_db,
                bandwidth_hz: bw.is_finite().then_some(bw),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crossings_of_a_sampled_sine_are_its_half_periods() {
        let f = 37.0;
        let t: Vec<f64> = (0..4000).map(|i| i as f64 * 1e-4).collect();
        let x: Vec<f64> = t
            .iter()
            .map(|&t| (std::f64::consts::TAU * f * t).sin())
            .collect();
        let c = crossings(&t, &x, 0.3);
        // 0.4 s of 37 Hz: zero at 0, then every 1/74 s; the first counts, the last partial
        // half period does not end on zero.
        assert_eq!(c.len(), 30, "{c:?}");
        for (k, ck) in c.iter().enumerate() {
            assert!((ck - k as f64 / 74.0).abs() < 2e-6, "{k}: {ck}");
        }
    }
}
