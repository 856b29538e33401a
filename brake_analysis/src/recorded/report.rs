//! The bag analysis report: `analysis.json`, `report.md` and PNG figures in the style of
//! the reproduction's figures.

use super::{ModelComparison, RecordedAnalysis, RecordedRun};
use crate::experiments::Setup;
use crate::plot::{draw, Figure, Legend, Panel, Series, PALETTE};
use anyhow::Context;
use plotters::style::RGBColor;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::Path;

/// What `analysis.json` holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BagReport {
    /// The bag (or run) analysed.
    pub source: String,
    pub recorded: RecordedAnalysis,
    /// The scenario's model run, analysed the same way, when a scenario was given.
    pub model: Option<ModelComparison>,
    /// Parameters of the model run and of the bar conversion.
    pub setup: Setup,
}

/// Largest number of points drawn per curve: longer series are cut into buckets and each
/// bucket drawn by its smallest and largest value (in time order), so peaks survive.
const MAX_PLOT_POINTS: usize = 20_000;

/// (x, y) thinned to at most about [`MAX_PLOT_POINTS`] points, keeping each bucket's extremes;
/// a bucket without finite values becomes one NaN (a break in the curve).
fn thin(x: &[f64], y: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let bucket = (2 * x.len()).div_ceil(MAX_PLOT_POINTS).max(1);
    if bucket <= 2 {
        return (x.to_vec(), y.to_vec());
    }
    let (mut tx, mut ty) = (Vec::new(), Vec::new());
    for start in (0..x.len()).step_by(bucket) {
        let end = (start + bucket).min(x.len());
        let finite = (start..end).filter(|&i| y[i].is_finite());
        let lo = finite.clone().min_by(|&a, &b| y[a].total_cmp(&y[b]));
        let hi = finite.max_by(|&a, &b| y[a].total_cmp(&y[b]));
        match (lo, hi) {
            (Some(a), Some(b)) => {
                for i in [a.min(b), a.max(b)] {
                    tx.push(x[i]);
                    ty.push(y[i]);
                }
            }
            _ => {
                tx.push(x[start]);
                ty.push(f64::NAN);
            }
        }
    }
    (tx, ty)
}

/// A series from a run's time axis and a column scaled by `k`, thinned for drawing.
fn series(label: &str, t: &[f64], v: &[f64], k: f64, color: RGBColor) -> Series {
    let (x, y) = thin(t, v);
    Series::new(label, x, scaled(&y, k), color)
}

fn scaled(v: &[f64], k: f64) -> Vec<f64> {
    v.iter().map(|x| x * k).collect()
}

/// (F_S - F_S,set) / F_S,set [%] inside the steady windows, NaN elsewhere (the plot breaks
/// the curve there).
fn steady_error(run: &RecordedRun, a: &RecordedAnalysis) -> Vec<f64> {
    let mut e = vec![f64::NAN; run.len()];
    for w in &a.error_windows {
        let i0 = run.t.partition_point(|&t| t < w.start);
        let i1 = run.t.partition_point(|&t| t <= w.end);
        for (i, ei) in e.iter_mut().enumerate().take(i1).skip(i0) {
            *ei = (run.supporting_force[i] - run.demand[i]) / run.demand[i] * 100.0;
        }
    }
    e
}

fn f2(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "-".into()
    }
}

fn opt2(v: Option<f64>) -> String {
    v.map_or("-".into(), f2)
}

/// Writes `analysis.json`, `report.md`, `response.png`, `error.png` and, for a run with a
/// sweep, `bode.png` into `out` (created if missing). `model_run` is the model trace of
/// `report.model`, drawn dashed beside the recording.
pub fn write_report(
    out: &Path,
    report: &BagReport,
    run: &RecordedRun,
    model_run: Option<&RecordedRun>,
) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let a = &report.recorded;
    // The last two path components (a launcher's bag is `<run>/bag`) and the unit.
    let path = Path::new(&report.source);
    let tail: Vec<String> = path
        .components()
        .rev()
        .take(2)
        .map(|c| c.as_os_str().to_string_lossy().to_string())
        .collect();
    let mut name = tail.into_iter().rev().collect::<Vec<_>>().join("/");
    if !a.namespace.is_empty() {
        name = format!("{name} {}", a.namespace);
    }
    let mu_range = run
        .friction_coefficient
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &m| {
            (lo.min(m), hi.max(m))
        });
    let mu_constant = mu_range.1 - mu_range.0 <= a.options.mu_tolerance;
    let mu_note = if mu_constant {
        format!(", mu = {:.3}", mu_range.0)
    } else {
        String::new()
    };
    let model_series = |label: &str, col: fn(&RecordedRun) -> &Vec<f64>, k: f64, c: usize| {
        model_run.map(|m| series(label, &m.t, col(m), k, PALETTE[c]).dashed())
    };
    let mut force = vec![
        series("F_S,set", &run.t, &run.demand, 1e-3, PALETTE[5]).dashed(),
        series(
            "F_S recorded",
            &run.t,
            &run.supporting_force,
            1e-3,
            PALETTE[0],
        ),
    ];
    force.extend(model_series("F_S model", |m| &m.supporting_force, 1e-3, 1));
    let mut pressure = vec![series(
        "p recorded",
        &run.t,
        &run.pressure,
        1e-5,
        PALETTE[0],
    )];
    pressure.extend(model_series("p model", |m| &m.pressure, 1e-5, 1));
    // A constant mu goes into the title: a flat panel only shows axis rounding.
    let mu = || {
        (!mu_constant).then(|| Panel {
            y_label: "friction coefficient mu [1]".into(),
            series: vec![series(
                "mu recorded",
                &run.t,
                &run.friction_coefficient,
                1.0,
                PALETTE[3],
            )],
        })
    };
    draw(
        &out.join("response.png"),
        &Figure {
            title: format!("{name}: F_S follows F_S,set{mu_note}"),
            x_label: "time [s]".into(),
            log_x: false,
            legend: Legend::UpperRight,
            panels: [
                Some(Panel {
                    y_label: "force [kN]".into(),
                    series: force,
                }),
                Some(Panel {
                    y_label: "brake pressure p [bar]".into(),
                    series: pressure,
                }),
                mu(),
            ]
            .into_iter()
            .flatten()
            .collect(),
        },
    )?;

    let mut err = vec![series(
        "recorded",
        &run.t,
        &steady_error(run, a),
        1.0,
        PALETTE[0],
    )];
    let mut panels = Vec::new();
    let mut diff_panel = None;
    if let (Some(m), Some(c)) = (model_run, &report.model) {
        err.push(series("model", &m.t, &steady_error(m, &c.model), 1.0, PALETTE[1]).dashed());
        let diff: Vec<f64> = run
            .t
            .iter()
            .zip(&run.supporting_force)
            .map(|(&t, &f)| {
                if t >= c.compared_span.start && t <= c.compared_span.end {
                    f - RecordedRun::interpolate(&m.t, &m.supporting_force, t)
                } else {
                    f64::NAN
                }
            })
            .collect();
        diff_panel = Some(Panel {
            y_label: "F_S recorded - F_S model [N]".into(),
            series: vec![series("difference", &run.t, &diff, 1.0, PALETTE[2])],
        });
    }
    panels.push(Panel {
        y_label: "steady error of F_S [%]".into(),
        series: err,
    });
    panels.extend(diff_panel);
    panels.extend(mu());
    draw(
        &out.join("error.png"),
        &Figure {
            title: format!("{name}: (F_S - F_S,set) / F_S,set in steady periods"),
            x_label: "time [s]".into(),
            log_x: false,
            legend: Legend::UpperRight,
            panels,
        },
    )?;

    if !a.sweeps.is_empty() {
        let mut mag = Vec::new();
        let mut phase = Vec::new();
        let bar = a.bar_per_newton;
        for (i, sw) in a.sweeps.iter().enumerate() {
            let f: Vec<f64> = sw.points.iter().map(|p| p.frequency_hz).collect();
            let label = format!("{:.1} bar, recorded", sw.offset * bar);
            mag.push(Series::new(
                label.clone(),
                f.clone(),
                sw.points.iter().map(|p| p.gain_db).collect(),
                PALETTE[i % 3],
            ));
            phase.push(Series::new(
                label,
                f,
                sw.points.iter().map(|p| p.phase_deg).collect(),
                PALETTE[i % 3],
            ));
        }
        if let Some(c) = &report.model {
            for (i, sw) in c.model.sweeps.iter().enumerate() {
                let f: Vec<f64> = sw.points.iter().map(|p| p.frequency_hz).collect();
                let label = format!("{:.1} bar, model", sw.offset * bar);
                mag.push(
                    Series::new(
                        label.clone(),
                        f.clone(),
                        sw.points.iter().map(|p| p.gain_db).collect(),
                        PALETTE[i % 3 + 3],
                    )
                    .dashed(),
                );
                phase.push(
                    Series::new(
                        label,
                        f,
                        sw.points.iter().map(|p| p.phase_deg).collect(),
                        PALETTE[i % 3 + 3],
                    )
                    .dashed(),
                );
            }
        }
        draw(
            &out.join("bode.png"),
            &Figure {
                title: format!("{name}: Bode of F_S / F_S,set from the sine segments"),
                x_label: "frequency [Hz]".into(),
                log_x: true,
                legend: Legend::UpperRight,
                panels: vec![
                    Panel {
                        y_label: "|F_S / F_S,set| [dB]".into(),
                        series: mag,
                    },
                    Panel {
                        y_label: "phase [deg]".into(),
                        series: phase,
                    },
                ],
            },
        )?;
    }

    let json = serde_json::to_string_pretty(report)?;
    std::fs::write(out.join("analysis.json"), json + "\n")
        .with_context(|| format!("writing {}", out.join("analysis.json").display()))?;
    std::fs::write(out.join("report.md"), markdown(report))
        .with_context(|| format!("writing {}", out.join("report.md").display()))?;
    Ok(())
}

/// Index of the element of `v` that `close` accepts with the smallest `distance`.
fn nearest<T>(v: &[T], close: impl Fn(&T) -> bool, distance: impl Fn(&T) -> f64) -> Option<&T> {
    v.iter()
        .filter(|x| close(x))
        .min_by(|a, b| distance(a).total_cmp(&distance(b)))
}

/// The Markdown report: what was analysed, metric tables (recorded vs model), figures.
pub fn markdown(r: &BagReport) -> String {
    let a = &r.recorded;
    let m = r.model.as_ref();
    let mut s = String::new();
    markdown_header(&mut s, r);
    markdown_steps(&mut s, a, m);
    markdown_error_windows(&mut s, a, m);
    markdown_frequency(&mut s, a, m);
    if !a.unclassified.is_empty() {
        let _ = writeln!(s, "## Other demand changes\n\nThe demand moved without forming a step or a sine (ramps, noise) in: {}.\n", a.unclassified.iter().map(|u| format!("{:.3}..{:.3} s", u.start, u.end)).collect::<Vec<_>>().join(", "));
    }
    s
}

/// Title, what was recorded, gaps, the model comparison and the units.
fn markdown_header(s: &mut String, r: &BagReport) {
    let a = &r.recorded;
    let m = r.model.as_ref();
    let bar = a.bar_per_newton;
    let _ = writeln!(s, "# Bag analysis: {}\n", r.source);
    let unit = if a.namespace.is_empty() {
        "in-process run".to_string()
    } else {
        format!("unit `{}`", a.namespace)
    };
    let _ = writeln!(
        s,
        "{unit}: {} samples over {:.4} s, median sample period {:.1} us; demand from `{}`.\n",
        a.samples,
        a.duration,
        a.sample_period * 1e6,
        match a.demand_source {
            super::DemandSource::Model => "model trace",
            super::DemandSource::ForceDemand => "force_demand.force",
            super::DemandSource::ValveCommandSetForce =>
                "valve_command.set_force, release bias taken out",
        }
    );
    if !a.gaps.is_empty() {
        let _ = writeln!(s, "**Gaps:** {} sample(s) missing at the median period, in {} hole(s) of the recording: {}. Metrics whose windows include a hole use the samples around it.\n", a.missing_samples, a.gaps.len(), a.gaps.iter().take(10).map(|g| format!("{:.5}..{:.5} s", g.start, g.end)).collect::<Vec<_>>().join(", "));
    }
    match m {
        Some(c) => {
            let shift = if c.time_offset == 0.0 {
                "t = 0 of the recording is t = 0 of the scenario".to_string()
            } else {
                format!("the model is shifted by {:+.6} s so that its first change of the demand falls on the recording's", c.time_offset)
            };
            let kind = match c.kind {
                super::ModelKind::Coupled => "the in-process coupled model (plant + hydromechanical valve integrated together",
                super::ModelKind::Split => "the in-process split loop (plant and valve stepped in turn with the other's signal held, as the lockstep nodes run",
            };
            let _ = writeln!(s, "Model: scenario `{}` on {kind}, RK4 at {} us, parameters in `analysis.json`), analysed by the same code; {shift}. Over {:.4}..{:.4} s, which both cover: largest |F_S recorded - F_S model| = **{:.4e} N** at t = {:.4} s, RMS {:.4e} N; largest demand difference {:.4e} N.\n", c.scenario, r.setup.plant.integration.rk4_step() * 1e6, c.compared_span.start, c.compared_span.end, c.max_abs_fs_difference, c.max_abs_fs_difference_time, c.rms_fs_difference, c.max_abs_demand_difference);
            if c.recording_ends_early_by > 0.0 {
                let _ = writeln!(s, "**Warning: shorter than the scenario.** The recording ends {:.4} s before the scenario's end (at {:.4} s of {:.4} s): samples of its tail never reached the bag, and every figure here covers only the recorded span.\n", c.recording_ends_early_by, c.compared_span.end, c.compared_span.end + c.recording_ends_early_by);
            }
            let peak = a
                .steps
                .iter()
                .map(|st| st.to.abs().max(st.from.abs()))
                .fold(a.options.step_threshold, f64::max);
            if c.max_abs_demand_difference > (0.01 * peak).max(a.options.step_threshold) {
                let _ = writeln!(s, "**Warning:** the recorded demand differs from the scenario's by up to {:.3} N: the recording did not run this scenario on the same time base (other scenario, real-time timing, lost samples), so the trace difference mixes timing with dynamics.\n", c.max_abs_demand_difference);
            }
        }
        None => {
            let _ = writeln!(
                s,
                "No scenario given (`--scenario`): recorded metrics only.\n"
            );
        }
    }
    let _ = writeln!(s, "Units: the tables show demands as set pressure p_set = F_S,set / A_valve in bar ({:.3} N per bar) and times in ms, like the reproduction's tables; `analysis.json` holds the SI values (N, Pa, s) beside them. \"-\" = not measurable or no counterpart.\n", 1.0 / bar);
    let _ = writeln!(s, "![response](response.png)\n");
}

/// The step table: recorded metrics beside the model's nearest step.
fn markdown_steps(s: &mut String, a: &RecordedAnalysis, m: Option<&ModelComparison>) {
    let _ = writeln!(s, "## Step responses\n");
    if a.steps.is_empty() {
        let _ = writeln!(
            s,
            "No demand steps (held demand jumping by more than {} N).\n",
            a.options.step_threshold
        );
    } else {
        let _ = writeln!(s, "Rise 10-90 %, overshoot in % of the step, settling to a 2 % band of the step, steady-state error in % of the demand (of the step for a step to released); the same `step_metrics` as fig. 9a.\n");
        let _ = writeln!(s, "| t [s] | from [bar] | to [bar] | rise [ms] | rise, model [ms] | overshoot [%] | overshoot, model [%] | settling [ms] | settling, model [ms] | ss error [%] | ss error, model [%] |\n|---|---|---|---|---|---|---|---|---|---|---|");
        for st in &a.steps {
            let ms = m.and_then(|c| {
                nearest(
                    &c.model.steps,
                    |q| {
                        (q.time - st.time).abs() <= 0.01
                            && (q.to - st.to).abs() <= (0.01 * st.to.abs()).max(1.0)
                    },
                    |q| (q.time - st.time).abs(),
                )
            });
            let mm = |g: fn(&crate::metrics::StepMetrics) -> f64| {
                ms.map_or("-".to_string(), |q| f2(g(&q.metrics)))
            };
            let k = &st.metrics;
            let _ = writeln!(
                s,
                "| {:.4} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                st.time,
                f2(k.from_bar),
                f2(k.to_bar),
                f2(k.rise_ms),
                mm(|q| q.rise_ms),
                f2(k.overshoot_pct),
                mm(|q| q.overshoot_pct),
                f2(k.settling_ms),
                mm(|q| q.settling_ms),
                f2(k.ss_error_pct),
                mm(|q| q.ss_error_pct)
            );
        }
        let _ = writeln!(s);
    }
}

/// The steady-window table: error, drift and pressure change, recorded and model.
fn markdown_error_windows(s: &mut String, a: &RecordedAnalysis, m: Option<&ModelComparison>) {
    let bar = a.bar_per_newton;
    let _ = writeln!(
        s,
        "## Error response in steady periods\n\n![error](error.png)\n"
    );
    if a.error_windows.is_empty() {
        let _ = writeln!(
            s,
            "No steady periods (constant positive demand after a settled step).\n"
        );
    } else {
        let _ = writeln!(s, "Each window runs from the settled step to the next change of the demand. Error = (F_S - F_S,set) / F_S,set; drift = largest |F_S - F_S(ref)| / F_S(ref) from the last sample before mu starts to move (fig. 9b's measure); pressure change from there to the window's end.\n");
        let _ = writeln!(s, "| window [s] | demand [bar] | mu | max error [%] | max error, model [%] | rms error [%] | rms error, model [%] | drift [%] | drift, model [%] | pressure change [bar] | pressure change, model [bar] |\n|---|---|---|---|---|---|---|---|---|---|---|");
        for w in &a.error_windows {
            let mw = m.and_then(|c| {
                nearest(
                    &c.model.error_windows,
                    |q| {
                        (q.demand - w.demand).abs() <= (0.01 * w.demand.abs()).max(1.0)
                            && q.start < w.end
                            && w.start < q.end
                    },
                    |q| (q.start - w.start).abs(),
                )
            });
            let mm = |g: fn(&super::ErrorWindow) -> f64| mw.map_or("-".to_string(), |q| f2(g(q)));
            let mu = if w.mu_varies {
                format!("{:.3}..{:.3}", w.mu_min, w.mu_max)
            } else {
                format!("{:.3}", w.mu_min)
            };
            let _ = writeln!(
                s,
                "| {:.3}..{:.3} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                w.start,
                w.end,
                f2(w.demand * bar),
                mu,
                f2(w.max_error_pct),
                mm(|q| q.max_error_pct),
                f2(w.rms_error_pct),
                mm(|q| q.rms_error_pct),
                f2(w.max_drift_pct),
                mm(|q| q.max_drift_pct),
                f2(w.pressure_change / 1e5),
                mm(|q| q.pressure_change / 1e5)
            );
        }
        let _ = writeln!(s);
    }
}

/// The frequency response: one pair of tables per sweep.
fn markdown_frequency(s: &mut String, a: &RecordedAnalysis, m: Option<&ModelComparison>) {
    let bar = a.bar_per_newton;
    let _ = writeln!(s, "## Frequency response\n");
    if a.sweeps.is_empty() {
        let _ = writeln!(s, "No sine segments in the demand.\n");
    } else {
        let _ = writeln!(s, "![bode](bode.png)\n");
        let _ = writeln!(s, "One point per sine segment of the demand: frequency from its zero crossings, refined to the best-fitting sine; the first periods discarded as in the reproduction's stepped sine (at least 2 periods and 50 ms), F_S and F_S,set demodulated over the remaining whole periods. Peak and -3 dB bandwidth by the reproduction's `peak_and_bandwidth`.\n");
        for sw in &a.sweeps {
            let msw = m.and_then(|c| {
                nearest(
                    &c.model.sweeps,
                    |q| (q.offset - sw.offset).abs() <= (0.01 * sw.offset.abs()).max(1.0),
                    |q| (q.offset - sw.offset).abs(),
                )
            });
            sweep_tables(s, sw, msw, bar);
        }
    }
}

/// One sweep's peak table and its point table, recorded beside the model's nearest sweep.
fn sweep_tables(
    s: &mut String,
    sw: &super::SweepEstimate,
    msw: Option<&super::SweepEstimate>,
    bar: f64,
) {
    let _ = writeln!(
        s,
        "### Around {:.2} bar ({:.3} N)\n",
        sw.offset * bar,
        sw.offset
    );
    let _ = writeln!(
        s,
        "| | peak [Hz] | peak [dB] | -3 dB bandwidth [Hz] |\n|---|---|---|---|"
    );
    let _ = writeln!(
        s,
        "| recorded | {} | {} | {} |",
        f2(sw.peak_hz),
        f2(sw.peak_db),
        opt2(sw.bandwidth_hz)
    );
    if let Some(q) = msw {
        let _ = writeln!(
            s,
            "| model | {} | {} | {} |",
            f2(q.peak_hz),
            f2(q.peak_db),
            opt2(q.bandwidth_hz)
        );
    }
    let _ = writeln!(s, "\n| f [Hz] | periods | sine amplitude [N] | gain [dB] | gain, model [dB] | phase [deg] | phase, model [deg] |\n|---|---|---|---|---|---|---|");
    for p in &sw.points {
        let mp = msw.and_then(|q| {
            nearest(
                &q.points,
                |x| (x.frequency_hz / p.frequency_hz - 1.0).abs() <= 0.02,
                |x| (x.frequency_hz - p.frequency_hz).abs(),
            )
        });
        let _ = writeln!(
            s,
            "| {:.3} | {} | {:.3} | {} | {} | {} | {} |",
            p.frequency_hz,
            p.periods,
            p.demand_amplitude,
            f2(p.gain_db),
            mp.map_or("-".into(), |x| f2(x.gain_db)),
            f2(p.phase_deg),
            mp.map_or("-".into(), |x| f2(x.phase_deg)),
        );
    }
    let _ = writeln!(s);
}
