//! The main-valve spool: the hydromechanical controller itself.
//!
//! Force balance on the spool (eq. 3; the printed `c_f * ydot` is a spring term `c_f y`):
//! ```text
//! m_v y'' = F_set - F_bias - F_fb - c_f y - d y' - F_stop(y, y')
//! F_set   = p_set A_valve                       (set-pressure piston)
//! F_fb    = |F_S|                               hydromechanical mode: bidirectional capture
//! F_fb    = p A_valve                           open-loop baseline: pressure feedback
//! ```
//! Bidirectional capture (figs. 11, 12): pulling F_S drags the spool, pushing F_S pushes
//! the sleeve; either way the relative motion closes the supply edge as |F_S| rises.
//!
//! The release bias F_bias (a small spring) makes a zero demand release fully instead of
//! leaving the pads in light contact through the underlap. The pilot stage compensates it
//! for any positive demand (`bias_compensation`), so the bias costs no steady-state error.
//!
//! The open-loop baseline is the conventional brake of fig. 2b: the same valve, but it
//! feeds back the brake pressure and is commanded with the pressure that gives the demand
//! at the nominal mu and alpha. It holds pressure, not force, so F_S follows mu.

use brake_plant_sim::params::{check_all, circle_area, ParamError, PlantParams, Rule};
use serde::{Deserialize, Serialize};

/// Which law closes the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControlMode {
    /// F_S fed back onto the spool (the paper's closed loop).
    Hydromechanical,
    /// Conventional brake: brake pressure fed back, commanded at nominal mu.
    OpenLoop,
}

/// Spool mechanics and the set-pressure piston.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SpoolParams {
    /// Moving mass of spool, sleeve and capture linkage m_v [kg].
    pub moving_mass: f64,
    /// Centring spring c_f [N/m].
    pub spring_stiffness: f64,
    /// Viscous spool friction d [N s/m].
    pub damping: f64,
    /// Stroke to the end stops, |y| <= stroke [m]. The stops are rigid and the impact
    /// inelastic: a spool that reaches one stays on it until the force turns.
    pub stroke: f64,
    /// Diameter of the set-pressure piston (A_valve) [m].
    pub set_piston_diameter: f64,
    /// Release-bias spring force towards the tank edge [N].
    pub release_bias_force: f64,
    /// Pilot adds the bias force back for every positive demand.
    pub bias_compensation: bool,
    /// Highest set pressure the pilot stage can produce [Pa].
    pub max_set_pressure: f64,
}

impl Default for SpoolParams {
    fn default() -> Self {
        Self {
            moving_mass: 0.37,
            spring_stiffness: 520e3,
            damping: 1650.0,
            stroke: 0.5e-3,
            set_piston_diameter: 0.020,
            release_bias_force: 10.0,
            bias_compensation: true,
            max_set_pressure: 150e5,
        }
    }
}

impl SpoolParams {
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        check_all(
            prefix,
            &[
                ("moving_mass", self.moving_mass, Rule::Positive),
                ("spring_stiffness", self.spring_stiffness, Rule::Positive),
                ("damping", self.damping, Rule::NonNegative),
                ("stroke", self.stroke, Rule::Within(1e-6, 0.05)),
                (
                    "set_piston_diameter",
                    self.set_piston_diameter,
                    Rule::Positive,
                ),
                (
                    "release_bias_force",
                    self.release_bias_force,
                    Rule::NonNegative,
                ),
                ("max_set_pressure", self.max_set_pressure, Rule::Positive),
            ],
        )
    }

    /// Set-pressure piston area A_valve [m^2].
    pub fn set_area(&self) -> f64 {
        circle_area(self.set_piston_diameter)
    }
}

/// Calibration of the conventional (open-loop) brake: demand -> brake pressure at nominal
/// friction and geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpenLoopCalibration {
    /// Friction coefficient the conventional brake is calibrated for [1].
    pub nominal_friction_coefficient: f64,
    /// Force ratio alpha at nominal geometry [1].
    pub nominal_alpha: f64,
    /// Brake piston area [m^2].
    pub piston_area: f64,
    /// Pads per disc [1].
    pub pad_count: f64,
    /// Share of piston force reaching the pads, k_pad / (k_pad + k_ret) [1].
    pub contact_gain: f64,
    /// Force lost to the return spring at contact, k_ret s0 + preload [N].
    pub clearance_force: f64,
}

impl OpenLoopCalibration {
    /// Calibration that matches a plant at friction coefficient `mu0`.
    pub fn from_plant(p: &PlantParams, mu0: f64) -> Self {
        let k = &p.caliper;
        let linkage = brake_plant_sim::linkage::Linkage::new(&p.linkage);
        let alpha = linkage
            .pose(0.0, 0.0)
            .map(|pose| pose.alpha)
            .unwrap_or(0.1316);
        Self {
            nominal_friction_coefficient: mu0,
            nominal_alpha: alpha,
            piston_area: k.piston_area(),
            pad_count: k.pad_count,
            contact_gain: k.pad_stiffness / (k.pad_stiffness + k.return_spring_stiffness),
            clearance_force: k.return_spring_stiffness * k.running_clearance
                + k.return_spring_preload,
        }
    }

    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        check_all(
            prefix,
            &[
                (
                    "nominal_friction_coefficient",
                    self.nominal_friction_coefficient,
                    Rule::Within(1e-3, 1.0),
                ),
                (
                    "nominal_alpha",
                    self.nominal_alpha,
                    Rule::Within(1e-4, 10.0),
                ),
                ("piston_area", self.piston_area, Rule::Positive),
                ("pad_count", self.pad_count, Rule::Within(1.0, 8.0)),
                ("contact_gain", self.contact_gain, Rule::Within(1e-3, 1.0)),
                ("clearance_force", self.clearance_force, Rule::NonNegative),
            ],
        )
    }

    /// Brake pressure (above tank) that gives supporting force `demand` [N] at nominal
    /// mu and alpha [Pa]. Zero demand commands zero pressure.
    pub fn pressure_for(&self, demand: f64) -> f64 {
        if demand <= 0.0 {
            return 0.0;
        }
        let normal_force =
            demand / (self.pad_count * self.nominal_friction_coefficient * self.nominal_alpha);
        (normal_force / self.contact_gain + self.clearance_force) / self.piston_area
    }
}

impl OpenLoopCalibration {
    /// Demand [N] whose commanded pressure is `pressure` [Pa]: the inverse of
    /// [`Self::pressure_for`] (0 where the pressure does not reach the pads).
    pub fn demand_for(&self, pressure: f64) -> f64 {
        let normal_force =
            ((pressure * self.piston_area - self.clearance_force) * self.contact_gain).max(0.0);
        normal_force * self.pad_count * self.nominal_friction_coefficient * self.nominal_alpha
    }
}

impl Default for OpenLoopCalibration {
    fn default() -> Self {
        Self::from_plant(&PlantParams::default(), 0.38)
    }
}

/// All controller parameters (the `brake_controller` node's `ros__parameters`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerParams {
    pub mode: ControlMode,
    pub spool: SpoolParams,
    pub open_loop: OpenLoopCalibration,
}

impl Default for ControllerParams {
    fn default() -> Self {
        Self {
            mode: ControlMode::Hydromechanical,
            spool: SpoolParams::default(),
            open_loop: OpenLoopCalibration::default(),
        }
    }
}

impl ControllerParams {
    pub fn validate(&self) -> Result<(), ParamError> {
        self.spool.validate("spool")?;
        self.open_loop.validate("open_loop")
    }

    /// Largest supporting-force demand the pilot stage can realise [N].
    pub fn max_demand(&self) -> f64 {
        self.spool.max_set_pressure * self.spool.set_area() - self.bias_offset()
    }

    fn bias_offset(&self) -> f64 {
        if self.spool.bias_compensation {
            self.spool.release_bias_force
        } else {
            0.0
        }
    }
}

impl brake_params::Validate for ControllerParams {
    fn validate(&self) -> Result<(), ParamError> {
        ControllerParams::validate(self)
    }
}

/// Spool state (serializable so runs can be saved and compared).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct SpoolState {
    /// Spool position y [m]; > 0 opens the supply edge.
    pub position: f64,
    /// Spool velocity [m/s].
    pub velocity: f64,
}

/// What the controller measures.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Feedback {
    /// Supporting force F_S [N], signed.
    pub supporting_force: f64,
    /// Brake pressure p [Pa] (used by the open-loop baseline only).
    pub pressure: f64,
}

/// Bad demand given to the controller.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DemandError {
    #[error("force demand {0} N is not a finite number")]
    NotFinite(f64),
    #[error("force demand {0} N is negative (0 releases the brake)")]
    Negative(f64),
    #[error("force demand {demand} N exceeds the {max} N the pilot stage can set")]
    TooLarge { demand: f64, max: f64 },
}

/// The control law with precomputed constants: pure functions of state and signals.
#[derive(Debug, Clone)]
pub struct ControlLaw {
    params: ControllerParams,
    set_area: f64,
    inv_mass: f64,
}

impl ControlLaw {
    pub fn new(params: ControllerParams) -> Result<Self, ParamError> {
        params.validate()?;
        Ok(Self {
            set_area: params.spool.set_area(),
            inv_mass: 1.0 / params.spool.moving_mass,
            params,
        })
    }

    pub fn params(&self) -> &ControllerParams {
        &self.params
    }

    /// Checks a demand the way a node must before using it.
    pub fn check_demand(&self, demand: f64) -> Result<f64, DemandError> {
        if !demand.is_finite() {
            return Err(DemandError::NotFinite(demand));
        }
        if demand < 0.0 {
            return Err(DemandError::Negative(demand));
        }
        let max = self.params.max_demand();
        if demand > max {
            return Err(DemandError::TooLarge { demand, max });
        }
        Ok(demand)
    }

    /// Set pressure p_set the pilot applies for `demand` [N] -> [Pa].
    pub fn set_pressure(&self, demand: f64) -> f64 {
        let p = match self.params.mode {
            ControlMode::Hydromechanical => {
                if demand > 0.0 {
                    (demand + self.params.bias_offset()) / self.set_area
                } else {
                    0.0
                }
            }
            ControlMode::OpenLoop => {
                let p = self.params.open_loop.pressure_for(demand);
                if p > 0.0 {
                    p + self.params.bias_offset() / self.set_area
                } else {
                    0.0
                }
            }
        };
        p.min(self.params.spool.max_set_pressure)
    }

    /// Set force on the spool F_set = p_set A_valve [N].
    pub fn set_force(&self, demand: f64) -> f64 {
        self.set_pressure(demand) * self.set_area
    }

    /// The demand [N] whose set force is `set_force` [N]: the inverse of
    /// [`Self::set_force`] for positive demands, before the pilot's limit.
    pub fn demand_for_set_force(&self, set_force: f64) -> f64 {
        let net = (set_force - self.params.bias_offset()).max(0.0);
        match self.params.mode {
            ControlMode::Hydromechanical => net,
            ControlMode::OpenLoop => self.params.open_loop.demand_for(net / self.set_area),
        }
    }

    /// Force the feedback path puts on the spool [N]: |F_S| (bidirectional capture) or the
    /// brake pressure on the set area (open-loop baseline).
    #[inline]
    pub fn feedback_force(&self, fb: &Feedback) -> f64 {
        match self.params.mode {
            ControlMode::Hydromechanical => fb.supporting_force.abs(),
            ControlMode::OpenLoop => fb.pressure * self.set_area,
        }
    }

    /// Puts a spool that an integration step carried past a stop back on it, and takes
    /// away its outward velocity (the stop is rigid, the impact inelastic: the oil squeezed
    /// out of the closing gap takes the energy). Inside the stroke it changes nothing.
    /// A penalty spring here (2e7 N/m before) let the whole pilot force push the spool
    /// 182 um past a 500 um stroke on a released -> 100 bar step; a spring stiff enough
    /// to keep the stroke would put the spool's eigenvalue outside RK4's stability region.
    #[inline]
    pub fn keep_in_stroke(&self, position: &mut f64, velocity: &mut f64) {
        let stroke = self.params.spool.stroke;
        if *position > stroke {
            *position = stroke;
            *velocity = velocity.min(0.0);
        } else if *position < -stroke {
            *position = -stroke;
            *velocity = velocity.max(0.0);
        }
    }

    /// Spool acceleration [m/s^2] for set force `set_force` [N] and feedback force [N].
    #[inline]
    pub fn spool_acceleration(&self, y: f64, v: f64, set_force: f64, feedback_force: f64) -> f64 {
        let s = &self.params.spool;
        (set_force - s.release_bias_force - feedback_force - s.spring_stiffness * y - s.damping * v)
            * self.inv_mass
    }

    /// Static spool position for a net force (spring in equilibrium, or on a stop) [m].
    pub fn static_position(&self, set_force: f64, feedback_force: f64) -> f64 {
        let s = &self.params.spool;
        let net = set_force - s.release_bias_force - feedback_force;
        let y = net / s.spring_stiffness;
        // max/min rather than clamp: NaN must not panic.
        y.max(-s.stroke).min(s.stroke)
    }
}

/// The controller as a node runs it: the law plus the spool state, stepped with the
/// feedback held over each period (the controller half of a split loop).
#[derive(Debug, Clone)]
pub struct ValveController {
    law: ControlLaw,
    state: SpoolState,
}

impl ValveController {
    pub fn new(params: ControllerParams) -> Result<Self, ParamError> {
        Ok(Self {
            law: ControlLaw::new(params)?,
            state: SpoolState::default(),
        })
    }

    /// A controller that continues from `state`, a snapshot of [`ValveController::state`]
    /// (in lockstep: what a killed controller last published). The spool's two states are
    /// all a step carries over, so stepping it is bit-identical to stepping the controller
    /// the snapshot was taken of.
    pub fn restored(params: ControllerParams, state: SpoolState) -> Result<Self, ParamError> {
        let mut c = Self::new(params)?;
        c.state = state;
        Ok(c)
    }

    pub fn law(&self) -> &ControlLaw {
        &self.law
    }

    pub fn state(&self) -> SpoolState {
        self.state
    }

    pub fn set_state(&mut self, s: SpoolState) {
        self.state = s;
    }

    /// Advances the spool by `dt` [s] in `substeps` RK4 steps with demand and feedback held.
    pub fn step(&mut self, demand: f64, fb: &Feedback, dt: f64, substeps: u32) -> SpoolState {
        let set = self.law.set_force(demand);
        let ff = self.law.feedback_force(fb);
        let h = dt / substeps.max(1) as f64;
        let mut x = nalgebra::Vector2::new(self.state.position, self.state.velocity);
        for _ in 0..substeps.max(1) {
            x = brake_plant_sim::integrator::rk4_step(&x, h, |x| {
                nalgebra::Vector2::new(x[1], self.law.spool_acceleration(x[0], x[1], set, ff))
            });
            let (mut y, mut v) = (x[0], x[1]);
            self.law.keep_in_stroke(&mut y, &mut v);
            x = nalgebra::Vector2::new(y, v);
        }
        self.state = SpoolState {
            position: x[0],
            velocity: x[1],
        };
        self.state
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn law(mode: ControlMode) -> ControlLaw {
        ControlLaw::new(ControllerParams {
            mode,
            ..Default::default()
        })
        .unwrap()
    }

    /// Restore from a snapshot: N steps, snapshot, restore into a fresh controller, M more
    /// steps give the same bits as N + M steps of one controller. Demand and feedback vary
    /// per step, through the end stop (release at the start), so every term of the force
    /// balance is exercised.
    #[test]
    fn a_restored_controller_continues_bit_identically() {
        let (n, m) = (400, 600);
        let input = |k: usize| {
            let t = k as f64 * 50e-6;
            let demand = if k < 300 { 0.0 } else { 1570.8 };
            let fb = Feedback {
                supporting_force: 1500.0 * (1.0 - (-t / 0.01).exp()) + 20.0 * (t * 300.0).sin(),
                pressure: 30e5 * (1.0 - (-t / 0.01).exp()),
            };
            (demand, fb)
        };
        let mut whole = ValveController::new(ControllerParams::default()).unwrap();
        let mut first = whole.clone();
        let mut reference = Vec::new();
        for k in 0..n + m {
            let (d, fb) = input(k);
            reference.push(whole.step(d, &fb, 50e-6, 1));
        }
        for k in 0..n {
            let (d, fb) = input(k);
            first.step(d, &fb, 50e-6, 1);
        }
        // The node sends the snapshot as two f64 in CDR, which keeps their bits.
        let snapshot = first.state();
        let mut restored =
            ValveController::restored(ControllerParams::default(), snapshot).unwrap();
        for (k, want) in reference.iter().enumerate().skip(n) {
            let (d, fb) = input(k);
            let got = restored.step(d, &fb, 50e-6, 1);
            assert_eq!(got.position.to_bits(), want.position.to_bits(), "step {k}");
            assert_eq!(got.velocity.to_bits(), want.velocity.to_bits(), "step {k}");
        }
        assert!(reference[n - 1].position != reference[n + m - 1].position);
    }

    #[test]
    fn set_force_is_set_pressure_times_valve_area() {
        let l = law(ControlMode::Hydromechanical);
        let area = std::f64::consts::PI * 0.01 * 0.01;
        let demand = 50e5 * area;
        // Bias compensation adds the bias force back on top of p_set A_valve.
        assert!((l.set_force(demand) - (demand + 10.0)).abs() < 1e-9);
        assert_eq!(l.set_force(0.0), 0.0);
    }

    /// Figs. 11/12: rising |F_S| closes the supply edge whether F_S pulls or pushes.
    #[test]
    fn rising_supporting_force_closes_the_supply_edge_in_both_directions() {
        let l = law(ControlMode::Hydromechanical);
        let set = l.set_force(1000.0);
        for sign in [1.0, -1.0] {
            let y = |fs: f64| {
                l.static_position(
                    set,
                    l.feedback_force(&Feedback {
                        supporting_force: sign * fs,
                        pressure: 0.0,
                    }),
                )
            };
            assert!(y(1100.0) < y(1000.0) && y(1000.0) < y(900.0), "sign {sign}");
            let a = |fs: f64| {
                l.spool_acceleration(
                    0.0,
                    0.0,
                    set,
                    l.feedback_force(&Feedback {
                        supporting_force: sign * fs,
                        pressure: 0.0,
                    }),
                )
            };
            assert!(a(1100.0) < a(900.0));
        }
    }

    #[test]
    fn zero_demand_pushes_the_spool_to_the_tank_side() {
        let l = law(ControlMode::Hydromechanical);
        let y = l.static_position(l.set_force(0.0), 0.0);
        // 10 N bias on 520 N/mm: -19.2 um, beyond the 15 um underlap of the supply edge.
        assert!((y + 10.0 / 520e3).abs() < 1e-12 && y < -15e-6, "{y}");
    }

    /// The envelope turns a held state back into a demand: the inverse must round-trip.
    #[test]
    fn demand_for_set_force_inverts_set_force_in_both_modes() {
        for mode in [ControlMode::Hydromechanical, ControlMode::OpenLoop] {
            let l = law(mode);
            for demand in [50.0, 1000.0, 3000.0] {
                let back = l.demand_for_set_force(l.set_force(demand));
                assert!(
                    (back - demand).abs() < 1e-9 * demand,
                    "{mode:?}: {back} vs {demand}"
                );
            }
        }
    }

    #[test]
    fn end_stops_keep_the_stroke() {
        let l = law(ControlMode::Hydromechanical);
        assert_eq!(l.static_position(5000.0, 0.0), 0.5e-3);
        assert_eq!(l.static_position(0.0, 5000.0), -0.5e-3);
        // The whole pilot force (150 bar set pressure, 4.7 kN) against no feedback: the
        // spool runs onto the supply-side stop and stays on it, then leaves it once the
        // feedback outweighs the set force.
        let mut c = ValveController::new(ControllerParams::default()).unwrap();
        let max = c.law().params().max_demand();
        let none = Feedback {
            supporting_force: 0.0,
            pressure: 0.0,
        };
        let mut reached = None;
        for k in 0..2_000 {
            let s = c.step(max, &none, 50e-6, 1);
            assert!(s.position <= 0.5e-3, "past the stop: {} m", s.position);
            if s.position == 0.5e-3 && reached.is_none() {
                reached = Some(k);
            }
        }
        assert!(reached.is_some(), "never reached the stop");
        assert_eq!(c.state().position, 0.5e-3);
        assert_eq!(c.state().velocity, 0.0);
        let pushing = Feedback {
            supporting_force: 2.0 * max,
            pressure: 0.0,
        };
        c.step(max, &pushing, 50e-6, 1);
        assert!(c.state().position < 0.5e-3, "stuck on the stop");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(64))]
        /// Whatever the demand and the feedback do, the spool stays within its stroke.
        #[test]
        fn the_spool_never_leaves_its_stroke(
            seq in proptest::collection::vec((0.0f64..4_000.0, -6_000.0f64..6_000.0, 1u32..50), 1..40)
        ) {
            let mut c = ValveController::new(ControllerParams::default()).unwrap();
            let stroke = c.law().params().spool.stroke;
            for (demand, fs, periods) in seq {
                let fb = Feedback { supporting_force: fs, pressure: 0.0 };
                for _ in 0..periods {
                    let s = c.step(demand, &fb, 50e-6, 1);
                    proptest::prop_assert!(s.position.abs() <= stroke, "y = {}", s.position);
                }
            }
        }
    }

    #[test]
    fn bad_demands_are_rejected_with_the_value() {
        let l = law(ControlMode::Hydromechanical);
        assert!(matches!(
            l.check_demand(f64::NAN),
            Err(DemandError::NotFinite(_))
        ));
        assert!(matches!(l.check_demand(-1.0), Err(DemandError::Negative(v)) if v == -1.0));
        assert!(matches!(
            l.check_demand(1e9),
            Err(DemandError::TooLarge { .. })
        ));
        assert_eq!(l.check_demand(1000.0), Ok(1000.0));
    }
}
