//! Nonlinear plant: metering edges of the main valve, pressure build-up in the brake
//! chamber, brake piston with cylinder friction, running clearance and return spring,
//! pad/disc contact, friction and supporting force through the linkage, disc rotation and a
//! lumped disc temperature.
//!
//! The spool position y is an input: it comes from the hydromechanical controller (in the
//! real brake the spool is moved by the force balance; here the two halves can run in
//! different processes). Equations (docs/model.md, "Plant"):
//!
//! ```text
//! Q1   = Q(Cd w1 max(y + u1, 0), p_s - p)        supply -> chamber (edge 1)
//! Q2   = Q(Cd w2 max(u2 - y, 0), p - p_t)        chamber -> tank   (edge 2)
//! (V0 + A x)/beta p' = Q1 - Q2 - Q_thr - K_lecp (p - p_t) - A x'          (eq. 6)
//! m_p x''  = A (p - p_t) - d_x x' - F_ret(x) - F_N(x, x') + F_stop(x, x') (eq. 1)
//! F_N      = max(0, k_pad (x - s0) + d_pad x')     for x > s0
//! F_R      = n mu F_N sgn(omega),  M_Br = F_R r_f,  F_S = alpha(dy, dx) F_R   (eq. 2)
//!            near standstill the pads stick: F_R = M_drive / r_f, up to the break-away force
//! J omega' = M_drive - M_Br        (inertia mode; constant-speed mode holds omega)
//! C_th T'  = |M_Br omega| - h (T - T_amb)
//! ```

use crate::integrator::rk4_step;
use crate::linkage::{Linkage, LinkageError, LinkagePose};
use crate::orifice;
use crate::params::{DiscMode, PlantParams};
use nalgebra::SVector;
use serde::{Deserialize, Serialize};

/// Plant state vector as named fields (serializable so runs can be saved and compared).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlantState {
    /// Brake piston position x from the rear stop [m].
    pub piston_position: f64,
    /// Brake piston velocity [m/s].
    pub piston_velocity: f64,
    /// Brake chamber pressure p [Pa].
    pub pressure: f64,
    /// Disc angular velocity omega [rad/s].
    pub angular_velocity: f64,
    /// Lumped disc temperature [K].
    pub disc_temperature: f64,
}

pub const PLANT_STATES: usize = 5;
pub type PlantVector = SVector<f64, PLANT_STATES>;

impl PlantState {
    pub fn to_vector(&self) -> PlantVector {
        PlantVector::new(
            self.piston_position,
            self.piston_velocity,
            self.pressure,
            self.angular_velocity,
            self.disc_temperature,
        )
    }

    pub fn from_vector(v: &PlantVector) -> Self {
        Self {
            piston_position: v[0],
            piston_velocity: v[1],
            pressure: v[2],
            angular_velocity: v[3],
            disc_temperature: v[4],
        }
    }
}

/// Inputs held over one exchange period.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlantInputs {
    /// Main-valve spool position y [m].
    pub spool_position: f64,
    /// Friction coefficient mu [1].
    pub friction_coefficient: f64,
    /// Suspension travel dy [m].
    pub suspension_travel: f64,
    /// Support-arm length change dx [m].
    pub arm_length_change: f64,
    /// Drive torque on the disc [N m]: the rig motor's (inertia mode), or the wheelset's
    /// through the rail (constant-speed mode, where it matters only while the pads stick).
    pub drive_torque: f64,
}

impl Default for PlantInputs {
    fn default() -> Self {
        Self {
            spool_position: 0.0,
            friction_coefficient: 0.38,
            suspension_travel: 0.0,
            arm_length_change: 0.0,
            drive_torque: 0.0,
        }
    }
}

/// Everything observable about the plant at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PlantOutputs {
    /// Brake chamber pressure p [Pa].
    pub pressure: f64,
    /// Pad normal force F_N [N].
    pub normal_force: f64,
    /// Friction force F_R [N], signed with the rotation.
    pub friction_force: f64,
    /// Supporting force F_S [N]; > 0 pulling (forward), < 0 pushing (backward).
    pub supporting_force: f64,
    /// Brake torque M_Br [N m], signed with the rotation.
    pub brake_torque: f64,
    /// Force ratio alpha [1].
    pub alpha: f64,
    /// Friction radius r_f [m].
    pub friction_radius: f64,
    /// Flow through edge 1, supply -> chamber [m^3/s].
    pub supply_flow: f64,
    /// Flow through edge 2, chamber -> tank [m^3/s].
    pub tank_flow: f64,
}

/// Flows into and out of the brake chamber at one (y, p).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Flows {
    pub supply: f64,
    pub tank: f64,
    pub throttle: f64,
    pub leakage: f64,
}

impl Flows {
    /// Net flow into the chamber before piston displacement [m^3/s].
    pub fn net(&self) -> f64 {
        self.supply - self.tank - self.throttle - self.leakage
    }
}

/// Precomputed constants so the derivative does no divisions it need not do.
#[derive(Debug, Clone)]
struct Constants {
    area: f64,
    cd_w1: f64,
    cd_w2: f64,
    u1: f64,
    u2: f64,
    cd_throttle: f64,
    ps: f64,
    pt: f64,
    sqrt_2_over_rho: f64,
    dp_lam: f64,
    sqrt_dp_lam: f64,
    k_lec: f64,
    v0: f64,
    beta: f64,
    inv_mass: f64,
    d_x: f64,
    s0: f64,
    k_ret: f64,
    f_pre: f64,
    k_pad: f64,
    d_pad: f64,
    k_stop: f64,
    d_stop: f64,
    pads: f64,
    inertia_mode: bool,
    inv_inertia: f64,
    omega_eps: f64,
    static_ratio: f64,
    inv_heat_capacity: f64,
    heat_transfer: f64,
    ambient: f64,
}

/// The plant: parameters plus the linkage solver. Stateless itself; the state is a value.
#[derive(Debug, Clone)]
pub struct Plant {
    params: PlantParams,
    linkage: Linkage,
    c: Constants,
}

impl Plant {
    /// Builds the plant from validated parameters.
    pub fn new(params: PlantParams) -> Result<Self, crate::ParamError> {
        params.validate()?;
        let h = &params.hydraulics;
        let e = &params.metering_edges;
        let k = &params.caliper;
        let d = &params.disc;
        let c = Constants {
            area: k.piston_area(),
            cd_w1: e.discharge_coefficient * e.supply_edge_width,
            cd_w2: e.discharge_coefficient * e.tank_edge_width,
            u1: e.supply_edge_underlap,
            u2: e.tank_edge_underlap,
            cd_throttle: h.throttle_discharge_coefficient * h.throttle_area(),
            ps: h.supply_pressure,
            pt: h.tank_pressure,
            sqrt_2_over_rho: (2.0 / h.oil_density).sqrt(),
            dp_lam: h.laminar_transition_pressure,
            sqrt_dp_lam: h.laminar_transition_pressure.sqrt(),
            k_lec: h.leakage_coefficient,
            v0: h.dead_volume,
            beta: h.bulk_modulus,
            inv_mass: 1.0 / k.piston_mass,
            d_x: k.piston_friction,
            s0: k.running_clearance,
            k_ret: k.return_spring_stiffness,
            f_pre: k.return_spring_preload,
            k_pad: k.pad_stiffness,
            d_pad: k.pad_damping,
            k_stop: k.stop_stiffness,
            d_stop: k.stop_damping,
            pads: k.pad_count,
            inertia_mode: d.mode == DiscMode::Inertia,
            inv_inertia: 1.0 / d.inertia,
            omega_eps: d.stick_speed,
            static_ratio: d.static_friction_ratio,
            inv_heat_capacity: 1.0 / d.heat_capacity,
            heat_transfer: d.heat_transfer,
            ambient: d.ambient_temperature,
        };
        Ok(Self {
            linkage: Linkage::new(&params.linkage),
            params,
            c,
        })
    }

    pub fn params(&self) -> &PlantParams {
        &self.params
    }

    /// Released state: piston at the rear stop, chamber at tank pressure.
    pub fn initial_state(&self) -> PlantState {
        PlantState {
            piston_position: 0.0,
            piston_velocity: 0.0,
            pressure: self.c.pt,
            angular_velocity: self.params.disc.initial_angular_velocity,
            disc_temperature: self.params.disc.initial_temperature,
        }
    }

    /// Linkage pose for the geometric disturbances (solve once per exchange period).
    pub fn pose(&self, dy: f64, dx: f64) -> Result<LinkagePose, LinkageError> {
        self.linkage.pose(dy, dx)
    }

    /// Flows at spool position `y` [m] and chamber pressure `p` [Pa].
    #[inline]
    pub fn flows(&self, y: f64, p: f64) -> Flows {
        let c = &self.c;
        let x1 = (y + c.u1).max(0.0);
        let x2 = (c.u2 - y).max(0.0);
        let (dp1, dp2) = (c.ps - p, p - c.pt);
        // Edge 2 and the throttle see the same pressure difference: one square root.
        let root2 = dp2.abs().sqrt();
        let q = |area: f64, dp: f64, root: f64| {
            orifice::flow_with_root(area, dp, root, c.sqrt_2_over_rho, c.dp_lam, c.sqrt_dp_lam)
        };
        Flows {
            supply: q(c.cd_w1 * x1, dp1, dp1.abs().sqrt()),
            tank: q(c.cd_w2 * x2, dp2, root2),
            throttle: q(c.cd_throttle, dp2, root2),
            leakage: c.k_lec * dp2,
        }
    }

    /// Pad normal force F_N [N] at piston position x [m] and velocity v [m/s].
    #[inline]
    pub fn normal_force(&self, x: f64, v: f64) -> f64 {
        let c = &self.c;
        if x > c.s0 {
            (c.k_pad * (x - c.s0) + c.d_pad * v).max(0.0)
        } else {
            0.0
        }
    }

    /// Friction force F_R [N] of the pads on the disc, signed like the torque it resists
    /// (M_Br = F_R r_f; J omega' = M_drive - M_Br).
    ///
    /// Sliding (|omega| >= `disc.stick_speed`): Coulomb, `n mu F_N sgn(omega)`. Below that
    /// speed the pads stick: they transmit the torque the drive (rig motor, or the wheelset
    /// through the rail) puts on the disc, M_drive / r_f, plus `n mu F_N omega/stick_speed`,
    /// which brings a slow disc to rest and joins the sliding force at the band's edge; both
    /// together up to the break-away force `static_friction_ratio n mu F_N`. So a held disc
    /// holds with no creep, and a drive above the break-away torque turns it.
    #[inline]
    fn friction_force(&self, f_n: f64, mu: f64, omega: f64, drive_torque: f64, r_f: f64) -> f64 {
        let c = &self.c;
        let sliding = c.pads * mu * f_n;
        let r = omega / c.omega_eps;
        if r.abs() >= 1.0 {
            return sliding * r.signum();
        }
        let limit = c.static_ratio * sliding;
        // max/min rather than clamp: a non-finite state must not panic here.
        (drive_torque / r_f + sliding * r).max(-limit).min(limit)
    }

    /// Supporting force F_S [N] for a state and pose; the signal the controller feeds back.
    /// `drive_torque` [N m] matters only while the disc sticks (see `friction_force`).
    #[inline]
    pub fn supporting_force(
        &self,
        s: &PlantVector,
        mu: f64,
        drive_torque: f64,
        pose: &LinkagePose,
    ) -> f64 {
        let f_n = self.normal_force(s[0], s[1]);
        pose.alpha * self.friction_force(f_n, mu, s[3], drive_torque, pose.friction_radius)
    }

    /// Time derivative of the plant state for spool position `y` [m].
    #[inline]
    pub fn derivative(
        &self,
        s: &PlantVector,
        y: f64,
        u: &PlantInputs,
        pose: &LinkagePose,
    ) -> PlantVector {
        self.derivative_and_supporting_force(s, y, u, pose).0
    }

    /// Time derivative and the supporting force F_S [N] of the same state, computed
    /// together because the coupled loop needs both at every RK4 stage.
    #[inline]
    pub fn derivative_and_supporting_force(
        &self,
        s: &PlantVector,
        y: f64,
        u: &PlantInputs,
        pose: &LinkagePose,
    ) -> (PlantVector, f64) {
        let c = &self.c;
        let (x, v, p, omega, temp) = (s[0], s[1], s[2], s[3], s[4]);
        let q = self.flows(y, p);
        let volume = c.v0 + c.area * x.max(0.0);
        let dp = c.beta / volume * (q.net() - c.area * v);

        let f_n = self.normal_force(x, v);
        let f_stop = if x < 0.0 {
            (-c.k_stop * x - c.d_stop * v).max(0.0)
        } else {
            0.0
        };
        let f_ret = c.k_ret * x + c.f_pre;
        let dv = (c.area * (p - c.pt) - c.d_x * v - f_ret - f_n + f_stop) * c.inv_mass;

        let friction = self.friction_force(
            f_n,
            u.friction_coefficient,
            omega,
            u.drive_torque,
            pose.friction_radius,
        );
        let torque = friction * pose.friction_radius;
        let domega = if c.inertia_mode {
            (u.drive_torque - torque) * c.inv_inertia
        } else {
            0.0
        };
        let dtemp =
            ((torque * omega).abs() - c.heat_transfer * (temp - c.ambient)) * c.inv_heat_capacity;
        (
            PlantVector::new(v, dv, dp, domega, dtemp),
            pose.alpha * friction,
        )
    }

    /// Observables for a state, inputs and pose.
    pub fn outputs(&self, s: &PlantState, u: &PlantInputs, pose: &LinkagePose) -> PlantOutputs {
        let f_n = self.normal_force(s.piston_position, s.piston_velocity);
        let f_r = self.friction_force(
            f_n,
            u.friction_coefficient,
            s.angular_velocity,
            u.drive_torque,
            pose.friction_radius,
        );
        let q = self.flows(u.spool_position, s.pressure);
        PlantOutputs {
            pressure: s.pressure,
            normal_force: f_n,
            friction_force: f_r,
            supporting_force: pose.alpha * f_r,
            brake_torque: f_r * pose.friction_radius,
            alpha: pose.alpha,
            friction_radius: pose.friction_radius,
            supply_flow: q.supply,
            tank_flow: q.tank,
        }
    }

    /// Advances the plant by one exchange period with the spool position held (the plant
    /// half of a split loop). Uses `integration.substeps` RK4 steps.
    pub fn step(&self, s: &PlantState, u: &PlantInputs, pose: &LinkagePose) -> PlantState {
        let n = self.params.integration.substeps;
        let h = self.params.integration.rk4_step();
        let mut x = s.to_vector();
        for _ in 0..n {
            x = rk4_step(&x, h, |x| self.derivative(x, u.spool_position, u, pose));
        }
        PlantState::from_vector(&x)
    }
}
