//! `brake_bag regress`: feeds a bag's recorded controller inputs (`force_demand`,
//! `supporting_force`, `pressure` of one brake unit) through the controller node's own core
//! (`brake_controller_node::run`, in lockstep, offline) and compares its valve commands with
//! the recorded `valve_command`s stamp by stamp. Zero differences means the recorded run is
//! explained by this build of the controller with these parameters; a difference names the
//! first stamps where the law now answers otherwise (a changed parameter, a changed law, or
//! a sample the live controller saw differently).
//!
//! Lockstep recordings replay exactly: every input carries the step's stamp, so inputs are
//! fed in stamp order (demand first). Real-time recordings are stepped by the controller's
//! own clock, which a bag does not hold; use `--order receive` to feed them in receive
//! order, and expect differences of the size of the timing jitter.

use brake_bag::{decode_cdr, BagReader};
use brake_controller::valve::ControlMode;
use brake_controller_node::{
    ControllerInput, ControllerIo, ControllerNodeConfig, ControllerOutput, TimingMode,
};
use brake_msgs::standard::FluidPressure;
use brake_msgs::{ForceDemand, SupportingForce, Time, ValveCommand};
use brake_node::diagnostics::Level;
use std::collections::BTreeMap;

/// The order recorded inputs are fed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FeedOrder {
    /// By header stamp, demand before feedback at equal stamps (lockstep runs).
    Stamp,
    /// By receive time in the recorder (real-time runs).
    Receive,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegressError {
    #[error("the bag has no `valve_command` topic to compare with (topics: {0:?})")]
    NoValveCommands(Vec<String>),
    #[error("the bag holds several brake units {0:?}; choose one with --namespace")]
    SeveralUnits(Vec<String>),
    #[error("--namespace {given}: no such unit in the bag (units: {units:?})")]
    NoSuchUnit { given: String, units: Vec<String> },
    #[error("--tolerance must be finite and >= 0 [m], not {0}")]
    Tolerance(f64),
}

/// One stamp where the replayed command differs from the recorded one.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Difference {
    /// Step stamp [ns].
    pub stamp_ns: i64,
    /// Spool position recorded / replayed [m].
    pub recorded_spool: f64,
    pub replayed_spool: f64,
    /// Mode recorded / replayed (ValveCommand.MODE_*).
    pub recorded_mode: u8,
    pub replayed_mode: u8,
}

/// What a regression replay found.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct RegressReport {
    pub namespace: String,
    /// Inputs fed per topic.
    pub inputs: BTreeMap<String, u64>,
    /// Inputs the controller rejected (as it would have live).
    pub rejected_inputs: u64,
    /// Recorded and replayed commands (distinct stamps).
    pub recorded_commands: u64,
    pub replayed_commands: u64,
    /// Stamps present in both.
    pub compared: u64,
    /// Recorded stamps the replay did not answer, and replayed stamps not in the bag.
    pub missing_in_replay: u64,
    pub extra_in_replay: u64,
    /// Largest |spool recorded - spool replayed| over the compared stamps [m].
    pub max_spool_difference: f64,
    /// Compared stamps whose spool differs by more than the tolerance or whose mode differs.
    pub differing: u64,
    /// The first differences, in stamp order.
    pub first_differences: Vec<Difference>,
    pub tolerance: f64,
}

impl RegressReport {
    /// True when every recorded command was reproduced within the tolerance.
    pub fn reproduced(&self) -> bool {
        self.differing == 0 && self.missing_in_replay == 0 && self.compared > 0
    }
}

fn ns_of(t: &Time) -> i64 {
    t.as_nanos()
}

/// The brake-unit namespaces of a bag: prefixes of its `valve_command` topics.
pub fn units(topics: &[String]) -> Vec<String> {
    topics
        .iter()
        .filter_map(|t| t.strip_suffix("/valve_command"))
        .map(|ns| {
            if ns.is_empty() {
                "/".into()
            } else {
                ns.to_string()
            }
        })
        .collect()
}

/// The one unit to replay: `namespace` if given, else the bag's only unit.
pub fn choose_unit(topics: &[String], namespace: Option<&str>) -> Result<String, RegressError> {
    let units = units(topics);
    match namespace {
        Some(ns) => {
            let ns = ns.trim_end_matches('/');
            let ns = if ns.is_empty() { "/" } else { ns };
            if units.iter().any(|u| u == ns) {
                Ok(ns.to_string())
            } else {
                Err(RegressError::NoSuchUnit {
                    given: ns.to_string(),
                    units,
                })
            }
        }
        None => match units.len() {
            0 => Err(RegressError::NoValveCommands(topics.to_vec())),
            1 => Ok(units[0].clone()),
            _ => Err(RegressError::SeveralUnits(units)),
        },
    }
}

/// Replays the unit `namespace` of `reader` through the controller configured by `cfg`
/// (forced to lockstep: the replay is stepped by the recorded stamps).
pub async fn regress(
    reader: &BagReader,
    mut cfg: ControllerNodeConfig,
    namespace: Option<&str>,
    order: FeedOrder,
    tolerance: f64,
    max_reported: usize,
) -> anyhow::Result<RegressReport> {
    if !(tolerance.is_finite() && tolerance >= 0.0) {
        return Err(RegressError::Tolerance(tolerance).into());
    }
    let info = reader.info()?;
    let topics: Vec<String> = info.topics.keys().cloned().collect();
    let ns = choose_unit(&topics, namespace)?;
    let name = |rel: &str| {
        if ns == "/" {
            format!("/{rel}")
        } else {
            format!("{ns}/{rel}")
        }
    };
    let (demand_t, force_t, pressure_t, command_t) = (
        name("force_demand"),
        name("supporting_force"),
        name("pressure"),
        name("valve_command"),
    );
    // Rank at equal stamps: demand, then the feedback that does not trigger, then the trigger.
    let trigger_is_pressure = cfg.mode == ControlMode::OpenLoop;
    let mut report = RegressReport {
        namespace: ns.clone(),
        tolerance,
        ..Default::default()
    };
    let mut inputs: Vec<((i64, u8), ControllerInput)> = Vec::new();
    let mut recorded: BTreeMap<i64, ValveCommand> = BTreeMap::new();
    let mut decode_failures = 0u64;
    for m in reader.messages() {
        let m = m?;
        let key = |stamp: i64, rank: u8| match order {
            FeedOrder::Stamp => (stamp, rank),
            FeedOrder::Receive => (m.log_time as i64, 0),
        };
        let topic = m.topic.as_str();
        let input = if topic == demand_t {
            decode_cdr::<ForceDemand>(&m.data).map(|d| {
                let s = ns_of(&d.header.stamp);
                (
                    key(s, 0),
                    ControllerInput::Demand {
                        // A bag keeps no writer: one stream of demands.
                        writer: Default::default(),
                        stamp_ns: s,
                        force: d.force,
                    },
                )
            })
        } else if topic == force_t {
            decode_cdr::<SupportingForce>(&m.data).map(|f| {
                let s = ns_of(&f.header.stamp);
                let rank = if trigger_is_pressure { 1 } else { 2 };
                (
                    key(s, rank),
                    ControllerInput::SupportingForce {
                        stamp_ns: s,
                        force: f.force,
                    },
                )
            })
        } else if topic == pressure_t {
            decode_cdr::<FluidPressure>(&m.data).map(|p| {
                let s = ns_of(&p.header.stamp);
                let rank = if trigger_is_pressure { 2 } else { 1 };
                (
                    key(s, rank),
                    ControllerInput::Pressure {
                        stamp_ns: s,
                        pressure: p.fluid_pressure,
                    },
                )
            })
        } else if topic == command_t {
            match decode_cdr::<ValveCommand>(&m.data) {
                Ok(c) => {
                    recorded.entry(ns_of(&c.header.stamp)).or_insert(c);
                }
                Err(e) => {
                    decode_failures += 1;
                    tracing::warn!(topic, "undecodable recorded command: {e}");
                }
            }
            continue;
        } else {
            continue;
        };
        match input {
            Ok(i) => {
                *report.inputs.entry(m.topic.clone()).or_default() += 1;
                inputs.push(i);
            }
            Err(e) => {
                decode_failures += 1;
                tracing::warn!(topic, "undecodable input: {e}");
            }
        }
    }
    // Stable: equal keys keep the recorded order (a resent sample stays after the first).
    inputs.sort_by_key(|(k, _)| *k);

    cfg.node.mode = TimingMode::Lockstep;
    let (in_tx, in_rx) = tokio::sync::mpsc::channel(1024);
    let (out_tx, mut out_rx) = tokio::sync::mpsc::channel(1024);
    let (_utx, urx) = tokio::sync::watch::channel(cfg.clone());
    let io = ControllerIo {
        inputs: in_rx,
        outputs: out_tx,
        updates: urx,
        wall_clock: || 0,
    };
    let controller = tokio::spawn(brake_controller_node::run(cfg, io));
    let collector = tokio::spawn(async move {
        let mut replayed: BTreeMap<i64, (f64, u8)> = BTreeMap::new();
        let mut rejected = 0u64;
        while let Some(o) = out_rx.recv().await {
            match o {
                ControllerOutput::Command {
                    stamp_ns,
                    spool_position,
                    mode,
                    ..
                } => {
                    replayed.entry(stamp_ns).or_insert((spool_position, mode));
                }
                ControllerOutput::Diagnostic(d) if d.level > Level::Ok => rejected += 1,
                ControllerOutput::Diagnostic(_) => {}
                // The state for a restarted controller: not a command to compare.
                ControllerOutput::State(_) => {}
                // Replayed inputs have no DDS writer (in-process): never quarantined.
                ControllerOutput::Quarantine(_) => {}
            }
        }
        (replayed, rejected)
    });
    for (_, i) in inputs {
        if in_tx.send(i).await.is_err() {
            break;
        }
    }
    drop(in_tx);
    controller.await??;
    let (replayed, rejected) = collector.await?;
    report.rejected_inputs = rejected + decode_failures;
    report.recorded_commands = recorded.len() as u64;
    report.replayed_commands = replayed.len() as u64;
    for (stamp, rec) in &recorded {
        let Some(&(spool, mode)) = replayed.get(stamp) else {
            report.missing_in_replay += 1;
            continue;
        };
        report.compared += 1;
        let d = (spool - rec.spool_position).abs();
        report.max_spool_difference = report.max_spool_difference.max(d);
        // A NaN on either side counts as a difference.
        if d.is_nan() || d > tolerance || mode != rec.mode {
            report.differing += 1;
            if report.first_differences.len() < max_reported {
                report.first_differences.push(Difference {
                    stamp_ns: *stamp,
                    recorded_spool: rec.spool_position,
                    replayed_spool: spool,
                    recorded_mode: rec.mode,
                    replayed_mode: mode,
                });
            }
        }
    }
    report.extra_in_replay = replayed
        .keys()
        .filter(|s| !recorded.contains_key(s))
        .count() as u64;
    Ok(report)
}

/// The human-readable report.
pub fn render(r: &RegressReport) -> String {
    let mut s = format!(
        "Unit:                 {}\nInputs fed:           {}\nInputs rejected:      {}\nCommands recorded:    {}\nCommands replayed:    {}\nCompared:             {}\nMissing in replay:    {}\nExtra in replay:      {}\nMax spool difference: {:.3e} m (tolerance {:.1e} m)\nDiffering:            {}\n",
        r.namespace,
        r.inputs.iter().map(|(t, n)| format!("{t} {n}")).collect::<Vec<_>>().join(", "),
        r.rejected_inputs,
        r.recorded_commands,
        r.replayed_commands,
        r.compared,
        r.missing_in_replay,
        r.extra_in_replay,
        r.max_spool_difference,
        r.tolerance,
        r.differing,
    );
    for d in &r.first_differences {
        s += &format!(
            "  t = {:.6} s: recorded y = {:.6e} m (mode {}), replayed y = {:.6e} m (mode {})\n",
            d.stamp_ns as f64 * 1e-9,
            d.recorded_spool,
            d.recorded_mode,
            d.replayed_spool,
            d.replayed_mode
        );
    }
    s += if r.reproduced() {
        "Result:               reproduced\n"
    } else {
        "Result:               DIFFERS\n"
    };
    s
}
