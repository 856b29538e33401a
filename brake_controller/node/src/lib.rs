//! The controller node's logic: the hydromechanical law (or the open-loop baseline) fed
//! with `force_demand` and `supporting_force` / `pressure`, answering `valve_command`.
//! Lockstep: one spool step per plant step, stamped with the plant's time. Real time: one
//! step per timer tick with the newest feedback, whose age is measured.

pub mod latency;
pub mod margin;
pub mod shell;

use brake_controller::valve::{
    ControlMode, ControllerParams, Feedback, OpenLoopCalibration, SpoolParams, ValveController,
};
use brake_node::diagnostics::{Diagnostic, Level};
pub use brake_node::driver::LoopIo;
use brake_node::driver::{Now, Pace, Period, Taken};
use brake_node::ingress::RejectionLog;
use brake_node::input_guard::{InputGuard, NodeClock, Rejection, StampUse, WriterId};
pub use brake_node::ros::LoopQos;
use brake_node::rt::{Histogram, RealTimeSettings};
pub use brake_node::timing::TimingMode;
use brake_plant_sim::params::{check, IntegrationParams, ParamError, Rule, MAX_VALVE_COMMAND};
use serde::{Deserialize, Serialize};
use std::time::Duration;
use tokio::sync::{mpsc, watch};

/// Node settings beside the control law (`node.*` parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerNodeSettings {
    pub mode: TimingMode,
    /// Lockstep: wait for a `force_demand` stamped at or after the plant's step.
    pub wait_for_demand: bool,
    /// Lockstep: a controller whose first trigger is past t = 0 (a restart mid-run) waits
    /// this long for `controller_state_held` before it steps from the released spool
    /// (ERROR) [s]. 0 (default): no wait, a held state is taken if it came before the
    /// first step (a rig that starts at t > 0 holds no state for it).
    pub restore_wait: f64,
    /// Before its first command, wait until `valve_command` and (lockstep)
    /// `controller_state` each have at least this many readers (0: do not wait).
    /// `brake_launch` sets 2 when it records (the plant and the recorder), so the bag
    /// has the first command however late the recorder's readers match (with SROS2,
    /// authentication and key exchange delay them by a second or more).
    pub min_readers_per_topic: u32,
    /// Reject feedback and demands older than this in real-time mode [s].
    pub max_input_age: f64,
    /// Reject inputs stamped further than this ahead of the controller's clock [s]
    /// (lockstep: the plant's latest step; real time: wall or sim time), without moving
    /// any watermark. Demands stamped zero, or with wall time on sim time, apply at receipt.
    pub max_future_stamp: f64,
    /// Rejections are logged and reported on `/diagnostics` at most once per (topic,
    /// reason) per this interval [s], with the count since the last report; 0 reports each.
    pub report_interval: f64,
    /// Real time: warn when the window's p99 effective feedback delay (age + half a
    /// period of hold, see `latency`) exceeds this share of the delay margin [1].
    pub latency_warn_fraction: f64,
    /// Real time: hold the feedforward spool position when that p99 exceeds this share [1].
    pub latency_fallback_fraction: f64,
    /// Real time: close the loop again when that p99 is below this share [1] (hysteresis).
    pub latency_recover_fraction: f64,
    /// Real time: length of the window of recent delays the state and `/diagnostics` are
    /// judged on [s].
    pub latency_window: f64,
    /// Real time: the plant counts as lost when the feedback the law uses
    /// (`supporting_force`, open loop `pressure`) is older than this, or was never received
    /// this long after start [s]; the controller then stops publishing `valve_command`.
    pub feedback_lost_age: f64,
    /// Real time: apply `emergency_demand` when no `force_demand` was accepted for this
    /// long (never received counts from start) [s]; 0 = off, the demand holds for ever.
    pub demand_deadman: f64,
    /// Demand applied when the deadman expires [N] (limited: a full application at low
    /// adhesion slides the wheel).
    pub emergency_demand: f64,
    /// Friction coefficient of the nominal plant the delay margin is computed for [1].
    pub nominal_friction_coefficient: f64,
    /// Reliability of `supporting_force`, `pressure` and `valve_command`.
    pub loop_qos: LoopQos,
    /// Scheduling of the loop thread (`SCHED_FIFO` priority, spin before deadlines).
    pub realtime: RealTimeSettings,
    /// Writers sending nothing but bad samples, many a second, are quarantined: DDS
    /// discards their samples on arrival for a while (`docs/inputs.md`).
    pub quarantine: brake_node::ingress::QuarantineSettings,
}

impl Default for ControllerNodeSettings {
    fn default() -> Self {
        Self {
            mode: TimingMode::Lockstep,
            wait_for_demand: false,
            min_readers_per_topic: 0,
            max_input_age: 0.05,
            max_future_stamp: 1e-3,
            report_interval: 1.0,
            latency_warn_fraction: 0.75,
            latency_fallback_fraction: 0.9,
            latency_recover_fraction: 0.7,
            latency_window: 1.0,
            feedback_lost_age: 0.1,
            demand_deadman: 0.0,
            restore_wait: 0.0,
            emergency_demand: DEFAULT_EMERGENCY_DEMAND,
            nominal_friction_coefficient: 0.38,
            loop_qos: LoopQos::Reliable,
            realtime: RealTimeSettings::default(),
            quarantine: Default::default(),
        }
    }
}

/// The last admission check and its verdict. A `ros2 param set` validates the same config
/// twice (the validator on a trial copy, then the set itself) and node start-up sets every
/// declared parameter to its current value once: all of these hit this cache instead of
/// solving the loop again (up to about 1 s in an unoptimised build).
type AdmissionKey = (
    ControllerParams,
    brake_controller::admission::AdmissionSettings,
);
static LAST_ADMISSION: std::sync::Mutex<Option<(AdmissionKey, Result<(), ParamError>)>> =
    std::sync::Mutex::new(None);

fn admit_cached(
    law: ControllerParams,
    settings: brake_controller::admission::AdmissionSettings,
) -> Result<(), ParamError> {
    let key = (law, settings);
    let mut last = LAST_ADMISSION
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    if let Some((k, verdict)) = last.as_ref() {
        if *k == key {
            return verdict.clone();
        }
    }
    let verdict = brake_controller::admission::admit(&key.0, &key.1).map(|_| ());
    *last = Some((key, verdict.clone()));
    verdict
}

pub use brake_controller::DEFAULT_EMERGENCY_DEMAND;

/// Smallest delay margin of the loop, in exchange periods (see
/// [`ControllerNodeConfig::admission_settings`]).
pub const MIN_DELAY_MARGIN_PERIODS: f64 = 1.5;

/// The controller node's `ros__parameters`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerNodeConfig {
    pub mode: ControlMode,
    pub spool: SpoolParams,
    pub open_loop: OpenLoopCalibration,
    /// Exchange period and RK4 substeps; must equal the plant's for lockstep runs.
    pub integration: IntegrationParams,
    pub node: ControllerNodeSettings,
}

impl Default for ControllerNodeConfig {
    fn default() -> Self {
        let c = ControllerParams::default();
        Self {
            mode: c.mode,
            spool: c.spool,
            open_loop: c.open_loop,
            integration: IntegrationParams::default(),
            node: ControllerNodeSettings::default(),
        }
    }
}

impl ControllerNodeConfig {
    pub fn law_params(&self) -> ControllerParams {
        ControllerParams {
            mode: self.mode,
            spool: self.spool.clone(),
            open_loop: self.open_loop.clone(),
        }
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        self.law_params().validate()?;
        self.integration.validate("integration")?;
        brake_node::input_guard::check_input_settings(
            self.node.max_input_age,
            self.node.max_future_stamp,
            self.node.report_interval,
        )?;
        self.node.quarantine.validate("node.")?;
        let n = &self.node;
        check(
            "node.nominal_friction_coefficient",
            n.nominal_friction_coefficient,
            Rule::Within(0.01, 1.0),
        )?;
        check(
            "node.latency_recover_fraction",
            n.latency_recover_fraction,
            Rule::Within(0.0, 1.0),
        )?;
        check(
            "node.latency_warn_fraction",
            n.latency_warn_fraction,
            Rule::Within(n.latency_recover_fraction, 1.0),
        )?;
        check(
            "node.latency_fallback_fraction",
            n.latency_fallback_fraction,
            Rule::Within(n.latency_warn_fraction, 1.0),
        )?;
        check(
            "node.latency_window",
            n.latency_window,
            Rule::Within(0.01, 60.0),
        )?;
        check(
            "node.feedback_lost_age",
            n.feedback_lost_age,
            Rule::Within(1e-3, 60.0),
        )?;
        check(
            "node.demand_deadman",
            n.demand_deadman,
            Rule::Within(0.0, 3600.0),
        )?;
        check("node.restore_wait", n.restore_wait, Rule::Within(0.0, 60.0))?;
        check(
            "node.emergency_demand",
            n.emergency_demand,
            Rule::Within(0.0, self.law_params().max_demand()),
        )?;
        n.realtime
            .validate("node.realtime")
            .map_err(|message| ParamError::Inconsistent {
                field: "node.realtime".into(),
                message,
            })?;
        admit_cached(self.law_params(), self.admission_settings())
    }

    /// What [`brake_controller::admission::admit`] checks this config against. The minimum
    /// delay margin is 1.5 exchange periods: a sampled loop delays F_S by one period (the
    /// command answers the last sample and is held for a period) plus half a period of
    /// zero-order hold of the feedback, so with less margin the lockstep loop, which no
    /// latency supervisor watches, is unstable even without transport delay. In real time
    /// the supervisor also needs `delay margin * latency_fallback_fraction` above one
    /// period to close the loop at all; below that it holds the feedforward position, which
    /// is safe, so that is not refused.
    pub fn admission_settings(&self) -> brake_controller::admission::AdmissionSettings {
        brake_controller::admission::AdmissionSettings {
            rk4_step: self.integration.rk4_step(),
            nominal_friction_coefficient: self.node.nominal_friction_coefficient,
            min_delay_margin: MIN_DELAY_MARGIN_PERIODS * self.integration.step,
        }
    }

    fn latency_limits(&self) -> latency::LatencyLimits {
        latency::LatencyLimits {
            warn: self.node.latency_warn_fraction,
            fallback: self.node.latency_fallback_fraction,
            recover: self.node.latency_recover_fraction,
            window: self.node.latency_window,
        }
    }
}

impl brake_params::Validate for ControllerNodeConfig {
    fn validate(&self) -> Result<(), ParamError> {
        ControllerNodeConfig::validate(self)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum ControllerInput {
    /// `force_demand`, from any of several writers (the latest valid one wins).
    Demand {
        writer: WriterId,
        stamp_ns: i64,
        force: f64,
    },
    SupportingForce {
        stamp_ns: i64,
        force: f64,
    },
    Pressure {
        stamp_ns: i64,
        pressure: f64,
    },
    /// `/clock` (only with `use_sim_time`): the node's time in real-time mode.
    Clock {
        stamp_ns: i64,
    },
    Malformed {
        topic: String,
        message: String,
    },
    /// A sample refused for its writer (a second writer on a loop topic, a wrong type).
    Refused(Rejection),
    /// Lockstep: `controller_state_held`, the last state a controller published, which the
    /// plant sends back while it waits for a command. A controller that has not stepped yet
    /// continues from it (a restart); otherwise it is ignored.
    HeldState(StateSnapshot),
}

impl brake_node::ros::MalformedInput for ControllerInput {
    fn malformed(topic: &str, message: String) -> Self {
        ControllerInput::Malformed {
            topic: topic.to_string(),
            message,
        }
    }

    fn refused(e: Rejection) -> Self {
        ControllerInput::Refused(e)
    }
}

/// The controller's state after one lockstep step (`brake_msgs/ControllerState`): all
/// the next step needs, so a restarted controller continues bit-identically.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateSnapshot {
    /// The step answered [ns].
    pub stamp_ns: i64,
    /// Spool position after the step [m] (the command's).
    pub spool_position: f64,
    /// Spool velocity after the step [m/s].
    pub spool_velocity: f64,
    /// The command's set force [N].
    pub set_force: f64,
    /// The command's mode (`ValveCommand::MODE_*`).
    pub mode: u8,
    /// Demand the step applied [N].
    pub demand: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ControllerOutput {
    Command {
        stamp_ns: i64,
        spool_position: f64,
        set_force: f64,
        mode: u8,
    },
    Diagnostic(brake_node::diagnostics::Diagnostic),
    /// Lockstep: the state after the step, published (on `controller_state`) before the
    /// step's command so the plant holds the state of every command it received.
    State(StateSnapshot),
    /// A writer to quarantine at the node's DDS participant (reported already).
    Quarantine(brake_node::ingress::Quarantined),
}

impl ControllerInput {
    /// The writer known to have sent this input: a demand's, or the one a refusal names.
    fn writer(&self) -> Option<WriterId> {
        match self {
            ControllerInput::Demand { writer, .. } => Some(*writer),
            ControllerInput::Refused(e) => e.writer(),
            _ => None,
        }
    }
}

pub struct ControllerIo {
    pub inputs: mpsc::Receiver<ControllerInput>,
    pub outputs: mpsc::Sender<ControllerOutput>,
    /// Accepted `ros2 param set`s arrive here as whole configs.
    pub updates: watch::Receiver<ControllerNodeConfig>,
    pub wall_clock: fn() -> i64,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct ControllerSummary {
    pub steps: u64,
    pub accepted: u64,
    pub rejected: u64,
    /// Steps whose law output was not finite or beyond the plant's valve_command limit
    /// (replaced by the safe-fallback position, never published).
    pub invalid_outputs: u64,
}

/// Demands below this are a release [N]. A real demand is hundreds of newtons or more
/// (50 bar is about 1.6 kN); a demand under 1 N is rounding noise or a denormal from the
/// sender, and the valve law turned even 5e-324 N into an engaged brake (F_S about 6 N).
pub const RELEASE_BELOW_DEMAND: f64 = 1.0;

/// The demand the controller acts on for an accepted `ForceDemand.force` [N]: zero below
/// [`RELEASE_BELOW_DEMAND`], else the value itself.
pub fn effective_demand(force: f64) -> f64 {
    if force < RELEASE_BELOW_DEMAND {
        0.0
    } else {
        force
    }
}

/// Largest supporting force or pressure accepted as plausible feedback [N] / [Pa].
const MAX_FEEDBACK_FORCE: f64 = 1e6;
const MAX_PRESSURE: f64 = 1e9;

struct State {
    supervisor: latency::LatencySupervisor,
    /// Rate limit of the supervision status (once a second, rises at once).
    status_gate: brake_node::diagnostics::StatusGate,
    valve: ValveController,
    cfg: ControllerNodeConfig,
    demand: InputGuard,
    force: InputGuard,
    pressure: InputGuard,
    latest_demand: (i64, f64),
    latest_force: (i64, f64),
    latest_pressure: (i64, f64),
    last_done: Option<i64>,
    last_command: Option<ControllerOutput>,
    steps: u64,
    log: RejectionLog,
    quarantine: brake_node::ingress::Quarantine,
    /// Writer of the demand applied, and when a change of it was last logged.
    demand_writer: Option<WriterId>,
    demand_writer_logged: Option<std::time::Instant>,
    demand_writer_changes: u64,
    /// The law's output check: in fallback since an invalid output, their count, the
    /// count since the last log line and when that was written.
    output_fallback: bool,
    invalid_outputs: u64,
    invalid_unlogged: u64,
    invalid_logged: Option<std::time::Instant>,
    /// Spool position of the last valid command [m].
    last_valid_spool: Option<f64>,
    /// Statuses to publish after the step's command.
    pending: Vec<ControllerOutput>,
    /// Real time: the first tick [ns] (what "never received" ages count from).
    started_ns: Option<i64>,
    /// Real time: when the last demand was accepted, on the node's clock [ns].
    demand_received_ns: Option<i64>,
    /// Real time: the demand the deadman applies instead of the last one [N].
    demand_override: Option<f64>,
    /// Real time: the feedback's health at the last tick.
    health: FeedbackHealth,
    /// Real time: age of the feedback at the last tick [s].
    feedback_age: f64,
    /// Lockstep: `controller_state_held` samples (checked like any input).
    held: InputGuard,
    /// Lockstep: since when [wall ns] a first trigger past t = 0 waits for a held state.
    restore_wait_since: Option<i64>,
    /// Lockstep: the step a held state was restored from, if any.
    restored_from: Option<i64>,
    /// Lockstep: `node.restore_wait` passed without a held state; stepping from the release.
    restore_given_up: bool,
    /// Lockstep, not yet stepped: the newest valid held state received. The plant's
    /// transient-local writer replays every sample a dead reader left unacknowledged,
    /// oldest first, so the first one to arrive is not the one to restore from.
    held_newest: Option<StateSnapshot>,
    /// Lockstep, not yet stepped: held states received and the oldest one's step [ns],
    /// reported with the restore (how much of the writer's history was replayed).
    held_replayed: (u64, i64),
    /// Lockstep: restored from the state of the step the plant waits on, whose command
    /// must be sent (again) before anything is stepped.
    answer_restored: bool,
    /// Lockstep: the state published with [`State::last_command`], repeated with it.
    last_state: Option<ControllerOutput>,
}

/// The feedback the law acts on, judged each real-time tick.
#[derive(Debug, Clone, Copy, PartialEq)]
enum FeedbackHealth {
    Fresh,
    /// Never received, or older than the delay margin at the operating point: the
    /// feedforward fallback. `age` [s] counts from start when never received.
    Stale {
        age: f64,
        never: bool,
    },
    /// Older than `node.feedback_lost_age` (or never received that long): not commanding.
    Lost {
        age: f64,
        never: bool,
    },
}

impl FeedbackHealth {
    fn kind(&self) -> u8 {
        match self {
            FeedbackHealth::Fresh => 0,
            FeedbackHealth::Stale { .. } => 1,
            FeedbackHealth::Lost { .. } => 2,
        }
    }
}

/// A spool command the plant accepts: finite and within its valve_command limit [m].
fn valid_spool(y: f64) -> bool {
    y.is_finite() && y.abs() <= MAX_VALVE_COMMAND
}

impl State {
    #[cfg(test)]
    fn new(cfg: ControllerNodeConfig) -> anyhow::Result<Self> {
        let margins = margin_cache(&cfg)?;
        Self::with_margins(cfg, margins)
    }

    fn with_margins(
        cfg: ControllerNodeConfig,
        margins: margin::MarginCache,
    ) -> anyhow::Result<Self> {
        let log = RejectionLog::new(Duration::from_secs_f64(cfg.node.report_interval));
        let age = match cfg.node.mode {
            TimingMode::Lockstep => None,
            TimingMode::RealTime => Some(cfg.node.max_input_age),
        };
        let supervisor = latency::LatencySupervisor::with_cache(
            margins,
            cfg.latency_limits(),
            cfg.node.nominal_friction_coefficient,
        );
        let quarantine = brake_node::ingress::Quarantine::new(cfg.node.quarantine);
        Ok(Self {
            supervisor,
            status_gate: brake_node::diagnostics::StatusGate::new(1_000_000_000),
            valve: ValveController::new(cfg.law_params())?,
            demand: InputGuard::new("force_demand", age)
                .with_unset_zero_stamps()
                .with_max_future(cfg.node.max_future_stamp),
            force: InputGuard::new("supporting_force", age)
                .with_max_future(cfg.node.max_future_stamp),
            pressure: InputGuard::new("pressure", age).with_max_future(cfg.node.max_future_stamp),
            cfg,
            latest_demand: (i64::MIN, 0.0),
            latest_force: (i64::MIN, 0.0),
            latest_pressure: (i64::MIN, 0.0),
            last_done: None,
            last_command: None,
            steps: 0,
            log,
            quarantine,
            demand_writer: None,
            demand_writer_logged: None,
            demand_writer_changes: 0,
            output_fallback: false,
            invalid_outputs: 0,
            invalid_unlogged: 0,
            invalid_logged: None,
            last_valid_spool: None,
            pending: Vec::new(),
            started_ns: None,
            demand_received_ns: None,
            demand_override: None,
            health: FeedbackHealth::Fresh,
            feedback_age: 0.0,
            held: InputGuard::new("controller_state_held", None),
            restore_wait_since: None,
            restored_from: None,
            restore_given_up: false,
            held_newest: None,
            held_replayed: (0, i64::MAX),
            answer_restored: false,
            last_state: None,
        })
    }

    /// The controller's clock in lockstep: the plant's latest step, as its trigger
    /// samples say (none before the first); wall stamps are recognised against `wall_ns`.
    fn lockstep_clock(&self, wall_ns: i64) -> (Option<i64>, NodeClock) {
        let trigger = match self.cfg.mode {
            ControlMode::Hydromechanical => self.latest_force.0,
            ControlMode::OpenLoop => self.latest_pressure.0,
        };
        let now = (trigger != i64::MIN).then_some(trigger);
        (now, NodeClock::sim(now.map(secs), secs(wall_ns)))
    }

    /// The clock feedback of the law `trigger_of` is judged against: in lockstep the
    /// trigger samples are the controller's clock (their steps may be of any length), so
    /// they are judged for order only; one writer per topic keeps a second plant out.
    fn feedback_clock(&self, trigger_of: ControlMode, clock: NodeClock) -> NodeClock {
        if self.cfg.node.mode == TimingMode::Lockstep && self.cfg.mode == trigger_of {
            NodeClock::at(None)
        } else {
            clock
        }
    }

    /// Validates and stores one input judged against the node's `clock`; `now_ns` is that
    /// clock in ns, if it has a time (what an unstamped demand is taken at).
    fn accept(
        &mut self,
        input: ControllerInput,
        now_ns: Option<i64>,
        clock: NodeClock,
    ) -> Result<(), Rejection> {
        match input {
            ControllerInput::Demand {
                writer,
                stamp_ns,
                force,
            } => {
                let s = secs(stamp_ns);
                let max = self.valve.law().params().max_demand();
                let r = self.demand.judge(writer, s, clock);
                let used = *r.as_ref().unwrap_or(&StampUse::Stamped(s));
                let r = r.and_then(|_| self.demand.value("force", force, 0.0, max));
                let f = self.demand.record_from(writer, used, r)?;
                let at = match used {
                    StampUse::Stamped(_) => stamp_ns,
                    // At receipt: the node's time, so a wall stamp cannot stand for a
                    // demand of a step to come.
                    // Never earlier than the demand it replaces: the lockstep wait for a
                    // demand of this step stays satisfied.
                    StampUse::AtReceipt => now_ns.unwrap_or(i64::MIN + 1).max(self.latest_demand.0),
                };
                self.latest_demand = (at, effective_demand(f));
                if let Some(t) = now_ns {
                    self.demand_received_ns = Some(t);
                }
                self.note_demand_writer(writer);
            }
            ControllerInput::SupportingForce { stamp_ns, force } => {
                let s = stamp_ns as f64 * 1e-9;
                // A repeated lockstep stamp is the plant asking again, not an out-of-order sample.
                if self.cfg.node.mode == TimingMode::Lockstep && Some(stamp_ns) == self.last_done {
                    self.latest_force = (stamp_ns, force);
                    return Ok(());
                }
                let c = self.feedback_clock(ControlMode::Hydromechanical, clock);
                let r = self.force.judge(WriterId::UNKNOWN, s, c).and_then(|_| {
                    self.force
                        .value("force", force, -MAX_FEEDBACK_FORCE, MAX_FEEDBACK_FORCE)
                });
                let f = self.force.record(s, r)?;
                self.latest_force = (stamp_ns, f);
            }
            ControllerInput::Pressure { stamp_ns, pressure } => {
                let s = stamp_ns as f64 * 1e-9;
                if self.cfg.node.mode == TimingMode::Lockstep && Some(stamp_ns) == self.last_done {
                    return Ok(());
                }
                let r = self
                    .pressure
                    .judge(
                        WriterId::UNKNOWN,
                        s,
                        self.feedback_clock(ControlMode::OpenLoop, clock),
                    )
                    .and_then(|_| {
                        self.pressure
                            .value("fluid_pressure", pressure, -1e5, MAX_PRESSURE)
                    });
                let p = self.pressure.record(s, r)?;
                self.latest_pressure = (stamp_ns, p);
            }
            // Time, not a sample: the loop consumes it before `accept`.
            ControllerInput::Clock { .. } => {}
            ControllerInput::HeldState(h) => self.restore(h)?,
            ControllerInput::Malformed { topic, message } => {
                let g = match topic.as_str() {
                    "force_demand" => &mut self.demand,
                    "controller_state_held" => &mut self.held,
                    "pressure" => &mut self.pressure,
                    _ => &mut self.force,
                };
                g.record::<()>(0.0, Err(Rejection::Malformed { topic, message }))?;
            }
            ControllerInput::Refused(e) => {
                let g = match e.topic().rsplit('/').next().unwrap_or_default() {
                    "force_demand" => &mut self.demand,
                    "controller_state_held" => &mut self.held,
                    "pressure" => &mut self.pressure,
                    _ => &mut self.force,
                };
                g.count(&e);
                return Err(e);
            }
        }
        Ok(())
    }

    /// Logs (INFO) that the demand applied now comes from another writer: at most once a
    /// second, with the number of changes, so writers taking turns cannot flood the log.
    fn note_demand_writer(&mut self, writer: WriterId) {
        if self.demand_writer == Some(writer) {
            return;
        }
        let previous = self.demand_writer.replace(writer);
        self.demand_writer_changes += 1;
        let now = std::time::Instant::now();
        if self
            .demand_writer_logged
            .is_some_and(|t| now.saturating_duration_since(t) < std::time::Duration::from_secs(1))
        {
            return;
        }
        self.demand_writer_logged = Some(now);
        tracing::info!(
            writer = %writer,
            previous = %previous.map(|w| w.to_string()).unwrap_or_else(|| "none".into()),
            changes = std::mem::take(&mut self.demand_writer_changes),
            "force_demand: applying demands of another writer"
        );
    }

    /// Lockstep: continues from `h`, the state a killed controller last published, if
    /// this controller has not stepped yet (a restart); a running one ignores it. The
    /// state is checked like any input: a spool the plant would refuse, a non-finite
    /// velocity or a demand beyond the pilot's limit is rejected and counted.
    fn restore(&mut self, h: StateSnapshot) -> Result<(), Rejection> {
        let g = &mut self.held;
        let max = self.valve.law().params().max_demand();
        let s = secs(h.stamp_ns);
        let r = g
            .value(
                "spool_position",
                h.spool_position,
                -MAX_VALVE_COMMAND,
                MAX_VALVE_COMMAND,
            )
            .and_then(|_| g.value("spool_velocity", h.spool_velocity, -1e3, 1e3))
            .and_then(|_| g.value("set_force", h.set_force, -1e6, 1e6))
            .and_then(|_| g.value("demand", h.demand, 0.0, max))
            .and_then(|_| g.value("header.stamp", s, 0.0, f64::MAX));
        g.record(s, r)?;
        if self.cfg.node.mode != TimingMode::Lockstep || self.last_done.is_some() {
            return Ok(());
        }
        tracing::debug!(held_step_s = s, "controller_state_held received");
        self.held_replayed = (
            self.held_replayed.0 + 1,
            self.held_replayed.1.min(h.stamp_ns),
        );
        if self.held_newest.is_none_or(|n| n.stamp_ns <= h.stamp_ns) {
            self.held_newest = Some(h);
        }
        self.restore_if_awaited();
        Ok(())
    }

    /// Lockstep, not yet stepped: restores from the newest held state if it is the one of
    /// the step the plant waits on or of the step before (the trigger known); a state
    /// ahead of the plant's step is dropped. `true` when restored.
    fn restore_if_awaited(&mut self) -> bool {
        let (trigger, Some(h)) = (self.trigger(), self.held_newest) else {
            return false;
        };
        if trigger == i64::MIN || self.last_done.is_some() {
            return false;
        }
        if h.stamp_ns > trigger {
            // A state ahead of the plant: a plant restarted from t = 0 (its run starts
            // over, and so does this controller's).
            tracing::warn!(
                held_step_s = secs(h.stamp_ns),
                plant_step_s = secs(trigger),
                "controller_state_held is ahead of the plant's step: not restored"
            );
            self.held_newest = None;
            return false;
        }
        let dt = brake_node::timing::nanos_of_secs(self.cfg.integration.step);
        if trigger - h.stamp_ns > dt {
            return false;
        }
        self.apply_restore(h, trigger);
        true
    }

    /// Continues from the held state `h` while the plant waits at `trigger` [ns]: the
    /// spool state, the last command and the demand.
    fn apply_restore(&mut self, h: StateSnapshot, trigger: i64) {
        let s = secs(h.stamp_ns);
        self.valve.set_state(brake_controller::valve::SpoolState {
            position: h.spool_position,
            velocity: h.spool_velocity,
        });
        self.last_done = Some(h.stamp_ns);
        self.last_valid_spool = Some(h.spool_position);
        self.last_command = Some(ControllerOutput::Command {
            stamp_ns: h.stamp_ns,
            spool_position: h.spool_position,
            set_force: h.set_force,
            mode: h.mode,
        });
        self.last_state = Some(ControllerOutput::State(h));
        if self.latest_demand.0 < h.stamp_ns {
            self.latest_demand = (h.stamp_ns, h.demand);
        }
        self.restored_from = Some(h.stamp_ns);
        self.restore_wait_since = None;
        self.held_newest = None;
        // The state went out, its command did not: answer that step from it.
        self.answer_restored = h.stamp_ns == trigger;
        let dt = brake_node::timing::nanos_of_secs(self.cfg.integration.step);
        let exact = (0..=dt).contains(&(trigger - h.stamp_ns));
        let message = format!(
            "restored from the controller state of step t = {s} s (spool {:e} m, {:e} m/s){}",
            h.spool_position,
            h.spool_velocity,
            if exact {
                String::new()
            } else {
                format!(
                    "; the plant waits at t = {} s, more than one step later: this run departs from an unbroken one",
                    secs(trigger)
                )
            }
        );
        let level = if exact { Level::Ok } else { Level::Warn };
        if exact {
            tracing::info!("{message}");
        } else {
            tracing::warn!("{message}");
        }
        let mut d = Diagnostic::new(level, message);
        d.values = vec![
            ("restored_step_s".into(), s.to_string()),
            ("plant_step_s".into(), secs(trigger).to_string()),
            ("held_received".into(), self.held_replayed.0.to_string()),
            (
                "held_oldest_step_s".into(),
                secs(self.held_replayed.1.min(h.stamp_ns)).to_string(),
            ),
            ("spool_position".into(), format!("{:e}", h.spool_position)),
            ("spool_velocity".into(), format!("{:e}", h.spool_velocity)),
        ];
        self.pending.push(ControllerOutput::Diagnostic(d));
    }

    /// The latest sample's stamp of the signal that triggers a lockstep step.
    fn trigger(&self) -> i64 {
        match self.cfg.mode {
            ControlMode::Hydromechanical => self.latest_force.0,
            ControlMode::OpenLoop => self.latest_pressure.0,
        }
    }

    /// Lockstep: whether a first trigger past t = 0 must still wait for a held state at
    /// wall time `wall_ns`; once `node.restore_wait` has passed without one, reports ERROR
    /// and lets the step go on from the released spool.
    fn awaits_restore(&mut self, wall_ns: i64) -> bool {
        if self.cfg.node.mode != TimingMode::Lockstep
            || self.last_done.is_some()
            || self.restore_given_up
            || self.restore_if_awaited()
        {
            return false;
        }
        let trigger = self.trigger();
        let wait = self.cfg.node.restore_wait;
        if trigger == i64::MIN || (trigger <= 0 && self.held_newest.is_none()) {
            return false;
        }
        if wait > 0.0 {
            let since = *self.restore_wait_since.get_or_insert(wall_ns);
            if wall_ns - since < brake_node::timing::nanos_of_secs(wait) {
                return true;
            }
        }
        // No wait, or it is over without the awaited step's state: the newest one held
        // (with a WARN that the run departs), else the released spool.
        if let Some(h) = self.held_newest {
            self.apply_restore(h, trigger);
            return false;
        }
        if wait <= 0.0 {
            return false;
        }
        let t = secs(trigger);
        let message = format!(
            "started in a lockstep run at t = {t} s and no controller_state_held came within {wait} s: continuing from the released spool (this run departs from an unbroken one)"
        );
        tracing::error!("{message}");
        let mut d = Diagnostic::new(Level::Error, message);
        d.values = vec![("sim_time_s".into(), t.to_string())];
        self.pending.push(ControllerOutput::Diagnostic(d));
        self.restore_given_up = true;
        false
    }

    /// The state after the last step, for `controller_state`.
    fn snapshot(&self, c: &ControllerOutput) -> Option<ControllerOutput> {
        let ControllerOutput::Command {
            stamp_ns,
            set_force,
            mode,
            ..
        } = *c
        else {
            return None;
        };
        let s = self.valve.state();
        Some(ControllerOutput::State(StateSnapshot {
            stamp_ns,
            spool_position: s.position,
            spool_velocity: s.velocity,
            set_force,
            mode,
            demand: self.demand_override.unwrap_or(self.latest_demand.1),
        }))
    }

    /// The stamp the lockstep loop can answer now, if any.
    fn ready(&self) -> Option<i64> {
        let trigger = self.trigger();
        if trigger == i64::MIN || Some(trigger) <= self.last_done {
            return None;
        }
        if self.cfg.node.wait_for_demand && self.latest_demand.0 < trigger {
            return None;
        }
        Some(trigger)
    }

    fn step(&mut self, stamp_ns: i64) -> ControllerOutput {
        let fb = Feedback {
            supporting_force: self.latest_force.1,
            pressure: self.latest_pressure.1,
        };
        // The deadman's emergency demand, set only in real time: lockstep runs the last demand.
        let demand = self.demand_override.unwrap_or(self.latest_demand.1);
        let s = self.valve.step(
            demand,
            &fb,
            self.cfg.integration.step,
            self.cfg.integration.substeps,
        );
        self.steps += 1;
        self.last_done = Some(stamp_ns);
        let mode = match self.cfg.mode {
            ControlMode::Hydromechanical => brake_msgs::ValveCommand::MODE_HYDROMECHANICAL,
            ControlMode::OpenLoop => brake_msgs::ValveCommand::MODE_OPEN_LOOP,
        };
        let set_force = self.valve.law().set_force(demand);
        let c = if valid_spool(s.position) && s.velocity.is_finite() && set_force.is_finite() {
            if self.output_fallback {
                self.leave_output_fallback(stamp_ns);
            }
            self.last_valid_spool = Some(s.position);
            ControllerOutput::Command {
                stamp_ns,
                spool_position: s.position,
                set_force,
                mode,
            }
        } else {
            // Never publish it: hold a safe position and restart the spool there, so a NaN
            // does not stay in the integrator.
            let y = self.hold_position(demand, stamp_ns);
            self.valve.set_state(brake_controller::valve::SpoolState {
                position: y,
                velocity: 0.0,
            });
            self.note_invalid_output(stamp_ns, s.position, set_force);
            ControllerOutput::Command {
                stamp_ns,
                spool_position: y,
                set_force: if set_force.is_finite() {
                    set_force
                } else {
                    0.0
                },
                mode: brake_msgs::ValveCommand::MODE_SAFE_FALLBACK,
            }
        };
        self.last_command = Some(c.clone());
        c
    }

    /// Where the spool is held when the law's output is invalid: the nominal plant's
    /// feedforward position for the demand (the latency fallback's), the release position
    /// for zero demand, else the last valid command, else centred.
    fn hold_position(&mut self, demand: f64, now_ns: i64) -> f64 {
        let law = self.valve.law();
        let candidate = if demand > 0.0 {
            self.supervisor
                .estimate_for(demand, now_ns)
                .map(|e| e.feedforward_spool)
        } else {
            Some(law.static_position(0.0, 0.0))
        };
        candidate
            .filter(|y| valid_spool(*y))
            .or(self.last_valid_spool)
            .unwrap_or(0.0)
    }

    /// Counts an invalid law output and reports it: one ERROR log line and `/diagnostics`
    /// status when the fallback starts, then at most one a second with the count.
    fn note_invalid_output(&mut self, stamp_ns: i64, spool: f64, set_force: f64) {
        self.invalid_outputs += 1;
        self.invalid_unlogged += 1;
        let now = std::time::Instant::now();
        let due = !self.output_fallback
            || self
                .invalid_logged
                .is_none_or(|t| now.saturating_duration_since(t) >= Duration::from_secs(1));
        self.output_fallback = true;
        if !due {
            return;
        }
        self.invalid_logged = Some(now);
        let count = std::mem::take(&mut self.invalid_unlogged);
        let message = format!(
            "control law output invalid at step time {:.6} s: spool position {spool:e} m              (valve_command accepts finite values within +-{MAX_VALVE_COMMAND} m), set force              {set_force:e} N; holding the safe-fallback spool position",
            secs(stamp_ns)
        );
        tracing::error!(
            count_since_last_report = count,
            total = self.invalid_outputs,
            "{message}"
        );
        self.pending.push(ControllerOutput::Diagnostic(Diagnostic {
            level: Level::Error,
            message,
            values: vec![
                ("spool_position".into(), format!("{spool:e}")),
                ("step_time_s".into(), format!("{:.6}", secs(stamp_ns))),
                ("count_since_last_report".into(), count.to_string()),
                ("invalid_outputs".into(), self.invalid_outputs.to_string()),
            ],
        }));
    }

    fn leave_output_fallback(&mut self, stamp_ns: i64) {
        self.output_fallback = false;
        let message = format!(
            "control law output valid again at step time {:.6} s: loop closed",
            secs(stamp_ns)
        );
        tracing::info!(total = self.invalid_outputs, "{message}");
        self.pending.push(ControllerOutput::Diagnostic(Diagnostic {
            level: Level::Ok,
            message,
            values: vec![("invalid_outputs".into(), self.invalid_outputs.to_string())],
        }));
    }

    /// Publishes the statuses the last step left; `false` when the outputs closed.
    fn flush(&mut self, io: &mut ControllerLoopIo<'_>) -> bool {
        self.pending.drain(..).all(|o| io.emit(o))
    }

    /// The topic the law feeds back and the stamp of its latest accepted sample.
    fn feedback_topic(&self) -> (&'static str, i64) {
        match self.cfg.mode {
            ControlMode::Hydromechanical => ("supporting_force", self.latest_force.0),
            ControlMode::OpenLoop => ("pressure", self.latest_pressure.0),
        }
    }

    /// Real-time step at `now_ns`: the law, unless the feedback is stale (never received,
    /// or older than the delay margin at the operating point) or the window of recent
    /// delays has come too close to the margin, in which case the spool is held at the
    /// model's feedforward position; `None` (no command) when the plant is lost.
    fn step_supervised(&mut self, now_ns: i64) -> Option<ControllerOutput> {
        let started = *self.started_ns.get_or_insert(now_ns);
        let n = &self.cfg.node;
        let since = |t: i64| now_ns.saturating_sub(t).max(0) as f64 * 1e-9;
        // A demand is a setpoint and holds; only a configured deadman replaces it.
        self.demand_override = (n.demand_deadman > 0.0
            && since(self.demand_received_ns.unwrap_or(started)) > n.demand_deadman)
            .then_some(n.emergency_demand);
        let demand = self.demand_override.unwrap_or(self.latest_demand.1);
        let (_, stamp) = self.feedback_topic();
        let never = stamp == i64::MIN;
        let age = since(if never { started } else { stamp });
        self.feedback_age = age;
        if age > n.feedback_lost_age {
            if !matches!(self.health, FeedbackHealth::Lost { .. }) {
                // Resume from the feedforward position when the plant is back, not from
                // wherever the law drifted without feedback.
                let y = self.hold_position(demand, now_ns);
                self.valve.set_state(brake_controller::valve::SpoolState {
                    position: y,
                    velocity: 0.0,
                });
            }
            // Solves of misses still arrive while nothing is commanded.
            self.supervisor.cache.pump(now_ns);
            self.health = FeedbackHealth::Lost { age, never };
            self.last_command = None;
            return None;
        }
        // mu from the measured pressure and F_S, while both are as fresh as the lost age.
        let fresh = |t: i64| t != i64::MIN && since(t) <= n.feedback_lost_age;
        let mu = (fresh(self.latest_force.0) && fresh(self.latest_pressure.0))
            .then(|| {
                brake_controller::friction_estimate::estimate_friction(
                    &self.cfg.open_loop,
                    self.latest_pressure.1,
                    self.latest_force.1,
                )
            })
            .flatten();
        let period = self.cfg.integration.step;
        // Never received is no delay to measure: kept out of the window, so the first
        // fresh sample closes the loop at once.
        let state = if never {
            self.supervisor.update_estimate(demand, now_ns);
            self.supervisor.state
        } else {
            self.supervisor.observe(age, period, now_ns, demand, mu)
        };
        let stale = never
            || self
                .supervisor
                .margin()
                .is_some_and(|m| latency::effective_delay(age, period) > m);
        self.health = if stale {
            FeedbackHealth::Stale { age, never }
        } else {
            FeedbackHealth::Fresh
        };
        let normal = self.step(now_ns);
        if state != latency::LatencyState::Fallback && !stale {
            return Some(normal);
        }
        let y = self.hold_position(demand, now_ns);
        self.valve.set_state(brake_controller::valve::SpoolState {
            position: y,
            velocity: 0.0,
        });
        let c = ControllerOutput::Command {
            stamp_ns: now_ns,
            spool_position: y,
            set_force: self.valve.law().set_force(demand),
            mode: brake_msgs::ValveCommand::MODE_SAFE_FALLBACK,
        };
        self.last_command = Some(c.clone());
        Some(c)
    }

    /// What the supervision report is about; a change of it is reported at once.
    fn supervision_key(&self) -> (latency::LatencyState, u8, bool) {
        (
            self.supervisor.state,
            self.health.kind(),
            self.demand_override.is_some(),
        )
    }

    /// The `/diagnostics` status of the real-time supervision: feedback health, latency
    /// state and the deadman, worst level first, with the window's figures.
    fn latency_report(&mut self) -> ControllerOutput {
        let (topic, _) = self.feedback_topic();
        let period = self.cfg.integration.step;
        let s = &self.supervisor;
        let margin = s.margin().unwrap_or(f64::NAN);
        let mu = s.friction();
        let ms = |x: f64| format!("{:.3}", x * 1e3);
        let aged = |age: f64, never: bool| {
            if never {
                format!("never received ({age:.3} s since start)")
            } else {
                format!("{} ms old", ms(age))
            }
        };
        let mut parts: Vec<(Level, String)> = Vec::new();
        match self.health {
            FeedbackHealth::Lost { age, never } => parts.push((
                Level::Error,
                format!(
                    "plant lost: {topic} {} (node.feedback_lost_age {} s): not commanding the valve",
                    aged(age, never),
                    self.cfg.node.feedback_lost_age
                ),
            )),
            // Before any feedback there is no operating point, so no margin to name.
            FeedbackHealth::Stale { age, never: true } => parts.push((
                Level::Error,
                format!(
                    "{topic} {}: no feedback to close the loop on; holding the feedforward spool position",
                    aged(age, true),
                ),
            )),
            FeedbackHealth::Stale { age, never: false } => parts.push((
                Level::Error,
                format!(
                    "{topic} {}: beyond the {} ms delay margin at mu {mu:.2} (effective delay {} ms); holding the feedforward spool position",
                    aged(age, false),
                    ms(margin),
                    ms(latency::effective_delay(age, period)),
                ),
            )),
            FeedbackHealth::Fresh => {}
        }
        if !matches!(self.health, FeedbackHealth::Lost { .. }) {
            let d = s.delay_stats();
            match s.state {
                latency::LatencyState::Normal => {}
                latency::LatencyState::Warning => parts.push((
                    Level::Warn,
                    format!(
                        "feedback delay approaching the delay margin: p99 {} ms of {} ms",
                        ms(d.p99),
                        ms(margin)
                    ),
                )),
                latency::LatencyState::Fallback => parts.push((
                    Level::Error,
                    format!(
                        "feedback delay too close to the delay margin (p99 {} ms of {} ms, {:.2} of the margin at each tick, over the last {} s): holding the feedforward spool position",
                        ms(d.p99),
                        ms(margin),
                        s.share_stats().p99,
                        self.cfg.node.latency_window
                    ),
                )),
            }
        }
        if let Some(e) = self.demand_override {
            parts.push((
                Level::Error,
                format!(
                    "force_demand: none accepted for over node.demand_deadman = {} s: applying the emergency demand {e} N",
                    self.cfg.node.demand_deadman
                ),
            ));
        }
        let level = parts.iter().map(|p| p.0).max().unwrap_or(Level::Ok);
        let message = if parts.is_empty() {
            "feedback fresh, delay within limits".to_string()
        } else {
            parts
                .into_iter()
                .map(|p| p.1)
                .collect::<Vec<_>>()
                .join("; ")
        };
        let (age_ms, never) = match self.health {
            FeedbackHealth::Fresh => (ms(self.feedback_age), false),
            FeedbackHealth::Stale { age, never } | FeedbackHealth::Lost { age, never } => {
                (ms(age), never)
            }
        };
        let d = s.delay_stats();
        let a = s.age_stats();
        ControllerOutput::Diagnostic(Diagnostic {
            level,
            message,
            values: vec![
                ("feedback_topic".into(), topic.into()),
                ("feedback_age_ms".into(), age_ms),
                ("feedback_never_received".into(), never.to_string()),
                ("feedback_delay_ms".into(), ms(s.last_delay)),
                ("delay_p50_ms".into(), ms(d.p50)),
                ("delay_p99_ms".into(), ms(d.p99)),
                ("delay_max_ms".into(), ms(d.max)),
                // What the latency state is judged on (thresholds node.latency_*_fraction).
                (
                    "delay_p99_share_of_margin".into(),
                    format!("{:.3}", s.share_stats().p99),
                ),
                ("feedback_age_p50_ms".into(), ms(a.p50)),
                ("feedback_age_p99_ms".into(), ms(a.p99)),
                ("feedback_age_max_ms".into(), ms(a.max)),
                ("window_ticks".into(), s.window_len().to_string()),
                ("delay_margin_ms".into(), ms(margin)),
                ("friction_estimate".into(), format!("{mu:.3}")),
                (
                    "friction_source".into(),
                    if s.friction_estimated() {
                        "estimated"
                    } else {
                        "nominal"
                    }
                    .into(),
                ),
                (
                    "demand_n".into(),
                    format!("{}", self.demand_override.unwrap_or(self.latest_demand.1)),
                ),
            ],
        })
    }

    /// Applies a new config from `ros2 param set`, keeping the spool where it is.
    fn reconfigure(&mut self, cfg: ControllerNodeConfig) -> anyhow::Result<()> {
        // A change of timing mode restarts the loop's pacing anyway: margins solved afresh.
        let fresh = if cfg.node.mode != self.cfg.node.mode {
            Some(margin_cache(&cfg)?)
        } else {
            None
        };
        let spool = self.valve.state();
        self.valve = ValveController::new(cfg.law_params())?;
        self.valve.set_state(spool);
        if self.output_fallback || !valid_spool(spool.position) || !spool.velocity.is_finite() {
            // Start the new law from its own static position for the current signals.
            let law = self.valve.law();
            let fb = Feedback {
                supporting_force: self.latest_force.1,
                pressure: self.latest_pressure.1,
            };
            let y =
                law.static_position(law.set_force(self.latest_demand.1), law.feedback_force(&fb));
            self.valve.set_state(brake_controller::valve::SpoolState {
                position: if valid_spool(y) { y } else { 0.0 },
                velocity: 0.0,
            });
        }
        // The solver (its worker thread) stays; for a new law only the current operating
        // point is solved here, the rest of the nominal range by the solver.
        let old = std::mem::replace(
            &mut self.supervisor,
            latency::LatencySupervisor::new(
                ControllerParams::default(),
                cfg.latency_limits(),
                cfg.node.nominal_friction_coefficient,
            ),
        );
        // The new supervisor starts at the nominal mu (its friction filter restarts).
        let mu = cfg.node.nominal_friction_coefficient;
        let cache = if let Some(c) = fresh {
            c
        } else {
            let mut cache = old.cache;
            if cache.relaw(cfg.law_params()) && cfg.node.mode == TimingMode::RealTime {
                cache.presolve_in_background(
                    self.demand_override.unwrap_or(self.latest_demand.1),
                    mu,
                );
            }
            cache
        };
        self.supervisor = latency::LatencySupervisor::with_cache(
            cache,
            cfg.latency_limits(),
            cfg.node.nominal_friction_coefficient,
        );
        self.quarantine.set_settings(cfg.node.quarantine);
        self.cfg = cfg;
        Ok(())
    }

    fn summary(&self) -> ControllerSummary {
        let g = [&self.demand, &self.force, &self.pressure, &self.held];
        ControllerSummary {
            steps: self.steps,
            accepted: g.iter().map(|g| g.accepted).sum(),
            rejected: g.iter().map(|g| g.rejected_total()).sum(),
            invalid_outputs: self.invalid_outputs,
        }
    }
}

/// The margin cache of a new node: lockstep solves on demand, synchronously (no supervisor
/// runs there; only the invalid-output hold asks, and its answer must be reproducible);
/// real time pre-solves the nominal mu over the demand range here, before the loop runs,
/// and solves misses on a worker thread (`margin`).
pub fn margin_cache(cfg: &ControllerNodeConfig) -> anyhow::Result<margin::MarginCache> {
    if cfg.node.mode == TimingMode::Lockstep {
        return Ok(margin::MarginCache::new(cfg.law_params()));
    }
    let solver = margin::ThreadSolver::spawn()
        .map_err(|e| anyhow::anyhow!("starting the margin solver thread: {e}"))?;
    let mut cache = margin::MarginCache::with_solver(cfg.law_params(), Box::new(solver));
    let t0 = std::time::Instant::now();
    let n = cache.presolve(cfg.node.nominal_friction_coefficient);
    tracing::info!(
        "delay margins pre-solved for {n} demand buckets at mu {} (the bound) in {:.3} s; mu {} follows on the solver thread",
        brake_controller::friction_estimate::PLAUSIBLE_FRICTION.1,
        t0.elapsed().as_secs_f64(),
        cfg.node.nominal_friction_coefficient
    );
    Ok(cache)
}

fn secs(ns: i64) -> f64 {
    ns as f64 * 1e-9
}

/// What the controller loop runs on: [`LoopIo`] on its inputs and outputs. The DDS shell
/// implements it on subscriptions it `take`s from directly (no async stream, no extra
/// thread hop); [`run`] uses [`brake_node::driver::ChannelIo`] for tests.
pub type ControllerLoopIo<'a> = dyn LoopIo<ControllerInput, ControllerOutput> + 'a;

/// Loop timing measured in real-time mode, reported on `/diagnostics` once a second.
#[derive(Debug, Clone, Default)]
pub struct LoopStats {
    /// Age of the feedback each step acted on (step time minus the sample's stamp) [ns],
    /// since start (`/diagnostics` reports the recent window's instead).
    pub feedback_age: Histogram,
    /// How late each tick woke after its deadline [ns] (wall clock only).
    pub wake_late: Histogram,
    /// Periods that passed without a step.
    pub missed: u64,
    pub ticks: u64,
}

impl LoopStats {
    /// The figures as `/diagnostics` key/values (times in ms).
    pub fn values(&self) -> Vec<(String, String)> {
        let ms = |ns: i64| format!("{:.4}", ns as f64 * 1e-6);
        // The feedback age's figures come from the supervisor's recent window instead.
        vec![
            ("ticks".into(), self.ticks.to_string()),
            ("missed_periods".into(), self.missed.to_string()),
            (
                "wake_late_p99_ms".into(),
                ms(self.wake_late.quantile_ns(0.99)),
            ),
            ("wake_late_max_ms".into(), ms(self.wake_late.max_ns())),
        ]
    }
}

/// Reports a rejected sample on `/diagnostics` with the running counts: at most one log
/// line and status per (topic, reason) per second.
fn report(io: &mut ControllerLoopIo<'_>, st: &mut State, e: &Rejection) -> bool {
    let s = st.summary();
    let counts = (s.accepted, s.rejected);
    brake_node::driver::report(io, &mut st.log, counts, e, ControllerOutput::Diagnostic)
}

/// Accepts one input judged against `clock`, or reports its rejection; a writer whose
/// samples are all rejected, many a second, is quarantined. `None` when the outputs
/// closed, else whether the input was accepted.
fn admit(
    io: &mut ControllerLoopIo<'_>,
    st: &mut State,
    input: ControllerInput,
    now_ns: Option<i64>,
    clock: NodeClock,
) -> Option<bool> {
    let writer = input.writer();
    match st.accept(input, now_ns, clock) {
        Ok(()) => {
            if let Some(w) = writer {
                st.quarantine.accepted(w, std::time::Instant::now());
            }
            Some(true)
        }
        Err(e) => {
            if !report(io, st, &e) {
                return None;
            }
            let verdict =
                writer.and_then(|w| st.quarantine.rejected(w, &e, std::time::Instant::now()));
            if let Some(q) = verdict {
                if !io.emit(ControllerOutput::Diagnostic(q.report()))
                    || !io.emit(ControllerOutput::Quarantine(q))
                {
                    return None;
                }
            }
            Some(false)
        }
    }
}

/// How long a blocking wait lasts before the loop looks at parameter updates again.
const IDLE: Duration = Duration::from_millis(100);

/// Runs the controller loop on the calling thread until the inputs close: lockstep (one
/// step per trigger sample, answered at once) or real time (one step per period, with the
/// newest inputs). Meant for a dedicated thread; see [`LoopIo`].
pub fn run_loop(
    cfg: ControllerNodeConfig,
    io: &mut ControllerLoopIo<'_>,
    updates: watch::Receiver<ControllerNodeConfig>,
    wall_clock: fn() -> i64,
    use_sim_time: bool,
) -> anyhow::Result<(ControllerSummary, LoopStats)> {
    let margins = margin_cache(&cfg)?;
    run_loop_with(cfg, margins, io, updates, wall_clock, use_sim_time)
}

/// [`run_loop`] on margins prepared with [`margin_cache`] (the DDS shell solves them before
/// it joins the graph, so peers never meet a node that is not yet looping).
pub fn run_loop_with(
    cfg: ControllerNodeConfig,
    margins: margin::MarginCache,
    io: &mut ControllerLoopIo<'_>,
    mut updates: watch::Receiver<ControllerNodeConfig>,
    wall_clock: fn() -> i64,
    use_sim_time: bool,
) -> anyhow::Result<(ControllerSummary, LoopStats)> {
    let mut st = State::with_margins(cfg, margins)?;
    let mut stats = LoopStats::default();
    let mut timing: Option<Pace> = None;
    let mut buf = Vec::with_capacity(64);
    let how = st.cfg.node.realtime.apply_to_current_thread();
    tracing::info!("controller loop thread: {how}");
    loop {
        if updates.has_changed().unwrap_or(false) {
            let new = updates.borrow_and_update().clone();
            if new.node.mode != st.cfg.node.mode || new.integration.step != st.cfg.integration.step
            {
                timing = None;
            }
            if let Err(e) = st.reconfigure(new) {
                tracing::error!("reconfiguration failed, keeping the old law: {e:#}");
            }
        }
        buf.clear();
        let go_on = match st.cfg.node.mode {
            TimingMode::Lockstep => lockstep_round(&mut st, io, &mut buf, wall_clock),
            TimingMode::RealTime => {
                let period_ns = brake_node::timing::nanos_of_secs(st.cfg.integration.step);
                // A backlog of /clock readings is one late step, not a burst of them.
                let t = timing.get_or_insert_with(|| {
                    let spin_ns = brake_node::timing::nanos_of_secs(st.cfg.node.realtime.spin);
                    Pace::new(period_ns, spin_ns, use_sim_time)
                });
                match next_period(&mut st, io, &mut buf, t, &mut stats, wall_clock) {
                    Period::Closed => false,
                    Period::NotYet => true,
                    Period::Due { now_ns, .. } => real_time_step(&mut st, io, &mut stats, now_ns),
                }
            }
        };
        if !go_on {
            break;
        }
    }
    Ok((st.summary(), stats))
}

/// One lockstep round: takes the inputs that arrived (waiting at most [`IDLE`]) and answers
/// each trigger sample with a step, or a repeated trigger with the last command again.
/// `false` when the inputs or outputs closed.
fn lockstep_round(
    st: &mut State,
    io: &mut ControllerLoopIo<'_>,
    buf: &mut Vec<ControllerInput>,
    wall_clock: fn() -> i64,
) -> bool {
    if !io.wait(IDLE, buf) {
        return false;
    }
    for input in buf.drain(..) {
        if matches!(input, ControllerInput::Clock { .. }) {
            continue;
        }
        // Only the signal that triggers a step may ask for the answer again.
        let repeat = match (&input, st.cfg.mode) {
            (ControllerInput::SupportingForce { stamp_ns, .. }, ControlMode::Hydromechanical)
            | (ControllerInput::Pressure { stamp_ns, .. }, ControlMode::OpenLoop) => {
                Some(*stamp_ns) == st.last_done
            }
            _ => false,
        };
        let (now, clock) = st.lockstep_clock(wall_clock());
        match admit(io, st, input, now, clock) {
            None => return false,
            Some(false) => continue,
            Some(true) => {}
        }
        if !st.flush(io) {
            return false;
        }
        // A repeated trigger (the plant resent its step): the last state and command
        // again. Each write carries a heartbeat, so a lost sample of either is repaired
        // within the resend pause, not the next periodic heartbeat (up to 1 s).
        if repeat {
            if !repeat_last(st, io) {
                return false;
            }
            continue;
        }
        if step_ready(st, io, wall_clock).is_none() {
            return false;
        }
    }
    // A controller waiting for its held state steps once the wait is over, input or not.
    step_ready(st, io, wall_clock).is_some()
}

/// Sends the last state and command again (lockstep). `false` when the outputs closed.
fn repeat_last(st: &State, io: &mut ControllerLoopIo<'_>) -> bool {
    [st.last_state.clone(), st.last_command.clone()]
        .into_iter()
        .flatten()
        .all(|o| io.emit(o))
}

/// Answers every lockstep step that is ready: the state, then the command. `None` when
/// the outputs closed.
fn step_ready(
    st: &mut State,
    io: &mut ControllerLoopIo<'_>,
    wall_clock: fn() -> i64,
) -> Option<()> {
    if st.awaits_restore(wall_clock()) {
        return Some(());
    }
    if !st.flush(io) {
        return None;
    }
    // Restored at the step the plant waits on: the killed controller had published its
    // state, the command may be lost with it; send it (again).
    if std::mem::take(&mut st.answer_restored) && !repeat_last(st, io) {
        return None;
    }
    while let Some(stamp) = st.ready() {
        let c = st.step(stamp);
        if let Some(snap) = st.snapshot(&c) {
            st.last_state = Some(snap.clone());
            if !io.emit(snap) {
                return None;
            }
        }
        if !io.emit(c) || !st.flush(io) {
            return None;
        }
    }
    Some(())
}

/// Waits for the next period (the wall-clock deadline, or a /clock past it) and accepts
/// the inputs that arrived meanwhile, judged against that clock.
fn next_period(
    st: &mut State,
    io: &mut ControllerLoopIo<'_>,
    buf: &mut Vec<ControllerInput>,
    pace: &mut Pace,
    stats: &mut LoopStats,
    wall_clock: fn() -> i64,
) -> Period {
    let period = pace.next(io, buf, IDLE, wall_clock, |io, input, now| {
        if let ControllerInput::Clock { stamp_ns } = input {
            return Taken::Clock(stamp_ns);
        }
        let (now_ns, clock) = match now {
            Now::Wall(t) => (Some(t), NodeClock::wall(secs(t))),
            Now::Sim { now_ns, wall_ns } => {
                (now_ns, NodeClock::sim(now_ns.map(secs), secs(wall_ns)))
            }
        };
        match admit(io, st, input, now_ns, clock) {
            None => Taken::Stop,
            Some(_) => Taken::Taken,
        }
    });
    if let Period::Due {
        missed, late_ns, ..
    } = period
    {
        if let Some(late) = late_ns {
            stats.wake_late.record(late);
        }
        stats.missed += missed;
    }
    period
}

/// One real-time step at `now` [ns] under the latency supervisor, and its report on
/// `/diagnostics` once a second, or at once when the level rises
/// ([`brake_node::diagnostics::StatusGate`]). `false` when the
/// outputs closed.
fn real_time_step(
    st: &mut State,
    io: &mut ControllerLoopIo<'_>,
    stats: &mut LoopStats,
    now: i64,
) -> bool {
    stats.ticks += 1;
    let trigger = match st.cfg.mode {
        ControlMode::Hydromechanical => st.latest_force.0,
        ControlMode::OpenLoop => st.latest_pressure.0,
    };
    if trigger != i64::MIN {
        stats.feedback_age.record(now - trigger);
    }
    let before = st.supervision_key();
    // No command while the plant is lost: the plant's own watchdog takes over when
    // valve_command stops (docs/fail_safe.md, "Controller side").
    if let Some(c) = st.step_supervised(now) {
        if !io.emit(c) {
            return false;
        }
    }
    if !st.flush(io) {
        return false;
    }
    let changed = st.supervision_key() != before;
    if changed || st.status_gate.due(now) {
        let mut r = st.latency_report();
        // "Plant lost" (no commands) ranks above "feedback stale" (fallback), both ERROR.
        let rank = st.health.kind();
        if let ControllerOutput::Diagnostic(d) = &mut r {
            // A state flapping at the loop's rate (feedback ages jittering around the
            // margin on a loaded host) must not flood /diagnostics or the log.
            let Some(held) = st.status_gate.admit_ranked(now, d.level, rank, changed) else {
                return true;
            };
            if changed || held > 0 {
                match d.level {
                    Level::Ok => tracing::info!(changes_held = held, "{}", d.message),
                    Level::Warn => tracing::warn!(changes_held = held, "{}", d.message),
                    _ => tracing::error!(changes_held = held, "{}", d.message),
                }
            }
            d.values.extend(stats.values());
            d.values.push(("changes_held".into(), held.to_string()));
        }
        if !io.emit(r) {
            return false;
        }
    }
    true
}

/// Runs the controller until its input channel closes: [`run_loop`] on a blocking thread,
/// fed and drained through the channels of `io`, on the wall clock.
pub async fn run(cfg: ControllerNodeConfig, io: ControllerIo) -> anyhow::Result<ControllerSummary> {
    run_with_clock(cfg, io, false).await
}

/// [`run`], with `use_sim_time`: real-time mode then takes its time, for stamps, input ages
/// and periods, from `ControllerInput::Clock` (`/clock`) instead of the wall clock.
pub async fn run_with_clock(
    cfg: ControllerNodeConfig,
    io: ControllerIo,
    use_sim_time: bool,
) -> anyhow::Result<ControllerSummary> {
    let ControllerIo {
        inputs,
        outputs,
        updates,
        wall_clock,
    } = io;
    brake_node::driver::run_on_channels("controller", inputs, outputs, move |chan| {
        run_loop(cfg, chan, updates, wall_clock, use_sim_time).map(|(s, _)| s)
    })
    .await
}

#[cfg(test)]
mod demand_mapping_tests {
    use super::*;

    #[test]
    fn denormal_and_sub_newton_demands_are_a_release() {
        for f in [5e-324, f64::MIN_POSITIVE, 1e-9, 0.999_999] {
            assert_eq!(effective_demand(f), 0.0, "{f:e}");
        }
        assert_eq!(effective_demand(0.0), 0.0);
        for f in [1.0, 1570.8] {
            assert_eq!(effective_demand(f), f);
        }
    }
}

#[cfg(test)]
mod output_check_tests {
    use super::*;
    use brake_controller::valve::SpoolState;
    use brake_msgs::ValveCommand;

    fn command(c: &ControllerOutput) -> (f64, u8) {
        match c {
            ControllerOutput::Command {
                spool_position,
                mode,
                ..
            } => (*spool_position, *mode),
            other => panic!("not a command: {other:?}"),
        }
    }

    fn errors(st: &mut State) -> Vec<Diagnostic> {
        st.pending
            .drain(..)
            .filter_map(|o| match o {
                ControllerOutput::Diagnostic(d) => Some(d),
                _ => None,
            })
            .collect()
    }

    /// A spool state gone NaN is never published: the step holds the feedforward position
    /// in MODE_SAFE_FALLBACK with an ERROR status, restarts the spool there, and the next
    /// valid output closes the loop again. (A finite state past the stroke cannot come out
    /// of a step: the rigid stops put it back.)
    #[test]
    fn an_invalid_law_output_is_held_safe_reported_and_recovers() {
        let mut st = State::new(ControllerNodeConfig::default()).unwrap();
        let demand = 1570.8;
        st.latest_demand = (0, demand);
        st.latest_force = (50_000, 1500.0);
        let (y0, mode) = command(&st.step(50_000));
        assert_eq!(mode, ValveCommand::MODE_HYDROMECHANICAL);
        assert!(valid_spool(y0) && errors(&mut st).is_empty());
        let feedforward = latency::estimate(&st.cfg.law_params(), demand, 0.38)
            .unwrap()
            .feedforward_spool;
        let bad_states = [(f64::NAN, 0.0), (0.0, f64::NAN), (0.0, f64::INFINITY)];
        for (k, (position, velocity)) in bad_states.into_iter().enumerate() {
            let bad = format!("y {position}, y' {velocity}");
            let t = 100_000 + 100_000 * k as i64;
            st.valve.set_state(SpoolState { position, velocity });
            st.latest_force = (t, 1500.0);
            let (y, mode) = command(&st.step(t));
            assert_eq!(mode, ValveCommand::MODE_SAFE_FALLBACK, "{bad}");
            assert_eq!(y, feedforward, "{bad}");
            assert_eq!(st.valve.state().position, feedforward);
            let d = errors(&mut st);
            assert_eq!(d.len(), 1, "{bad}: {d:?}");
            assert_eq!(d[0].level, Level::Error);
            assert!(d[0].message.contains("spool position"), "{}", d[0].message);
            assert_eq!(st.summary().invalid_outputs, k as u64 + 1);
            // The law runs again from the held position: valid, so the loop closes.
            st.latest_force = (t + 50_000, 1500.0);
            let (y, mode) = command(&st.step(t + 50_000));
            assert_eq!(mode, ValveCommand::MODE_HYDROMECHANICAL, "{bad}");
            assert!(valid_spool(y) && (y - feedforward).abs() < 1e-4, "{y}");
            let d = errors(&mut st);
            assert!(d.len() == 1 && d[0].level == Level::Ok, "{d:?}");
        }
    }

    /// A reconfigure while in the fallback starts the new law from its static position, so
    /// a NaN left in the spool state cannot survive it.
    #[test]
    fn a_reconfigure_in_the_fallback_restarts_the_spool_from_its_static_position() {
        let mut st = State::new(ControllerNodeConfig::default()).unwrap();
        st.latest_demand = (0, 1570.8);
        st.latest_force = (50_000, 1500.0);
        st.valve.set_state(SpoolState {
            position: f64::NAN,
            velocity: f64::NAN,
        });
        let (_, mode) = command(&st.step(50_000));
        assert_eq!(mode, ValveCommand::MODE_SAFE_FALLBACK);
        st.valve.set_state(SpoolState {
            position: f64::NAN,
            velocity: 0.0,
        });
        let mut cfg = ControllerNodeConfig::default();
        cfg.spool.damping = 1600.0;
        st.reconfigure(cfg).unwrap();
        let law = st.valve.law();
        let fb = Feedback {
            supporting_force: 1500.0,
            pressure: 0.0,
        };
        let y = law.static_position(law.set_force(1570.8), law.feedback_force(&fb));
        assert_eq!(st.valve.state().position, y);
        st.latest_force = (100_000, 1500.0);
        let (y1, mode) = command(&st.step(100_000));
        assert_eq!(mode, ValveCommand::MODE_HYDROMECHANICAL);
        assert!(valid_spool(y1));
    }

    /// Invalid outputs in a row log once, then at most once a second.
    #[test]
    fn repeated_invalid_outputs_are_reported_once_a_second() {
        let mut st = State::new(ControllerNodeConfig::default()).unwrap();
        for k in 1..=100 {
            st.valve.set_state(SpoolState {
                position: f64::NAN,
                velocity: 0.0,
            });
            st.latest_force = (k * 50_000, 0.0);
            let (y, mode) = command(&st.step(k * 50_000));
            assert_eq!(mode, ValveCommand::MODE_SAFE_FALLBACK);
            // Zero demand: held at the release position.
            assert!((y + 10.0 / 520e3).abs() < 1e-12, "{y}");
        }
        assert_eq!(errors(&mut st).len(), 1);
        assert_eq!(st.summary().invalid_outputs, 100);
    }
}

#[cfg(test)]
mod admission_tests {
    use super::*;

    /// The shipped parameter file and the defaults pass the admission check with the node's
    /// settings; the loop check takes a few ms (a `ros2 param set` runs it).
    #[test]
    fn shipped_file_and_defaults_are_admitted() {
        let text = include_str!("../../../launch_scripts/params/brake_controller.yaml");
        let cfg: ControllerNodeConfig =
            brake_params::load_ros_parameters(text, "brake_controller", "brake_controller.yaml")
                .unwrap();
        cfg.validate().unwrap();
        let d = ControllerNodeConfig::default();
        let t = std::time::Instant::now();
        let a =
            brake_controller::admission::admit(&d.law_params(), &d.admission_settings()).unwrap();
        println!("admission of the defaults in {:?}: {a:?}", t.elapsed());
        assert!((d.admission_settings().min_delay_margin - 75e-6).abs() < 1e-12);
    }

    /// A 5 ms exchange period is longer than the nominal loop's delay margin: refused.
    #[test]
    fn an_exchange_period_beyond_the_delay_margin_is_refused() {
        let mut cfg = ControllerNodeConfig::default();
        cfg.integration.step = 0.005;
        cfg.integration.substeps = 50;
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains("delay margin"), "{e}");
        cfg.integration.step = 0.001;
        cfg.integration.substeps = 10;
        cfg.validate().unwrap();
    }
}

#[cfg(test)]
mod supervision_tests {
    use super::*;
    use brake_msgs::ValveCommand;

    const DEMAND: f64 = 1570.8;
    const PERIOD_NS: i64 = 500_000;

    fn real_time(f: impl FnOnce(&mut ControllerNodeConfig)) -> State {
        let mut cfg = ControllerNodeConfig::default();
        cfg.node.mode = TimingMode::RealTime;
        cfg.integration.step = 0.5e-3;
        cfg.integration.substeps = 10;
        f(&mut cfg);
        cfg.validate().unwrap();
        // Margins solved synchronously at each new operating point: these tests are about
        // the supervision at the exact margin, not about when a worker thread answers.
        let margins = margin::MarginCache::new(cfg.law_params());
        State::with_margins(cfg, margins).unwrap()
    }

    fn mode(c: &Option<ControllerOutput>) -> Option<u8> {
        match c {
            Some(ControllerOutput::Command { mode, .. }) => Some(*mode),
            _ => None,
        }
    }

    fn report(st: &mut State) -> Diagnostic {
        match st.latency_report() {
            ControllerOutput::Diagnostic(d) => d,
            other => panic!("{other:?}"),
        }
    }

    fn demand_at(st: &mut State, t: i64, force: f64) {
        st.accept(
            ControllerInput::Demand {
                writer: Default::default(),
                stamp_ns: 0,
                force,
            },
            Some(t),
            NodeClock::wall(secs(t)),
        )
        .unwrap();
    }

    /// Feedback at `t` stamped `age_ns` earlier: F_S and the pressure of 50 bar at mu0.
    fn feedback(st: &mut State, t: i64, age_ns: i64) {
        st.latest_force = (t - age_ns, DEMAND);
        st.latest_pressure = (t - age_ns, st.cfg.open_loop.pressure_for(DEMAND));
    }

    /// Never received feedback is not an age of 0: from the first tick the spool is held at
    /// the feedforward position with an ERROR naming the topic, after
    /// `node.feedback_lost_age` the controller stops commanding, and the first fresh
    /// sample closes the loop.
    #[test]
    fn never_received_feedback_holds_then_stops_commanding_then_recovers() {
        let mut st = real_time(|_| {});
        demand_at(&mut st, 0, DEMAND);
        let ff = latency::estimate(&st.cfg.law_params(), DEMAND, 0.38)
            .unwrap()
            .feedforward_spool;
        let c = st.step_supervised(0);
        assert_eq!(mode(&c), Some(ValveCommand::MODE_SAFE_FALLBACK));
        let Some(ControllerOutput::Command { spool_position, .. }) = c else {
            unreachable!()
        };
        assert!(
            (spool_position - ff).abs() < 0.02 * ff.abs(),
            "{spool_position} vs {ff}"
        );
        let d = report(&mut st);
        assert_eq!(d.level, Level::Error);
        assert!(
            d.message.contains("supporting_force never received"),
            "{}",
            d.message
        );
        // 0.1 s default lost age: 200 ticks of 0.5 ms still hold, the next one stops.
        let mut t = 0;
        let mut held = 1;
        loop {
            t += PERIOD_NS;
            match mode(&st.step_supervised(t)) {
                Some(ValveCommand::MODE_SAFE_FALLBACK) => held += 1,
                None => break,
                other => panic!("{other:?} at {t}"),
            }
        }
        assert_eq!(held, 201, "stopped at {t} ns");
        let d = report(&mut st);
        assert_eq!(d.level, Level::Error);
        assert!(
            d.message
                .contains("plant lost: supporting_force never received"),
            "{}",
            d.message
        );
        assert!(st.step_supervised(t + PERIOD_NS).is_none());
        // The plant is back: the loop closes on the first fresh sample.
        t += 2 * PERIOD_NS;
        feedback(&mut st, t, 150_000);
        assert_eq!(
            mode(&st.step_supervised(t)),
            Some(ValveCommand::MODE_HYDROMECHANICAL)
        );
        assert_eq!(report(&mut st).level, Level::Ok);
    }

    /// Feedback older than the margin at the operating point falls back in that very tick,
    /// with its age; fresh feedback ends the ERROR at once (the latency window closes the
    /// loop when the late samples have left it). Gone for longer than the lost age: no
    /// command.
    #[test]
    fn feedback_older_than_the_margin_falls_back_at_once_and_lost_stops_commanding() {
        let mut st = real_time(|_| {});
        demand_at(&mut st, 0, DEMAND);
        let mut t = 0;
        for _ in 0..100 {
            t += PERIOD_NS;
            feedback(&mut st, t, 150_000);
            assert_eq!(
                mode(&st.step_supervised(t)),
                Some(ValveCommand::MODE_HYDROMECHANICAL)
            );
        }
        let margin = st.supervisor.margin().unwrap();
        assert!((margin - 1.63e-3).abs() < 0.05e-3, "{margin}");
        // The plant stops publishing: the last sample ages.
        let last = t - 150_000;
        let mut stale_at = None;
        let mut lost_at = None;
        for _ in 0..400 {
            t += PERIOD_NS;
            match mode(&st.step_supervised(t)) {
                Some(ValveCommand::MODE_SAFE_FALLBACK) => {
                    stale_at.get_or_insert(t);
                }
                Some(m) => assert!(stale_at.is_none(), "mode {m} after the fallback"),
                None => {
                    lost_at.get_or_insert(t);
                }
            }
        }
        let stale_age = secs(stale_at.unwrap() - last);
        // The first tick whose effective delay (age + 0.25 ms) exceeds the margin.
        assert!(
            stale_age + 0.25e-3 > margin && stale_age + 0.25e-3 - PERIOD_NS as f64 * 1e-9 <= margin,
            "fell back at age {stale_age}"
        );
        let lost_age = secs(lost_at.unwrap() - last);
        assert!(
            (0.1..0.1 + 0.6e-3).contains(&lost_age),
            "lost at age {lost_age}"
        );
        let d = report(&mut st);
        assert!(
            d.message.starts_with("plant lost: supporting_force"),
            "{}",
            d.message
        );
        // Back: fresh samples end the feedback ERROR at once.
        t += PERIOD_NS;
        feedback(&mut st, t, 150_000);
        let c = st.step_supervised(t);
        assert!(c.is_some());
        assert!(matches!(st.health, FeedbackHealth::Fresh));
        // Hold 2 ms of age once more: stale ERROR naming the topic and its age.
        t += PERIOD_NS;
        feedback(&mut st, t, 2_000_000);
        assert_eq!(
            mode(&st.step_supervised(t)),
            Some(ValveCommand::MODE_SAFE_FALLBACK)
        );
        let d = report(&mut st);
        assert_eq!(d.level, Level::Error);
        assert!(
            d.message
                .contains("supporting_force 2.000 ms old: beyond the"),
            "{}",
            d.message
        );
        // The window still holds the outage's late ticks; it closes the loop within one
        // window (1 s) of fresh feedback.
        let mut closed = None;
        for k in 0..2100 {
            t += PERIOD_NS;
            feedback(&mut st, t, 150_000);
            if mode(&st.step_supervised(t)) == Some(ValveCommand::MODE_HYDROMECHANICAL) {
                closed = Some(k);
                break;
            }
        }
        let k = closed.expect("did not close within 1.05 s");
        assert!(k <= 2000, "{k}");
    }

    /// The demand is a setpoint: with no deadman it holds for ever (`ros2 topic pub
    /// --once`); a deadman applies the emergency demand once it has expired, with an ERROR,
    /// and a new demand ends it.
    /// A demand ramp over many margin buckets at 2 kHz with a solver that never answers:
    /// every tick commands, closed loop (quiet feedback), on the pre-solved and stand-in
    /// margins; the misses are queued for the solver, not solved in the step.
    #[test]
    fn a_demand_ramp_with_a_silent_solver_commands_every_tick() {
        let mut st = real_time(|_| {});
        let mut cache = margin::MarginCache::with_solver(
            st.cfg.law_params(),
            Box::new(margin::testing::DelayedSolver::new(i64::MAX)),
        );
        cache.presolve(st.cfg.node.nominal_friction_coefficient);
        st.supervisor = latency::LatencySupervisor::with_cache(
            cache,
            st.cfg.latency_limits(),
            st.cfg.node.nominal_friction_coefficient,
        );
        let ticks = 2000;
        let mut closed = 0;
        for k in 0..ticks {
            let t = 1_000_000_000 + k * PERIOD_NS;
            demand_at(&mut st, t, DEMAND * (0.2 + 1.6 * k as f64 / ticks as f64));
            feedback(&mut st, t, 150_000);
            if mode(&st.step_supervised(t)) == Some(ValveCommand::MODE_HYDROMECHANICAL) {
                closed += 1;
            }
        }
        assert_eq!(st.steps, ticks as u64);
        assert_eq!(closed, ticks, "{:?}", st.supervisor.estimate);
        assert!(
            st.supervisor.cache.misses > 500,
            "{}",
            st.supervisor.cache.misses
        );
        assert!(
            st.supervisor.cache.pending() > 50,
            "{}",
            st.supervisor.cache.pending()
        );
    }

    #[test]
    fn demand_holds_unless_a_deadman_expires() {
        let set_force = |c: Option<ControllerOutput>| match c {
            Some(ControllerOutput::Command { set_force, .. }) => set_force,
            other => panic!("{other:?}"),
        };
        let mut st = real_time(|_| {});
        demand_at(&mut st, 0, DEMAND);
        let t = 600_000_000_000; // ten minutes later
        feedback(&mut st, t, 150_000);
        let f = set_force(st.step_supervised(t));
        assert_eq!(f, st.valve.law().set_force(DEMAND));
        assert!(st.demand_override.is_none());

        let mut st = real_time(|c| {
            c.node.demand_deadman = 0.5;
            c.node.emergency_demand = 1000.0;
        });
        demand_at(&mut st, 0, DEMAND);
        let t = 500_000_000;
        feedback(&mut st, t, 150_000);
        assert_eq!(
            set_force(st.step_supervised(t)),
            st.valve.law().set_force(DEMAND)
        );
        let t = t + PERIOD_NS;
        feedback(&mut st, t, 150_000);
        assert_eq!(
            set_force(st.step_supervised(t)),
            st.valve.law().set_force(1000.0)
        );
        let d = report(&mut st);
        assert_eq!(d.level, Level::Error);
        assert!(
            d.message.contains("emergency demand 1000 N"),
            "{}",
            d.message
        );
        demand_at(&mut st, t, 2000.0);
        let t = t + PERIOD_NS;
        feedback(&mut st, t, 150_000);
        assert_eq!(
            set_force(st.step_supervised(t)),
            st.valve.law().set_force(2000.0)
        );
    }

    #[test]
    fn new_parameters_are_validated() {
        let bad = |f: fn(&mut ControllerNodeConfig), field: &str| {
            let mut c = ControllerNodeConfig::default();
            f(&mut c);
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{e}");
        };
        bad(|c| c.node.demand_deadman = -1.0, "node.demand_deadman");
        bad(|c| c.node.demand_deadman = f64::NAN, "node.demand_deadman");
        bad(|c| c.node.emergency_demand = 1e9, "node.emergency_demand");
        bad(|c| c.node.feedback_lost_age = 0.0, "node.feedback_lost_age");
        bad(|c| c.node.latency_window = 0.0, "node.latency_window");
    }
}

#[cfg(test)]
mod restore_tests {
    use super::*;

    const DT: i64 = 50_000;

    /// The plant's step `k`: F_S, then the demand (a demand stamped 0 counts at receipt,
    /// so F_S of step 0 must come first for it to count for that step).
    fn feed(st: &mut State, k: i64) {
        let t = k * DT;
        let demand = if k < 100 { 0.0 } else { 1570.8 };
        let force = 1500.0 * (1.0 - (-(k as f64) / 200.0).exp()) + 10.0 * (k as f64 * 0.1).sin();
        for i in [
            ControllerInput::SupportingForce { stamp_ns: t, force },
            ControllerInput::Demand {
                writer: WriterId::UNKNOWN,
                stamp_ns: t,
                force: demand,
            },
        ] {
            let (now, clock) = st.lockstep_clock(0);
            st.accept(i, now, clock).unwrap();
        }
    }

    /// Steps every ready stamp; the (state, command) pairs it produced.
    fn answer(st: &mut State) -> Vec<(StateSnapshot, ControllerOutput)> {
        let mut out = Vec::new();
        assert!(!st.awaits_restore(0));
        while let Some(t) = st.ready() {
            let c = st.step(t);
            let Some(ControllerOutput::State(s)) = st.snapshot(&c) else {
                panic!("no state");
            };
            out.push((s, c));
        }
        out
    }

    fn lockstep() -> State {
        let mut cfg = ControllerNodeConfig::default();
        cfg.node.wait_for_demand = true;
        cfg.node.restore_wait = 2.0;
        State::new(cfg).unwrap()
    }

    fn bits(c: &ControllerOutput) -> (i64, u64, u64, u8) {
        match c {
            ControllerOutput::Command {
                stamp_ns,
                spool_position,
                set_force,
                mode,
            } => (
                *stamp_ns,
                spool_position.to_bits(),
                set_force.to_bits(),
                *mode,
            ),
            other => panic!("not a command: {other:?}"),
        }
    }

    /// N steps, the state of the last one handed to a fresh controller (what the plant
    /// holds for it), M more: the same commands, bit for bit, as N + M steps of one
    /// controller; also when the killed one had published the state of the step the
    /// plant still waits on (its command lost): the restored one answers it from the state.
    #[test]
    fn a_restored_controller_answers_bit_identically() {
        let (n, m) = (300i64, 400i64);
        let mut whole = lockstep();
        let mut reference = Vec::new();
        for k in 0..n + m {
            feed(&mut whole, k);
            reference.extend(answer(&mut whole));
        }
        assert_eq!(reference.len() as i64, n + m);
        let held = reference[n as usize - 1].0;

        // The plant waits at step n; the new controller gets the held states first, as
        // the plant's transient-local writer replays them: the older ones a dead reader
        // left unacknowledged, oldest first, then the last. It restores once it knows the
        // step the plant waits on, from the state of the step before.
        let mut st = lockstep();
        for k in [n - 250, n - 120, n - 2, n - 1] {
            let h = reference[k as usize].0;
            st.accept(ControllerInput::HeldState(h), None, NodeClock::at(None))
                .unwrap();
        }
        assert_eq!(st.restored_from, None, "the plant's step is not known yet");
        for k in n..n + m {
            feed(&mut st, k);
            for (i, (s, c)) in answer(&mut st).iter().enumerate() {
                let want = &reference[(k as usize) + i];
                assert_eq!(bits(c), bits(&want.1), "step {k}");
                assert_eq!(s.spool_velocity.to_bits(), want.0.spool_velocity.to_bits());
            }
        }
        assert_eq!(st.steps as i64, m);
        assert_eq!(st.restored_from, Some((n - 1) * DT));

        // The step the plant waits on known first, then the replay: only the awaited
        // step's state is restored from, not the first that came.
        let mut st = lockstep();
        feed(&mut st, n);
        assert!(st.awaits_restore(0));
        for k in [n - 250, n - 120, n - 2] {
            let h = reference[k as usize].0;
            st.accept(ControllerInput::HeldState(h), None, NodeClock::at(None))
                .unwrap();
            assert!(st.awaits_restore(1), "restored from the state of step {k}");
        }
        st.accept(ControllerInput::HeldState(held), None, NodeClock::at(None))
            .unwrap();
        assert_eq!(st.restored_from, Some((n - 1) * DT));
        let next = answer(&mut st);
        assert_eq!(bits(&next[0].1), bits(&reference[n as usize].1));

        // No state of the awaited step within node.restore_wait: the newest held, with a
        // WARN that the run departs from an unbroken one.
        let mut st = lockstep();
        feed(&mut st, n);
        let old = reference[n as usize - 120].0;
        st.accept(ControllerInput::HeldState(old), None, NodeClock::at(None))
            .unwrap();
        assert!(st.awaits_restore(0));
        assert!(!st.awaits_restore(2_000_000_001));
        assert_eq!(st.restored_from, Some(old.stamp_ns));
        assert!(st
            .pending
            .iter()
            .any(|o| matches!(o, ControllerOutput::Diagnostic(d) if d.level == Level::Warn)));

        // The plant still waits at step n - 1 (the state went out, the command did not):
        // F_S of that step first, then the held state; the restored command is the one
        // the killed controller computed, and the next step goes on from it.
        let mut st = lockstep();
        feed(&mut st, n - 1);
        assert!(
            st.awaits_restore(0),
            "a first trigger past t = 0 waits for its state"
        );
        st.accept(ControllerInput::HeldState(held), None, NodeClock::at(None))
            .unwrap();
        assert_eq!(st.ready(), None);
        assert_eq!(
            bits(st.last_command.as_ref().unwrap()),
            bits(&reference[n as usize - 1].1)
        );
        feed(&mut st, n);
        let next = answer(&mut st);
        assert_eq!(bits(&next[0].1), bits(&reference[n as usize].1));
    }

    /// A running controller ignores a held state; a bad one is rejected and counted; a
    /// controller that starts mid-run and gets none steps from the release after
    /// `node.restore_wait`, with an ERROR; without that wait it steps at once.
    #[test]
    fn held_states_are_checked_and_only_a_fresh_controller_takes_one() {
        let mut st = lockstep();
        for k in 0..5 {
            feed(&mut st, k);
            answer(&mut st);
        }
        let before = st.valve.state();
        let odd = StateSnapshot {
            stamp_ns: 2 * DT,
            spool_position: 1e-4,
            spool_velocity: 0.1,
            set_force: 100.0,
            mode: 0,
            demand: 0.0,
        };
        st.accept(ControllerInput::HeldState(odd), None, NodeClock::at(None))
            .unwrap();
        assert_eq!(st.valve.state(), before);
        assert_eq!(st.restored_from, None);

        let mut fresh = lockstep();
        for bad in [
            StateSnapshot {
                spool_velocity: f64::NAN,
                ..odd
            },
            StateSnapshot {
                spool_position: 1.0,
                ..odd
            },
            StateSnapshot { demand: 1e9, ..odd },
        ] {
            let e = fresh
                .accept(ControllerInput::HeldState(bad), None, NodeClock::at(None))
                .unwrap_err();
            assert_eq!(e.topic(), "controller_state_held", "{e}");
        }
        assert_eq!(fresh.summary().rejected, 3);
        assert_eq!(fresh.restored_from, None);

        let mut late = lockstep();
        feed(&mut late, 40);
        assert!(late.awaits_restore(1));
        assert!(late.awaits_restore(2_000_000_000));
        assert!(!late.awaits_restore(2_000_000_001));
        assert!(late
            .pending
            .iter()
            .any(|o| matches!(o, ControllerOutput::Diagnostic(d) if d.level == Level::Error)));
        assert_eq!(answer(&mut late).len(), 1);

        let mut cfg = ControllerNodeConfig::default();
        cfg.node.wait_for_demand = true;
        let mut rig = State::new(cfg).unwrap();
        feed(&mut rig, 40);
        assert!(!rig.awaits_restore(0), "no wait by default");
        assert_eq!(answer(&mut rig).len(), 1);
        assert!(rig.pending.is_empty());
    }
}
