//! A stop to standstill: the coupled brake loop on a wheel of a vehicle.
//!
//! Per exchange period dt (the plant's `integration.step`):
//!
//! 1. the pads' mu follows speed and disc temperature ([`crate::pad_friction`]); the
//!    wheel-slide protection passes its share of the demand;
//! 2. the brake loop (`BrakeLoop`, valve and plant coupled, disc in constant-speed mode)
//!    steps with the wheel's omega held, and the torque the rail puts on the wheel as the
//!    plant's drive torque (it matters only while the pads stick);
//! 3. the vehicle steps with the loop's brake torque held (its mean over the period):
//!
//! ```text
//! m v'     = -F_a - F_res(v) - m g sin(theta)      F_a = mu_a(s, v, x) m g cos(theta)
//! J omega' =  F_a r - M_Br                          x' = v
//! ```
//! 4. once vehicle and wheel are both slower than `hold_speed` and the brake's break-away
//!    torque and the adhesion can hold the gradient, the vehicle is held at rest (v = omega
//!    = 0, the pads transmit the gradient's torque); it leaves the hold if either falls
//!    short. A creep law alone cannot hold anything: at rest it needs slip to make force.
//!
//! Every joule is accounted for ([`EnergyBalance`]): kinetic energy and the gravity's work
//! go into the disc (its heat capacity times its temperature rise, plus what it gave to
//! the air), the running resistance and slip at the rail.

use crate::adhesion::Adhesion;
use crate::pad_friction;
use crate::params::{RailCondition, VehicleParams, GRAVITY};
use crate::wheel_slide_protection::WheelSlideProtection;
use brake_controller::closed_loop::{BrakeLoop, LoopInputs, SimError};
use brake_controller::valve::ControllerParams;
use brake_params::{check_all, ParamError, Rule};
use brake_plant_sim::integrator::rk4_step;
use brake_plant_sim::params::DiscMode;
use brake_plant_sim::PlantParams;
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

/// What a stop is asked to do.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StopScenario {
    /// Speed at the brake application [m/s].
    pub initial_speed: f64,
    /// Supporting-force demand F_S,set from t = 0 [N].
    pub demand: f64,
    /// Pads' cold, high-speed friction coefficient [1] (the pad model adds speed and
    /// temperature).
    pub pad_friction: f64,
    pub rail: RailCondition,
    /// Track gradient in the direction of travel, rise over run [1] (0.04 = 40 per mille
    /// uphill; negative downhill).
    pub gradient: f64,
    /// The run ends here if the vehicle has not stopped [s].
    pub max_duration: f64,
    /// How long to stay at standstill after stopping, with the demand still applied [s].
    pub hold_duration: f64,
    /// Sampling period of the trace [s].
    pub trace_period: f64,
}

impl Default for StopScenario {
    fn default() -> Self {
        Self {
            initial_speed: 20.0,
            demand: 1_570.796,
            pad_friction: 0.38,
            rail: RailCondition::Dry,
            gradient: 0.0,
            max_duration: 120.0,
            hold_duration: 2.0,
            trace_period: 0.01,
        }
    }
}

impl StopScenario {
    pub fn validate(&self) -> Result<(), ParamError> {
        check_all(
            "stop",
            &[
                (
                    "initial_speed",
                    self.initial_speed,
                    Rule::Within(0.0, 150.0),
                ),
                ("demand", self.demand, Rule::NonNegative),
                ("pad_friction", self.pad_friction, Rule::Within(0.01, 1.0)),
                ("gradient", self.gradient, Rule::Within(-0.1, 0.1)),
                (
                    "max_duration",
                    self.max_duration,
                    Rule::Within(1e-3, 3600.0),
                ),
                (
                    "hold_duration",
                    self.hold_duration,
                    Rule::Within(0.0, 3600.0),
                ),
                ("trace_period", self.trace_period, Rule::Within(1e-4, 10.0)),
            ],
        )
    }
}

/// Where the stop's energy went [J]. `kinetic_start + gravity_work` should equal the rest.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct EnergyBalance {
    /// Translational plus rotational energy at the start [J].
    pub kinetic_start: f64,
    /// ... and at the end [J].
    pub kinetic_end: f64,
    /// Work gravity did on the vehicle [J] (> 0 downhill).
    pub gravity_work: f64,
    /// Heat the disc took: heat capacity times temperature rise plus what it gave to the
    /// air, from the plant's own thermal state [J].
    pub disc_heat: f64,
    /// Work against the running resistance [J].
    pub running_resistance: f64,
    /// Work of the adhesion force over the slip speed at the rail [J].
    pub rail_slip: f64,
}

impl EnergyBalance {
    /// (supplied - accounted) / supplied [1].
    pub fn residual(&self) -> f64 {
        let supplied = self.kinetic_start + self.gravity_work;
        let accounted =
            self.kinetic_end + self.disc_heat + self.running_resistance + self.rail_slip;
        (supplied - accounted) / supplied
    }
}

/// Sampled time series of a stop, SI units.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct StopTrace {
    /// [s]
    pub time: Vec<f64>,
    /// Vehicle speed [m/s].
    pub speed: Vec<f64>,
    /// Wheel circumferential speed omega r [m/s].
    pub wheel_speed: Vec<f64>,
    /// [m]
    pub distance: Vec<f64>,
    /// Demand after the wheel-slide protection [N].
    pub demand: Vec<f64>,
    /// F_S [N]
    pub supporting_force: Vec<f64>,
    /// Brake chamber pressure [Pa].
    pub pressure: Vec<f64>,
    /// Pad mu [1].
    pub pad_friction: Vec<f64>,
    /// Adhesion force over wheel load [1].
    pub adhesion_used: Vec<f64>,
    /// [1]
    pub slip: Vec<f64>,
    /// [K]
    pub disc_temperature: Vec<f64>,
}

/// What a stop did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StopResult {
    /// Time from the application to standstill [s]; `None` if it never stopped.
    pub stopping_time: Option<f64>,
    /// Distance from the application to standstill [m].
    pub stopping_distance: Option<f64>,
    /// Distance travelled while the vehicle should have been held [m] (after the stop).
    pub creep_after_stop: f64,
    /// Vehicle speed at the end [m/s].
    pub final_speed: f64,
    /// Largest slip while faster than the slip reference speed [1].
    pub max_slip: f64,
    /// Time spent past the adhesion peak (sliding) while faster than the slip reference
    /// speed [s].
    pub slide_time: f64,
    /// Time the wheel turned at less than a tenth of the vehicle speed while faster than
    /// 1 m/s (a locked wheel) [s].
    pub locked_time: f64,
    pub wheel_slide_protection_releases: u32,
    /// Largest |spool position| [m].
    pub max_spool_travel: f64,
    /// Largest chamber pressure [Pa].
    pub max_pressure: f64,
    /// Chamber pressure [Pa] and F_S [N] at the end.
    pub final_pressure: f64,
    pub final_supporting_force: f64,
    pub energy: EnergyBalance,
    pub trace: StopTrace,
}

/// Why a stop could not be run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StopError {
    #[error(transparent)]
    Param(#[from] ParamError),
    #[error(transparent)]
    Sim(#[from] SimError),
    #[error("stop demand {value} N is invalid: {reason}")]
    BadDemand { value: f64, reason: String },
}

/// Vehicle state [v, omega, x].
#[derive(Debug, Clone, Copy)]
struct Motion {
    v: f64,
    omega: f64,
    x: f64,
}

struct Vehicle<'a> {
    p: &'a VehicleParams,
    adhesion: Adhesion,
    r: f64,
    load: f64,
    gravity_force: f64,
}

impl Vehicle<'_> {
    fn resistance(&self, v: f64) -> f64 {
        let rr = &self.p.running_resistance;
        // The rolling term only opposes motion: it fades in over the hold speed.
        let rolling = rr.rolling * (v / self.p.hold_speed).clamp(-1.0, 1.0);
        rolling + rr.linear * v + rr.aerodynamic * v * v.abs()
    }

    fn adhesion_force(&self, m: &Motion) -> f64 {
        self.adhesion.coefficient(m.v, m.omega, self.r, m.x) * self.load
    }

    fn derivative(&self, m: &Motion, brake_torque: f64) -> Motion {
        let f_a = self.adhesion_force(m);
        Motion {
            v: (-f_a - self.resistance(m.v) + self.gravity_force) / self.p.mass,
            omega: (f_a * self.r - brake_torque) / self.p.wheel_inertia,
            x: m.v,
        }
    }

    /// One RK4 step of the vehicle (the project's integrator) with the torque held.
    fn rk4(&self, m: &Motion, brake_torque: f64, h: f64) -> Motion {
        let x = SVector::<f64, 3>::new(m.v, m.omega, m.x);
        let next = rk4_step(&x, h, |x| {
            let d = self.derivative(
                &Motion {
                    v: x[0],
                    omega: x[1],
                    x: x[2],
                },
                brake_torque,
            );
            SVector::<f64, 3>::new(d.v, d.omega, d.x)
        });
        Motion {
            v: next[0],
            omega: next[1],
            x: next[2],
        }
    }

    fn kinetic(&self, m: &Motion) -> f64 {
        0.5 * self.p.mass * m.v * m.v + 0.5 * self.p.wheel_inertia * m.omega * m.omega
    }
}

/// Runs one stop of a unit with `plant` and `controller` parameters on `vehicle`. The
/// plant's disc is driven by the wheel (its mode is set to constant speed, its speed to
/// the wheel's); the wheel radius is the plant's `disc.wheel_radius`.
pub fn run_stop(
    mut plant: PlantParams,
    controller: ControllerParams,
    vehicle: &VehicleParams,
    scenario: &StopScenario,
) -> Result<StopResult, StopError> {
    vehicle.validate()?;
    scenario.validate()?;
    let r = plant.disc.wheel_radius;
    plant.disc.mode = DiscMode::ConstantSpeed;
    plant.disc.initial_angular_velocity = scenario.initial_speed / r;
    let disc = plant.disc.clone();
    let pads = plant.caliper.pad_count;
    let mut brake = BrakeLoop::new(plant, controller)?;
    brake
        .law()
        .check_demand(scenario.demand)
        .map_err(|e| StopError::BadDemand {
            value: scenario.demand,
            reason: e.to_string(),
        })?;
    let dt = brake.step_period();
    let theta = scenario.gradient.atan();
    let mut veh = Vehicle {
        p: vehicle,
        adhesion: Adhesion::new(vehicle.adhesion.clone(), scenario.rail),
        r,
        load: vehicle.mass * GRAVITY * theta.cos(),
        gravity_force: -vehicle.mass * GRAVITY * theta.sin(),
    };
    let slip_ref = vehicle.adhesion.slip_reference_speed;

    let mut m = Motion {
        v: scenario.initial_speed,
        omega: scenario.initial_speed / r,
        x: 0.0,
    };
    let mut state = brake.initial_state();
    let mut wsp = WheelSlideProtection::default();
    let mut held = false;
    let mut stopped_at: Option<(f64, f64)> = None;
    let mut energy = EnergyBalance {
        kinetic_start: veh.kinetic(&m),
        ..EnergyBalance::default()
    };
    let temp_start = state.plant.disc_temperature;
    let convected = |t: f64| disc.heat_transfer * (t - disc.ambient_temperature);
    let mut res = StopResult {
        stopping_time: None,
        stopping_distance: None,
        creep_after_stop: 0.0,
        final_speed: m.v,
        max_slip: 0.0,
        slide_time: 0.0,
        locked_time: 0.0,
        wheel_slide_protection_releases: 0,
        max_spool_travel: 0.0,
        max_pressure: state.plant.pressure,
        final_pressure: state.plant.pressure,
        final_supporting_force: 0.0,
        energy,
        trace: StopTrace::default(),
    };
    let trace_every = ((scenario.trace_period / dt).round() as u64).max(1);
    let max_steps = (scenario.max_duration / dt).ceil() as u64;
    let peak_slip = vehicle.adhesion.peak_slip;

    for k in 0..max_steps {
        let t = k as f64 * dt;
        if let Some((t_stop, _)) = stopped_at {
            if t >= t_stop + scenario.hold_duration {
                break;
            }
        }
        veh.adhesion.extend_to(m.x + m.v.abs() * dt + 1.0);
        let slip = veh.adhesion.slip(m.v, m.omega, r);
        let share = wsp.update(&vehicle.wheel_slide_protection, slip, m.v, dt);
        let mu = pad_friction::coefficient(
            &vehicle.pad_friction,
            scenario.pad_friction,
            m.v,
            state.plant.disc_temperature,
        );
        // The torque the rail (or, held, the gradient through the rail) puts on the wheel.
        let wheel_drive = if held {
            veh.gravity_force * r
        } else {
            veh.adhesion_force(&m) * r
        };
        let inputs = LoopInputs {
            demand: scenario.demand * share,
            friction_coefficient: mu,
            suspension_travel: 0.0,
            arm_length_change: 0.0,
            drive_torque: wheel_drive,
        };
        state.plant.angular_velocity = m.omega;
        let before = brake.outputs(&state, &inputs)?;
        if k % trace_every == 0 {
            let tr = &mut res.trace;
            tr.time.push(t);
            tr.speed.push(m.v);
            tr.wheel_speed.push(m.omega * r);
            tr.distance.push(m.x);
            tr.demand.push(inputs.demand);
            tr.supporting_force.push(before.supporting_force);
            tr.pressure.push(before.pressure);
            tr.pad_friction.push(mu);
            tr.adhesion_used.push(if held {
                0.0
            } else {
                veh.adhesion_force(&m) / veh.load
            });
            tr.slip.push(slip);
            tr.disc_temperature.push(state.plant.disc_temperature);
        }
        let temp0 = state.plant.disc_temperature;
        state = brake.step(&state, &inputs)?;
        let after = brake.outputs(&state, &inputs)?;
        energy.disc_heat += 0.5 * (convected(temp0) + convected(state.plant.disc_temperature)) * dt;
        res.max_spool_travel = res.max_spool_travel.max(state.spool.position.abs());
        res.max_pressure = res.max_pressure.max(state.plant.pressure);

        // The brake's break-away torque now, and whether brake and rail can hold the
        // gradient at rest.
        let breakaway =
            disc.static_friction_ratio * pads * mu * after.normal_force * after.friction_radius;
        let can_hold = (veh.gravity_force * r).abs() <= breakaway
            && veh.gravity_force.abs() <= veh.adhesion.level(0.0, m.x) * veh.load;
        if held {
            if !can_hold {
                held = false;
            }
        } else {
            let torque = 0.5 * (before.brake_torque + after.brake_torque);
            let power = |m: &Motion| {
                let f_a = veh.adhesion_force(m);
                (veh.resistance(m.v) * m.v, f_a * (m.v - m.omega * r))
            };
            let (p_res0, p_slip0) = power(&m);
            let x0 = m.x;
            m = veh.rk4(&m, torque, dt);
            let (p_res1, p_slip1) = power(&m);
            energy.running_resistance += 0.5 * (p_res0 + p_res1) * dt;
            energy.rail_slip += 0.5 * (p_slip0 + p_slip1) * dt;
            energy.gravity_work += veh.gravity_force * (m.x - x0);
            if stopped_at.is_some() {
                res.creep_after_stop += (m.x - x0).abs();
            }
            if m.v.abs() > slip_ref {
                let s = veh.adhesion.slip(m.v, m.omega, r);
                res.max_slip = res.max_slip.max(s.abs());
                if s.abs() > peak_slip {
                    res.slide_time += dt;
                }
            }
            if m.v.abs() > 1.0 && (m.omega * r).abs() < 0.1 * m.v.abs() {
                res.locked_time += dt;
            }
            if m.v.abs() < vehicle.hold_speed
                && (m.omega * r).abs() < vehicle.hold_speed
                && can_hold
            {
                // Stopped. What kinetic energy is left below hold_speed (about 1 J for
                // 6 t at 0.02 m/s) stays unaccounted in the balance's residual.
                m.v = 0.0;
                m.omega = 0.0;
                held = true;
                if stopped_at.is_none() {
                    stopped_at = Some((t + dt, m.x));
                }
            }
        }
        if !state.plant.pressure.is_finite() || !m.v.is_finite() || !m.omega.is_finite() {
            return Err(StopError::Sim(SimError::Diverged {
                time: t + dt,
                state: [f64::NAN; brake_controller::closed_loop::LOOP_STATES],
            }));
        }
        res.final_pressure = after.pressure;
        res.final_supporting_force = after.supporting_force;
    }
    res.wheel_slide_protection_releases = wsp.releases;
    res.final_speed = m.v;
    energy.kinetic_end = veh.kinetic(&m);
    energy.disc_heat += disc.heat_capacity * (state.plant.disc_temperature - temp_start);
    res.energy = energy;
    if let Some((t, x)) = stopped_at {
        res.stopping_time = Some(t);
        res.stopping_distance = Some(x);
    }
    Ok(res)
}
