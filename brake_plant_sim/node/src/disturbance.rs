//! The disturbance generator's logic: plays a scenario's mu, dy, dx (and, if asked, the
//! demand) as topics. Lockstep: one sample per `/clock` tick, stamped with it. Real time:
//! `publish_rate` samples per second of wall time since start.

use brake_node::diagnostics::{Diagnostic, Level};
use brake_node::input_guard::{InputGuard, Rejection};
use brake_node::timing::SimPeriods;
use brake_params::Validate;
use brake_plant_sim::disturbance::{ProfileSampler, SampleContext};
use brake_plant_sim::params::{check, ParamError, Rule};
use brake_plant_sim::scenario::Scenario;
use serde::{Deserialize, Serialize};
use tokio::sync::mpsc;

pub use crate::plant::TimingMode;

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
    /// Rejections are logged and reported on `/diagnostics` at most once per (topic,
    /// reason) per this interval [s], with the count since the last report; 0 reports each.
    pub report_interval: f64,
    /// Once the scenario is run: `exit` or `stay_until_signal` (see the plant's
    /// `node.at_end`).
    pub at_end: brake_node::ros::AtEnd,
}

impl Default for DisturbanceNodeConfig {
    fn default() -> Self {
        Self {
            scenario: String::new(),
            publish_demand: true,
            mode: TimingMode::Lockstep,
            publish_rate: 1000.0,
            max_input_age: 0.05,
            report_interval: 1.0,
            at_end: brake_node::ros::AtEnd::Exit,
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
        check("report_interval", self.report_interval, Rule::NonNegative)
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
}

impl Guards {
    fn totals(&self) -> (u64, u64) {
        (
            self.clock.accepted + self.state.accepted,
            self.clock.rejected_total() + self.state.rejected_total(),
        )
    }
}

async fn send(io: &DisturbanceIo, o: DisturbanceOutput) -> anyhow::Result<()> {
    io.outputs
        .send(o)
        .await
        .map_err(|_| anyhow::anyhow!("output channel closed"))
}

/// Reports a rejected sample on `/diagnostics` with the running counts.
/// Reports a rejected sample on `/diagnostics` with the running counts: at most one log
/// line and status per (topic, reason) per second.
async fn reject(io: &DisturbanceIo, g: &mut Guards, e: &Rejection) -> anyhow::Result<()> {
    let (a, r) = g.totals();
    match g.log.note(e, a, r, std::time::Instant::now()) {
        Some(d) => send(io, DisturbanceOutput::Diagnostic(d)).await,
        None => Ok(()),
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
    mut io: DisturbanceIo,
    use_sim_time: bool,
) -> anyhow::Result<u64> {
    let sim_rt = use_sim_time && cfg.mode == TimingMode::RealTime;
    let period_ns = brake_node::timing::nanos_of_secs(1.0 / cfg.publish_rate);
    // Real time on sim time: sample periods on /clock; inputs are judged against the
    // latest accepted clock.
    let mut sim = SimPeriods::new(period_ns);
    let mut s = Samplers {
        friction: scenario.friction.sampler(),
        dy: scenario.suspension_travel.sampler(),
        dx: scenario.arm_length_change.sampler(),
        demand: scenario.demand.sampler(),
        ctx: SampleContext {
            speed: 0.0,
            temperature: 293.15,
        },
    };
    let age = match cfg.mode {
        TimingMode::Lockstep => None,
        TimingMode::RealTime => Some(cfg.max_input_age),
    };
    let mut g = Guards {
        clock: InputGuard::new("/clock", None),
        state: InputGuard::new("brake_state", age),
        log: brake_node::ingress::RejectionLog::new(std::time::Duration::from_secs_f64(
            cfg.report_interval,
        )),
    };
    let mut count = 0;
    let mut last: Option<DisturbanceSample> = None;
    let t0 = (io.wall_clock)();
    // Wall-clock real time: ticks on absolute deadlines (tokio's timer has 1 ms granularity).
    let mut ticks = if cfg.mode == TimingMode::RealTime && !sim_rt {
        Some(brake_node::rt::Ticks::spawn(
            "disturbance ticker",
            period_ns,
            0,
        )?)
    } else {
        None
    };
    loop {
        let sample = match (cfg.mode, sim_rt) {
            (TimingMode::Lockstep, _) | (TimingMode::RealTime, true) => {
                let Some(i) = io.inputs.recv().await else {
                    break;
                };
                let now = if sim_rt {
                    sim.now().unwrap_or(i64::MIN / 2)
                } else {
                    (io.wall_clock)()
                };
                match accept(&mut g, &mut s.ctx, i, now) {
                    Err(e) => {
                        reject(&io, &mut g, &e).await?;
                        continue;
                    }
                    Ok(None) => continue,
                    // Real time on sim time: one sample per period of the clock.
                    Ok(Some(stamp_ns)) if sim_rt => {
                        sim.observe(stamp_ns);
                        if sim.due().is_none() {
                            continue;
                        }
                        s.sample(stamp_ns, stamp_ns as f64 * 1e-9, cfg.publish_demand)
                    }
                    Ok(Some(stamp_ns)) => match &last {
                        // The plant repeats a tick it is still waiting on: repeat the answer.
                        Some(l) if l.stamp_ns == stamp_ns => Ok(l.clone()),
                        _ => s.sample(stamp_ns, stamp_ns as f64 * 1e-9, cfg.publish_demand),
                    },
                }
            }
            (TimingMode::RealTime, false) => {
                let Some(ticks) = ticks.as_mut() else { break };
                tokio::select! {
                    ticked = ticks.next() => {
                        if !ticked {
                            break;
                        }
                        let now = (io.wall_clock)();
                        s.sample(now, (now - t0) as f64 * 1e-9, cfg.publish_demand)
                    }
                    i = io.inputs.recv() => {
                        let Some(i) = i else { break };
                        // /clock only paces lockstep; in real time it is not an input.
                        if !matches!(i, DisturbanceInput::Clock { .. }) {
                            if let Err(e) = accept(&mut g, &mut s.ctx, i, (io.wall_clock)()) {
                                reject(&io, &mut g, &e).await?;
                            }
                        }
                        continue;
                    }
                }
            }
        };
        match sample {
            Ok(x) => {
                last = Some(x.clone());
                send(&io, DisturbanceOutput::Sample(x)).await?;
                count += 1;
            }
            Err(message) => {
                tracing::error!("{message}");
                send(
                    &io,
                    DisturbanceOutput::Diagnostic(Diagnostic::new(Level::Error, message)),
                )
                .await?;
            }
        }
    }
    Ok(count)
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
