//! The plant node's logic: lockstep (time master: publishes `/clock`, steps only when the
//! controller's command for the current step has arrived) or real time (steps on a timer
//! with the latest inputs). Inputs are validated; rejected samples are counted, reported
//! and leave the state untouched.

use brake_node::diagnostics::{Diagnostic, Level};
use brake_node::ingress::RejectionLog;
use brake_node::input_guard::{InputGuard, NodeClock, Rejection, StampUse, WriterId};
use brake_node::timing::SimPeriods;
pub use brake_node::timing::TimingMode;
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
    /// Stop after this much simulated time [s]; 0 runs until shut down.
    pub duration: f64,
    /// Warn when a lockstep input is awaited longer than this [s].
    pub input_timeout: f64,
    /// Reject inputs older than this in real-time mode [s].
    pub max_input_age: f64,
    /// Reject inputs stamped further than this ahead of the plant's clock [s] (lockstep:
    /// its step time; real time: wall or sim time), without moving any watermark.
    pub max_future_stamp: f64,
    /// Rejections are logged and reported on `/diagnostics` at most once per (topic,
    /// reason) per this interval [s], with the count since the last report; 0 reports each.
    pub report_interval: f64,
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
    /// Once `duration` is run: `exit` (after the last samples' delivery time) or
    /// `stay_until_signal` (writers stay up for readers that are behind, until
    /// SIGINT/SIGTERM; what `brake_launch` uses, so that it can stop the recorder first).
    pub at_end: brake_node::ros::AtEnd,
    /// When `duration` is run, write the run's summary (JSON: steps, accepted and rejected
    /// inputs, last outputs in SI units) to this file; empty: none. Written whole
    /// (temporary file, then renamed), so its presence means the scenario ended.
    pub summary_file: String,
}

/// Default lead a stamp may have over the receiving node's clock [s]: 20 periods of the
/// default 50 us step, above the jitter of stamps taken on one host.
pub const DEFAULT_MAX_FUTURE_STAMP: f64 = 1e-3;

impl Default for PlantNodeSettings {
    fn default() -> Self {
        Self {
            mode: TimingMode::Lockstep,
            wait_for_disturbance: false,
            initial_friction_coefficient: 0.38,
            duration: 0.0,
            input_timeout: 2.0,
            max_input_age: 0.05,
            max_future_stamp: DEFAULT_MAX_FUTURE_STAMP,
            report_interval: 1.0,
            wait_for_subscribers: 1,
            min_readers_per_topic: 0,
            loop_qos: brake_node::ros::LoopQos::Reliable,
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
        check("node.duration", self.node.duration, Rule::NonNegative)?;
        check(
            "node.input_timeout",
            self.node.input_timeout,
            Rule::Positive,
        )?;
        brake_node::input_guard::check_input_settings(
            self.node.max_input_age,
            self.node.max_future_stamp,
            self.node.report_interval,
        )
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
    /// `/clock` (real-time mode with `use_sim_time` only): the plant's time.
    Clock { stamp_ns: i64 },
    /// A sample that could not be decoded.
    Malformed { topic: String, message: String },
    /// A sample refused for its writer (a second writer, a wrong type).
    Refused(Rejection),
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
}

/// How a run ended (also the JSON of `node.summary_file`).
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct PlantSummary {
    pub steps: u64,
    pub accepted: u64,
    pub rejected: u64,
    /// Outputs of the last step taken.
    pub last: PlantOutputs,
}

/// How long a lockstep wait lasts before the last output is sent again.
const RESEND: std::time::Duration = std::time::Duration::from_millis(200);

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
    y: (i64, f64),
    mu: (i64, f64),
    geometry: (i64, f64, f64),
    log: RejectionLog,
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
            y: (i64::MIN, 0.0),
            mu: (i64::MIN, cfg.node.initial_friction_coefficient),
            geometry: (i64::MIN, 0.0, 0.0),
            log: RejectionLog::new(std::time::Duration::from_secs_f64(cfg.node.report_interval)),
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
                self.mu = (stamp_ns, mu);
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
                self.geometry = (stamp_ns, dy, dx);
            }
            // Time, not a sample: the real-time loop consumes it before `accept`.
            PlantInput::Clock { .. } => {}
            PlantInput::Malformed { topic, message } => {
                let guard = match topic.as_str() {
                    "friction" => &mut self.friction,
                    "suspension" => &mut self.suspension,
                    "/clock" => &mut self.clock,
                    _ => &mut self.valve,
                };
                guard.record::<()>(0.0, Err(Rejection::Malformed { topic, message }))?;
            }
            PlantInput::Refused(e) => {
                let guard = match e.topic().rsplit('/').next().unwrap_or_default() {
                    "friction" => &mut self.friction,
                    "suspension" => &mut self.suspension,
                    "clock" => &mut self.clock,
                    _ => &mut self.valve,
                };
                guard.count(&e);
                return Err(e);
            }
        }
        Ok(())
    }

    fn totals(&self) -> (u64, u64) {
        let g = [&self.valve, &self.friction, &self.suspension, &self.clock];
        (
            g.iter().map(|g| g.accepted).sum(),
            g.iter().map(|g| g.rejected_total()).sum(),
        )
    }
}

/// The channels a plant node runs on.
pub struct PlantIo {
    pub inputs: mpsc::Receiver<PlantInput>,
    pub outputs: mpsc::Sender<PlantOutput>,
    /// Wall-clock time source [ns] (real-time mode and input ages).
    pub wall_clock: fn() -> i64,
}

async fn emit(io: &PlantIo, o: PlantOutput) -> anyhow::Result<()> {
    io.outputs
        .send(o)
        .await
        .map_err(|_| anyhow::anyhow!("output channel closed"))
}

/// Reports a rejection: at most one log line and status per (topic, reason) per second.
async fn reject(io: &PlantIo, e: &Rejection, inputs: &mut Inputs) -> anyhow::Result<()> {
    let (a, r) = inputs.totals();
    match inputs.log.note(e, a, r, std::time::Instant::now()) {
        Some(d) => emit(io, PlantOutput::Diagnostic(d)).await,
        None => Ok(()),
    }
}

/// Lockstep wait: takes inputs until `ready`, sending the outputs `again` every [`RESEND`]
/// and warning every `timeout`. Returns `false` when the input channel closed.
async fn wait_for(
    io: &mut PlantIo,
    inputs: &mut Inputs,
    t_ns: i64,
    ready: impl Fn(&Inputs) -> bool,
    again: &[PlantOutput],
    timeout: std::time::Duration,
    what: &str,
) -> anyhow::Result<bool> {
    let mut waited = std::time::Duration::ZERO;
    let mut since_report = std::time::Duration::ZERO;
    let mut stalled = false;
    while !ready(inputs) {
        match tokio::time::timeout(RESEND, io.inputs.recv()).await {
            Ok(Some(i)) => {
                if let Err(e) = inputs.accept(i, Some(t_ns)) {
                    reject(io, &e, inputs).await?;
                }
            }
            Ok(None) => return Ok(false),
            Err(_) => {
                for o in again {
                    emit(io, o.clone()).await?;
                }
                waited += RESEND;
                since_report += RESEND;
                if since_report >= timeout {
                    since_report = std::time::Duration::ZERO;
                    stalled = true;
                    let d = stall(Level::Error, t_ns, waited, what);
                    emit(io, PlantOutput::Diagnostic(d)).await?;
                }
            }
        }
    }
    if stalled {
        let d = stall(Level::Ok, t_ns, waited, what);
        emit(io, PlantOutput::Diagnostic(d)).await?;
    }
    Ok(true)
}

/// The lockstep loop's state for `/diagnostics` (also logged): ERROR while it waits
/// longer than `node.input_timeout` for `what` of the step at `t_ns`, OK once it came.
fn stall(level: Level, t_ns: i64, waited: std::time::Duration, what: &str) -> Diagnostic {
    let t = t_ns as f64 * 1e-9;
    let waited_s = waited.as_secs_f64();
    let message = if level == Level::Ok {
        tracing::info!(t, waited_s, "lockstep resumed: {what} arrived");
        format!("lockstep resumed at t = {t} s: {what} came after {waited_s:.1} s")
    } else {
        tracing::warn!(t, waited_s, "waiting for {what} of this step");
        format!("lockstep stalled at t = {t} s: waiting {waited_s:.1} s for {what} of this step")
    };
    let mut d = Diagnostic::new(level, message);
    d.values = vec![
        ("sim_time_s".into(), t.to_string()),
        ("waited_s".into(), format!("{waited_s:.3}")),
        ("waiting_for".into(), what.to_string()),
    ];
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
    mut io: PlantIo,
    use_sim_time: bool,
) -> anyhow::Result<PlantSummary> {
    let sim_time = use_sim_time && cfg.node.mode == TimingMode::RealTime;
    let plant = Plant::new(cfg.plant_params())?;
    let dt_ns = brake_node::timing::nanos_of_secs(cfg.integration.step);
    let mut run = Run {
        state: plant.initial_state(),
        inputs: Inputs::new(&cfg),
        k: 0,
        last: PlantOutputs::default(),
        timeout: std::time::Duration::from_secs_f64(cfg.node.input_timeout),
    };
    let end_ns =
        (cfg.node.duration > 0.0).then(|| brake_node::timing::nanos_of_secs(cfg.node.duration));
    let mut sim = SimPeriods::new(dt_ns);
    let mut ticks = if cfg.node.mode == TimingMode::RealTime && !sim_time {
        Some(brake_node::rt::Ticks::spawn("plant ticker", dt_ns, 0)?)
    } else {
        None
    };
    let t0_wall = (io.wall_clock)();
    loop {
        // When this step happens [ns], and how many periods it integrates (sim time takes
        // every whole period that passed since the last step).
        let (t_ns, periods) = match (cfg.node.mode, ticks.as_mut()) {
            (TimingMode::Lockstep, _) => {
                let t_ns = run.k as i64 * dt_ns;
                if end_ns.is_some_and(|e| t_ns >= e)
                    || !run.lockstep_tick(&mut io, &cfg, t_ns).await?
                {
                    break;
                }
                (t_ns, 1)
            }
            (TimingMode::RealTime, None) => {
                let Some(due) = run.next_clock_period(&mut io, &mut sim).await? else {
                    break;
                };
                if end_ns.is_some_and(|e| due.now_ns - sim.first() >= e) {
                    break;
                }
                (due.now_ns, due.periods.clamp(1, 10_000))
            }
            (TimingMode::RealTime, Some(ticks)) => {
                if end_ns.is_some_and(|e| (io.wall_clock)() - t0_wall >= e) || !ticks.next().await {
                    break;
                }
                let t_ns = (io.wall_clock)();
                run.take_available(&mut io, t_ns).await?;
                (t_ns, 1)
            }
        };
        if !run.step(&mut io, &plant, &cfg, t_ns, periods).await? {
            break;
        }
    }
    if let Some(t) = &ticks {
        tracing::info!(
            steps = run.k,
            missed_periods = t.missed(),
            "real-time plant timing"
        );
    }
    Ok(summary(run.k, &run.inputs, run.last))
}

/// The state of one plant run between its steps.
struct Run {
    state: PlantState,
    inputs: Inputs,
    /// Steps integrated.
    k: u64,
    /// Outputs of the last step taken.
    last: PlantOutputs,
    /// How long a lockstep wait lasts before it warns.
    timeout: std::time::Duration,
}

impl Run {
    /// Lockstep: announces step time `t_ns` on `/clock` and, with
    /// `node.wait_for_disturbance`, waits for the disturbance samples of this step.
    /// `false` when the inputs closed.
    async fn lockstep_tick(
        &mut self,
        io: &mut PlantIo,
        cfg: &PlantNodeConfig,
        t_ns: i64,
    ) -> anyhow::Result<bool> {
        emit(io, PlantOutput::Clock { stamp_ns: t_ns }).await?;
        if !cfg.node.wait_for_disturbance {
            return Ok(true);
        }
        // Volatile topics drop samples sent before a reader matched: say it again.
        wait_for(
            io,
            &mut self.inputs,
            t_ns,
            |i: &Inputs| i.mu.0 >= t_ns && i.geometry.0 >= t_ns,
            &[PlantOutput::Clock { stamp_ns: t_ns }],
            self.timeout,
            "friction and suspension",
        )
        .await
    }

    /// Real time on sim time: takes inputs until a `/clock` at or past the next period;
    /// other inputs are judged against the sim clock. `None` when the inputs closed.
    async fn next_clock_period(
        &mut self,
        io: &mut PlantIo,
        sim: &mut SimPeriods,
    ) -> anyhow::Result<Option<brake_node::timing::Due>> {
        loop {
            let Some(i) = io.inputs.recv().await else {
                return Ok(None);
            };
            if let PlantInput::Clock { stamp_ns } = i {
                sim.observe(stamp_ns);
                if let Some(due) = sim.due() {
                    return Ok(Some(due));
                }
            } else if let Err(e) = self.inputs.accept(i, sim.now()) {
                reject(io, &e, &mut self.inputs).await?;
            }
        }
    }

    /// Real time on the wall clock: takes every input that arrived since the last tick.
    async fn take_available(&mut self, io: &mut PlantIo, t_ns: i64) -> anyhow::Result<()> {
        while let Ok(i) = io.inputs.try_recv() {
            if let Err(e) = self.inputs.accept(i, Some(t_ns)) {
                reject(io, &e, &mut self.inputs).await?;
            }
        }
        Ok(())
    }

    /// One step at `t_ns`: publishes the outputs of the current state, waits in lockstep for
    /// the controller's command of this step, then integrates `periods` RK4 steps. `false`
    /// when the inputs closed.
    async fn step(
        &mut self,
        io: &mut PlantIo,
        plant: &Plant,
        cfg: &PlantNodeConfig,
        t_ns: i64,
        periods: i64,
    ) -> anyhow::Result<bool> {
        let pose = match plant.pose(self.inputs.geometry.1, self.inputs.geometry.2) {
            Ok(p) => p,
            Err(e) => {
                tracing::error!("linkage: {e}");
                plant.pose(0.0, 0.0)?
            }
        };
        let mut u = PlantInputs {
            spool_position: self.inputs.y.1,
            friction_coefficient: self.inputs.mu.1,
            suspension_travel: self.inputs.geometry.1,
            arm_length_change: self.inputs.geometry.2,
            drive_torque: 0.0,
        };
        let outputs = plant.outputs(&self.state, &u, &pose);
        self.last = outputs;
        let published = PlantOutput::State {
            stamp_ns: t_ns,
            outputs,
            inputs: u,
            state: self.state,
        };
        emit(io, published.clone()).await?;
        if cfg.node.mode == TimingMode::Lockstep {
            // The controller answers with the command stamped with this step's time; it
            // ignores a repeated stamp except to repeat its answer. The tick goes out again
            // too: a controller that missed this step's force demand (its reader matched
            // the disturbance generator's writer after the sample) cannot answer until the
            // generator, seeing the tick repeated, repeats the demand.
            let again = [PlantOutput::Clock { stamp_ns: t_ns }, published];
            if !wait_for(
                io,
                &mut self.inputs,
                t_ns,
                |i: &Inputs| i.y.0 == t_ns,
                &again,
                self.timeout,
                "valve_command",
            )
            .await?
            {
                return Ok(false);
            }
            u.spool_position = self.inputs.y.1;
        }
        for _ in 0..periods {
            self.state = plant.step(&self.state, &u, &pose);
            self.k += 1;
        }
        Ok(true)
    }
}

fn summary(steps: u64, inputs: &Inputs, last: PlantOutputs) -> PlantSummary {
    let (accepted, rejected) = inputs.totals();
    PlantSummary {
        steps,
        accepted,
        rejected,
        last,
    }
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
