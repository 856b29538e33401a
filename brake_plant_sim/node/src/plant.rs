//! The plant node's logic: lockstep (time master: publishes `/clock`, steps only when the
//! controller's command for the current step has arrived) or real time (steps on a timer
//! with the latest inputs). Inputs are validated; rejected samples are counted, reported
//! and leave the state untouched.

use brake_node::diagnostics::Diagnostic;
use brake_node::input_guard::{InputGuard, Rejection};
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
}

impl Default for PlantNodeSettings {
    fn default() -> Self {
        Self {
            mode: TimingMode::Lockstep,
            wait_for_disturbance: false,
            initial_friction_coefficient: 0.38,
            duration: 0.0,
            input_timeout: 2.0,
            max_input_age: 0.05,
            wait_for_subscribers: 1,
            min_readers_per_topic: 0,
            loop_qos: brake_node::ros::LoopQos::Reliable,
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
        check(
            "node.max_input_age",
            self.node.max_input_age,
            Rule::Positive,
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

/// How a run ended.
#[derive(Debug, Clone, PartialEq, Default)]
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
const MAX_SPOOL: f64 = 0.05;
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
}

impl Inputs {
    fn new(cfg: &PlantNodeConfig) -> Self {
        let age = match cfg.node.mode {
            TimingMode::Lockstep => None,
            TimingMode::RealTime => Some(cfg.node.max_input_age),
        };
        Self {
            valve: InputGuard::new("valve_command", age),
            friction: InputGuard::new("friction", age),
            suspension: InputGuard::new("suspension", age),
            clock: InputGuard::new("/clock", None),
            y: (i64::MIN, 0.0),
            mu: (i64::MIN, cfg.node.initial_friction_coefficient),
            geometry: (i64::MIN, 0.0, 0.0),
        }
    }

    /// Validates and stores one sample; `now_ns` is the node's current time.
    fn accept(&mut self, input: PlantInput, now_ns: i64) -> Result<(), Rejection> {
        let now = now_ns as f64 * 1e-9;
        match input {
            PlantInput::Valve {
                stamp_ns,
                spool_position,
            } => {
                let s = stamp_ns as f64 * 1e-9;
                let r = self.valve.stamp(s, now).and_then(|_| {
                    self.valve
                        .value("spool_position", spool_position, -MAX_SPOOL, MAX_SPOOL)
                });
                let y = self.valve.record(s, r)?;
                self.y = (stamp_ns, y);
            }
            PlantInput::Friction {
                stamp_ns,
                friction_coefficient,
            } => {
                let s = stamp_ns as f64 * 1e-9;
                let r = self.friction.stamp(s, now).and_then(|_| {
                    self.friction
                        .value("friction_coefficient", friction_coefficient, 0.0, 1.0)
                });
                let mu = self.friction.record(s, r)?;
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
                    .stamp(s, now)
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
                let (dy, dx) = self.suspension.record(s, r)?;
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

async fn reject(io: &PlantIo, e: &Rejection, inputs: &Inputs) -> anyhow::Result<()> {
    let (a, r) = inputs.totals();
    emit(io, PlantOutput::Diagnostic(Diagnostic::rejected(e, a, r))).await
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
    while !ready(inputs) {
        match tokio::time::timeout(RESEND, io.inputs.recv()).await {
            Ok(Some(i)) => {
                if let Err(e) = inputs.accept(i, t_ns) {
                    reject(io, &e, inputs).await?;
                }
            }
            Ok(None) => return Ok(false),
            Err(_) => {
                for o in again {
                    emit(io, o.clone()).await?;
                }
                waited += RESEND;
                if waited >= timeout {
                    waited = std::time::Duration::ZERO;
                    tracing::warn!(t = t_ns as f64 * 1e-9, "waiting for {what} of this step");
                }
            }
        }
    }
    Ok(true)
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
    let dt = cfg.integration.step;
    let dt_ns = brake_node::timing::nanos_of_secs(dt);
    let mut sim = SimPeriods::new(dt_ns);
    // Sim time: periods that passed since the last step, integrated at the next one.
    let mut sim_periods = 1;
    let mut state = plant.initial_state();
    let mut inputs = Inputs::new(&cfg);
    let mut k: u64 = 0;
    let end_ns = if cfg.node.duration > 0.0 {
        Some(brake_node::timing::nanos_of_secs(cfg.node.duration))
    } else {
        None
    };
    let timeout = std::time::Duration::from_secs_f64(cfg.node.input_timeout);
    let mut ticks = if cfg.node.mode == TimingMode::RealTime && !sim_time {
        Some(brake_node::rt::Ticks::spawn("plant ticker", dt_ns, 0)?)
    } else {
        None
    };
    let t0_wall = (io.wall_clock)();
    let mut last = PlantOutputs::default();
    loop {
        let mut t_ns = match cfg.node.mode {
            TimingMode::Lockstep => k as i64 * dt_ns,
            TimingMode::RealTime => (io.wall_clock)(),
        };
        if !sim_time
            && end_ns.is_some_and(|e| {
                (t_ns
                    - if cfg.node.mode == TimingMode::RealTime {
                        t0_wall
                    } else {
                        0
                    })
                    >= e
            })
        {
            break;
        }
        if cfg.node.mode == TimingMode::Lockstep {
            emit(&io, PlantOutput::Clock { stamp_ns: t_ns }).await?;
            // Volatile topics drop samples sent before a reader matched: say it again.
            let ready = |i: &Inputs| i.mu.0 >= t_ns && i.geometry.0 >= t_ns;
            if cfg.node.wait_for_disturbance
                && !wait_for(
                    &mut io,
                    &mut inputs,
                    t_ns,
                    ready,
                    &[PlantOutput::Clock { stamp_ns: t_ns }],
                    timeout,
                    "friction and suspension",
                )
                .await?
            {
                return Ok(summary(k, &inputs, last));
            }
        } else if sim_time {
            // Wait for a /clock at or past the next period; other inputs are judged
            // against the sim clock.
            let due = loop {
                let Some(i) = io.inputs.recv().await else {
                    return Ok(summary(k, &inputs, last));
                };
                if let PlantInput::Clock { stamp_ns } = i {
                    sim.observe(stamp_ns);
                    if let Some(due) = sim.due() {
                        break due;
                    }
                } else if let Err(e) = inputs.accept(i, sim.now().unwrap_or(i64::MIN / 2)) {
                    reject(&io, &e, &inputs).await?;
                }
            };
            if end_ns.is_some_and(|e| due.now_ns - sim.first() >= e) {
                break;
            }
            t_ns = due.now_ns;
            sim_periods = due.periods.clamp(1, 10_000);
        } else {
            if let Some(t) = ticks.as_mut() {
                if !t.next().await {
                    break;
                }
            }
            t_ns = (io.wall_clock)();
            while let Ok(i) = io.inputs.try_recv() {
                if let Err(e) = inputs.accept(i, t_ns) {
                    reject(&io, &e, &inputs).await?;
                }
            }
        }
        let pose = match plant.pose(inputs.geometry.1, inputs.geometry.2) {
            Ok(p) => p,
            Err(e) => {
                tracing::error!("linkage: {e}");
                plant.pose(0.0, 0.0)?
            }
        };
        let mut u = PlantInputs {
            spool_position: inputs.y.1,
            friction_coefficient: inputs.mu.1,
            suspension_travel: inputs.geometry.1,
            arm_length_change: inputs.geometry.2,
            drive_torque: 0.0,
        };
        let outputs = plant.outputs(&state, &u, &pose);
        last = outputs;
        emit(
            &io,
            PlantOutput::State {
                stamp_ns: t_ns,
                outputs,
                inputs: u,
                state,
            },
        )
        .await?;
        if cfg.node.mode == TimingMode::Lockstep {
            // The controller answers with the command stamped with this step's time; it
            // ignores a repeated stamp except to repeat its answer. The tick goes out again
            // too: a controller that missed this step's force demand (its reader matched
            // the disturbance generator's writer after the sample) cannot answer until the
            // generator, seeing the tick repeated, repeats the demand.
            let again = [
                PlantOutput::Clock { stamp_ns: t_ns },
                PlantOutput::State {
                    stamp_ns: t_ns,
                    outputs,
                    inputs: u,
                    state,
                },
            ];
            if !wait_for(
                &mut io,
                &mut inputs,
                t_ns,
                |i: &Inputs| i.y.0 == t_ns,
                &again,
                timeout,
                "valve_command",
            )
            .await?
            {
                return Ok(summary(k, &inputs, last));
            }
            u.spool_position = inputs.y.1;
        }
        // Sim time integrates every whole period that passed since the last step.
        for _ in 0..sim_periods {
            state = plant.step(&state, &u, &pose);
            k += 1;
        }
    }
    if cfg.node.mode == TimingMode::RealTime {
        tracing::info!(
            steps = k,
            missed_periods = ticks.as_ref().map_or(0, |t| t.missed()),
            "real-time plant timing"
        );
    }
    Ok(summary(k, &inputs, last))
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
}
