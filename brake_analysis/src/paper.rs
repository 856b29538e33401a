//! `brake_analysis paper`: runs every experiment of the paper (see `experiments`) in parallel and
//! writes PNG figures, CSV time series, `report.md` and `results.json` into one directory.
//! Outputs hold no timings, so two runs give byte-identical files.

use crate::experiments::*;
use crate::metrics::StepMetrics;
use crate::plot::{draw, Figure, Legend, Panel, Series, PALETTE};
use crate::stopping::{self, StopRun, StoppingRow, STOP_MUS, STOP_RAILS, STOP_SPEEDS_KMH};
use anyhow::Context;
use brake_controller::valve::ControlMode;
use brake_controller::Trace;
use brake_vehicle::params::RailCondition;
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// Set pressures of figs. 9b and 10 [bar].
pub const PRESSURES_BAR: [f64; 3] = [10.0, 50.0, 100.0];
/// Demand amplitude of the small-signal sweeps [N]. It must stay inside the linear range:
/// at 100 bar the spool sits 6.5 um (3.4 N of spring force) from opening the tank edge.
pub const SMALL_AMPLITUDE_N: f64 = 0.5;
/// Demand amplitude of the large-signal sweeps, as a share of the mean demand [1].
pub const LARGE_AMPLITUDE_SHARE: f64 = 0.25;
/// Delays tried against each delay margin [1].
pub const DELAY_RATIOS: [f64; 2] = [0.7, 1.3];

enum Job {
    Alpha,
    Steps,
    Rig,
    MuRamp(f64, ControlMode),
    Bode {
        sweep: usize,
        p_set_bar: f64,
        amplitude: f64,
        f: f64,
    },
    Delay {
        p_set_bar: f64,
        delay: f64,
        margin: f64,
    },
    Margin {
        p_set_bar: f64,
        mu: f64,
    },
    Stop {
        speed_kmh: f64,
        rail: RailCondition,
        mu: f64,
        mode: ControlMode,
    },
}

enum Done {
    Alpha(AlphaMap),
    Steps(StepsResult),
    Rig(RigRun),
    MuRamp(MuRampRun),
    Bode(usize, BodePoint),
    Delay(DelayCheck),
    Margin(DelayMarginPoint),
    Stop(Box<StopRun>),
}

fn run_job(setup: &Setup, job: &Job) -> anyhow::Result<Done> {
    Ok(match *job {
        Job::Alpha => Done::Alpha(alpha_map(setup)?),
        Job::Steps => Done::Steps(steps(setup)?),
        Job::Rig => Done::Rig(rig(setup)?),
        Job::MuRamp(p, mode) => Done::MuRamp(
            mu_ramp(setup, p, mode).with_context(|| format!("mu ramp at {p} bar, {mode:?}"))?,
        ),
        Job::Bode {
            sweep,
            p_set_bar,
            amplitude,
            f,
        } => Done::Bode(
            sweep,
            bode_point(setup, p_set_bar, amplitude, f)
                .with_context(|| format!("Bode point {f} Hz at {p_set_bar} bar"))?,
        ),
        Job::Delay {
            p_set_bar,
            delay,
            margin,
        } => Done::Delay(delay_check(setup, p_set_bar, delay, margin)?),
        Job::Margin { p_set_bar, mu } => Done::Margin(
            delay_margin_at(setup, p_set_bar, mu)
                .with_context(|| format!("delay margin at {p_set_bar} bar, mu {mu}"))?,
        ),
        Job::Stop {
            speed_kmh,
            rail,
            mu,
            mode,
        } => Done::Stop(Box::new(stopping::stop(setup, speed_kmh, rail, mu, mode)?)),
    })
}

#[derive(Debug, Serialize)]
pub struct AlphaSummary {
    pub alpha0: f64,
    pub pct_dy_minus_12mm: f64,
    pub pct_dy_plus_20mm: f64,
    pub pct_dx_minus_10mm: f64,
    pub pct_dx_plus_10mm: f64,
    pub nonlinearity_dy_pct: f64,
    pub nonlinearity_dx_pct: f64,
}

#[derive(Debug, Serialize)]
pub struct MuRampSummary {
    pub p_set_bar: f64,
    pub closed_loop_max_dev_pct: f64,
    pub closed_loop_pressure_rise_bar: f64,
    pub open_loop_dev_pct: f64,
    pub open_loop_pressure_rise_bar: f64,
}

#[derive(Debug, Serialize)]
pub struct BodeSummary {
    pub p_set_bar: f64,
    pub amplitude_n: f64,
    pub peak_hz: f64,
    pub peak_db: f64,
    /// Whether the peak is a resonance (`experiments::is_resonance`).
    pub has_peak: bool,
    pub bandwidth_hz: f64,
    /// Peak of the full linearisation on the same grid [Hz].
    pub linear_peak_hz: f64,
    /// Largest |nonlinear gain / linear gain - 1| over the sweep [%].
    pub max_linear_mismatch_pct: f64,
}

#[derive(Debug, Serialize)]
pub struct RigSummary {
    pub fs_over_torque_cv_pct: f64,
    pub fn_over_torque_cv_pct: f64,
    pub fs_over_fn_pct: f64,
    pub mu_min: f64,
    pub mu_max: f64,
}

/// Everything `results.json` holds.
#[derive(Debug, Serialize)]
pub struct Results {
    pub alpha: AlphaSummary,
    pub steps: Vec<StepMetrics>,
    pub mu_ramp: Vec<MuRampSummary>,
    pub bode: Vec<BodeSummary>,
    pub bode_large_amplitude: Vec<BodeSummary>,
    pub linear: Vec<LinearRow>,
    /// The loop at 50 bar over the spool's moving mass.
    pub spool_mass: Vec<SpoolMassRow>,
    pub delay_checks: Vec<DelayCheck>,
    /// Stops to standstill, closed against open loop, over speed, rail and pad mu.
    pub stopping: Vec<StoppingRow>,
    /// The delay margin over the operating envelope (set pressure x pad mu).
    pub delay_margin_map: Vec<DelayMarginPoint>,
    pub test_rig: RigSummary,
    pub setup: Setup,
}

/// Computes every experiment. `tick` is called once per finished job; returns the job count
/// through `on_total` first so a progress bar can be sized.
pub fn compute(
    setup: &Setup,
    on_total: impl FnOnce(u64),
    tick: impl Fn() + Sync,
) -> anyhow::Result<(Results, Artifacts)> {
    let linear: Vec<LinearRow> = PRESSURES_BAR
        .iter()
        .map(|&p| linear_row(setup, p))
        .collect::<Result<_, _>>()?;
    let mut jobs = vec![Job::Alpha, Job::Steps, Job::Rig];
    for &p in &PRESSURES_BAR {
        jobs.push(Job::MuRamp(p, ControlMode::Hydromechanical));
        jobs.push(Job::MuRamp(p, ControlMode::OpenLoop));
    }
    let freqs = bode_frequencies();
    let mut sweeps = Vec::new();
    for &p in &PRESSURES_BAR {
        for amplitude in [
            SMALL_AMPLITUDE_N,
            LARGE_AMPLITUDE_SHARE * setup.demand_for_bar(p),
        ] {
            let sweep = sweeps.len();
            sweeps.push((p, amplitude));
            jobs.extend(freqs.iter().map(|&f| Job::Bode {
                sweep,
                p_set_bar: p,
                amplitude,
                f,
            }));
        }
    }
    for row in &linear {
        for r in DELAY_RATIOS {
            let margin = row.delay_margin_ms * 1e-3;
            jobs.push(Job::Delay {
                p_set_bar: row.p_set_bar,
                delay: r * margin,
                margin,
            });
        }
    }
    // The stops are the longest jobs (up to a minute of simulated time each): first, so
    // the pool does not end on one of them.
    let mut stops = Vec::new();
    for &speed_kmh in &STOP_SPEEDS_KMH {
        for &rail in &STOP_RAILS {
            for &mu in &STOP_MUS {
                for mode in [ControlMode::Hydromechanical, ControlMode::OpenLoop] {
                    stops.push(Job::Stop {
                        speed_kmh,
                        rail,
                        mu,
                        mode,
                    });
                }
            }
        }
    }
    jobs.splice(0..0, stops);
    for &p_set_bar in &MAP_PRESSURES_BAR {
        for &mu in &MAP_MUS {
            jobs.push(Job::Margin { p_set_bar, mu });
        }
    }
    on_total(jobs.len() as u64);
    let done: Vec<Done> = jobs
        .par_iter()
        .map(|j| {
            let r = run_job(setup, j);
            tick();
            r
        })
        .collect::<anyhow::Result<_>>()?;

    let mut alpha = None;
    let mut step_result = None;
    let mut rig_run = None;
    let mut ramps = Vec::new();
    let mut points: Vec<Vec<BodePoint>> = vec![Vec::new(); sweeps.len()];
    let mut delay_checks = Vec::new();
    let mut margin_map = Vec::new();
    let mut stop_runs = Vec::new();
    for d in done {
        match d {
            Done::Alpha(a) => alpha = Some(a),
            Done::Steps(s) => step_result = Some(s),
            Done::Rig(r) => rig_run = Some(r),
            Done::MuRamp(m) => ramps.push(m),
            Done::Bode(i, p) => points[i].push(p),
            Done::Delay(c) => delay_checks.push(c),
            Done::Margin(m) => margin_map.push(m),
            Done::Stop(r) => stop_runs.push(*r),
        }
    }
    let alpha = alpha.context("alpha map missing")?;
    let step_result = step_result.context("step responses missing")?;
    let rig_run = rig_run.context("test rig run missing")?;
    let sweeps: Vec<BodeSweep> = sweeps
        .iter()
        .zip(points)
        .map(|(&(p, a), pts)| bode_summary(p, a, pts))
        .collect();
    let bode_row = |s: &BodeSweep| {
        let f: Vec<f64> = s.points.iter().map(|p| p.frequency_hz).collect();
        let db: Vec<f64> = s.points.iter().map(|p| p.full_db).collect();
        let (linear_peak_hz, _, _) = peak_and_bandwidth(&f, &db);
        let max_linear_mismatch_pct = s
            .points
            .iter()
            .map(|p| (10f64.powf((p.nonlinear_db - p.full_db) / 20.0) - 1.0).abs() * 100.0)
            .fold(0.0, f64::max);
        BodeSummary {
            p_set_bar: s.p_set_bar,
            amplitude_n: s.amplitude_n,
            peak_hz: s.peak_hz,
            peak_db: s.peak_db,
            has_peak: s.has_peak,
            bandwidth_hz: s.bandwidth_hz,
            linear_peak_hz,
            max_linear_mismatch_pct,
        }
    };
    let small: Vec<&BodeSweep> = sweeps
        .iter()
        .filter(|s| s.amplitude_n == SMALL_AMPLITUDE_N)
        .collect();
    let large: Vec<&BodeSweep> = sweeps
        .iter()
        .filter(|s| s.amplitude_n != SMALL_AMPLITUDE_N)
        .collect();
    let ramp_of =
        |p: f64, mode: ControlMode| ramps.iter().find(|r| r.p_set_bar == p && r.mode == mode);
    let mu_ramp = PRESSURES_BAR
        .iter()
        .filter_map(|&p| {
            let (c, o) = (
                ramp_of(p, ControlMode::Hydromechanical)?,
                ramp_of(p, ControlMode::OpenLoop)?,
            );
            Some(MuRampSummary {
                p_set_bar: p,
                closed_loop_max_dev_pct: c.max_dev_pct,
                closed_loop_pressure_rise_bar: c.pressure_rise_bar,
                open_loop_dev_pct: o.end_dev_pct,
                open_loop_pressure_rise_bar: o.pressure_rise_bar,
            })
        })
        .collect();
    delay_checks.sort_by(|a, b| {
        (a.p_set_bar, a.delay_ratio)
            .partial_cmp(&(b.p_set_bar, b.delay_ratio))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    ramps.sort_by(|a, b| {
        (a.p_set_bar, a.mode == ControlMode::OpenLoop)
            .partial_cmp(&(b.p_set_bar, b.mode == ControlMode::OpenLoop))
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let results = Results {
        alpha: AlphaSummary {
            alpha0: alpha.alpha0,
            pct_dy_minus_12mm: alpha.pct_dy_minus_12mm,
            pct_dy_plus_20mm: alpha.pct_dy_plus_20mm,
            pct_dx_minus_10mm: alpha.pct_dx_minus_10mm,
            pct_dx_plus_10mm: alpha.pct_dx_plus_10mm,
            nonlinearity_dy_pct: alpha.nonlinearity_dy_pct,
            nonlinearity_dx_pct: alpha.nonlinearity_dx_pct,
        },
        steps: step_result.steps.clone(),
        mu_ramp,
        bode: small.iter().map(|s| bode_row(s)).collect(),
        bode_large_amplitude: large.iter().map(|s| bode_row(s)).collect(),
        linear,
        spool_mass: spool_mass_sensitivity(setup, 50.0)?,
        delay_checks,
        stopping: stopping::rows(&stop_runs),
        delay_margin_map: margin_map,
        test_rig: RigSummary {
            fs_over_torque_cv_pct: rig_run.fs_over_torque_cv_pct,
            fn_over_torque_cv_pct: rig_run.fn_over_torque_cv_pct,
            fs_over_fn_pct: rig_run.fs_over_fn_pct,
            mu_min: rig_run.mu_min,
            mu_max: rig_run.mu_max,
        },
        setup: setup.clone(),
    };
    Ok((
        results,
        Artifacts {
            alpha,
            steps: step_result,
            rig: rig_run,
            ramps,
            sweeps,
            stops: stop_runs,
        },
    ))
}

/// The time series and curves behind the results, for plots and CSV.
pub struct Artifacts {
    pub alpha: AlphaMap,
    pub steps: StepsResult,
    pub rig: RigRun,
    pub ramps: Vec<MuRampRun>,
    pub sweeps: Vec<BodeSweep>,
    pub stops: Vec<StopRun>,
}

/// Writes columns as CSV; `{}` prints the shortest representation that round-trips.
pub fn write_csv(path: &Path, header: &[&str], columns: &[&[f64]]) -> anyhow::Result<()> {
    let mut s = header.join(",");
    s.push('\n');
    let n = columns.iter().map(|c| c.len()).min().unwrap_or(0);
    for i in 0..n {
        for (j, c) in columns.iter().enumerate() {
            if j > 0 {
                s.push(',');
            }
            write!(s, "{}", c[i])?;
        }
        s.push('\n');
    }
    std::fs::write(path, s).with_context(|| format!("writing {}", path.display()))
}

pub fn write_trace(path: &Path, t: &Trace) -> anyhow::Result<()> {
    let cols: Vec<&[f64]> = t.columns().iter().map(|c| c.as_slice()).collect();
    write_csv(path, &Trace::COLUMNS, &cols)
}

/// `v` over the mean of its finite values, minus one, in percent (non-finite values stay).
fn relative_pct(v: &[f64]) -> Vec<f64> {
    let finite: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    let mean = finite.iter().sum::<f64>() / finite.len().max(1) as f64;
    v.iter().map(|x| (x / mean - 1.0) * 100.0).collect()
}

fn scaled(v: &[f64], k: f64) -> Vec<f64> {
    v.iter().map(|x| x * k).collect()
}

fn mode_name(m: ControlMode) -> &'static str {
    match m {
        ControlMode::Hydromechanical => "closed loop",
        ControlMode::OpenLoop => "open loop",
    }
}

/// Writes every output file into `out`.
pub fn write_outputs(out: &Path, results: &Results, a: &Artifacts) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let csv = out.join("csv");
    std::fs::create_dir_all(&csv)?;
    write_fig04(out, &csv, a)?;
    write_fig05b(out, &csv, results, a)?;
    write_fig09a(out, &csv, a)?;
    write_fig09b(out, &csv, a)?;
    write_fig10(out, &csv, a)?;
    write_stopping(out, &csv, results, a)?;
    write_delay_margin_map(out, &csv, results)?;
    let json = serde_json::to_string_pretty(results)?;
    std::fs::write(out.join("results.json"), json + "\n")?;
    std::fs::write(out.join("report.md"), report(results))?;
    Ok(())
}

/// Fig. 4: alpha over suspension travel and arm length (CSV per axis, one figure).
fn write_fig04(out: &Path, csv: &Path, a: &Artifacts) -> anyhow::Result<()> {
    let mm = |v: &[f64]| scaled(v, 1e3);
    let mut cols: Vec<Vec<f64>> = vec![mm(&a.alpha.dy)];
    cols.extend(a.alpha.alpha_vs_dy.iter().cloned());
    let refs: Vec<&[f64]> = cols.iter().map(|c| c.as_slice()).collect();
    write_csv(
        &csv.join("fig04_alpha_vs_dy.csv"),
        &[
            "dy_mm",
            "alpha_dx_minus10mm",
            "alpha_dx_0",
            "alpha_dx_plus10mm",
        ],
        &refs,
    )?;
    let mut cols: Vec<Vec<f64>> = vec![mm(&a.alpha.dx)];
    cols.extend(a.alpha.alpha_vs_dx.iter().cloned());
    let refs: Vec<&[f64]> = cols.iter().map(|c| c.as_slice()).collect();
    write_csv(
        &csv.join("fig04_alpha_vs_dx.csv"),
        &[
            "dx_mm",
            "alpha_dy_minus12mm",
            "alpha_dy_0",
            "alpha_dy_plus20mm",
        ],
        &refs,
    )?;
    draw(
        &out.join("fig04_alpha.png"),
        &Figure {
            title: "Fig. 4: force ratio alpha = F_S / F_R over suspension travel and arm length"
                .into(),
            x_label: "dy or dx [mm]".into(),
            log_x: false,
            legend: Legend::UpperRight,
            panels: vec![
                Panel {
                    y_label: "alpha over dy [1]".into(),
                    series: a
                        .alpha
                        .curve_dx
                        .iter()
                        .zip(&a.alpha.alpha_vs_dy)
                        .enumerate()
                        .map(|(i, (dx, c))| {
                            Series::new(
                                format!("dx = {} mm", dx * 1e3),
                                mm(&a.alpha.dy),
                                c.clone(),
                                PALETTE[i],
                            )
                        })
                        .collect(),
                },
                Panel {
                    y_label: "alpha over dx [1]".into(),
                    series: a
                        .alpha
                        .curve_dy
                        .iter()
                        .zip(&a.alpha.alpha_vs_dx)
                        .enumerate()
                        .map(|(i, (dy, c))| {
                            Series::new(
                                format!("dy = {} mm", dy * 1e3),
                                mm(&a.alpha.dx),
                                c.clone(),
                                PALETTE[i],
                            )
                        })
                        .collect(),
                },
            ],
        },
    )
}

/// Fig. 5b: the conventional brake on the test rig: force-to-torque ratios while braking.
fn write_fig05b(out: &Path, csv: &Path, results: &Results, a: &Artifacts) -> anyhow::Result<()> {
    write_trace(&csv.join("fig05b_test_rig.csv"), &a.rig.trace)?;
    let t = &a.rig.trace;
    let m_max = t
        .brake_torque
        .iter()
        .fold(0.0f64, |acc, m| acc.max(m.abs()));
    let ratio = |num: &Vec<f64>| {
        // Only while braking, as in the metric: torque above 20 % of its maximum, disc turning.
        num.iter()
            .zip(&t.brake_torque)
            .zip(&t.angular_velocity)
            .map(|((n, m), w)| {
                if m.abs() > 0.2 * m_max && *w > 2.0 {
                    n / m
                } else {
                    f64::NAN
                }
            })
            .collect::<Vec<f64>>()
    };
    draw(
        &out.join("fig05b_test_rig.png"),
        &Figure {
            title: "Fig. 5b: test rig, conventional brake: F_S / M_Br stays, F_N / M_Br follows mu"
                .into(),
            x_label: "time [s]".into(),
            log_x: false,
            legend: Legend::UpperRight,
            panels: vec![
                // Both ratios against their own mean while braking, on one axis: the point
                // is how little the one varies next to the other (0.64 % against 7.6 % as
                // coefficients of variation).
                Panel {
                    y_label: "ratio / its mean while braking - 1 [%]".into(),
                    series: vec![
                        Series::new(
                            "F_S / M_Br",
                            t.time.clone(),
                            relative_pct(&ratio(&t.supporting_force)),
                            PALETTE[0],
                        ),
                        Series::new(
                            "F_N / M_Br",
                            t.time.clone(),
                            relative_pct(&ratio(&t.normal_force)),
                            PALETTE[1],
                        ),
                    ],
                },
                Panel {
                    y_label: "speed [m/s], mu x 100 [1]".into(),
                    series: vec![
                        Series::new(
                            "vehicle speed",
                            t.time.clone(),
                            scaled(&t.angular_velocity, results.setup.plant.disc.wheel_radius),
                            PALETTE[2],
                        ),
                        Series::new(
                            "mu x 100",
                            t.time.clone(),
                            scaled(&t.friction_coefficient, 100.0),
                            PALETTE[3],
                        ),
                    ],
                },
            ],
        },
    )
}

/// Fig. 9a: step responses.
fn write_fig09a(out: &Path, csv: &Path, a: &Artifacts) -> anyhow::Result<()> {
    write_trace(&csv.join("fig09a_steps.csv"), &a.steps.trace)?;
    let t = &a.steps.trace;
    let every = |v: &Vec<f64>| v.iter().step_by(4).copied().collect::<Vec<f64>>();
    draw(
        &out.join("fig09a_steps.png"),
        &Figure {
            title: "Fig. 9a: step responses between released, 10, 50 and 100 bar set pressure"
                .into(),
            x_label: "time [s]".into(),
            log_x: false,
            legend: Legend::UpperRight,
            panels: vec![
                Panel {
                    y_label: "force [kN]".into(),
                    series: vec![
                        Series::new(
                            "F_S,set",
                            every(&t.time),
                            scaled(&every(&t.demand), 1e-3),
                            PALETTE[5],
                        )
                        .dashed(),
                        Series::new(
                            "F_S",
                            every(&t.time),
                            scaled(&every(&t.supporting_force), 1e-3),
                            PALETTE[0],
                        ),
                        Series::new(
                            "F_R / 10",
                            every(&t.time),
                            scaled(&every(&t.friction_force), 1e-4),
                            PALETTE[2],
                        ),
                    ],
                },
                Panel {
                    y_label: "brake pressure p [bar]".into(),
                    series: vec![Series::new(
                        "p",
                        every(&t.time),
                        scaled(&every(&t.pressure), 1e-5),
                        PALETTE[1],
                    )],
                },
                Panel {
                    y_label: "spool position y [um]".into(),
                    series: vec![Series::new(
                        "y",
                        every(&t.time),
                        scaled(&every(&t.spool_position), 1e6),
                        PALETTE[3],
                    )],
                },
            ],
        },
    )
}

/// Fig. 9b: the mu ramp, closed and open loop.
fn write_fig09b(out: &Path, csv: &Path, a: &Artifacts) -> anyhow::Result<()> {
    for r in &a.ramps {
        let name = format!(
            "fig09b_mu_ramp_{}bar_{}.csv",
            r.p_set_bar,
            if r.mode == ControlMode::OpenLoop {
                "open_loop"
            } else {
                "closed_loop"
            }
        );
        write_trace(&csv.join(name), &r.trace)?;
    }
    let mut force = Vec::new();
    let mut pressure = Vec::new();
    for (i, r) in a.ramps.iter().enumerate() {
        let label = format!("{} bar, {}", r.p_set_bar, mode_name(r.mode));
        let mut s = Series::new(
            label.clone(),
            r.trace.time.clone(),
            scaled(&r.trace.supporting_force, 1e-3),
            PALETTE[i / 2],
        );
        let mut p = Series::new(
            label,
            r.trace.time.clone(),
            scaled(&r.trace.pressure, 1e-5),
            PALETTE[i / 2],
        );
        if r.mode == ControlMode::OpenLoop {
            s = s.dashed();
            p = p.dashed();
        }
        force.push(s);
        pressure.push(p);
    }
    let mu = a.ramps.first().map(|r| {
        Series::new(
            "mu",
            r.trace.time.clone(),
            r.trace.friction_coefficient.clone(),
            PALETTE[5],
        )
    });
    draw(
        &out.join("fig09b_mu_ramp.png"),
        &Figure {
            title: "Fig. 9b: mu falls 0.38 -> 0.28; closed loop holds F_S, open loop loses it"
                .into(),
            x_label: "time [s]".into(),
            log_x: false,
            legend: Legend::UpperRight,
            panels: vec![
                Panel {
                    y_label: "supporting force F_S [kN]".into(),
                    series: force,
                },
                Panel {
                    y_label: "brake pressure p [bar]".into(),
                    series: pressure,
                },
                Panel {
                    y_label: "friction coefficient mu [1]".into(),
                    series: mu.into_iter().collect(),
                },
            ],
        },
    )
}

/// Fig. 10: one CSV per sweep, then the small-amplitude and the amplitude figures.
fn write_fig10(out: &Path, csv: &Path, a: &Artifacts) -> anyhow::Result<()> {
    for s in &a.sweeps {
        let f: Vec<f64> = s.points.iter().map(|p| p.frequency_hz).collect();
        let col = |g: fn(&BodePoint) -> f64| s.points.iter().map(g).collect::<Vec<f64>>();
        write_csv(
            &csv.join(format!(
                "fig10_bode_{}bar_{:.1}N.csv",
                s.p_set_bar, s.amplitude_n
            )),
            &[
                "frequency_hz",
                "nonlinear_db",
                "nonlinear_deg",
                "reduced_db",
                "reduced_deg",
                "full_db",
                "full_deg",
            ],
            &[
                &f,
                &col(|p| p.nonlinear_db),
                &col(|p| p.nonlinear_deg),
                &col(|p| p.reduced_db),
                &col(|p| p.reduced_deg),
                &col(|p| p.full_db),
                &col(|p| p.full_deg),
            ],
        )?;
    }
    draw(&out.join("fig10_bode.png"), &bode_figure(a, "Fig. 10: Bode of F_S / F_S,set at 10, 50, 100 bar: stepped sine (0.5 N) vs linear model", true))?;
    draw(&out.join("fig10_bode_amplitude.png"), &bode_figure(a, "Fig. 10 (amplitude): 0.5 N vs 25 % of the mean demand: larger sines give lower, flatter peaks", false))?;
    Ok(())
}

/// A Bode figure of the sweeps: with `small_only`, the 0.5 N sweeps beside the linear
/// model; else every amplitude, the large ones dashed.
fn bode_figure(a: &Artifacts, title: &str, small_only: bool) -> Figure {
    let mut mag = Vec::new();
    let mut phase = Vec::new();
    let pressures: Vec<f64> = PRESSURES_BAR.to_vec();
    for s in a
        .sweeps
        .iter()
        .filter(|s| (s.amplitude_n == SMALL_AMPLITUDE_N) || !small_only)
    {
        let i = pressures
            .iter()
            .position(|p| *p == s.p_set_bar)
            .unwrap_or(0);
        let f: Vec<f64> = s.points.iter().map(|p| p.frequency_hz).collect();
        let small = s.amplitude_n == SMALL_AMPLITUDE_N;
        let label = format!("{} bar, nonlinear, {:.1} N", s.p_set_bar, s.amplitude_n);
        let m = Series::new(
            label.clone(),
            f.clone(),
            s.points.iter().map(|p| p.nonlinear_db).collect(),
            PALETTE[i],
        );
        let ph = Series::new(
            label,
            f.clone(),
            s.points.iter().map(|p| p.nonlinear_deg).collect(),
            PALETTE[i],
        );
        if small_only {
            mag.push(m);
            phase.push(ph);
            mag.push(
                Series::new(
                    format!("{} bar, linear (eq. 7)", s.p_set_bar),
                    f.clone(),
                    s.points.iter().map(|p| p.reduced_db).collect(),
                    PALETTE[i],
                )
                .dashed(),
            );
            phase.push(
                Series::new(
                    format!("{} bar, linear (eq. 7)", s.p_set_bar),
                    f,
                    s.points.iter().map(|p| p.reduced_deg).collect(),
                    PALETTE[i],
                )
                .dashed(),
            );
        } else {
            mag.push(if small { m } else { m.dashed() });
            phase.push(if small { ph } else { ph.dashed() });
        }
    }
    Figure {
        title: title.into(),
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
    }
}

fn rail_name(rail: RailCondition) -> &'static str {
    match rail {
        RailCondition::Dry => "dry",
        RailCondition::Wet => "wet",
        RailCondition::Leaves => "leaves",
    }
}

/// Speed, mu and mode of the stops drawn over time: the ends of the mu range from the
/// highest speed on dry rail.
fn traced_stop(r: &StopRun) -> bool {
    r.speed_kmh == STOP_SPEEDS_KMH[0]
        && r.rail == RailCondition::Dry
        && (r.mu == STOP_MUS[0] || r.mu == STOP_MUS[STOP_MUS.len() - 1])
}

/// Stopping distances over mu (CSV per rail, one figure) and the extreme stops over time.
fn write_stopping(out: &Path, csv: &Path, results: &Results, a: &Artifacts) -> anyhow::Result<()> {
    for &rail in &STOP_RAILS {
        let rows: Vec<&StoppingRow> = results.stopping.iter().filter(|r| r.rail == rail).collect();
        let col = |g: fn(&StoppingRow) -> f64| rows.iter().map(|r| g(r)).collect::<Vec<f64>>();
        write_csv(
            &csv.join(format!("stopping_{}.csv", rail_name(rail))),
            &[
                "speed_kmh",
                "mu",
                "closed_loop_distance_m",
                "open_loop_distance_m",
                "closed_loop_time_s",
                "open_loop_time_s",
            ],
            &[
                &col(|r| r.speed_kmh),
                &col(|r| r.mu),
                &col(|r| r.closed_loop_distance_m),
                &col(|r| r.open_loop_distance_m),
                &col(|r| r.closed_loop_time_s),
                &col(|r| r.open_loop_time_s),
            ],
        )?;
    }
    // Relative to the stop at the nominal mu, so the two speeds and the rails share a
    // scale. Wet rail is left out of the figure: at this demand it stops as dry rail does
    // (the report's table).
    let drawn_rails = [RailCondition::Dry, RailCondition::Leaves];
    let panels = STOP_SPEEDS_KMH
        .iter()
        .map(|&v| {
            let mut series = Vec::new();
            for (i, &rail) in drawn_rails.iter().enumerate() {
                let rows: Vec<&StoppingRow> = results
                    .stopping
                    .iter()
                    .filter(|r| r.speed_kmh == v && r.rail == rail)
                    .collect();
                let nominal = rows.iter().find(|r| r.mu == results.setup.mu0);
                let rel = |d: fn(&StoppingRow) -> f64| -> Vec<f64> {
                    rows.iter()
                        .map(|r| nominal.map_or(f64::NAN, |n| (d(r) / d(n) - 1.0) * 100.0))
                        .collect()
                };
                let mu: Vec<f64> = rows.iter().map(|r| r.mu).collect();
                series.push(Series::new(
                    format!("{} rail, closed loop", rail_name(rail)),
                    mu.clone(),
                    rel(|r| r.closed_loop_distance_m),
                    PALETTE[i],
                ));
                series.push(
                    Series::new(
                        format!("{} rail, open loop", rail_name(rail)),
                        mu,
                        rel(|r| r.open_loop_distance_m),
                        PALETTE[i],
                    )
                    .dashed(),
                );
            }
            Panel {
                y_label: format!("from {v} km/h: change [%]"),
                series,
            }
        })
        .collect();
    draw(
        &out.join("stopping_distance.png"),
        &Figure {
            title: format!(
                "Stopping distance against the one at mu {}: closed loop flat, open loop as 1/mu",
                results.setup.mu0
            ),
            x_label: "pads' friction coefficient mu (cold, high speed) [1]".into(),
            log_x: false,
            legend: Legend::UpperRight,
            panels,
        },
    )?;
    let traced: Vec<&StopRun> = a.stops.iter().filter(|r| traced_stop(r)).collect();
    for r in &traced {
        let t = &r.result.trace;
        write_csv(
            &csv.join(format!(
                "stop_{}kmh_{}_mu{}_{}.csv",
                r.speed_kmh,
                rail_name(r.rail),
                r.mu,
                mode_name(r.mode).replace(' ', "_")
            )),
            &[
                "time_s",
                "speed_m_s",
                "wheel_speed_m_s",
                "distance_m",
                "demand_n",
                "supporting_force_n",
                "pressure_pa",
                "pad_friction",
                "adhesion_used",
                "slip",
                "disc_temperature_k",
            ],
            &[
                &t.time,
                &t.speed,
                &t.wheel_speed,
                &t.distance,
                &t.demand,
                &t.supporting_force,
                &t.pressure,
                &t.pad_friction,
                &t.adhesion_used,
                &t.slip,
                &t.disc_temperature,
            ],
        )?;
    }
    // Every 10th trace sample (0.1 s) is plenty for a minute-long stop.
    let every = |v: &Vec<f64>, k: f64| v.iter().step_by(10).map(|x| x * k).collect::<Vec<f64>>();
    let series = |g: fn(&StopRun) -> &Vec<f64>, k: f64| {
        traced
            .iter()
            .map(|r| {
                let colour = if r.mu == STOP_MUS[0] {
                    PALETTE[1]
                } else {
                    PALETTE[0]
                };
                let s = Series::new(
                    format!("mu {}, {}", r.mu, mode_name(r.mode)),
                    every(&r.result.trace.time, 1.0),
                    every(g(r), k),
                    colour,
                );
                if r.mode == ControlMode::OpenLoop {
                    s.dashed()
                } else {
                    s
                }
            })
            .collect::<Vec<Series>>()
    };
    draw(
        &out.join("stopping_160kmh.png"),
        &Figure {
            title: format!(
                "Stops from {} km/h, dry rail, mu {} and {}: the closed loops overlap, the open loops hold p",
                STOP_SPEEDS_KMH[0],
                STOP_MUS[0],
                STOP_MUS[STOP_MUS.len() - 1]
            ),
            x_label: "time [s]".into(),
            log_x: false,
            legend: Legend::UpperRight,
            panels: vec![
                Panel {
                    y_label: "vehicle speed [km/h]".into(),
                    series: series(|r| &r.result.trace.speed, 3.6),
                },
                Panel {
                    y_label: "supporting force F_S [kN]".into(),
                    series: series(|r| &r.result.trace.supporting_force, 1e-3),
                },
                Panel {
                    y_label: "brake pressure p [bar]".into(),
                    series: series(|r| &r.result.trace.pressure, 1e-5),
                },
            ],
        },
    )
}

/// The delay margin over set pressure, one curve per pad mu (CSV and figure).
fn write_delay_margin_map(out: &Path, csv: &Path, results: &Results) -> anyhow::Result<()> {
    let m = &results.delay_margin_map;
    write_csv(
        &csv.join("delay_margin_map.csv"),
        &["p_set_bar", "mu", "delay_margin_ms"],
        &[
            &m.iter().map(|p| p.p_set_bar).collect::<Vec<f64>>(),
            &m.iter().map(|p| p.mu).collect::<Vec<f64>>(),
            &m.iter().map(|p| p.delay_margin_ms).collect::<Vec<f64>>(),
        ],
    )?;
    let series = MAP_MUS
        .iter()
        .enumerate()
        .map(|(i, &mu)| {
            let pts: Vec<&DelayMarginPoint> = m.iter().filter(|p| p.mu == mu).collect();
            Series::new(
                format!("mu {mu}"),
                pts.iter().map(|p| p.p_set_bar).collect(),
                pts.iter().map(|p| p.delay_margin_ms).collect(),
                PALETTE[i % PALETTE.len()],
            )
        })
        .collect();
    draw(
        &out.join("delay_margin_map.png"),
        &Figure {
            title:
                "Delay margin of the F_S feedback over set pressure and pad mu (full linearisation)"
                    .into(),
            x_label: "set pressure p_set [bar]".into(),
            log_x: false,
            legend: Legend::UpperLeft,
            panels: vec![Panel {
                y_label: "delay margin [ms]".into(),
                series,
            }],
        },
    )
}

fn f2(v: f64) -> String {
    format!("{v:.2}")
}

/// The Markdown report: what was run, the metric tables, the figures.
pub fn report(r: &Results) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# Reproduction of the paper's results\n");
    let _ = writeln!(s, "Nonlinear model (plant + hydromechanical valve, RK4 at {} us), parameters of docs/model.md (Parameters), mu0 = {}. Every number below is computed by `brake_analysis paper`; CSV files in `csv/` hold every time series.\n", r.setup.plant.integration.rk4_step() * 1e6, r.setup.mu0);
    let a = &r.alpha;
    let _ = writeln!(
        s,
        "## Fig. 4: force ratio alpha\n\n![alpha](fig04_alpha.png)\n"
    );
    let _ = writeln!(s, "alpha0 = {:.4}. Change of alpha: dy = -12 mm: {:.2} %, dy = +20 mm: {:.2} %, dx = -10 mm: {:.2} %, dx = +10 mm: {:.2} %. Largest deviation from a straight line: {:.2} % of alpha0 over dy, {:.2} % over dx (the paper: linear, 5-7.5 %).\n", a.alpha0, a.pct_dy_minus_12mm, a.pct_dy_plus_20mm, a.pct_dx_minus_10mm, a.pct_dx_plus_10mm, a.nonlinearity_dy_pct, a.nonlinearity_dx_pct);
    let g = &r.test_rig;
    let _ = writeln!(s, "## Fig. 5b: test rig\n\n![rig](fig05b_test_rig.png)\n");
    let _ = writeln!(s, "Conventional brake on a driven disc with flywheel, mu from speed and disc temperature ({:.3}..{:.3} while braking). Coefficient of variation while braking: F_S / M_Br {:.2} %, F_N / M_Br {:.2} %. F_S is {:.2} % of F_N (the paper: about 10 %).\n", g.mu_min, g.mu_max, g.fs_over_torque_cv_pct, g.fn_over_torque_cv_pct, g.fs_over_fn_pct);
    let _ = writeln!(
        s,
        "## Fig. 9a: step responses\n\n![steps](fig09a_steps.png)\n"
    );
    let _ = writeln!(s, "| from [bar] | to [bar] | rise 10-90 % [ms] | overshoot [%] | settling 2 % [ms] | steady-state error [%] |\n|---|---|---|---|---|---|");
    for m in &r.steps {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            f2(m.from_bar),
            f2(m.to_bar),
            f2(m.rise_ms),
            f2(m.overshoot_pct),
            f2(m.settling_ms),
            f2(m.ss_error_pct)
        );
    }
    let _ = writeln!(s, "\nSteady-state error is relative to the demand; for a step to released, relative to the step.\n");
    let _ = writeln!(
        s,
        "## Fig. 9b: mu ramp 0.38 -> 0.28 over 5 s\n\n![mu ramp](fig09b_mu_ramp.png)\n"
    );
    let _ = writeln!(s, "| p_set [bar] | closed loop: max F_S deviation [%] | closed loop: pressure rise [bar] | open loop: F_S change [%] | open loop: pressure rise [bar] |\n|---|---|---|---|---|");
    for m in &r.mu_ramp {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            m.p_set_bar,
            f2(m.closed_loop_max_dev_pct),
            f2(m.closed_loop_pressure_rise_bar),
            f2(m.open_loop_dev_pct),
            f2(m.open_loop_pressure_rise_bar)
        );
    }
    let _ = writeln!(s, "\n## Fig. 10: Bode of F_S / F_S,set\n\n![bode](fig10_bode.png)\n\n![bode amplitude](fig10_bode_amplitude.png)\n");
    let _ = writeln!(s, "| p_set [bar] | sine amplitude [N] | resonance peak [Hz] | peak [dB] | -3 dB bandwidth [Hz] | linear peak [Hz] | max nonlinear/linear gain mismatch [%] |\n|---|---|---|---|---|---|---|");
    for b in r.bode.iter().chain(&r.bode_large_amplitude) {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} |",
            b.p_set_bar,
            f2(b.amplitude_n),
            if b.has_peak {
                f2(b.peak_hz)
            } else {
                format!("none (max {} Hz)", f2(b.peak_hz))
            },
            f2(b.peak_db),
            f2(b.bandwidth_hz),
            f2(b.linear_peak_hz),
            f2(b.max_linear_mismatch_pct)
        );
    }
    let _ = writeln!(s, "\n## Linear analysis and delay margin\n");
    let _ = writeln!(s, "Reduced model G(s) = K_Q k_b / (a3 s^3 + a2 s^2 + a1 s + a0) (eqs. 7-11 with sums, docs/model.md, Linear model); margins from the full Jacobian linearisation.\n");
    let _ = writeln!(s, "| p_set [bar] | p [bar] | y [um] | a3 | a2 | a1 | a0 | Routh-Hurwitz (a2 a1 / a3 a0) | dominant poles, damped / natural [Hz] | crossover [Hz] | phase margin [deg] | gain margin [dB] | delay margin [ms] | delay margin at mu {} / {} [ms] | delay margin, reduced [ms] |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|", MU_RANGE[0], MU_RANGE[1]);
    for l in &r.linear {
        let _ = writeln!(s, "| {} | {} | {} | {:.4e} | {:.4e} | {:.4e} | {:.4e} | {} ({}) | {} / {} | {} | {} | {} | {:.3} | {:.3} / {:.3} | {:.3} |", l.p_set_bar, f2(l.operating_pressure_bar), f2(l.operating_spool_um), l.a3, l.a2, l.a1, l.a0, if l.stable { "stable" } else { "unstable" }, f2(l.routh_ratio), f2(l.dominant_pole_damped_hz), f2(l.dominant_pole_natural_hz), f2(l.crossover_hz), f2(l.phase_margin_deg), f2(l.gain_margin_db), l.delay_margin_ms, l.delay_margin_ms_low_mu, l.delay_margin_ms_high_mu, l.reduced_delay_margin_ms);
    }
    let _ = writeln!(s, "\nThe loop at 50 bar over the spool's moving mass (a spool that carries part of the caliper, as in the paper's fig. 12 design):\n");
    let _ = writeln!(s, "| moving mass [kg] | Routh-Hurwitz ratio a2 a1 / a3 a0 | full linearisation | delay margin [ms] |\n|---|---|---|---|");
    for m in &r.spool_mass {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.3} |",
            m.moving_mass_kg,
            f2(m.routh_ratio),
            if m.full_stable { "stable" } else { "unstable" },
            m.delay_margin_ms
        );
    }
    let _ = writeln!(s, "\nThe delay margin over the operating envelope (rows: set pressure; columns: pads' mu; [ms]):\n\n![delay margin map](delay_margin_map.png)\n");
    let _ = write!(s, "| p_set [bar] |");
    for mu in MAP_MUS {
        let _ = write!(s, " mu {mu} |");
    }
    let _ = write!(s, "\n|---|");
    for _ in MAP_MUS {
        let _ = write!(s, "---|");
    }
    let _ = writeln!(s);
    for p in MAP_PRESSURES_BAR {
        let _ = write!(s, "| {p} |");
        for mu in MAP_MUS {
            match r
                .delay_margin_map
                .iter()
                .find(|m| m.p_set_bar == p && m.mu == mu)
            {
                Some(m) => {
                    let _ = write!(s, " {:.3} |", m.delay_margin_ms);
                }
                None => {
                    let _ = write!(s, " - |");
                }
            }
        }
        let _ = writeln!(s);
    }
    if let Some(min) = r
        .delay_margin_map
        .iter()
        .min_by(|a, b| a.delay_margin_ms.total_cmp(&b.delay_margin_ms))
    {
        let _ = writeln!(s, "\nThe smallest margin of the envelope is {:.3} ms, at {} bar and mu {}: a feedback path over a network must stay below it wherever the brake operates, not only at the nominal mu.", min.delay_margin_ms, min.p_set_bar, min.mu);
    }
    let _ = writeln!(s, "\nDelay margin checked on the nonlinear loop (transport delay in the F_S feedback, 1 N demand step, peak-to-peak F_S over the last 0.1 s of 0.6 s):\n");
    let _ = writeln!(s, "| p_set [bar] | delay [ms] | delay / margin | late peak-to-peak F_S [N] | nonlinear loop |\n|---|---|---|---|---|");
    for d in &r.delay_checks {
        let _ = writeln!(
            s,
            "| {} | {:.3} | {} | {:.3} | {} |",
            d.p_set_bar,
            d.delay_ms,
            f2(d.delay_ratio),
            d.late_peak_to_peak_n,
            if d.stable_in_simulation {
                "settles"
            } else {
                "oscillates"
            }
        );
    }
    stopping_report(&mut s, r);
    s
}

/// The report's stopping section.
fn stopping_report(s: &mut String, r: &Results) {
    let v = &r.setup.vehicle;
    let _ = writeln!(s, "\n## Stopping distance\n\n![stopping distance](stopping_distance.png)\n\n![stops over time](stopping_160kmh.png)\n");
    let _ = writeln!(s, "One brake unit on its wheel: {} kg of vehicle mass, a {} kg m^2 wheel, Davis running resistance, Curtius-Kniffler adhesion (wet rail x{}), wheel-slide protection on, pads whose mu rises at low speed and fades with disc temperature (docs/model.md, Vehicle). F_S,set = {:.1} N (set pressure 50 bar) from t = 0, the hydromechanical loop against the pressure-controlled brake (open loop) at the same set pressure, which gives F_S,set at mu {}; level track. After standstill the closed loop drives to full pressure (docs/model.md, Standstill); the distances do not depend on it.\n", v.mass, v.wheel_inertia, v.adhesion.wet_factor, r.setup.demand_for_bar(50.0), r.setup.mu0);
    let _ = writeln!(s, "| from [km/h] | rail | pad mu | closed loop: distance [m] | open loop: distance [m] | closed loop: time [s] | open loop: time [s] |\n|---|---|---|---|---|---|---|");
    for row in &r.stopping {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.1} | {:.1} | {} | {} |",
            row.speed_kmh,
            rail_name(row.rail),
            row.mu,
            row.closed_loop_distance_m,
            row.open_loop_distance_m,
            f2(row.closed_loop_time_s),
            f2(row.open_loop_time_s)
        );
    }
    let _ = writeln!(s, "\nLargest change of the stopping distance over pad mu {}..{}, against the distance at mu {}:\n", STOP_MUS[0], STOP_MUS[STOP_MUS.len() - 1], r.setup.mu0);
    let _ = writeln!(
        s,
        "| from [km/h] | rail | closed loop [%] | open loop [%] |\n|---|---|---|---|"
    );
    for &speed in &STOP_SPEEDS_KMH {
        for &rail in &STOP_RAILS {
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} |",
                speed,
                rail_name(rail),
                f2(stopping::spread_pct(
                    &r.stopping,
                    speed,
                    rail,
                    true,
                    r.setup.mu0
                )),
                f2(stopping::spread_pct(
                    &r.stopping,
                    speed,
                    rail,
                    false,
                    r.setup.mu0
                ))
            );
        }
    }
    let wet_dry = r
        .stopping
        .iter()
        .filter(|w| w.rail == RailCondition::Wet)
        .filter_map(|w| {
            let d = r.stopping.iter().find(|d| {
                d.rail == RailCondition::Dry && d.speed_kmh == w.speed_kmh && d.mu == w.mu
            })?;
            Some(
                (w.closed_loop_distance_m - d.closed_loop_distance_m)
                    .abs()
                    .max((w.open_loop_distance_m - d.open_loop_distance_m).abs()),
            )
        })
        .fold(0.0, f64::max);
    let _ = writeln!(s, "\nWet rail stops within {wet_dry:.1} m of dry rail: at this demand the brake asks the rail for less adhesion than wet rail gives, so the wheel rolls. A leaf film gives less: the wheel slides, the wheel-slide protection vents the demand, and the rail, not the brake, sets the distance of both brakes alike.");
}
