//! The plant node's logic: lockstep (time master: publishes `/clock`, steps only when the
//! controller's command for the current step has arrived) or real time (steps on a timer
//! with the latest inputs). Inputs are validated; rejected samples are counted, reported
//! and leave the state untouched.

use brake_node::diagnostics::{Diagnostic, Level};
use brake_node::driver::{LoopIo, Pace, Period, Taken};
use brake_node::ingress::RejectionLog;
use brake_node::input_guard::{InputGuard, NodeClock, Rejection, StampUse, WriterId};
pub use brake_node::timing::TimingMode;
use brake_plant_sim::linkage::{LinkageError, LinkagePose};
use brake_plant_sim::params::{check, ParamError, Rule};
use brake_plant_sim::plant::{Plant, PlantInputs, PlantOutputs, PlantState};
use brake_plant_sim::PlantParams;
use serde::{Deserialize, Serialize};
use tokio::sync::mpsc;

/// Node settings beside the model parameters (`node.*` parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantNodeSettings {
    pub mode: TimingMode,
    /// Wait for `friction` and `suspension` stamped with the current step (lockstep).
    pub wait_for_disturbance: bool,
    /// Friction coefficient until the first `friction` sample [1].
    pub initial_friction_coefficient: f64,
    /// How `friction` and `suspension` samples are held between arrivals (real time):
    /// `zero_order` (each sample until the next) or `first_order` (a ramp from the
    /// previous sample to the latest, one sample interval late), for disturbances sent at
    /// a rate far below the loop's.
    pub input_hold: InputHold,
    /// Stop after this much simulated time [s]; 0 runs until shut down.
    pub duration: f64,
    /// Warn when a lockstep input is awaited longer than this [s].
    pub input_timeout: f64,
    /// Lockstep: this long [s] after a step's outputs went out with its input still
    /// awaited, the plant sends them again (application-level repair: RustDDS repairs a
    /// lost sample only after its next heartbeat, up to 1 s later); after
    /// [`RESENDS_AT_FIRST_PAUSE`] resends the pause doubles up to [`RESEND_MAX`]. A few ms:
    /// above a step's round trip on one host, far below the heartbeat (docs/fail_safe.md,
    /// "Network faults"). A floor: when the recent steps waited longer, the first resend
    /// waits twice their median (`Pacing`).
    pub lockstep_resend: f64,
    /// Reject inputs older than this in real-time mode [s].
    pub max_input_age: f64,
    /// Reject inputs stamped further than this ahead of the plant's clock [s] (lockstep:
    /// its step time; real time: wall or sim time), without moving any watermark.
    pub max_future_stamp: f64,
    /// Rejections are logged and reported on `/diagnostics` at most once per (topic,
    /// reason) per this interval [s], with the count since the last report; 0 reports each.
    pub report_interval: f64,
    /// Writers sending nothing but bad samples, many a second, are quarantined: DDS
    /// discards their samples on arrival for a while (`docs/inputs.md`).
    pub quarantine: brake_node::ingress::QuarantineSettings,
    /// Before the first step, wait until this many readers take `supporting_force`
    /// (lockstep: the controller, plus any recorder that must see step 0).
    pub wait_for_subscribers: u32,
    /// Before the first step, also wait until every published topic (`supporting_force`,
    /// `pressure`, `brake_state`, `/clock`) has at least this many readers (0: do not
    /// wait). In a lockstep unit each has one reader in the loop (controller or
    /// disturbance generator); 2 makes the plant wait for a recorder on all of them, so
    /// the bag starts at step 0 however late the recorder's readers match.
    pub min_readers_per_topic: u32,
    /// Reliability of `supporting_force`, `pressure` and `valve_command` (must match the
    /// controller's: a best-effort writer does not serve reliable readers).
    pub loop_qos: brake_node::ros::LoopQos,
    /// Real time: with no valid `valve_command` for this long [s] the plant, standing in
    /// for the rig's valve driver, drives the valve as a conventional pressure-controlled
    /// brake (docs/fail_safe.md) until a command comes again. At least 2 exchange periods.
    pub command_watchdog: f64,
    /// Demand of that fallback [N] when no `force_demand` was ever received or the last
    /// one is older than `demand_deadman`; 0 releases (default: the controller's,
    /// [`brake_controller::DEFAULT_EMERGENCY_DEMAND`]).
    pub emergency_demand: f64,
    /// In the fallback, a demand received longer ago than this [s] gives way to
    /// `emergency_demand`; 0: a demand is a setpoint and holds until replaced.
    pub demand_deadman: f64,
    /// Once `duration` is run: `exit` (after the last samples' delivery time) or
    /// `stay_until_signal` (writers stay up for readers that are behind, until
    /// SIGINT/SIGTERM; what `brake_launch` uses, so that it can stop the recorder first).
    pub at_end: brake_node::ros::AtEnd,
    /// When `duration` is run, write the run's summary (JSON: steps, accepted and rejected
    /// inputs, last outputs in SI units) to this file; empty: none. Written whole
    /// (temporary file, then renamed), so its presence means the scenario ended.
    pub summary_file: String,
}

/// How a disturbance sample is held until the next (`node.input_hold`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InputHold {
    /// The latest sample, unchanged until the next: a step at each arrival.
    #[default]
    ZeroOrder,
    /// From the previous sample's value to the latest's over the interval between their
    /// stamps, starting at the latest's stamp, then held: continuous, never outside the
    /// two samples, one sample interval late. A mu ramp sent at 20 Hz reaches a 2 kHz
    /// loop as a ramp instead of 20 steps a second (each a transient of F_S).
    FirstOrder,
}

/// One held input: the latest sample and the one before it, with their stamps [ns].
#[derive(Debug, Clone, Copy, PartialEq)]
struct Held<const N: usize> {
    at: i64,
    value: [f64; N],
    before: Option<(i64, [f64; N])>,
}

impl<const N: usize> Held<N> {
    fn new(value: [f64; N]) -> Self {
        Self {
            at: i64::MIN,
            value,
            before: None,
        }
    }

    fn record(&mut self, at: i64, value: [f64; N]) {
        // Before the first sample the initial value is no sample to ramp from.
        self.before = (self.at != i64::MIN).then_some((self.at, self.value));
        self.at = at;
        self.value = value;
    }

    /// The value at `t_ns` under `hold`.
    fn at(&self, t_ns: i64, hold: InputHold) -> [f64; N] {
        match (hold, self.before) {
            (InputHold::FirstOrder, Some((t0, v0))) if self.at > t0 => {
                let w = ((t_ns - self.at) as f64 / (self.at - t0) as f64).clamp(0.0, 1.0);
                std::array::from_fn(|i| v0[i] + w * (self.value[i] - v0[i]))
            }
            _ => self.value,
        }
    }
}

/// Default lead a stamp may have over the receiving node's clock [s]: 20 periods of the
/// default 50 us step, above the jitter of stamps taken on one host.
pub const DEFAULT_MAX_FUTURE_STAMP: f64 = 1e-3;

/// Default `node.lockstep_resend` [s]: a clean lockstep step took 1.3-1.5 ms on average
/// over loopback on a loaded 2-core host; at 2 ms 4 % of its steps were resent (harmless:
/// an exact repeat), and 5 ms or 2 ms gave about the same wall time under 5 % loss.
pub const DEFAULT_LOCKSTEP_RESEND: f64 = 0.002;

/// Resends of one step at `node.lockstep_resend` before the pause doubles: under 20 %
/// loss a resend and its answer are lost together about a third of the time, and doubling
/// at once made those steps wait 4-8 resend periods.
const RESENDS_AT_FIRST_PAUSE: u32 = 4;

/// Longest wait between two resends of one step [s]: the backoff stops here, so a peer
/// that is gone gets 5 resends a second, not hundreds.
pub const RESEND_MAX: f64 = 0.2;

/// Default `node.command_watchdog` [s]: 100 exchange periods at 2 kHz, 50 at 1 kHz, and
/// the default `node.max_input_age`, beyond which a command is rejected as old anyway.
pub const DEFAULT_COMMAND_WATCHDOG: f64 = 0.05;

impl Default for PlantNodeSettings {
    fn default() -> Self {
        Self {
            mode: TimingMode::Lockstep,
            wait_for_disturbance: false,
            initial_friction_coefficient: 0.38,
            input_hold: InputHold::ZeroOrder,
            duration: 0.0,
            input_timeout: 2.0,
            lockstep_resend: DEFAULT_LOCKSTEP_RESEND,
            max_input_age: 0.05,
            max_future_stamp: DEFAULT_MAX_FUTURE_STAMP,
            report_interval: 1.0,
            quarantine: Default::default(),
            wait_for_subscribers: 1,
            min_readers_per_topic: 0,
            loop_qos: brake_node::ros::LoopQos::Reliable,
            command_watchdog: DEFAULT_COMMAND_WATCHDOG,
            emergency_demand: brake_controller::DEFAULT_EMERGENCY_DEMAND,
            demand_deadman: 0.0,
            at_end: brake_node::ros::AtEnd::Exit,
            summary_file: String::new(),
        }
    }
}

/// Everything the plant node is configured with (its `ros__parameters`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantNodeConfig {
    pub hydraulics: brake_plant_sim::params::HydraulicParams,
    pub metering_edges: brake_plant_sim::params::MeteringEdgeParams,
    pub caliper: brake_plant_sim::params::CaliperParams,
    pub linkage: brake_plant_sim::params::LinkageParams,
    pub disc: brake_plant_sim::params::DiscParams,
    pub integration: brake_plant_sim::params::IntegrationParams,
    pub node: PlantNodeSettings,
}

impl PlantNodeConfig {
    pub fn plant_params(&self) -> PlantParams {
        PlantParams {
            hydraulics: self.hydraulics.clone(),
            metering_edges: self.metering_edges.clone(),
            caliper: self.caliper.clone(),
            linkage: self.linkage.clone(),
            disc: self.disc.clone(),
            integration: self.integration.clone(),
        }
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        self.plant_params().validate()?;
        check(
            "node.initial_friction_coefficient",
            self.node.initial_friction_coefficient,
            Rule::Within(0.0, 1.0),
        )?;
        if self.node.input_hold == InputHold::FirstOrder && self.node.mode == TimingMode::Lockstep {
            // In lockstep each step has its own sample: a ramp to it would be one step late.
            return Err(ParamError::Inconsistent {
                field: "node.input_hold".into(),
                message: "first_order is for real time; lockstep applies each step's own \
                          sample"
                    .into(),
            });
        }
        check("node.duration", self.node.duration, Rule::NonNegative)?;
        check(
            "node.input_timeout",
            self.node.input_timeout,
            Rule::Positive,
        )?;
        check(
            "node.lockstep_resend",
            self.node.lockstep_resend,
            Rule::Within(1e-4, RESEND_MAX),
        )?;
        check(
            "node.command_watchdog",
            self.node.command_watchdog,
            Rule::Within(2.0 * self.integration.step, 3600.0),
        )?;
        let max_demand = crate::fallback::fallback_params(
            &self.plant_params(),
            self.node.initial_friction_coefficient,
        )
        .max_demand();
        check(
            "node.emergency_demand",
            self.node.emergency_demand,
            Rule::Within(0.0, max_demand),
        )?;
        check(
            "node.demand_deadman",
            self.node.demand_deadman,
            Rule::Within(0.0, 3600.0),
        )?;
        brake_node::input_guard::check_input_settings(
            self.node.max_input_age,
            self.node.max_future_stamp,
            self.node.report_interval,
        )?;
        self.node.quarantine.validate("node.")
    }
}

impl brake_params::Validate for PlantNodeConfig {
    fn validate(&self) -> Result<(), ParamError> {
        PlantNodeConfig::validate(self)
    }
}

/// A sample from the network, as decoded (not yet validated).
#[derive(Debug, Clone, PartialEq)]
pub enum PlantInput {
    /// `valve_command`: spool position y [m].
    Valve { stamp_ns: i64, spool_position: f64 },
    /// `friction`: mu [1].
    Friction {
        stamp_ns: i64,
        friction_coefficient: f64,
    },
    /// `suspension`: dy, dx [m].
    Suspension {
        stamp_ns: i64,
        suspension_travel: f64,
        arm_length_change: f64,
    },
    /// `force_demand` (real-time mode only): the supporting-force demand [N] the
    /// pressure fallback brakes to; several writers, the latest valid one wins.
    Demand {
        writer: WriterId,
        stamp_ns: i64,
        force: f64,
    },
    /// `/clock` (real-time mode with `use_sim_time` only): the plant's time.
    Clock { stamp_ns: i64 },
    /// A sample that could not be decoded.
    Malformed { topic: String, message: String },
    /// A sample refused for its writer (a second writer, a wrong type).
    Refused(Rejection),
    /// `controller_state` (lockstep): the controller's state after the step it stamps,
    /// kept for a restarted controller and sent back while the plant waits for a command.
    ControllerState(brake_msgs::ControllerState),
}

impl PlantInput {
    /// The writer known to have sent this input: a demand's, or the one a refusal names.
    fn writer(&self) -> Option<WriterId> {
        match self {
            PlantInput::Demand { writer, .. } => Some(*writer),
            PlantInput::Refused(e) => e.writer(),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum PlantOutput {
    /// `/clock` (lockstep).
    Clock { stamp_ns: i64 },
    /// Plant outputs at one instant: `supporting_force`, `pressure`, `brake_state`.
    State {
        stamp_ns: i64,
        outputs: PlantOutputs,
        inputs: PlantInputs,
        state: PlantState,
    },
    /// A status for `/diagnostics`.
    Diagnostic(brake_node::diagnostics::Diagnostic),
    /// A writer to quarantine at the node's DDS participant (reported already).
    Quarantine(brake_node::ingress::Quarantined),
    /// `controller_state_held` (lockstep): the latest controller state received, sent
    /// while the plant waits for a `valve_command` (docs/fail_safe.md, "Restart in
    /// lockstep").
    HeldControllerState(brake_msgs::ControllerState),
}

/// How a run ended (also the JSON of `node.summary_file`).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct PlantSummary {
    pub steps: u64,
    pub accepted: u64,
    pub rejected: u64,
    /// Times the real-time plant lost the controller and fell back to the conventional
    /// pressure-controlled brake.
    pub command_losses: u64,
    /// Lockstep: resends of a step's outputs (`node.lockstep_resend`) while waiting for
    /// `friction` and `suspension`, and for `valve_command`; each resend publishes `/clock`
    /// (and, for the command, `supporting_force`, `pressure`, `brake_state`) once more.
    pub resends_for_disturbance: u64,
    pub resends_for_command: u64,
    /// Distinct states sent (each on `brake_state`, `supporting_force` and `pressure`): a
    /// composed unit's every `unit.publish_rate`, the split plant's every step. What a
    /// recorder's count of `brake_state` is judged against.
    #[serde(default)]
    pub states_published: u64,
    /// Outputs of the last step taken.
    pub last: PlantOutputs,
}

/// Limits on inputs [m], matching the spool stroke and linkage ranges with margin.
const MAX_SPOOL: f64 = brake_plant_sim::params::MAX_VALVE_COMMAND;
const MAX_TRAVEL: f64 = 0.1;
const MAX_ARM: f64 = 0.05;

struct Inputs {
    valve: InputGuard,
    friction: InputGuard,
    suspension: InputGuard,
    /// `/clock` with `use_sim_time`: only malformed samples reach it (a clock that jumps
    /// back restarts sim time, it is not rejected).
    clock: InputGuard,
    demand: InputGuard,
    /// `controller_state`: only order and a stamp not ahead of the step are judged here;
    /// the controller that takes it back checks its values.
    controller_state: InputGuard,
    /// The latest controller state accepted.
    held: Option<brake_msgs::ControllerState>,
    y: (i64, f64),
    /// When the last valid command was accepted (plant time [ns]).
    command_at: Option<i64>,
    /// The last valid demand [N] and when it was received (plant time [ns]).
    latest_demand: Option<(i64, f64)>,
    /// The step time the last valid demand applies from [ns]: its stamp, or its receipt
    /// for a demand stamped zero (a composed unit in lockstep waits on it).
    demand_stamp: i64,
    max_demand: f64,
    hold: InputHold,
    mu: Held<1>,
    /// Suspension travel dy and arm length change dx [m].
    geometry: Held<2>,
    log: RejectionLog,
    quarantine: brake_node::ingress::Quarantine,
}

impl Inputs {
    fn new(cfg: &PlantNodeConfig) -> Self {
        let age = match cfg.node.mode {
            TimingMode::Lockstep => None,
            TimingMode::RealTime => Some(cfg.node.max_input_age),
        };
        Self {
            valve: InputGuard::new("valve_command", age).with_max_future(cfg.node.max_future_stamp),
            friction: InputGuard::new("friction", age).with_max_future(cfg.node.max_future_stamp),
            suspension: InputGuard::new("suspension", age)
                .with_max_future(cfg.node.max_future_stamp),
            clock: InputGuard::new("/clock", None),
            demand: InputGuard::new("force_demand", age)
                .with_unset_zero_stamps()
                .with_max_future(cfg.node.max_future_stamp),
            controller_state: InputGuard::new("controller_state", None).with_max_future(0.0),
            held: None,
            y: (i64::MIN, 0.0),
            command_at: None,
            latest_demand: None,
            demand_stamp: i64::MIN,
            max_demand: crate::fallback::fallback_params(
                &cfg.plant_params(),
                cfg.node.initial_friction_coefficient,
            )
            .max_demand(),
            hold: cfg.node.input_hold,
            mu: Held::new([cfg.node.initial_friction_coefficient]),
            geometry: Held::new([0.0, 0.0]),
            log: RejectionLog::new(std::time::Duration::from_secs_f64(cfg.node.report_interval)),
            quarantine: brake_node::ingress::Quarantine::new(cfg.node.quarantine),
        }
    }

    /// Validates and stores one sample; `now_ns` is the node's current time, if it has one
    /// (sim time before the first `/clock` has none).
    fn accept(&mut self, input: PlantInput, now_ns: Option<i64>) -> Result<(), Rejection> {
        let clock = NodeClock::at(now_ns.map(|t| t as f64 * 1e-9));
        let w = WriterId::UNKNOWN;
        match input {
            PlantInput::Valve {
                stamp_ns,
                spool_position,
            } => {
                let s = stamp_ns as f64 * 1e-9;
                let r = self.valve.judge(w, s, clock).and_then(|_| {
                    self.valve
                        .value("spool_position", spool_position, -MAX_SPOOL, MAX_SPOOL)
                });
                let y = self.valve.record_from(w, StampUse::Stamped(s), r)?;
                self.y = (stamp_ns, y);
                self.command_at = now_ns.or(self.command_at);
            }
            PlantInput::ControllerState(m) => {
                let s = m.header.stamp.as_nanos() as f64 * 1e-9;
                let r = self.controller_state.judge(w, s, clock).map(|_| ());
                self.controller_state
                    .record_from(w, StampUse::Stamped(s), r)?;
                self.held = Some(m);
            }
            PlantInput::Friction {
                stamp_ns,
                friction_coefficient,
            } => {
                let s = stamp_ns as f64 * 1e-9;
                let r = self.friction.judge(w, s, clock).and_then(|_| {
                    self.friction
                        .value("friction_coefficient", friction_coefficient, 0.0, 1.0)
                });
                let mu = self.friction.record_from(w, StampUse::Stamped(s), r)?;
                self.mu.record(stamp_ns, [mu]);
            }
            PlantInput::Suspension {
                stamp_ns,
                suspension_travel,
                arm_length_change,
            } => {
                let s = stamp_ns as f64 * 1e-9;
                let g = &self.suspension;
                let r = g
                    .judge(w, s, clock)
                    .and_then(|_| {
                        g.value(
                            "suspension_travel",
                            suspension_travel,
                            -MAX_TRAVEL,
                            MAX_TRAVEL,
                        )
                    })
                    .and_then(|dy| {
                        g.value("arm_length_change", arm_length_change, -MAX_ARM, MAX_ARM)
                            .map(|dx| (dy, dx))
                    });
                let (dy, dx) = self.suspension.record_from(w, StampUse::Stamped(s), r)?;
                self.geometry.record(stamp_ns, [dy, dx]);
            }
            PlantInput::Demand {
                writer,
                stamp_ns,
                force,
            } => {
                // The controller's rules: order per writer, zero (or wall on sim time)
                // stamps apply at receipt, 0 <= force <= what the pilot can set.
                let s = stamp_ns as f64 * 1e-9;
                let r = self.demand.judge(writer, s, clock);
                let used = *r.as_ref().unwrap_or(&StampUse::Stamped(s));
                let r = r.and_then(|_| self.demand.value("force", force, 0.0, self.max_demand));
                let f = self.demand.record_from(writer, used, r)?;
                let at = now_ns.unwrap_or(stamp_ns);
                self.latest_demand = Some((at, crate::fallback::effective_demand(f)));
                self.demand_stamp = match used {
                    StampUse::Stamped(_) => stamp_ns,
                    _ => at,
                };
            }
            // Time, not a sample: the real-time loop consumes it before `accept`.
            PlantInput::Clock { .. } => {}
            PlantInput::Malformed { topic, message } => {
                let guard = match topic.as_str() {
                    "force_demand" => &mut self.demand,
                    "friction" => &mut self.friction,
                    "suspension" => &mut self.suspension,
                    "/clock" => &mut self.clock,
                    "controller_state" => &mut self.controller_state,
                    _ => &mut self.valve,
                };
                guard.record::<()>(0.0, Err(Rejection::Malformed { topic, message }))?;
            }
            PlantInput::Refused(e) => {
                let guard = match e.topic().rsplit('/').next().unwrap_or_default() {
                    "force_demand" => &mut self.demand,
                    "friction" => &mut self.friction,
                    "suspension" => &mut self.suspension,
                    "clock" => &mut self.clock,
                    "controller_state" => &mut self.controller_state,
                    _ => &mut self.valve,
                };
                guard.count(&e);
                return Err(e);
            }
        }
        Ok(())
    }

    fn totals(&self) -> (u64, u64) {
        let g = [
            &self.valve,
            &self.friction,
            &self.suspension,
            &self.clock,
            &self.demand,
        ];
        // The held controller state is relayed, not used: its rejections count, its
        // accepted samples stay out of `accepted` (inputs the plant steps with).
        (
            g.iter().map(|g| g.accepted).sum(),
            g.iter().map(|g| g.rejected_total()).sum::<u64>()
                + self.controller_state.rejected_total(),
        )
    }
}

/// The plant node's core, without I/O: validated inputs in ([`PlantCore::accept`]), the
/// outputs of a step ([`PlantCore::publish`]) and its integration ([`PlantCore::step`]).
/// Time comes in as parameters; the drivers below decide when each is called.
///
/// A step has two halves, not one `step(now) -> outputs`: in lockstep the outputs of the
/// current state go out first and the integration waits for the controller's answer to
/// them.
pub struct PlantCore {
    plant: Plant,
    state: PlantState,
    inputs: Inputs,
    /// Steps integrated.
    k: u64,
    /// Outputs of the last step published.
    last: PlantOutputs,
    /// Inputs and pose of the step published last: what [`PlantCore::step`] integrates.
    held: Option<(PlantInputs, LinkagePose)>,
    /// Real time: the watchdog on `valve_command` and its pressure fallback.
    watchdog: crate::fallback::CommandWatchdog,
    /// Lockstep: times a step's outputs were sent again, waiting for the disturbance and
    /// for the command.
    resends: (u64, u64),
    /// States [`PlantCore::publish_due`] let out.
    published: u64,
    /// A composed unit's valve, stepped with the plant; `None`: the split plant, whose
    /// spool position comes on `valve_command`.
    composed: Option<Composed>,
}

/// The valve of a composed unit (`brake_unit`): the hydromechanical law stepped in-process
/// with the plant as one coupled model, as the paper simulated it.
#[derive(Debug, Clone)]
pub struct InProcessValve {
    pub law: brake_controller::valve::ControllerParams,
    /// Lockstep: each step waits for a `force_demand` stamped with it.
    pub wait_for_demand: bool,
    /// Exchange periods between two published states (at least 1).
    pub publish_every: u64,
}

struct Composed {
    lp: brake_controller::closed_loop::BrakeLoop,
    spool: brake_controller::valve::SpoolState,
    wait_for_demand: bool,
    publish_every: u64,
    /// Demand held with the inputs of the last publish [N].
    demand: f64,
    /// Whether the last publish's linkage pose was in range (else the neutral pose is
    /// stepped with, as the split plant does).
    pose_in_range: bool,
    /// Step count at which the next state goes out.
    next_publish: u64,
    emergency_demand: f64,
    deadman_ns: Option<i64>,
    /// Time of the first publish [ns]: a demand never received counts from it.
    started_ns: Option<i64>,
}

/// Why a composed unit stopped stepping.
pub type StepError = brake_controller::closed_loop::SimError;

impl PlantCore {
    pub fn new(cfg: &PlantNodeConfig) -> Result<Self, ParamError> {
        let plant = Plant::new(cfg.plant_params())?;
        Ok(Self {
            state: plant.initial_state(),
            plant,
            inputs: Inputs::new(cfg),
            k: 0,
            resends: (0, 0),
            published: 0,
            last: PlantOutputs::default(),
            held: None,
            watchdog: crate::fallback::CommandWatchdog::new(
                crate::fallback::WatchdogSettings {
                    limit_ns: brake_node::timing::nanos_of_secs(cfg.node.command_watchdog),
                    emergency_demand: cfg.node.emergency_demand,
                    deadman_ns: (cfg.node.demand_deadman > 0.0)
                        .then(|| brake_node::timing::nanos_of_secs(cfg.node.demand_deadman)),
                    period: cfg.integration.step,
                    substeps: cfg.integration.substeps,
                },
                &cfg.plant_params(),
                cfg.node.initial_friction_coefficient,
            )?,
            composed: None,
        })
    }

    /// A composed unit: the plant of `cfg` with `valve` stepped in-process.
    pub fn composed(cfg: &PlantNodeConfig, valve: InProcessValve) -> Result<Self, ParamError> {
        let mut core = Self::new(cfg)?;
        // A demand is bounded by what this unit's own pilot can set.
        core.inputs.max_demand = valve.law.max_demand();
        core.composed = Some(Composed {
            lp: brake_controller::closed_loop::BrakeLoop::new(cfg.plant_params(), valve.law)?,
            spool: Default::default(),
            wait_for_demand: valve.wait_for_demand,
            publish_every: valve.publish_every.max(1),
            demand: 0.0,
            pose_in_range: true,
            next_publish: 0,
            emergency_demand: cfg.node.emergency_demand,
            deadman_ns: (cfg.node.demand_deadman > 0.0)
                .then(|| brake_node::timing::nanos_of_secs(cfg.node.demand_deadman)),
            started_ns: None,
        });
        Ok(core)
    }

    /// Whether this core is a composed unit (valve in-process).
    pub fn is_composed(&self) -> bool {
        self.composed.is_some()
    }

    /// Whether a composed unit has what its step at `t_ns` waits for: the demand stamped
    /// with it (with `unit.wait_for_demand`), and the disturbance (with
    /// `node.wait_for_disturbance`, `wait_disturbance`).
    pub fn has_unit_inputs_of(&self, t_ns: i64, wait_disturbance: bool) -> bool {
        let demand = self
            .composed
            .as_ref()
            .is_none_or(|c| !c.wait_for_demand || self.inputs.demand_stamp >= t_ns);
        demand && (!wait_disturbance || self.has_disturbance_of(t_ns))
    }

    /// A composed unit: whether the state of this step goes out (every
    /// `unit.publish_rate`); the split plant publishes every step.
    pub fn publish_due(&mut self) -> bool {
        let k = self.k;
        match self.composed.as_mut() {
            // (counted in `publish`, which lockstep's resends do not call again)
            None => true,
            Some(c) if k >= c.next_publish => {
                c.next_publish = (k / c.publish_every + 1) * c.publish_every;
                self.published += 1;
                true
            }
            Some(_) => false,
        }
    }

    /// The demand a composed unit acts on at `t_ns`: the latest valid one (0 before any),
    /// or `node.emergency_demand` once `node.demand_deadman` has passed without one
    /// (never received: since the first publish).
    fn unit_demand(&self, t_ns: i64, c: &Composed) -> f64 {
        let latest = self.inputs.latest_demand;
        let since = t_ns.saturating_sub(latest.map_or(c.started_ns.unwrap_or(t_ns), |l| l.0));
        match c.deadman_ns {
            Some(d) if since > d => c.emergency_demand,
            _ => latest.map_or(0.0, |l| l.1),
        }
    }

    /// Real time, after [`PlantCore::publish`] at `t_ns` and before [`PlantCore::step`]
    /// of `periods`: the watchdog on `valve_command`. Without a valid command for
    /// `node.command_watchdog` the spool follows the conventional pressure-controlled
    /// brake at the last demand (or `node.emergency_demand`) until a command comes again.
    /// Returns the statuses to publish.
    pub fn supervise(&mut self, t_ns: i64, periods: i64) -> Vec<Diagnostic> {
        let (y, d) = self.watchdog.supervise(
            t_ns,
            periods,
            &self.last,
            self.inputs.command_at,
            self.inputs.latest_demand,
            self.inputs.y.1,
        );
        if let Some(y) = y {
            self.inputs.y.1 = y;
        }
        d
    }

    /// Whether the pressure fallback drives the valve (the controller is lost).
    pub fn in_fallback(&self) -> bool {
        self.watchdog.active()
    }

    /// Validates and stores one sample judged against the node's time `now_ns` [ns], if it
    /// has one (sim time before the first `/clock` has none).
    pub fn accept(&mut self, input: PlantInput, now_ns: Option<i64>) -> Result<(), Rejection> {
        self.inputs.accept(input, now_ns)
    }

    /// Whether the `friction` and `suspension` samples of the step at `t_ns` arrived.
    pub fn has_disturbance_of(&self, t_ns: i64) -> bool {
        self.inputs.mu.at >= t_ns && self.inputs.geometry.at >= t_ns
    }

    /// Whether the controller's `valve_command` of the step at `t_ns` arrived and, once
    /// the controller publishes `controller_state`, that step's state too: the plant then
    /// never steps past a state it does not hold, so the one it holds for a restarted
    /// controller is always that of the step it waits on or of the step before, whatever
    /// the order the two topics arrive in (a reliable reader holds samples behind a lost
    /// one until the repair).
    pub fn has_command_of(&self, t_ns: i64) -> bool {
        self.inputs.y.0 == t_ns
            && self
                .inputs
                .held
                .as_ref()
                .is_none_or(|h| h.header.stamp.as_nanos() == t_ns)
    }

    /// The latest controller state received (lockstep), for a restarted controller.
    pub fn held_controller_state(&self) -> Option<&brake_msgs::ControllerState> {
        self.inputs.held.as_ref()
    }

    /// The outputs of the current state at `t_ns` [ns] with the latest inputs, which are
    /// held for the next [`PlantCore::step`]. A linkage pose out of range is logged and
    /// the neutral pose used.
    pub fn publish(&mut self, t_ns: i64) -> Result<PlantOutput, LinkageError> {
        let hold = self.inputs.hold;
        let [dy, dx] = self.inputs.geometry.at(t_ns, hold);
        let [mu] = self.inputs.mu.at(t_ns, hold);
        let mut in_range = true;
        let pose = match self.plant.pose(dy, dx) {
            Ok(p) => p,
            Err(e) => {
                tracing::error!("linkage: {e}");
                in_range = false;
                self.plant.pose(0.0, 0.0)?
            }
        };
        let spool_position = match self.composed.take() {
            Some(mut c) => {
                c.started_ns.get_or_insert(t_ns);
                c.demand = self.unit_demand(t_ns, &c);
                c.pose_in_range = in_range;
                let y = c.spool.position;
                self.composed = Some(c);
                y
            }
            None => self.inputs.y.1,
        };
        let u = PlantInputs {
            spool_position,
            friction_coefficient: mu,
            suspension_travel: dy,
            arm_length_change: dx,
            drive_torque: 0.0,
        };
        let outputs = self.plant.outputs(&self.state, &u, &pose);
        self.last = outputs;
        if self.composed.is_none() {
            self.published += 1;
        }
        self.held = Some((u, pose));
        Ok(PlantOutput::State {
            stamp_ns: t_ns,
            outputs,
            inputs: u,
            state: self.state,
        })
    }

    /// Integrates `periods` RK4 steps from the state last published, with the inputs held
    /// then and the spool position of the latest command (in lockstep: the answer to that
    /// step). Nothing before the first [`PlantCore::publish`].
    ///
    /// A composed unit integrates plant and valve together (the coupled model of
    /// `brake_controller::closed_loop`, step for step what its `run_scenario` does) with
    /// the demand held at the publish; it fails only when that model diverges.
    pub fn step(&mut self, periods: i64) -> Result<(), StepError> {
        let Some((mut u, pose)) = self.held else {
            return Ok(());
        };
        if let Some(c) = self.composed.as_mut() {
            let (dy, dx) = if c.pose_in_range {
                (u.suspension_travel, u.arm_length_change)
            } else {
                (0.0, 0.0)
            };
            let inputs = brake_controller::closed_loop::LoopInputs {
                demand: c.demand,
                friction_coefficient: u.friction_coefficient,
                suspension_travel: dy,
                arm_length_change: dx,
                drive_torque: u.drive_torque,
            };
            let dt = self.plant.params().integration.step;
            for _ in 0..periods {
                let s = brake_controller::closed_loop::LoopState {
                    time: self.k as f64 * dt,
                    step_index: self.k,
                    spool: c.spool,
                    plant: self.state,
                };
                let next = c.lp.step(&s, &inputs)?;
                c.spool = next.spool;
                self.state = next.plant;
                self.k += 1;
            }
            return Ok(());
        }
        u.spool_position = self.inputs.y.1;
        for _ in 0..periods {
            self.state = self.plant.step(&self.state, &u, &pose);
            self.k += 1;
        }
        Ok(())
    }

    /// Steps integrated so far.
    pub fn steps(&self) -> u64 {
        self.k
    }

    /// Notes a rejection at `now` (a wall instant); the status to publish, if due.
    pub fn note_rejection(&mut self, e: &Rejection, now: std::time::Instant) -> Option<Diagnostic> {
        let (a, r) = self.inputs.totals();
        self.inputs.log.note(e, a, r, now)
    }

    pub fn summary(&self) -> PlantSummary {
        let (accepted, rejected) = self.inputs.totals();
        PlantSummary {
            steps: self.k,
            accepted,
            rejected,
            command_losses: self.watchdog.entries,
            resends_for_disturbance: self.resends.0,
            resends_for_command: self.resends.1,
            states_published: self.published,
            last: self.last,
        }
    }
}

/// The channels a plant node runs on.
pub struct PlantIo {
    pub inputs: mpsc::Receiver<PlantInput>,
    pub outputs: mpsc::Sender<PlantOutput>,
    /// Wall-clock time source [ns] (real-time mode and input ages).
    pub wall_clock: fn() -> i64,
}

/// The plant's view of a [`LoopIo`].
pub type PlantLoopIo<'a> = dyn LoopIo<PlantInput, PlantOutput> + 'a;

pub(crate) fn emit(io: &mut PlantLoopIo<'_>, o: PlantOutput) -> anyhow::Result<()> {
    if io.emit(o) {
        Ok(())
    } else {
        Err(anyhow::anyhow!("output channel closed"))
    }
}

/// Accepts `input` at `now_ns` and reports a rejection; a writer whose samples are all
/// rejected, many a second, is quarantined.
pub(crate) fn take(
    core: &mut PlantCore,
    io: &mut PlantLoopIo<'_>,
    input: PlantInput,
    now_ns: Option<i64>,
) -> anyhow::Result<()> {
    let writer = input.writer();
    let now = std::time::Instant::now();
    match core.accept(input, now_ns) {
        Ok(()) => {
            if let Some(w) = writer {
                core.inputs.quarantine.accepted(w, now);
            }
            Ok(())
        }
        Err(e) => {
            if let Some(d) = core.note_rejection(&e, now) {
                emit(io, PlantOutput::Diagnostic(d))?;
            }
            if let Some(q) = writer.and_then(|w| core.inputs.quarantine.rejected(w, &e, now)) {
                emit(io, PlantOutput::Diagnostic(q.report()))?;
                emit(io, PlantOutput::Quarantine(q))?;
            }
            Ok(())
        }
    }
}

/// Where the lockstep loop waits, for its stall report.
struct Awaited<'a> {
    t_ns: i64,
    /// What is awaited, as the stall report names it.
    what: &'a str,
    /// The topics it comes on, whose writers the report names.
    topics: &'a [&'a str],
}

/// Lockstep wait: takes inputs until `ready`, sending the outputs `again` when `resend`
/// has passed since the step's last send ([`RESENDS_AT_FIRST_PAUSE`] times), then twice as
/// long each time up to [`RESEND_MAX`] (a sample lost on the way, or sent before a
/// volatile reader matched, is not repaired in time by DDS), and reporting a stall every
/// `timeout`. The resend is due by time, not by silence: late repairs and repeated answers
/// of earlier steps trickling in must not put it off. `false` when the inputs closed.
fn wait_for(
    core: &mut PlantCore,
    io: &mut PlantLoopIo<'_>,
    at: Awaited<'_>,
    ready: impl Fn(&PlantCore) -> bool,
    again: &[PlantOutput],
    pacing: &mut Pacing,
    writers: &WritersOf,
) -> anyhow::Result<bool> {
    let max_pause = std::time::Duration::from_secs_f64(RESEND_MAX);
    let timeout = pacing.timeout;
    let start = std::time::Instant::now();
    let mut pause = pacing.first_pause();
    let mut sent = 0u32;
    let mut next_send = start + pause;
    let mut next_report = start + timeout;
    let mut stalled = false;
    let mut buf = Vec::new();
    while !ready(core) {
        let now = std::time::Instant::now();
        if now >= next_send {
            for o in again {
                emit(io, o.clone())?;
            }
            sent += 1;
            if at.topics == ["valve_command"] {
                core.resends.1 += 1;
                // While a command is awaited: the state the controller last published, so
                // a restarted one continues from it (sent at each resend, like the outputs).
                if let Some(h) = core.held_controller_state() {
                    emit(io, PlantOutput::HeldControllerState(h.clone()))?;
                }
            } else {
                core.resends.0 += 1;
            }
            if sent >= RESENDS_AT_FIRST_PAUSE {
                pause = (pause * 2).min(max_pause);
            }
            next_send = now + pause;
        }
        if now >= next_report {
            next_report = now + timeout;
            stalled = true;
            let from = writers_named(writers, at.topics);
            let d = stall(Level::Error, at.t_ns, now - start, at.what, from.as_deref());
            emit(io, PlantOutput::Diagnostic(d))?;
        }
        let wake = next_send.min(next_report).saturating_duration_since(now);
        if !io.wait(wake, &mut buf) {
            return Ok(false);
        }
        for i in buf.drain(..) {
            take(core, io, i, Some(at.t_ns))?;
        }
    }
    pacing.record(start.elapsed());
    if stalled {
        let d = stall(Level::Ok, at.t_ns, start.elapsed(), at.what, None);
        emit(io, PlantOutput::Diagnostic(d))?;
    }
    Ok(true)
}

/// How many recent lockstep waits the first resend is judged on.
const RECENT_WAITS: usize = 32;

/// The pace of a lockstep wait: the stall report interval and the first resend. The
/// first resend of a step comes after `node.lockstep_resend` or, when the loop's recent
/// waits were longer (a loaded host, a secured loop: answers that take 5 ms on a busy
/// 2-core machine), after twice their median: a resend before the answer can come only
/// adds traffic, and a secured loop that resent each step every 2 ms crawled (8 926
/// repeated steps of 4 000, not done in 120 s, while another build ran). The median is
/// not moved by the few steps a lost sample delays, so loss repair keeps its pace.
struct Pacing {
    resend: std::time::Duration,
    timeout: std::time::Duration,
    waits: [std::time::Duration; RECENT_WAITS],
    count: usize,
}

impl Pacing {
    fn new(resend: std::time::Duration, timeout: std::time::Duration) -> Self {
        Self {
            resend,
            timeout,
            waits: [std::time::Duration::ZERO; RECENT_WAITS],
            count: 0,
        }
    }

    /// The pause before a step's first resend.
    fn first_pause(&self) -> std::time::Duration {
        let n = self.count.min(RECENT_WAITS);
        if n < RECENT_WAITS / 4 {
            return self.resend;
        }
        let mut recent = self.waits;
        let recent = &mut recent[..n];
        recent.sort_unstable();
        (recent[n / 2] * 2)
            .max(self.resend)
            .min(std::time::Duration::from_secs_f64(RESEND_MAX))
    }

    fn record(&mut self, wait: std::time::Duration) {
        self.waits[self.count % RECENT_WAITS] = wait;
        self.count += 1;
    }
}

/// The writers the shell sees on a topic (the name as the plant subscribes it), as
/// printable ids; what a stall report says the plant is waiting on. Tests on channels have
/// none.
pub type WritersOf = Option<brake_node::ros::WriterLookup>;

/// `topic: writer, writer; topic: no matched writer` for `topics`, if the shell can say.
fn writers_named(writers: &WritersOf, topics: &[&str]) -> Option<String> {
    let w = writers.as_ref()?;
    let parts: Vec<String> = topics
        .iter()
        .map(|t| {
            let ids = w(t);
            if ids.is_empty() {
                format!("{t}: no matched writer")
            } else {
                format!("{t}: {}", ids.join(", "))
            }
        })
        .collect();
    Some(parts.join("; "))
}

/// The lockstep loop's state for `/diagnostics` (also logged): ERROR while it waits
/// longer than `node.input_timeout` for `what` of the step at `t_ns` (from the writers
/// `from`, if known), OK once it came.
fn stall(
    level: Level,
    t_ns: i64,
    waited: std::time::Duration,
    what: &str,
    from: Option<&str>,
) -> Diagnostic {
    let t = t_ns as f64 * 1e-9;
    let waited_s = waited.as_secs_f64();
    let message = if level == Level::Ok {
        tracing::info!(t, waited_s, "lockstep resumed: {what} arrived");
        format!("lockstep resumed at t = {t} s: {what} came after {waited_s:.1} s")
    } else {
        let from_s = from.unwrap_or("unknown");
        tracing::warn!(
            t,
            waited_s,
            writers = from_s,
            "waiting for {what} of this step"
        );
        let mut m = format!(
            "lockstep stalled at t = {t} s: waiting {waited_s:.1} s for {what} of this step"
        );
        if let Some(f) = from {
            m.push_str(&format!(" (writers: {f})"));
        }
        m
    };
    let mut d = Diagnostic::new(level, message);
    d.values = vec![
        ("sim_time_s".into(), t.to_string()),
        ("waited_s".into(), format!("{waited_s:.3}")),
        ("waiting_for".into(), what.to_string()),
    ];
    if let Some(f) = from {
        d.values.push(("writers".into(), f.to_string()));
    }
    d
}

/// Runs the plant until `duration` is reached or the input channel closes.
pub async fn run(cfg: PlantNodeConfig, io: PlantIo) -> anyhow::Result<PlantSummary> {
    run_with_clock(cfg, io, false).await
}

/// [`run`], with `use_sim_time`: in real-time mode the plant then takes its time from
/// `PlantInput::Clock` (`/clock`): each clock at or past the next period integrates the
/// sim time elapsed since the last step (whole periods, at most 10 000) and stamps the
/// outputs with it; without a clock it stands still. Lockstep ignores it (the plant is
/// the time master there).
pub async fn run_with_clock(
    cfg: PlantNodeConfig,
    io: PlantIo,
    use_sim_time: bool,
) -> anyhow::Result<PlantSummary> {
    run_with_writers(cfg, io, use_sim_time, None).await
}

/// [`run_with_clock`], with the shell's view of the writers of a topic for the lockstep
/// stall report.
pub async fn run_with_writers(
    cfg: PlantNodeConfig,
    io: PlantIo,
    use_sim_time: bool,
    writers: WritersOf,
) -> anyhow::Result<PlantSummary> {
    on_channels(cfg, None, io, use_sim_time, writers).await
}

/// [`run_with_clock`] for a composed unit (tests drive it on channels).
pub async fn run_unit(
    cfg: PlantNodeConfig,
    valve: InProcessValve,
    io: PlantIo,
    use_sim_time: bool,
) -> anyhow::Result<PlantSummary> {
    on_channels(cfg, Some(valve), io, use_sim_time, None).await
}

async fn on_channels(
    cfg: PlantNodeConfig,
    valve: Option<InProcessValve>,
    io: PlantIo,
    use_sim_time: bool,
    writers: WritersOf,
) -> anyhow::Result<PlantSummary> {
    let PlantIo {
        inputs,
        outputs,
        wall_clock,
    } = io;
    brake_node::driver::run_on_channels("plant", inputs, outputs, move |io| {
        drive_with(cfg, valve, io, wall_clock, use_sim_time, writers)
    })
    .await
}

/// Runs the plant's core on `io` on the calling thread until `duration` is reached or the
/// inputs close: the lockstep driver, or real time on the wall clock or `/clock`.
pub fn drive(
    cfg: PlantNodeConfig,
    io: &mut PlantLoopIo<'_>,
    wall_clock: fn() -> i64,
    use_sim_time: bool,
    writers: WritersOf,
) -> anyhow::Result<PlantSummary> {
    drive_with(cfg, None, io, wall_clock, use_sim_time, writers)
}

/// [`drive`], for a composed unit when `valve` is given: the plant of `cfg` with the valve
/// in-process.
pub fn drive_with(
    cfg: PlantNodeConfig,
    valve: Option<InProcessValve>,
    io: &mut PlantLoopIo<'_>,
    wall_clock: fn() -> i64,
    use_sim_time: bool,
    writers: WritersOf,
) -> anyhow::Result<PlantSummary> {
    let core = match valve {
        Some(v) => PlantCore::composed(&cfg, v)?,
        None => PlantCore::new(&cfg)?,
    };
    drive_core(cfg, core, io, wall_clock, use_sim_time, writers)
}

fn drive_core(
    cfg: PlantNodeConfig,
    mut core: PlantCore,
    io: &mut PlantLoopIo<'_>,
    wall_clock: fn() -> i64,
    use_sim_time: bool,
    writers: WritersOf,
) -> anyhow::Result<PlantSummary> {
    match cfg.node.mode {
        TimingMode::Lockstep => lockstep(&cfg, &mut core, io, &writers)?,
        TimingMode::RealTime => real_time(&cfg, &mut core, io, wall_clock, use_sim_time)?,
    }
    Ok(core.summary())
}

pub(crate) fn end_ns(cfg: &PlantNodeConfig) -> Option<i64> {
    (cfg.node.duration > 0.0).then(|| brake_node::timing::nanos_of_secs(cfg.node.duration))
}

/// Lockstep: the plant is the time master. Each step announces its time on `/clock`,
/// waits (with `node.wait_for_disturbance`) for that step's disturbance samples, publishes
/// its outputs and waits for the controller's command stamped with the step, then
/// integrates one period.
fn lockstep(
    cfg: &PlantNodeConfig,
    core: &mut PlantCore,
    io: &mut PlantLoopIo<'_>,
    writers: &WritersOf,
) -> anyhow::Result<()> {
    let dt_ns = brake_node::timing::nanos_of_secs(cfg.integration.step);
    let end = end_ns(cfg);
    let mut pacing = Pacing::new(
        std::time::Duration::from_secs_f64(cfg.node.lockstep_resend),
        std::time::Duration::from_secs_f64(cfg.node.input_timeout),
    );
    loop {
        let t_ns = core.steps() as i64 * dt_ns;
        if end.is_some_and(|e| t_ns >= e) {
            return Ok(());
        }
        let tick = PlantOutput::Clock { stamp_ns: t_ns };
        emit(io, tick.clone())?;
        if core.is_composed() {
            if !composed_lockstep_step(cfg, core, io, writers, &mut pacing, t_ns, tick)? {
                return Ok(());
            }
            continue;
        }
        if cfg.node.wait_for_disturbance {
            let at = Awaited {
                t_ns,
                what: "friction and suspension",
                topics: &["friction", "suspension"],
            };
            let ready = |c: &PlantCore| c.has_disturbance_of(t_ns);
            if !wait_for(
                core,
                io,
                at,
                ready,
                std::slice::from_ref(&tick),
                &mut pacing,
                writers,
            )? {
                return Ok(());
            }
        }
        let published = core.publish(t_ns)?;
        emit(io, published.clone())?;
        // The controller answers with the command stamped with this step's time; it
        // ignores a repeated stamp except to repeat its answer. The tick goes out again
        // too: a controller that missed this step's force demand (its reader matched
        // the disturbance generator's writer after the sample) cannot answer until the
        // generator, seeing the tick repeated, repeats the demand.
        let at = Awaited {
            t_ns,
            what: if core.held_controller_state().is_some() {
                "valve_command and controller_state"
            } else {
                "valve_command"
            },
            topics: &["valve_command"],
        };
        let ready = |c: &PlantCore| c.has_command_of(t_ns);
        if !wait_for(
            core,
            io,
            at,
            ready,
            &[tick, published],
            &mut pacing,
            writers,
        )? {
            return Ok(());
        }
        core.step(1)?;
    }
}

/// One lockstep step of a composed unit at `t_ns`, its `tick` sent: waits for what the
/// step needs (disturbance, demand), publishes when due and integrates plant and valve.
/// `false` when the inputs closed.
fn composed_lockstep_step(
    cfg: &PlantNodeConfig,
    core: &mut PlantCore,
    io: &mut PlantLoopIo<'_>,
    writers: &WritersOf,
    pacing: &mut Pacing,
    t_ns: i64,
    tick: PlantOutput,
) -> anyhow::Result<bool> {
    let disturbance = cfg.node.wait_for_disturbance;
    let demand = core.composed.as_ref().is_some_and(|c| c.wait_for_demand);
    let (what, topics): (&str, &[&str]) = match (disturbance, demand) {
        (true, true) => (
            "friction, suspension and force_demand",
            &["friction", "suspension", "force_demand"],
        ),
        (true, false) => ("friction and suspension", &["friction", "suspension"]),
        (false, true) => ("force_demand", &["force_demand"]),
        (false, false) => ("", &[]),
    };
    if disturbance || demand {
        let at = Awaited { t_ns, what, topics };
        let ready = |c: &PlantCore| c.has_unit_inputs_of(t_ns, disturbance);
        let again = std::slice::from_ref(&tick);
        if !wait_for(core, io, at, ready, again, pacing, writers)? {
            return Ok(false);
        }
    }
    let published = core.publish(t_ns)?;
    if core.publish_due() {
        emit(io, published)?;
    }
    core.step(1)?;
    Ok(true)
}

/// How long a sim-time wait for `/clock` lasts before the loop looks again.
pub(crate) const IDLE: std::time::Duration = std::time::Duration::from_millis(100);

/// Real time: one step per period of the wall clock (a [`brake_node::rt::Ticker`] on this
/// thread) or of `/clock`, with the inputs that arrived meanwhile judged against that
/// time. Sim time integrates every whole period that passed (at most 10 000).
fn real_time(
    cfg: &PlantNodeConfig,
    core: &mut PlantCore,
    io: &mut PlantLoopIo<'_>,
    wall_clock: fn() -> i64,
    use_sim_time: bool,
) -> anyhow::Result<()> {
    let dt_ns = brake_node::timing::nanos_of_secs(cfg.integration.step);
    let end = end_ns(cfg);
    let mut pace = Pace::new(dt_ns, 0, use_sim_time).each_clock();
    let mut buf = Vec::with_capacity(64);
    let t0_wall = wall_clock();
    let mut failed = None;
    loop {
        if !use_sim_time && end.is_some_and(|e| wall_clock() - t0_wall >= e) {
            break;
        }
        let period = pace.next(io, &mut buf, IDLE, wall_clock, |io, i, now| {
            if let PlantInput::Clock { stamp_ns } = i {
                return Taken::Clock(stamp_ns);
            }
            match take(core, io, i, now.ns()) {
                Ok(()) => Taken::Taken,
                Err(e) => {
                    failed = Some(e);
                    Taken::Stop
                }
            }
        });
        let (t_ns, periods) = match period {
            Period::Closed => break,
            Period::NotYet => continue,
            // A composed unit integrates the periods a late tick skipped, so its sim time
            // keeps wall time (its valve is in-process); the split plant skips them, as
            // each of its steps needs the controller's command.
            Period::Due {
                now_ns,
                periods,
                missed,
                ..
            } if core.is_composed() && !use_sim_time => (now_ns, periods + catch_up(missed)),
            Period::Due {
                now_ns, periods, ..
            } => (now_ns, periods),
        };
        if let Some(first) = pace.sim_start() {
            if end.is_some_and(|e| t_ns - first >= e) {
                break;
            }
        }
        let published = core.publish(t_ns)?;
        if core.publish_due() {
            emit(io, published)?;
        }
        let periods = periods.clamp(1, 10_000);
        // The watchdog stands in for a rig's valve driver; a composed unit has its valve.
        if !core.is_composed() {
            for d in core.supervise(t_ns, periods) {
                emit(io, PlantOutput::Diagnostic(d))?;
            }
        }
        core.step(periods)?;
    }
    if let Some(e) = failed {
        return Err(e);
    }
    if !use_sim_time {
        tracing::info!(
            steps = core.steps(),
            missed_periods = pace.wall_missed(),
            "real-time plant timing"
        );
    }
    Ok(())
}

/// Most skipped periods a composed unit integrates at one late tick: 50 ms at the default
/// 2 kHz. A tick later than that (a host that stalled) loses the rest, so a loop that is
/// behind never spends a whole tick catching up and falls further behind.
pub const MAX_CATCH_UP: u64 = 100;

/// The skipped periods to integrate at a tick that skipped `missed`.
pub fn catch_up(missed: u64) -> i64 {
    missed.min(MAX_CATCH_UP) as i64
}

impl brake_node::ros::MalformedInput for PlantInput {
    fn malformed(topic: &str, message: String) -> Self {
        PlantInput::Malformed {
            topic: topic.to_string(),
            message,
        }
    }

    fn refused(e: Rejection) -> Self {
        PlantInput::Refused(e)
    }
}

#[cfg(test)]
mod core_tests {
    use super::*;

    fn valve(stamp_ns: i64, spool_position: f64) -> PlantInput {
        PlantInput::Valve {
            stamp_ns,
            spool_position,
        }
    }

    #[test]
    fn the_first_resend_follows_the_median_wait_not_its_outliers() {
        use std::time::Duration;
        let ms = Duration::from_millis;
        let mut p = Pacing::new(ms(2), ms(2000));
        // Too few waits yet: the configured pause.
        for _ in 0..7 {
            p.record(ms(10));
        }
        assert_eq!(p.first_pause(), ms(2));
        // Fast steps: the configured pause is the floor.
        let mut p = Pacing::new(ms(2), ms(2000));
        for _ in 0..RECENT_WAITS {
            p.record(Duration::from_micros(300));
        }
        assert_eq!(p.first_pause(), ms(2));
        // Slow steps (a loaded host): twice their median.
        for _ in 0..RECENT_WAITS {
            p.record(ms(5));
        }
        assert_eq!(p.first_pause(), ms(10));
        // A quarter of the steps delayed by a lost sample do not move it.
        for i in 0..RECENT_WAITS {
            p.record(if i % 4 == 0 { ms(200) } else { ms(5) });
        }
        assert_eq!(p.first_pause(), ms(10));
        // Never beyond the longest pause.
        for _ in 0..RECENT_WAITS {
            p.record(Duration::from_secs(1));
        }
        assert_eq!(p.first_pause(), Duration::from_secs_f64(RESEND_MAX));
    }

    #[test]
    fn a_resend_pause_outside_its_range_is_refused_by_name() {
        for bad in [0.0, -0.002, 5e-5, 0.5, f64::NAN] {
            let mut cfg = PlantNodeConfig::default();
            cfg.node.lockstep_resend = bad;
            let e = cfg.validate().expect_err("refused").to_string();
            assert!(e.contains("node.lockstep_resend"), "{bad}: {e}");
        }
        let mut cfg = PlantNodeConfig::default();
        cfg.node.lockstep_resend = RESEND_MAX;
        cfg.validate().unwrap();
    }

    #[test]
    fn one_step_of_three_periods_is_three_steps_of_one() {
        let cfg = PlantNodeConfig::default();
        let dt = nanos(&cfg);
        let mut once = PlantCore::new(&cfg).unwrap();
        let mut thrice = PlantCore::new(&cfg).unwrap();
        for c in [&mut once, &mut thrice] {
            c.accept(valve(0, 1e-3), Some(0)).unwrap();
        }
        once.publish(0).unwrap();
        once.step(3).unwrap();
        for k in 0..3 {
            thrice.publish(k * dt).unwrap();
            thrice.step(1).unwrap();
        }
        assert_eq!(once.steps(), 3);
        assert_eq!(once.state, thrice.state, "bit-identical integration");
    }

    #[test]
    fn the_step_integrates_the_command_answering_the_published_outputs() {
        let cfg = PlantNodeConfig::default();
        let mut core = PlantCore::new(&cfg).unwrap();
        core.step(1).unwrap();
        assert_eq!(core.steps(), 0, "nothing to integrate before a publish");
        core.publish(0).unwrap();
        assert!(!core.has_command_of(0));
        core.accept(valve(0, 2e-3), Some(0)).unwrap();
        assert!(core.has_command_of(0));
        let before = core.state;
        core.step(1).unwrap();
        assert_ne!(core.state, before);
        // A command outside the spool stroke is refused and counted; the state is kept.
        let e = core.accept(valve(nanos(&cfg), 1.0), Some(nanos(&cfg)));
        assert!(e.is_err(), "{e:?}");
        let s = core.summary();
        assert_eq!((s.steps, s.accepted, s.rejected), (1, 1, 1));
    }

    #[test]
    fn a_composed_unit_refuses_a_demand_beyond_its_own_pilot_by_name() {
        let cfg = PlantNodeConfig::default();
        let mut law = brake_controller::valve::ControllerParams::default();
        law.spool.max_set_pressure = 50e5;
        let max = law.max_demand();
        let valve = InProcessValve {
            law,
            wait_for_demand: false,
            publish_every: 1,
        };
        let mut core = PlantCore::composed(&cfg, valve).unwrap();
        let demand = |force| PlantInput::Demand {
            writer: WriterId([3; 16]),
            stamp_ns: 0,
            force,
        };
        core.accept(demand(0.99 * max), Some(0)).unwrap();
        let e = core
            .accept(demand(1.01 * max), Some(0))
            .expect_err("refused");
        assert!(e.to_string().contains("force"), "{e}");
    }

    /// The friction coefficient a real-time plant at `hold` applies at each of `at_ms`,
    /// given mu samples `(stamp [ms], mu)` as they arrive.
    fn mu_applied(hold: InputHold, samples: &[(i64, f64)], at_ms: &[i64]) -> Vec<f64> {
        let mut cfg = PlantNodeConfig::default();
        cfg.node.mode = TimingMode::RealTime;
        cfg.node.input_hold = hold;
        cfg.validate().unwrap();
        let mut core = PlantCore::new(&cfg).unwrap();
        let ms = 1_000_000;
        let mut next = samples.iter().peekable();
        at_ms
            .iter()
            .map(|&t| {
                while let Some(&&(stamp, mu)) = next.peek().filter(|s| s.0 <= t) {
                    let input = PlantInput::Friction {
                        stamp_ns: stamp * ms,
                        friction_coefficient: mu,
                    };
                    core.accept(input, Some(t * ms)).unwrap();
                    next.next();
                }
                match core.publish(t * ms).unwrap() {
                    PlantOutput::State { inputs, .. } => inputs.friction_coefficient,
                    other => panic!("{other:?}"),
                }
            })
            .collect()
    }

    #[test]
    fn a_first_order_hold_ramps_between_samples_one_interval_late() {
        // mu 0.38 at 0 ms, 0.28 at 50 ms (a 20 Hz stream), then nothing new.
        let samples = [(0, 0.38), (50, 0.28)];
        let at = [10, 50, 75, 100, 140];
        let zoh = mu_applied(InputHold::ZeroOrder, &samples, &at);
        assert_eq!(zoh, [0.38, 0.28, 0.28, 0.28, 0.28], "a step at the arrival");
        let foh = mu_applied(InputHold::FirstOrder, &samples, &at);
        let want = [0.38, 0.38, 0.33, 0.28, 0.28];
        for (got, want) in foh.iter().zip(want) {
            assert!((got - want).abs() < 1e-12, "{foh:?}");
        }
        // The initial coefficient is no sample: the first one applies as it comes.
        let first = mu_applied(InputHold::FirstOrder, &[(20, 0.3)], &[20, 30]);
        assert_eq!(first, [0.3, 0.3]);
    }

    #[test]
    fn a_first_order_hold_is_refused_in_lockstep_by_name() {
        let mut cfg = PlantNodeConfig::default();
        cfg.node.input_hold = InputHold::FirstOrder;
        let e = cfg.validate().expect_err("lockstep");
        assert!(e.to_string().contains("node.input_hold"), "{e}");
    }

    fn nanos(cfg: &PlantNodeConfig) -> i64 {
        brake_node::timing::nanos_of_secs(cfg.integration.step)
    }
}
