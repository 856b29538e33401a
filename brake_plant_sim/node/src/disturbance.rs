//! The disturbance generator's logic: plays a scenario's mu, dy, dx (and, if asked, the
//! demand) as topics. Lockstep: one sample per `/clock` tick, stamped with it. Real time:
//! `publish_rate` samples per second of wall time since start.

use brake_plant_sim::config::Validate;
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
}

impl Default for DisturbanceNodeConfig {
    fn default() -> Self {
        Self {
            scenario: String::new(),
            publish_demand: true,
            mode: TimingMode::Lockstep,
            publish_rate: 1000.0,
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
        )
    }
}

#[derive(Debug, Clone, PartialEq)]
pub enum DisturbanceInput {
    Clock {
        stamp_ns: i64,
    },
    /// Context for speed- and temperature-dependent mu, from `brake_state`.
    PlantState {
        speed: f64,
        temperature: f64,
    },
}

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
    pub outputs: mpsc::Sender<DisturbanceSample>,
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
    fn sample(&mut self, stamp_ns: i64, t: f64, publish_demand: bool) -> Option<DisturbanceSample> {
        let mu = self.friction.sample(t, &self.ctx);
        if !(0.0..=1.0).contains(&mu) {
            tracing::error!(t, mu, "scenario friction left [0, 1]; sample not published");
            return None;
        }
        Some(DisturbanceSample {
            stamp_ns,
            friction_coefficient: mu,
            suspension_travel: self.dy.sample(t, &self.ctx),
            arm_length_change: self.dx.sample(t, &self.ctx),
            demand: publish_demand.then(|| self.demand.sample(t, &self.ctx)),
        })
    }
}

/// Plays `scenario` until the input channel closes.
pub async fn run(
    cfg: DisturbanceNodeConfig,
    scenario: Scenario,
    mut io: DisturbanceIo,
) -> anyhow::Result<u64> {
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
    let mut count = 0;
    let mut last: Option<DisturbanceSample> = None;
    let t0 = (io.wall_clock)();
    let mut ticker =
        tokio::time::interval(std::time::Duration::from_secs_f64(1.0 / cfg.publish_rate));
    loop {
        let sample = match cfg.mode {
            TimingMode::Lockstep => match io.inputs.recv().await {
                None => break,
                Some(DisturbanceInput::PlantState { speed, temperature }) => {
                    s.ctx = SampleContext { speed, temperature };
                    continue;
                }
                Some(DisturbanceInput::Clock { stamp_ns }) => match &last {
                    // The plant repeats a tick it is still waiting on: repeat the answer.
                    Some(l) if l.stamp_ns == stamp_ns => Some(l.clone()),
                    Some(l) if l.stamp_ns > stamp_ns => continue,
                    _ => s.sample(stamp_ns, stamp_ns as f64 * 1e-9, cfg.publish_demand),
                },
            },
            TimingMode::RealTime => {
                tokio::select! {
                    _ = ticker.tick() => {
                        let now = (io.wall_clock)();
                        s.sample(now, (now - t0) as f64 * 1e-9, cfg.publish_demand)
                    }
                    i = io.inputs.recv() => match i {
                        None => break,
                        Some(DisturbanceInput::PlantState { speed, temperature }) => { s.ctx = SampleContext { speed, temperature }; continue; }
                        Some(DisturbanceInput::Clock { .. }) => continue,
                    },
                }
            }
        };
        if let Some(x) = sample {
            last = Some(x.clone());
            io.outputs
                .send(x)
                .await
                .map_err(|_| anyhow::anyhow!("output channel closed"))?;
            count += 1;
        }
    }
    Ok(count)
}
