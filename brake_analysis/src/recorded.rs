//! Analysis of a recorded run (a bag of one brake unit, or any aligned time series) with the
//! same metric code as the offline reproduction, so a recorded run and the model can be
//! compared side by side:
//!
//! - [`RecordedRun`]: the aligned signals of one brake unit, from a bag
//!   ([`RecordedRun::from_bag`]) or from an in-process [`Trace`] ([`RecordedRun::from_trace`]);
//! - [`analyze`]: finds demand steps, steady periods and sine segments in the demand by
//!   itself and measures them with [`step_metrics`](crate::metrics::step_metrics),
//!   [`Demodulator`](crate::metrics::Demodulator) and
//!   [`peak_and_bandwidth`](crate::experiments::peak_and_bandwidth);
//! - [`compare_with_model`]: runs the scenario the recording used on the in-process model
//!   and analyses both the same way;
//! - [`write_report`]: PNG figures, `analysis.json` and `report.md`;
//! - [`analyse_bag`]: all of it for one unit of a bag (the `brake_analysis bag` command).
//!
//! Everything here is pure and deterministic: no clock reads, time comes from the samples.

mod bag;
mod detect;
mod report;

pub use detect::{
    analyze, analyze_with, AnalysisOptions, DetectedStep, ErrorWindow, RecordedAnalysis,
    SweepEstimate, SweepPoint, TimeSpan,
};
pub use report::{write_report, BagReport};

use crate::experiments::Setup;
use brake_controller::closed_loop::run_scenario;
use brake_controller::{SimError, Trace};
use brake_plant_sim::scenario::Scenario;
use serde::{Deserialize, Serialize};

/// Where [`RecordedRun::demand`] came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DemandSource {
    /// The demand column of an in-process model run.
    Model,
    /// `force_demand.force` (F_S,set as commanded), held from sample to sample.
    ForceDemand,
    /// `valve_command.set_force`, held: the force the pilot puts on the spool, which for
    /// a positive demand includes the release-bias compensation
    /// ([`RecordedRun::demand_from_set_force`] takes it out).
    ValveCommandSetForce,
}

/// Aligned time series of one brake unit, one entry per `brake_state` sample, SI units.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RecordedRun {
    /// What the run is (bag path, scenario name).
    pub label: String,
    /// Namespace of the brake unit (`/brake`, `/car1/bogie1/disc1`); empty for a model run.
    pub namespace: String,
    /// Header stamp of the first `brake_state` sample [ns]; `t` is relative to it.
    pub start_stamp_ns: i64,
    /// Where `demand` came from.
    pub demand_source: DemandSource,
    /// Time since the first sample [s] (`brake_state` header stamp - `start_stamp_ns`).
    pub t: Vec<f64>,
    /// Supporting-force demand F_S,set [N], sample-and-hold of the newest demand message
    /// stamped at or before the sample (before the first one: the first one's value).
    pub demand: Vec<f64>,
    /// Supporting force F_S [N].
    pub supporting_force: Vec<f64>,
    /// Brake cylinder pressure p [Pa].
    pub pressure: Vec<f64>,
    /// Friction coefficient mu [1].
    pub friction_coefficient: Vec<f64>,
    /// Brake torque M_Br [N m].
    pub brake_torque: Vec<f64>,
    /// Valve spool position y [m].
    pub spool_position: Vec<f64>,
}

/// Why a recorded run could not be read or analysed.
#[derive(Debug, thiserror::Error)]
pub enum RecordedError {
    #[error(transparent)]
    Bag(#[from] brake_bag::BagError),
    #[error("{path}: message {index} on `{topic}` does not decode as {type_name}: {message}")]
    Decode {
        path: String,
        topic: String,
        type_name: String,
        index: u64,
        message: String,
    },
    #[error("{path}: no `brake_state` topic (brake_msgs/msg/BrakeState, published by brake_plant_sim), which bag analysis needs; topics in the bag: {topics}")]
    NoBrakeState { path: String, topics: String },
    #[error("{path}: no brake unit in namespace `{requested}`; namespaces with `brake_state`: {available}")]
    UnknownNamespace {
        path: String,
        requested: String,
        available: String,
    },
    #[error("{path}: `{topic}` has {count} message(s); analysis needs at least 2")]
    TooFewSamples {
        path: String,
        topic: String,
        count: usize,
    },
    #[error("{path}: no demand for unit `{namespace}`: neither `{namespace}/force_demand` nor `{namespace}/valve_command` has messages")]
    NoDemand { path: String, namespace: String },
    #[error("invalid recorded run `{label}`: {message}")]
    Invalid { label: String, message: String },
    #[error("running the model: {0}")]
    Model(#[from] SimError),
}

impl RecordedRun {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Converts an in-process run (brake_controller's [`Trace`]).
    pub fn from_trace(label: impl Into<String>, trace: &Trace) -> Self {
        let t0 = trace.time.first().copied().unwrap_or(0.0);
        Self {
            label: label.into(),
            namespace: String::new(),
            start_stamp_ns: (t0 * 1e9).round() as i64,
            demand_source: DemandSource::Model,
            t: trace.time.iter().map(|t| t - t0).collect(),
            demand: trace.demand.clone(),
            supporting_force: trace.supporting_force.clone(),
            pressure: trace.pressure.clone(),
            friction_coefficient: trace.friction_coefficient.clone(),
            brake_torque: trace.brake_torque.clone(),
            spool_position: trace.spool_position.clone(),
        }
    }

    /// Reads one brake unit from a bag directory (with `metadata.yaml` and `*.mcap`) or a
    /// bare `.mcap` file. `namespace` picks the unit (`/brake`, `car1/bogie1/disc1`); without
    /// it the bag must hold exactly one unit, or the first in sorted order is taken.
    pub fn from_bag(
        path: &std::path::Path,
        namespace: Option<&str>,
    ) -> Result<Self, RecordedError> {
        bag::read(path, namespace)
    }

    /// Columns with their names, in a fixed order.
    fn columns(&self) -> [(&'static str, &Vec<f64>); 7] {
        [
            ("t", &self.t),
            ("demand", &self.demand),
            ("supporting_force", &self.supporting_force),
            ("pressure", &self.pressure),
            ("friction_coefficient", &self.friction_coefficient),
            ("brake_torque", &self.brake_torque),
            ("spool_position", &self.spool_position),
        ]
    }

    /// Checks equal column lengths, at least two samples, finite values and strictly
    /// increasing time.
    pub fn validate(&self) -> Result<(), RecordedError> {
        let bad = |message: String| RecordedError::Invalid {
            label: self.label.clone(),
            message,
        };
        let n = self.t.len();
        if n < 2 {
            return Err(bad(format!("{n} sample(s); at least 2 needed")));
        }
        for (name, c) in self.columns() {
            if c.len() != n {
                return Err(bad(format!(
                    "column {name} has {} samples, t has {n}",
                    c.len()
                )));
            }
            if let Some(i) = c.iter().position(|v| !v.is_finite()) {
                return Err(bad(format!("{name}[{i}] = {} is not finite", c[i])));
            }
        }
        if let Some(i) = (1..n).find(|&i| self.t[i] <= self.t[i - 1]) {
            return Err(bad(format!(
                "time does not increase at sample {i}: {} s after {} s",
                self.t[i],
                self.t[i - 1]
            )));
        }
        Ok(())
    }

    /// For a run whose demand is `valve_command.set_force`: the F_S,set it stands for under
    /// the hydromechanical law of `setup` (set force minus the release-bias compensation
    /// for a positive demand). Other runs are returned unchanged.
    pub fn demand_from_set_force(&self, setup: &Setup) -> Self {
        let mut out = self.clone();
        if self.demand_source != DemandSource::ValveCommandSetForce {
            return out;
        }
        let spool = &setup.controller.spool;
        let bias = if spool.bias_compensation {
            spool.release_bias_force
        } else {
            0.0
        };
        for d in &mut out.demand {
            if *d > 0.0 {
                *d = (*d - bias).max(0.0);
            }
        }
        out.demand_source = DemandSource::ForceDemand;
        out
    }

    /// Linear interpolation of `column` at time `t` [s], clamped to the ends.
    pub(crate) fn interpolate(t_axis: &[f64], column: &[f64], t: f64) -> f64 {
        let i = t_axis.partition_point(|&x| x <= t);
        if i == 0 {
            return column[0];
        }
        if i == t_axis.len() {
            return column[i - 1];
        }
        let (t0, t1) = (t_axis[i - 1], t_axis[i]);
        let r = (t - t0) / (t1 - t0);
        column[i - 1] + r * (column[i] - column[i - 1])
    }
}

/// Which in-process model a recording is compared with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// The coupled loop of the reproduction (plant and valve integrated together, RK4):
    /// the paper's model.
    #[default]
    Coupled,
    /// The loop split as the nodes split it (`brake_controller::split_loop`): a lockstep
    /// run of the node suite reproduces it exactly, so the comparison is a regression check
    /// of the recording rather than of the model.
    Split,
}

/// Runs `scenario` on the in-process model `kind` with `setup`'s parameters and control
/// mode, recording every exchange period.
pub fn run_model(
    scenario: &Scenario,
    setup: &Setup,
    kind: ModelKind,
) -> Result<RecordedRun, SimError> {
    let trace = match kind {
        ModelKind::Coupled => {
            let mut lp = setup.build(setup.controller.mode)?;
            let mut sc = scenario.clone();
            sc.record_period = lp.step_period();
            let start = lp.initial_state();
            run_scenario(&mut lp, &sc, start)?.0
        }
        ModelKind::Split => brake_controller::split_loop::split_trace(
            setup.plant.clone(),
            setup.controller.clone(),
            scenario,
        )?,
    };
    let name = match kind {
        ModelKind::Coupled => "model",
        ModelKind::Split => "split-loop model",
    };
    Ok(RecordedRun::from_trace(
        format!("{name}: {}", scenario.name),
        &trace,
    ))
}

/// The model run next to a recording: the same analysis of both, and how far the F_S
/// traces lie apart.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModelComparison {
    /// Scenario name.
    pub scenario: String,
    /// The model it ran on.
    pub kind: ModelKind,
    /// The model run analysed exactly like the recording.
    pub model: RecordedAnalysis,
    /// Shift of the model's time axis onto the recording's [s] (see [`compare_with_model`]).
    pub time_offset: f64,
    /// Time span both runs cover, on the recording's time axis [s].
    pub compared_span: TimeSpan,
    /// Largest |F_S recorded - F_S model| over the compared span [N] (the model
    /// interpolated linearly at the recorded sample times) ...
    pub max_abs_fs_difference: f64,
    /// ... and when it occurs [s].
    pub max_abs_fs_difference_time: f64,
    /// RMS of F_S recorded - F_S model over the compared span [N].
    pub rms_fs_difference: f64,
    /// Largest |demand recorded - demand model| [N]: near zero when the recording ran this
    /// scenario on the same time base.
    pub max_abs_demand_difference: f64,
    /// How long before the scenario's end the recording stops [s] (on the recording's
    /// axis, beyond one and a half recorded periods); 0 when it reaches the end. A bag
    /// that lost its tail is analysed over the shorter span, and the report says so.
    #[serde(default)]
    pub recording_ends_early_by: f64,
}

/// Time of the first sample whose demand differs from the first sample's (beyond
/// rounding) [s], if the demand ever changes.
fn first_demand_change(run: &RecordedRun) -> Option<f64> {
    let scale = run.demand.iter().fold(1.0f64, |a, v| a.max(v.abs()));
    let d0 = run.demand[0];
    run.demand
        .iter()
        .position(|d| (d - d0).abs() > 1e-9 * scale)
        .map(|i| run.t[i])
}

/// How long before `end` (the scenario's end on the recording's axis) [s] `run` stops,
/// 0 within one and a half recorded periods `dt` [s] of it (a run's last sample comes one
/// period before its end).
fn ends_early_by(run: &RecordedRun, end: f64, dt: f64) -> f64 {
    let short = end - run.t[run.len() - 1];
    if short > 1.5 * dt {
        short
    } else {
        0.0
    }
}

/// Runs `scenario` on the model and compares it with `run`. The model's time axis is
/// shifted so that its first change of the demand falls on the recording's (a lockstep run
/// needs no shift; a real-time run starts its scenario clock when its nodes start); without
/// a change of the demand, t = 0 of the recording is t = 0 of the scenario. Returns the
/// comparison and the shifted model run (for plots).
pub fn compare_with_model(
    run: &RecordedRun,
    scenario: &Scenario,
    setup: &Setup,
    options: &AnalysisOptions,
) -> Result<(ModelComparison, RecordedRun), RecordedError> {
    run.validate()?;
    let mut model = run_model(scenario, setup, options.model)?;
    let model_dt = setup.plant.integration.step;
    let recorded_dt = (run.t[run.len() - 1] - run.t[0]) / (run.len() - 1) as f64;
    let offset = match (first_demand_change(run), first_demand_change(&model)) {
        (Some(a), Some(b)) if (a - b).abs() > 0.5 * model_dt.max(recorded_dt) => a - b,
        _ => 0.0,
    };
    for t in &mut model.t {
        *t += offset;
    }
    let model_analysis = analyze_with(&model, setup, options)?;
    let (from, to) = (
        run.t[0].max(model.t[0]),
        run.t[run.len() - 1].min(model.t[model.len() - 1]),
    );
    let (mut worst, mut worst_t, mut sq, mut n, mut worst_d) = (0.0f64, 0.0, 0.0, 0usize, 0.0f64);
    for i in 0..run.len() {
        let t = run.t[i];
        if t < from {
            continue;
        }
        if t > to {
            break;
        }
        let fs = RecordedRun::interpolate(&model.t, &model.supporting_force, t);
        let d = run.supporting_force[i] - fs;
        if d.abs() > worst {
            worst = d.abs();
            worst_t = t;
        }
        sq += d * d;
        n += 1;
        // The demand is held between samples: compare with the model's held value, taking
        // a recorded stamp within half a model period of a model sample as that sample.
        let j = model
            .t
            .partition_point(|&x| x <= t + 0.5 * model_dt)
            .saturating_sub(1);
        worst_d = worst_d.max((run.demand[i] - model.demand[j]).abs());
    }
    Ok((
        ModelComparison {
            scenario: scenario.name.clone(),
            kind: options.model,
            model: model_analysis,
            time_offset: offset,
            compared_span: TimeSpan {
                start: from,
                end: to,
            },
            max_abs_fs_difference: worst,
            max_abs_fs_difference_time: worst_t,
            rms_fs_difference: (sq / n.max(1) as f64).sqrt(),
            max_abs_demand_difference: worst_d,
            recording_ends_early_by: ends_early_by(run, scenario.duration + offset, recorded_dt),
        },
        model,
    ))
}

/// `brake_analysis bag`: reads unit `namespace` of the bag at `bag` (see
/// [`RecordedRun::from_bag`]), analyses it with the default [`AnalysisOptions`], with a
/// scenario also the model next to it, and writes the report into `out`.
pub fn analyse_bag(
    bag: &std::path::Path,
    namespace: Option<&str>,
    scenario: Option<&Scenario>,
    setup: &Setup,
    out: &std::path::Path,
) -> anyhow::Result<BagReport> {
    analyse_bag_with(
        bag,
        namespace,
        scenario,
        setup,
        &AnalysisOptions::default(),
        out,
    )
}

/// [`analyse_bag`] with explicit detection options.
pub fn analyse_bag_with(
    bag: &std::path::Path,
    namespace: Option<&str>,
    scenario: Option<&Scenario>,
    setup: &Setup,
    options: &AnalysisOptions,
    out: &std::path::Path,
) -> anyhow::Result<BagReport> {
    let run = RecordedRun::from_bag(bag, namespace)?;
    let recorded = analyze_with(&run, setup, options)?;
    let (model, model_run) = match scenario {
        Some(sc) => {
            let (c, m) = compare_with_model(&run, sc, setup, options)
                .map_err(|e| anyhow::anyhow!("comparing with scenario {}: {e}", sc.name))?;
            (Some(c), Some(m))
        }
        None => (None, None),
    };
    let report = BagReport {
        source: bag.display().to_string(),
        recorded,
        model,
        setup: setup.clone(),
    };
    write_report(out, &report, &run, model_run.as_ref())?;
    Ok(report)
}
