//! Plant and valve coupled into one model (what the paper simulated in DSHplus), stepped
//! with fixed-step RK4, and a scenario runner that records time series.
//!
//! State z = [y, y', x, x', p, omega, T]: spool position and velocity, then the plant
//! state. Inside one exchange period the demand, mu, dy, dx and drive torque are held; the
//! spool sees the plant's F_S continuously (the mechanical feedback of the paper) unless a
//! transport delay is configured, in which case it sees F_S from `delay` seconds ago,
//! sampled once per period (what a networked loop does).

use crate::valve::{ControlLaw, ControllerParams, Feedback, SpoolState};
use brake_plant_sim::disturbance::{ProfileSampler, SampleContext};
use brake_plant_sim::integrator::rk4_step;
use brake_plant_sim::linkage::{LinkageError, LinkagePose};
use brake_plant_sim::params::{ParamError, PlantParams};
use brake_plant_sim::plant::{Plant, PlantInputs, PlantOutputs, PlantState, PlantVector};
use brake_plant_sim::scenario::{Drive, Scenario};
use nalgebra::SVector;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

pub const LOOP_STATES: usize = 7;
pub type LoopVector = SVector<f64, LOOP_STATES>;

/// Coupled state, serializable so runs can be saved, resumed and compared.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LoopState {
    /// Simulated time [s].
    pub time: f64,
    /// Exchange periods taken so far.
    pub step_index: u64,
    pub spool: SpoolState,
    pub plant: PlantState,
}

/// Why a run stopped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error("at t = {time} s: {source}")]
    Linkage {
        time: f64,
        #[source]
        source: LinkageError,
    },
    #[error("at t = {time} s: friction coefficient {value} left [0, 1]")]
    FrictionOutOfRange { time: f64, value: f64 },
    #[error("at t = {time} s: demand {value} N is invalid: {reason}")]
    BadDemand {
        time: f64,
        value: f64,
        reason: String,
    },
    #[error("at t = {time} s: state diverged ({state:?})")]
    Diverged {
        time: f64,
        state: [f64; LOOP_STATES],
    },
}

/// Signals held over one exchange period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopInputs {
    /// Supporting-force demand F_S,set [N].
    pub demand: f64,
    /// Friction coefficient mu [1].
    pub friction_coefficient: f64,
    /// Suspension travel dy [m].
    pub suspension_travel: f64,
    /// Support-arm length change dx [m].
    pub arm_length_change: f64,
    /// Rig drive torque [N m].
    pub drive_torque: f64,
}

impl LoopInputs {
    pub fn constant(demand: f64, mu: f64) -> Self {
        Self {
            demand,
            friction_coefficient: mu,
            suspension_travel: 0.0,
            arm_length_change: 0.0,
            drive_torque: 0.0,
        }
    }
}

/// The coupled model.
#[derive(Debug, Clone)]
pub struct BrakeLoop {
    plant: Plant,
    law: ControlLaw,
    /// Feedback transport delay in exchange periods (0: mechanical, continuous).
    delay_steps: usize,
    delay_line: VecDeque<Feedback>,
    pose_cache: Option<((f64, f64), LinkagePose)>,
    tank_pressure: f64,
}

impl BrakeLoop {
    pub fn new(plant: PlantParams, controller: ControllerParams) -> Result<Self, ParamError> {
        Ok(Self {
            tank_pressure: plant.hydraulics.tank_pressure,
            plant: Plant::new(plant)?,
            law: ControlLaw::new(controller)?,
            delay_steps: 0,
            delay_line: VecDeque::new(),
            pose_cache: None,
        })
    }

    /// Puts a transport delay of `delay` [s] (rounded to whole periods) into the F_S path.
    pub fn with_feedback_delay(mut self, delay: f64) -> Self {
        self.delay_steps = (delay / self.step_period()).round().max(0.0) as usize;
        self
    }

    /// The delay actually applied [s].
    pub fn feedback_delay(&self) -> f64 {
        self.delay_steps as f64 * self.step_period()
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    pub fn law(&self) -> &ControlLaw {
        &self.law
    }

    /// Exchange period [s].
    pub fn step_period(&self) -> f64 {
        self.plant.params().integration.step
    }

    /// Released start: spool at rest, piston at the rear stop, chamber at tank pressure.
    pub fn initial_state(&self) -> LoopState {
        LoopState {
            time: 0.0,
            step_index: 0,
            spool: SpoolState::default(),
            plant: self.plant.initial_state(),
        }
    }

    pub fn pose(&mut self, dy: f64, dx: f64, time: f64) -> Result<LinkagePose, SimError> {
        if let Some(((cy, cx), pose)) = self.pose_cache {
            if cy == dy && cx == dx {
                return Ok(pose);
            }
        }
        let pose = self
            .plant
            .pose(dy, dx)
            .map_err(|source| SimError::Linkage { time, source })?;
        self.pose_cache = Some(((dy, dx), pose));
        Ok(pose)
    }

    fn feedback_of(&self, z: &LoopVector, u: &PlantInputs, pose: &LinkagePose) -> Feedback {
        let s = PlantVector::new(z[2], z[3], z[4], z[5], z[6]);
        Feedback {
            supporting_force: self.plant.supporting_force(
                &s,
                u.friction_coefficient,
                u.drive_torque,
                pose,
            ),
            pressure: z[4] - self.plant.params().hydraulics.tank_pressure,
        }
    }

    /// Right-hand side of the coupled model. `held` replaces the live feedback when the
    /// loop has a transport delay.
    #[inline]
    pub fn derivative(
        &self,
        z: &LoopVector,
        set_force: f64,
        u: &PlantInputs,
        pose: &LinkagePose,
        held: Option<f64>,
    ) -> LoopVector {
        let s = PlantVector::new(z[2], z[3], z[4], z[5], z[6]);
        let (ds, supporting_force) = self
            .plant
            .derivative_and_supporting_force(&s, z[0], u, pose);
        let fb_force = match held {
            Some(f) => f,
            None => self.law.feedback_force(&Feedback {
                supporting_force,
                pressure: z[4] - self.tank_pressure,
            }),
        };
        let a = self.law.spool_acceleration(z[0], z[1], set_force, fb_force);
        LoopVector::from([z[1], a, ds[0], ds[1], ds[2], ds[3], ds[4]])
    }

    /// Advances one exchange period.
    pub fn step(&mut self, state: &LoopState, inputs: &LoopInputs) -> Result<LoopState, SimError> {
        let pose = self.pose(
            inputs.suspension_travel,
            inputs.arm_length_change,
            state.time,
        )?;
        let set_force = self.law.set_force(inputs.demand);
        let u = PlantInputs {
            spool_position: state.spool.position,
            friction_coefficient: inputs.friction_coefficient,
            suspension_travel: inputs.suspension_travel,
            arm_length_change: inputs.arm_length_change,
            drive_torque: inputs.drive_torque,
        };
        let mut z = to_vector(state);
        let held = if self.delay_steps > 0 {
            let now = self.feedback_of(&z, &u, &pose);
            if self.delay_line.is_empty() {
                // The line starts at rest: it has carried the first value forever.
                self.delay_line
                    .extend(std::iter::repeat_n(now, self.delay_steps));
            }
            self.delay_line.push_back(now);
            let fb = self.delay_line.pop_front().unwrap_or(now);
            Some(self.law.feedback_force(&fb))
        } else {
            None
        };
        let p = &self.plant.params().integration;
        let h = p.rk4_step();
        for _ in 0..p.substeps {
            z = rk4_step(&z, h, |z| self.derivative(z, set_force, &u, &pose, held));
            let (mut y, mut v) = (z[0], z[1]);
            self.law.keep_in_stroke(&mut y, &mut v);
            z[0] = y;
            z[1] = v;
        }
        let next = LoopState {
            time: (state.step_index + 1) as f64 * self.step_period(),
            step_index: state.step_index + 1,
            spool: SpoolState {
                position: z[0],
                velocity: z[1],
            },
            plant: PlantState::from_vector(&PlantVector::new(z[2], z[3], z[4], z[5], z[6])),
        };
        if !z.iter().all(|v| v.is_finite()) || z[4].abs() > 1e10 {
            return Err(SimError::Diverged {
                time: next.time,
                state: z.into(),
            });
        }
        Ok(next)
    }

    /// Observables of a state.
    pub fn outputs(
        &mut self,
        state: &LoopState,
        inputs: &LoopInputs,
    ) -> Result<PlantOutputs, SimError> {
        let pose = self.pose(
            inputs.suspension_travel,
            inputs.arm_length_change,
            state.time,
        )?;
        let u = PlantInputs {
            spool_position: state.spool.position,
            friction_coefficient: inputs.friction_coefficient,
            suspension_travel: inputs.suspension_travel,
            arm_length_change: inputs.arm_length_change,
            drive_torque: inputs.drive_torque,
        };
        Ok(self.plant.outputs(&state.plant, &u, &pose))
    }
}

pub fn to_vector(s: &LoopState) -> LoopVector {
    let p = s.plant.to_vector();
    LoopVector::from_column_slice(&[
        s.spool.position,
        s.spool.velocity,
        p[0],
        p[1],
        p[2],
        p[3],
        p[4],
    ])
}

/// Recorded time series of a run, one column per signal, SI units.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Trace {
    /// [s]
    pub time: Vec<f64>,
    /// F_S,set [N]
    pub demand: Vec<f64>,
    /// p [Pa]
    pub pressure: Vec<f64>,
    /// F_N [N]
    pub normal_force: Vec<f64>,
    /// F_R [N]
    pub friction_force: Vec<f64>,
    /// F_S [N]
    pub supporting_force: Vec<f64>,
    /// M_Br [N m]
    pub brake_torque: Vec<f64>,
    /// mu [1]
    pub friction_coefficient: Vec<f64>,
    /// alpha [1]
    pub alpha: Vec<f64>,
    /// y [m]
    pub spool_position: Vec<f64>,
    /// x [m]
    pub piston_position: Vec<f64>,
    /// omega [rad/s]
    pub angular_velocity: Vec<f64>,
    /// [K]
    pub disc_temperature: Vec<f64>,
}

impl Trace {
    /// Column names with units, in CSV order.
    pub const COLUMNS: [&'static str; 13] = [
        "time_s",
        "demand_n",
        "pressure_pa",
        "normal_force_n",
        "friction_force_n",
        "supporting_force_n",
        "brake_torque_nm",
        "friction_coefficient",
        "alpha",
        "spool_position_m",
        "piston_position_m",
        "angular_velocity_rad_s",
        "disc_temperature_k",
    ];

    pub fn columns(&self) -> [&Vec<f64>; 13] {
        [
            &self.time,
            &self.demand,
            &self.pressure,
            &self.normal_force,
            &self.friction_force,
            &self.supporting_force,
            &self.brake_torque,
            &self.friction_coefficient,
            &self.alpha,
            &self.spool_position,
            &self.piston_position,
            &self.angular_velocity,
            &self.disc_temperature,
        ]
    }

    fn push(&mut self, s: &LoopState, demand: f64, mu: f64, o: &PlantOutputs) {
        self.time.push(s.time);
        self.demand.push(demand);
        self.pressure.push(o.pressure);
        self.normal_force.push(o.normal_force);
        self.friction_force.push(o.friction_force);
        self.supporting_force.push(o.supporting_force);
        self.brake_torque.push(o.brake_torque);
        self.friction_coefficient.push(mu);
        self.alpha.push(o.alpha);
        self.spool_position.push(s.spool.position);
        self.piston_position.push(s.plant.piston_position);
        self.angular_velocity.push(s.plant.angular_velocity);
        self.disc_temperature.push(s.plant.disc_temperature);
    }

    pub fn len(&self) -> usize {
        self.time.len()
    }

    pub fn is_empty(&self) -> bool {
        self.time.is_empty()
    }
}

/// Samplers for every profile of a scenario.
#[derive(Debug, Clone)]
pub struct ScenarioSignals {
    demand: ProfileSampler,
    friction: ProfileSampler,
    dy: ProfileSampler,
    dx: ProfileSampler,
    drive: Drive,
    drive_sampler: Option<ProfileSampler>,
    wheel_radius: f64,
}

impl ScenarioSignals {
    pub fn new(s: &Scenario, plant: &PlantParams) -> Self {
        let drive_sampler = match &s.drive {
            Drive::None => None,
            Drive::Torque { torque } => Some(torque.sampler()),
            Drive::SpeedControl { target_speed, .. } => Some(target_speed.sampler()),
        };
        Self {
            demand: s.demand.sampler(),
            friction: s.friction.sampler(),
            dy: s.suspension_travel.sampler(),
            dx: s.arm_length_change.sampler(),
            drive: s.drive.clone(),
            drive_sampler,
            wheel_radius: plant.disc.wheel_radius,
        }
    }

    /// Inputs at time `t` for plant state `p` (mu may depend on speed and temperature).
    pub fn inputs(&mut self, t: f64, p: &PlantState) -> Result<LoopInputs, SimError> {
        let ctx = SampleContext {
            speed: p.angular_velocity.abs() * self.wheel_radius,
            temperature: p.disc_temperature,
        };
        let mu = self.friction.sample(t, &ctx);
        if !(0.0..=1.0).contains(&mu) {
            return Err(SimError::FrictionOutOfRange { time: t, value: mu });
        }
        let drive_torque = match (&self.drive, self.drive_sampler.as_mut()) {
            (Drive::Torque { .. }, Some(s)) => s.sample(t, &ctx),
            (
                Drive::SpeedControl {
                    gain, max_torque, ..
                },
                Some(s),
            ) => {
                let target = s.sample(t, &ctx);
                (gain * (target - p.angular_velocity)).clamp(0.0, *max_torque)
            }
            _ => 0.0,
        };
        Ok(LoopInputs {
            demand: self.demand.sample(t, &ctx),
            friction_coefficient: mu,
            suspension_travel: self.dy.sample(t, &ctx),
            arm_length_change: self.dx.sample(t, &ctx),
            drive_torque,
        })
    }
}

/// Runs a scenario from `start` and records every `record_period`.
pub fn run_scenario(
    lp: &mut BrakeLoop,
    scenario: &Scenario,
    start: LoopState,
) -> Result<(Trace, LoopState), SimError> {
    let mut signals = ScenarioSignals::new(scenario, lp.plant().params());
    let dt = lp.step_period();
    let steps = (scenario.duration / dt).round() as u64;
    let every = ((scenario.record_period / dt).round() as u64).max(1);
    let mut trace = Trace::default();
    let mut s = start;
    let t0 = start.step_index;
    for k in 0..=steps {
        let inputs = signals.inputs(s.time, &s.plant)?;
        lp.law()
            .check_demand(inputs.demand)
            .map_err(|e| SimError::BadDemand {
                time: s.time,
                value: inputs.demand,
                reason: e.to_string(),
            })?;
        if k % every == 0 {
            let o = lp.outputs(&s, &inputs)?;
            trace.push(&s, inputs.demand, inputs.friction_coefficient, &o);
        }
        if k == steps {
            break;
        }
        s = lp.step(&s, &inputs)?;
        debug_assert_eq!(s.step_index, t0 + k + 1);
    }
    Ok((trace, s))
}
