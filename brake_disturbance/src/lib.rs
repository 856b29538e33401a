//! The disturbance generator: plays a scenario's mu, dy, dx (and, if asked, the demand) as
//! topics. Lockstep: one sample per `/clock` tick, stamped with it. Real time:
//! `publish_rate` samples per second of wall time since start.
//!
//! This module is the sans-I/O core ([`DisturbanceCore`]) and its drivers ([`run`],
//! [`run_with_clock`]), driven through channels so tests exercise the node logic without
//! DDS; [`shell`] is the thin DDS shell the `brake_disturbance` binary runs.

pub mod shell;

use brake_node::diagnostics::{Diagnostic, Level};
use brake_node::driver::{LoopIo, Now, Pace, Period, Taken};
use brake_node::input_guard::{InputGuard, Rejection};
use brake_params::Validate;
use brake_plant_sim::disturbance::{ProfileSampler, SampleContext};
use brake_plant_sim::params::{check, ParamError, Rule};
use brake_plant_sim::scenario::Scenario;
use serde::{Deserialize, Serialize};
use tokio::sync::mpsc;

pub use brake_node::timing::TimingMode;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisturbanceNodeConfig {
    /// Path of the scenario YAML.
    pub scenario: String,
    /// Also publish the scenario's demand on `force_demand`.
    pub publish_demand: bool,
    pub mode: TimingMode,
    /// Samples per second in real-time mode [Hz].
    pub publish_rate: f64,
    /// Real time: reject `brake_state` older than this [s].
    pub max_input_age: f64,
    /// Before its first sample, wait until `friction`, `suspension` and (with
    /// `publish_demand`) `force_demand` each have at least this many readers (0: do not
    /// wait). `brake_launch` sets 2 when it records (the loop's reader and the recorder),
    /// so the bag starts at step 0 however late the recorder's readers match.
    pub min_readers_per_topic: u32,
    /// Rejections are logged and reported on `/diagnostics` at most once per (topic,
    /// reason) per this interval [s], with the count since the last report; 0 reports each.
    pub report_interval: f64,
    /// Writers sending nothing but bad samples, many a second, are quarantined: DDS
    /// discards their samples on arrival for a while (`docs/inputs.md`).
    pub quarantine: brake_node::ingress::QuarantineSettings,
    /// Once the scenario is run: `exit` or `stay_until_signal` (see the plant's
    /// `node.at_end`).
    pub at_end: brake_node::ros::AtEnd,
    /// Drive a container of units (`cars` > 0, real time): the same layout as the
    /// `brake_unit` container's, one sample stream per unit in its namespace, each unit's
    /// random walks reseeded with its index (`Scenario::for_unit`); `threads` is unused
    /// (one loop thread publishes for all). It reads the units' `brake_state` only for a
    /// scenario with a speed- or temperature-dependent profile.
    pub container: brake_node::layout::ContainerLayout,
}

impl Default for DisturbanceNodeConfig {
    fn default() -> Self {
        Self {
            scenario: String::new(),
            publish_demand: true,
            mode: TimingMode::Lockstep,
            publish_rate: 1000.0,
            max_input_age: 0.05,
            min_readers_per_topic: 0,
            report_interval: 1.0,
            quarantine: Default::default(),
            at_end: brake_node::ros::AtEnd::Exit,
            container: Default::default(),
        }
    }
}

impl Validate for DisturbanceNodeConfig {
    fn validate(&self) -> Result<(), ParamError> {
        if self.scenario.trim().is_empty() {
            return Err(ParamError::Inconsistent {
                field: "scenario".into(),
                message: "needs the path of a scenario YAML file".into(),
            });
        }
        check(
            "publish_rate",
            self.publish_rate,
            Rule::Within(0.1, 100_000.0),
        )?;
        check("max_input_age", self.max_input_age, Rule::Positive)?;
        check("report_interval", self.report_interval, Rule::NonNegative)?;
        self.container.validate(self.mode)?;
        self.quarantine.validate("")
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum DisturbanceInput {
    Clock {
        stamp_ns: i64,
    },
    /// Context for speed- and temperature-dependent mu, from `brake_state`: vehicle speed
    /// |omega| r [m/s] and disc temperature [K].
    PlantState {
        stamp_ns: i64,
        speed: f64,
        temperature: f64,
    },
    /// A sample that could not be decoded (wrong size, wrong type).
    Malformed {
        topic: String,
        message: String,
    },
    /// A sample refused for its writer (a second `/clock`, a wrong type).
    Refused(Rejection),
}

/// What the generator sends: a sample for `friction`, `suspension` (and `force_demand`),
/// or a status for `/diagnostics`.
#[derive(Debug, Clone, PartialEq)]
pub enum DisturbanceOutput {
    Sample(DisturbanceSample),
    Diagnostic(brake_node::diagnostics::Diagnostic),
    /// A writer to quarantine at the node's DDS participant (reported already).
    Quarantine(brake_node::ingress::Quarantined),
}

/// Largest plausible vehicle speed [m/s] and disc temperature [K] from `brake_state`.
const MAX_SPEED: f64 = 200.0;
const MAX_TEMPERATURE: f64 = 2000.0;
/// Largest plausible /clock [s] (about 31 years of sim time).
const MAX_CLOCK: f64 = 1e9;

#[derive(Debug, Clone, PartialEq)]
pub struct DisturbanceSample {
    pub stamp_ns: i64,
    pub friction_coefficient: f64,
    pub suspension_travel: f64,
    pub arm_length_change: f64,
    pub demand: Option<f64>,
}

pub struct DisturbanceIo {
    pub inputs: mpsc::Receiver<DisturbanceInput>,
    pub outputs: mpsc::Sender<DisturbanceOutput>,
    pub wall_clock: fn() -> i64,
}

struct Samplers {
    friction: ProfileSampler,
    dy: ProfileSampler,
    dx: ProfileSampler,
    demand: ProfileSampler,
    ctx: SampleContext,
}

impl Samplers {
    fn sample(
        &mut self,
        stamp_ns: i64,
        t: f64,
        publish_demand: bool,
    ) -> Result<DisturbanceSample, String> {
        let mu = self.friction.sample(t, &self.ctx);
        if !(0.0..=1.0).contains(&mu) {
            return Err(format!(
                "scenario friction {mu} at t = {t} s left [0, 1]; sample not published"
            ));
        }
        Ok(DisturbanceSample {
            stamp_ns,
            friction_coefficient: mu,
            suspension_travel: self.dy.sample(t, &self.ctx),
            arm_length_change: self.dx.sample(t, &self.ctx),
            demand: publish_demand.then(|| self.demand.sample(t, &self.ctx)),
        })
    }
}

/// The generator's input checks: `/clock` and `brake_state`, with their counts.
struct Guards {
    clock: InputGuard,
    state: InputGuard,
    log: brake_node::ingress::RejectionLog,
    quarantine: brake_node::ingress::Quarantine,
}

impl Guards {
    fn totals(&self) -> (u64, u64) {
        (
            self.clock.accepted + self.state.accepted,
            self.clock.rejected_total() + self.state.rejected_total(),
        )
    }
}

/// The disturbance generator's core, without I/O: validated `/clock` ticks and plant
/// states in ([`DisturbanceCore::accept`]), one sample of the scenario out per
/// [`DisturbanceCore::step`]. Time comes in as parameters.
pub struct DisturbanceCore {
    samplers: Samplers,
    guards: Guards,
    publish_demand: bool,
    /// The last sample published, repeated for a repeated lockstep tick.
    last: Option<DisturbanceSample>,
    /// The latest accepted `/clock` tick not yet taken [ns].
    tick: Option<i64>,
    /// Samples published.
    count: u64,
}

impl DisturbanceCore {
    pub fn new(cfg: &DisturbanceNodeConfig, scenario: &Scenario) -> Self {
        let age = match cfg.mode {
            TimingMode::Lockstep => None,
            TimingMode::RealTime => Some(cfg.max_input_age),
        };
        Self {
            samplers: Samplers {
                friction: scenario.friction.sampler(),
                dy: scenario.suspension_travel.sampler(),
                dx: scenario.arm_length_change.sampler(),
                demand: scenario.demand.sampler(),
                ctx: SampleContext {
                    speed: 0.0,
                    temperature: 293.15,
                },
            },
            guards: Guards {
                clock: InputGuard::new("/clock", None),
                state: InputGuard::new("brake_state", age),
                log: brake_node::ingress::RejectionLog::new(std::time::Duration::from_secs_f64(
                    cfg.report_interval,
                )),
                quarantine: brake_node::ingress::Quarantine::new(cfg.quarantine),
            },
            publish_demand: cfg.publish_demand,
            last: None,
            tick: None,
            count: 0,
        }
    }

    /// Validates one input judged against the node's time `now_ns` [ns]: a plant state
    /// sets the sampling context, an accepted `/clock` is kept for [`Self::take_tick`].
    pub fn accept(&mut self, input: DisturbanceInput, now_ns: i64) -> Result<(), Rejection> {
        if let Some(t) = accept(&mut self.guards, &mut self.samplers.ctx, input, now_ns)? {
            self.tick = Some(t);
        }
        Ok(())
    }

    /// The accepted `/clock` tick [ns] since the last call, if any.
    pub fn take_tick(&mut self) -> Option<i64> {
        self.tick.take()
    }

    /// The sample of scenario time `t` [s], stamped `stamp_ns` [ns], or an ERROR status if
    /// the scenario left its range there (then nothing is published).
    pub fn step(&mut self, stamp_ns: i64, t: f64) -> DisturbanceOutput {
        match self.samplers.sample(stamp_ns, t, self.publish_demand) {
            Ok(x) => {
                self.last = Some(x.clone());
                self.count += 1;
                DisturbanceOutput::Sample(x)
            }
            Err(message) => {
                tracing::error!("{message}");
                DisturbanceOutput::Diagnostic(Diagnostic::new(Level::Error, message))
            }
        }
    }

    /// Lockstep: the answer to the tick `stamp_ns` [ns] (scenario time = sim time); a tick
    /// the plant repeats because it still waits on it gets the same sample again.
    pub fn answer(&mut self, stamp_ns: i64) -> DisturbanceOutput {
        match &self.last {
            Some(l) if l.stamp_ns == stamp_ns => {
                self.count += 1;
                DisturbanceOutput::Sample(l.clone())
            }
            _ => self.step(stamp_ns, stamp_ns as f64 * 1e-9),
        }
    }

    /// Notes a rejection at `now` (a wall instant); the status to publish, if due.
    pub fn note_rejection(&mut self, e: &Rejection, now: std::time::Instant) -> Option<Diagnostic> {
        let (a, r) = self.guards.totals();
        self.guards.log.note(e, a, r, now)
    }

    /// Samples published so far (repeats included).
    pub fn samples(&self) -> u64 {
        self.count
    }
}

/// The generator's view of a [`LoopIo`].
pub type DisturbanceLoopIo<'a> = dyn LoopIo<DisturbanceInput, DisturbanceOutput> + 'a;

/// Accepts `input` at `now_ns` and reports a rejection; a writer whose samples are all
/// rejected, many a second, is quarantined. `false` when the outputs closed.
fn take(
    core: &mut DisturbanceCore,
    io: &mut DisturbanceLoopIo<'_>,
    input: DisturbanceInput,
    now_ns: i64,
) -> bool {
    // Only refusals name their writer here (the generator's topics have one each).
    let writer = match &input {
        DisturbanceInput::Refused(e) => e.writer(),
        _ => None,
    };
    let now = std::time::Instant::now();
    match core.accept(input, now_ns) {
        Ok(()) => true,
        Err(e) => {
            if let Some(d) = core.note_rejection(&e, now) {
                if !io.emit(DisturbanceOutput::Diagnostic(d)) {
                    return false;
                }
            }
            match writer.and_then(|w| core.guards.quarantine.rejected(w, &e, now)) {
                Some(q) => {
                    io.emit(DisturbanceOutput::Diagnostic(q.report()))
                        && io.emit(DisturbanceOutput::Quarantine(q))
                }
                None => true,
            }
        }
    }
}

/// Validates one input; `Ok(Some(stamp))` for an accepted /clock tick, `Ok(None)` for an
/// accepted plant state (applied to the sampling context).
fn accept(
    g: &mut Guards,
    ctx: &mut SampleContext,
    input: DisturbanceInput,
    now_ns: i64,
) -> Result<Option<i64>, Rejection> {
    let now = now_ns as f64 * 1e-9;
    match input {
        DisturbanceInput::Clock { stamp_ns } => {
            let s = stamp_ns as f64 * 1e-9;
            // Sim time: never stale, but not negative, absurd or going back.
            let r = g
                .clock
                .stamp(s, s)
                .and_then(|_| g.clock.value("clock", s, 0.0, MAX_CLOCK));
            g.clock.record(s, r)?;
            Ok(Some(stamp_ns))
        }
        DisturbanceInput::PlantState {
            stamp_ns,
            speed,
            temperature,
        } => {
            let s = stamp_ns as f64 * 1e-9;
            let st = &g.state;
            let r = st
                .stamp(s, now)
                .and_then(|_| st.value("speed", speed, 0.0, MAX_SPEED))
                .and_then(|v| {
                    st.value("disc_temperature", temperature, 0.0, MAX_TEMPERATURE)
                        .map(|t| (v, t))
                });
            let (speed, temperature) = g.state.record(s, r)?;
            *ctx = SampleContext { speed, temperature };
            Ok(None)
        }
        DisturbanceInput::Malformed { topic, message } => {
            let guard = if topic.contains("clock") {
                &mut g.clock
            } else {
                &mut g.state
            };
            guard.record::<()>(0.0, Err(Rejection::Malformed { topic, message }))?;
            Ok(None)
        }
        DisturbanceInput::Refused(e) => {
            if e.topic().ends_with("clock") {
                g.clock.count(&e)
            } else {
                g.state.count(&e)
            }
            Err(e)
        }
    }
}

/// Plays `scenario` until the input channel closes.
pub async fn run(
    cfg: DisturbanceNodeConfig,
    scenario: Scenario,
    io: DisturbanceIo,
) -> anyhow::Result<u64> {
    run_with_clock(cfg, scenario, io, false).await
}

/// [`run`], with `use_sim_time`: real-time mode then samples at `publish_rate` in sim time,
/// on `/clock`, stamped with it (scenario time = sim time, as in lockstep).
pub async fn run_with_clock(
    cfg: DisturbanceNodeConfig,
    scenario: Scenario,
    io: DisturbanceIo,
    use_sim_time: bool,
) -> anyhow::Result<u64> {
    let DisturbanceIo {
        inputs,
        outputs,
        wall_clock,
    } = io;
    brake_node::driver::run_on_channels("disturbance", inputs, outputs, move |io| {
        Ok(drive(&cfg, &scenario, io, wall_clock, use_sim_time))
    })
    .await
}

/// How long a wait for inputs lasts before the loop looks again.
const IDLE: std::time::Duration = std::time::Duration::from_millis(100);

/// Runs the generator's core on `io` on the calling thread until the inputs or outputs
/// close; returns the samples published. Lockstep answers each `/clock` tick; real time
/// samples `publish_rate` times per second of wall time since start (a
/// [`brake_node::rt::Ticker`] on this thread) or of `/clock`.
pub fn drive(
    cfg: &DisturbanceNodeConfig,
    scenario: &Scenario,
    io: &mut DisturbanceLoopIo<'_>,
    wall_clock: fn() -> i64,
    use_sim_time: bool,
) -> u64 {
    let mut core = DisturbanceCore::new(cfg, scenario);
    match cfg.mode {
        TimingMode::Lockstep => lockstep(&mut core, io, wall_clock),
        TimingMode::RealTime => real_time(cfg, &mut core, io, wall_clock, use_sim_time),
    }
    core.samples()
}

/// Lockstep: one sample per accepted `/clock` tick, stamped with it.
fn lockstep(core: &mut DisturbanceCore, io: &mut DisturbanceLoopIo<'_>, wall_clock: fn() -> i64) {
    let mut buf = Vec::with_capacity(64);
    while io.wait(IDLE, &mut buf) {
        for i in buf.drain(..) {
            if !take(core, io, i, wall_clock()) {
                return;
            }
            if let Some(stamp_ns) = core.take_tick() {
                let o = core.answer(stamp_ns);
                if !io.emit(o) {
                    return;
                }
            }
        }
    }
}

fn real_time(
    cfg: &DisturbanceNodeConfig,
    core: &mut DisturbanceCore,
    io: &mut DisturbanceLoopIo<'_>,
    wall_clock: fn() -> i64,
    use_sim_time: bool,
) {
    let period_ns = brake_node::timing::nanos_of_secs(1.0 / cfg.publish_rate);
    let mut pace = Pace::new(period_ns, 0, use_sim_time).each_clock();
    let mut left = Vec::with_capacity(64);
    let t0 = wall_clock();
    loop {
        let period = pace.next(io, &mut left, IDLE, wall_clock, |io, i, now| match now {
            // /clock only paces lockstep and sim time; on the wall clock it is not an input.
            Now::Wall(_) if matches!(i, DisturbanceInput::Clock { .. }) => Taken::Taken,
            Now::Wall(t) => {
                if take(core, io, i, t) {
                    Taken::Taken
                } else {
                    Taken::Stop
                }
            }
            // Sim time: inputs are judged against the latest accepted clock; a /clock
            // is validated before it paces the samples.
            Now::Sim { now_ns, .. } => {
                if !take(core, io, i, now_ns.unwrap_or(i64::MIN / 2)) {
                    return Taken::Stop;
                }
                match core.take_tick() {
                    Some(t) => Taken::Clock(t),
                    None => Taken::Taken,
                }
            }
        });
        let o = match period {
            Period::Closed => return,
            Period::NotYet => continue,
            Period::Due { now_ns, .. } if use_sim_time => core.step(now_ns, now_ns as f64 * 1e-9),
            Period::Due { now_ns, .. } => core.step(now_ns, (now_ns - t0) as f64 * 1e-9),
        };
        if !io.emit(o) {
            return;
        }
    }
}

/// A container's view of the I/O: inputs and outputs with the unit they belong to.
pub type UnitsLoopIo<'a> = dyn LoopIo<(usize, DisturbanceInput), (usize, DisturbanceOutput)> + 'a;

/// Real time on the wall clock for a container: one core per scenario of `scenarios` (a
/// unit's, [`Scenario::for_unit`]), all sampled at each of `publish_rate`'s periods, each
/// unit's inputs (its `brake_state`) judged by its own core. Returns the samples
/// published.
pub fn drive_units(
    cfg: &DisturbanceNodeConfig,
    scenarios: &[Scenario],
    io: &mut UnitsLoopIo<'_>,
    wall_clock: fn() -> i64,
) -> u64 {
    let mut cores: Vec<DisturbanceCore> = scenarios
        .iter()
        .map(|s| DisturbanceCore::new(cfg, s))
        .collect();
    let period_ns = brake_node::timing::nanos_of_secs(1.0 / cfg.publish_rate);
    let mut pace = Pace::new(period_ns, 0, false);
    let mut left = Vec::with_capacity(64);
    let t0 = wall_clock();
    loop {
        let period = pace.next(io, &mut left, IDLE, wall_clock, |io, (u, i), now| {
            let Some(core) = cores.get_mut(u) else {
                return Taken::Taken;
            };
            match (i, now) {
                (DisturbanceInput::Clock { .. }, _) => Taken::Taken,
                (i, Now::Wall(t)) | (i, Now::Sim { wall_ns: t, .. }) => {
                    let mut view = brake_node::driver::UnitView { io, unit: u };
                    if take(core, &mut view, i, t) {
                        Taken::Taken
                    } else {
                        Taken::Stop
                    }
                }
            }
        });
        let now_ns = match period {
            Period::Closed => break,
            Period::NotYet => continue,
            Period::Due { now_ns, .. } => now_ns,
        };
        let t = (now_ns - t0) as f64 * 1e-9;
        for (u, core) in cores.iter_mut().enumerate() {
            if !io.emit((u, core.step(now_ns, t))) {
                return cores.iter().map(DisturbanceCore::samples).sum();
            }
        }
    }
    cores.iter().map(DisturbanceCore::samples).sum()
}

impl brake_node::ros::MalformedInput for DisturbanceInput {
    fn malformed(topic: &str, message: String) -> Self {
        DisturbanceInput::Malformed {
            topic: topic.to_string(),
            message,
        }
    }

    fn refused(e: Rejection) -> Self {
        DisturbanceInput::Refused(e)
    }
}

#[cfg(test)]
mod core_tests {
    use super::*;

    const SCENARIO: &str = "
name: core
duration: 1.0
demand: {constant: {value: 1000.0}}
friction: {constant: {value: 0.38}}
suspension_travel: {sinusoid: {offset: 0.0, amplitude: 0.004, frequency: 30.0}}
arm_length_change: {constant: {value: 0.0}}
";

    #[test]
    fn a_repeated_tick_gets_the_same_sample_and_a_new_one_a_new_sample() {
        let scenario = Scenario::from_yaml(SCENARIO, "inline").unwrap();
        let mut core = DisturbanceCore::new(&DisturbanceNodeConfig::default(), &scenario);
        let answer = |core: &mut DisturbanceCore, t: i64| {
            core.accept(DisturbanceInput::Clock { stamp_ns: t }, 0)
                .unwrap();
            let tick = core.take_tick().expect("an accepted tick");
            match core.answer(tick) {
                DisturbanceOutput::Sample(x) => x,
                other => panic!("{other:?}"),
            }
        };
        let first = answer(&mut core, 5_000_000);
        assert_eq!(first.stamp_ns, 5_000_000);
        assert_eq!(answer(&mut core, 5_000_000), first);
        let next = answer(&mut core, 6_000_000);
        assert_ne!(next.suspension_travel, first.suspension_travel);
        assert_eq!(core.samples(), 3);
        assert_eq!(core.take_tick(), None, "a tick is taken once");
    }
}
