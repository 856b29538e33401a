//! Plant parameters: one serde struct per component, SI units, defaults from the default
//! parameter set (docs/model.md, "Default parameter set"), and validation that names the
//! offending field.
//!
//! Every struct denies unknown fields so a misspelt parameter is an error, not a silently
//! ignored line. Validation never clamps: a bad value is reported with its full dotted
//! name (the ROS 2 parameter name, e.g. `caliper.piston_diameter`).

use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

// The value rules live in the leaf crate `brake_params`; re-exported so the model's
// callers keep one import path for a parameter's error.
pub use brake_params::{check, check_all, join, ParamError, Rule};

/// Area of a circle of diameter `d` [m] -> [m^2].
pub fn circle_area(d: f64) -> f64 {
    PI * d * d / 4.0
}

/// Oil, supply and the hydraulic lines of the brake chamber.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HydraulicParams {
    /// Supply pressure p_supply [Pa] (100 bar, the original brake's maximum).
    pub supply_pressure: f64,
    /// Tank pressure p_tank [Pa].
    pub tank_pressure: f64,
    /// Oil density rho [kg/m^3].
    pub oil_density: f64,
    /// Effective bulk modulus beta_eff of oil and hoses [Pa].
    pub bulk_modulus: f64,
    /// Dead volume V0 of brake chamber and line at x = 0 [m^3].
    pub dead_volume: f64,
    /// Leakage coefficient K_lecp, Q_lec = K_lecp (p - p_tank) [m^3/(s Pa)] (eq. 5).
    pub leakage_coefficient: f64,
    /// Pressure difference below which orifice flow turns laminar [Pa]; keeps dQ/dp finite.
    pub laminar_transition_pressure: f64,
    /// Diameter of the damping throttle brake chamber -> tank [m].
    pub throttle_diameter: f64,
    /// Discharge coefficient of the damping throttle [1].
    pub throttle_discharge_coefficient: f64,
}

impl Default for HydraulicParams {
    fn default() -> Self {
        Self {
            supply_pressure: 100e5,
            tank_pressure: 0.0,
            oil_density: 870.0,
            bulk_modulus: 0.8e9,
            dead_volume: 80e-6,
            leakage_coefficient: 2e-13,
            laminar_transition_pressure: 0.2e5,
            throttle_diameter: 0.3e-3,
            throttle_discharge_coefficient: 0.7,
        }
    }
}

impl HydraulicParams {
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        check_all(
            prefix,
            &[
                ("supply_pressure", self.supply_pressure, Rule::Positive),
                ("tank_pressure", self.tank_pressure, Rule::NonNegative),
                ("oil_density", self.oil_density, Rule::Positive),
                ("bulk_modulus", self.bulk_modulus, Rule::Positive),
                ("dead_volume", self.dead_volume, Rule::Positive),
                (
                    "leakage_coefficient",
                    self.leakage_coefficient,
                    Rule::NonNegative,
                ),
                (
                    "laminar_transition_pressure",
                    self.laminar_transition_pressure,
                    Rule::Positive,
                ),
                (
                    "throttle_diameter",
                    self.throttle_diameter,
                    Rule::NonNegative,
                ),
                (
                    "throttle_discharge_coefficient",
                    self.throttle_discharge_coefficient,
                    Rule::Within(0.0, 1.0),
                ),
            ],
        )?;
        if self.tank_pressure >= self.supply_pressure {
            return Err(ParamError::Inconsistent {
                field: join(prefix, "tank_pressure"),
                message: format!(
                    "tank pressure {} Pa must be below the supply pressure {} Pa",
                    self.tank_pressure, self.supply_pressure
                ),
            });
        }
        Ok(())
    }

    /// Area of the damping throttle [m^2].
    pub fn throttle_area(&self) -> f64 {
        circle_area(self.throttle_diameter)
    }
}

/// The two metering edges of the 3/3 main valve (the spool moves them, the plant sees flow).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeteringEdgeParams {
    /// Discharge coefficient Cd of both edges [1].
    pub discharge_coefficient: f64,
    /// Width (area gradient) of edge 1, supply -> brake chamber [m].
    pub supply_edge_width: f64,
    /// Width of edge 2, brake chamber -> tank [m].
    pub tank_edge_width: f64,
    /// Underlap of edge 1 [m]; negative means overlap. Opening = y + underlap.
    pub supply_edge_underlap: f64,
    /// Underlap of edge 2 [m]; negative means overlap. Opening = underlap - y.
    pub tank_edge_underlap: f64,
}

impl Default for MeteringEdgeParams {
    fn default() -> Self {
        Self {
            discharge_coefficient: 0.61,
            supply_edge_width: 3.5e-3,
            tank_edge_width: 5.0e-3,
            supply_edge_underlap: 15e-6,
            tank_edge_underlap: 15e-6,
        }
    }
}

impl MeteringEdgeParams {
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        check_all(
            prefix,
            &[
                (
                    "discharge_coefficient",
                    self.discharge_coefficient,
                    Rule::Within(1e-3, 1.0),
                ),
                ("supply_edge_width", self.supply_edge_width, Rule::Positive),
                ("tank_edge_width", self.tank_edge_width, Rule::Positive),
                (
                    "supply_edge_underlap",
                    self.supply_edge_underlap,
                    Rule::Within(-1e-3, 1e-3),
                ),
                (
                    "tank_edge_underlap",
                    self.tank_edge_underlap,
                    Rule::Within(-1e-3, 1e-3),
                ),
            ],
        )
    }
}

/// Brake cylinder, piston, running clearance, return spring, pads and disc contact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CaliperParams {
    /// Brake piston diameter [m].
    pub piston_diameter: f64,
    /// Moving mass of piston and pad carrier [kg].
    pub piston_mass: f64,
    /// Viscous cylinder friction d_x [N s/m] (eq. 1).
    pub piston_friction: f64,
    /// Running clearance between pads and disc at x = 0 [m].
    pub running_clearance: f64,
    /// Return spring stiffness [N/m], pulls the piston back to x = 0.
    pub return_spring_stiffness: f64,
    /// Return spring preload at x = 0 [N]: what still pushes the oil out when the piston
    /// is almost back on its rear stop, so a release ends (docs/model.md, "The laminar
    /// transition and the release time").
    pub return_spring_preload: f64,
    /// Stiffness of pads + disc + caliper once in contact [N/m].
    pub pad_stiffness: f64,
    /// Damping of the pad contact [N s/m].
    pub pad_damping: f64,
    /// Stiffness of the rear stop at x = 0 [N/m].
    pub stop_stiffness: f64,
    /// Damping of the rear stop [N s/m].
    pub stop_damping: f64,
    /// Number of pads acting on the disc (F_R = n mu F_N) [1].
    pub pad_count: f64,
}

impl Default for CaliperParams {
    fn default() -> Self {
        Self {
            piston_diameter: 0.080,
            piston_mass: 1.5,
            piston_friction: 2000.0,
            running_clearance: 0.5e-3,
            return_spring_stiffness: 200e3,
            return_spring_preload: 200.0,
            pad_stiffness: 40e6,
            pad_damping: 15e3,
            stop_stiffness: 40e6,
            stop_damping: 15e3,
            pad_count: 2.0,
        }
    }
}

impl CaliperParams {
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        check_all(
            prefix,
            &[
                ("piston_diameter", self.piston_diameter, Rule::Positive),
                ("piston_mass", self.piston_mass, Rule::Positive),
                ("piston_friction", self.piston_friction, Rule::NonNegative),
                (
                    "running_clearance",
                    self.running_clearance,
                    Rule::NonNegative,
                ),
                (
                    "return_spring_stiffness",
                    self.return_spring_stiffness,
                    Rule::NonNegative,
                ),
                (
                    "return_spring_preload",
                    self.return_spring_preload,
                    Rule::NonNegative,
                ),
                ("pad_stiffness", self.pad_stiffness, Rule::Positive),
                ("pad_damping", self.pad_damping, Rule::NonNegative),
                ("stop_stiffness", self.stop_stiffness, Rule::Positive),
                ("stop_damping", self.stop_damping, Rule::NonNegative),
                ("pad_count", self.pad_count, Rule::Within(1.0, 8.0)),
            ],
        )
    }

    /// Piston area A_piston [m^2].
    pub fn piston_area(&self) -> f64 {
        circle_area(self.piston_diameter)
    }
}

/// 2-D linkage of fig. 3 in the bogie frame [m], disc centre at the origin when dy = 0.
///
/// The caliper is a rigid body turning about the pivot bearing; the support arm is a
/// two-force member from its caliper joint to its bogie joint. The friction force acts
/// at the pad centre, tangential to the disc. Defaults give alpha0 = 0.1316 and the
/// 5-7.5 % variation of fig. 4 (see `linkage`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkageParams {
    /// Pivot bearing of the caliper on the bogie [m, m].
    pub pivot: [f64; 2],
    /// Centre of the pads (friction force application point) at dy = dx = 0 [m, m].
    pub pad_centre: [f64; 2],
    /// Support-arm joint on the caliper at dx = 0 [m, m].
    pub arm_caliper_joint: [f64; 2],
    /// Support-arm joint on the bogie [m, m].
    pub arm_bogie_joint: [f64; 2],
}

impl Default for LinkageParams {
    fn default() -> Self {
        Self {
            pivot: [0.290, -0.040],
            pad_centre: [0.247, 0.0],
            arm_caliper_joint: [0.500, 0.250],
            arm_bogie_joint: [0.375, 0.466_506_350_946_109_7],
        }
    }
}

impl LinkageParams {
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        for (name, p) in [
            ("pivot", self.pivot),
            ("pad_centre", self.pad_centre),
            ("arm_caliper_joint", self.arm_caliper_joint),
            ("arm_bogie_joint", self.arm_bogie_joint),
        ] {
            for (i, v) in p.iter().enumerate() {
                check(
                    &format!("{}[{i}]", join(prefix, name)),
                    *v,
                    Rule::Within(-5.0, 5.0),
                )?;
            }
        }
        let dist = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        let checks = [
            (
                "arm_bogie_joint",
                dist(self.arm_caliper_joint, self.arm_bogie_joint),
                "support arm has zero length",
            ),
            (
                "pad_centre",
                dist(self.pad_centre, [0.0, 0.0]),
                "pad centre sits on the disc centre",
            ),
            (
                "arm_caliper_joint",
                dist(self.arm_caliper_joint, self.pivot),
                "arm joint sits on the pivot",
            ),
        ];
        for (field, d, what) in checks {
            if d < 1e-3 {
                return Err(ParamError::Inconsistent {
                    field: join(prefix, field),
                    message: format!("{what} ({d} m)"),
                });
            }
        }
        Ok(())
    }
}

/// How the disc turns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "snake_case")]
pub enum DiscMode {
    /// Disc speed imposed (the vehicle's inertia dwarfs the brake's time scales).
    ConstantSpeed,
    /// Test rig (fig. 5): disc + flywheel inertia driven by a motor torque.
    Inertia,
}

/// Disc, wheel and thermal parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DiscParams {
    /// `constant_speed` or `inertia` (test rig).
    pub mode: DiscMode,
    /// Initial (or imposed) angular velocity omega [rad/s]; > 0 forward, < 0 backward.
    pub initial_angular_velocity: f64,
    /// Rotational inertia of disc, wheelset and rig flywheel [kg m^2] (inertia mode).
    pub inertia: f64,
    /// Wheel radius, converts omega to vehicle speed for speed-dependent mu [m].
    pub wheel_radius: f64,
    /// Speed below which the pads stick to the disc instead of sliding [rad/s]
    /// (docs/model.md, "Standstill").
    pub stick_speed: f64,
    /// Break-away (static) over sliding friction coefficient [1]: a stuck disc turns once
    /// its drive torque exceeds `static_friction_ratio n mu F_N r_f`.
    pub static_friction_ratio: f64,
    /// Lumped heat capacity of the disc [J/K].
    pub heat_capacity: f64,
    /// Heat transfer to ambient [W/K].
    pub heat_transfer: f64,
    /// Ambient temperature [K].
    pub ambient_temperature: f64,
    /// Initial disc temperature [K].
    pub initial_temperature: f64,
}

impl Default for DiscParams {
    fn default() -> Self {
        Self {
            mode: DiscMode::ConstantSpeed,
            initial_angular_velocity: 50.0,
            inertia: 60.0,
            wheel_radius: 0.46,
            stick_speed: 0.05,
            static_friction_ratio: 1.1,
            heat_capacity: 36_800.0,
            heat_transfer: 40.0,
            ambient_temperature: 293.15,
            initial_temperature: 293.15,
        }
    }
}

impl DiscParams {
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        check_all(
            prefix,
            &[
                (
                    "initial_angular_velocity",
                    self.initial_angular_velocity,
                    Rule::Within(-1000.0, 1000.0),
                ),
                ("inertia", self.inertia, Rule::Positive),
                ("wheel_radius", self.wheel_radius, Rule::Positive),
                ("stick_speed", self.stick_speed, Rule::Within(1e-4, 10.0)),
                (
                    "static_friction_ratio",
                    self.static_friction_ratio,
                    Rule::Within(1.0, 3.0),
                ),
                ("heat_capacity", self.heat_capacity, Rule::Positive),
                ("heat_transfer", self.heat_transfer, Rule::NonNegative),
                (
                    "ambient_temperature",
                    self.ambient_temperature,
                    Rule::Positive,
                ),
                (
                    "initial_temperature",
                    self.initial_temperature,
                    Rule::Positive,
                ),
            ],
        )
    }
}

/// Fixed-step integration settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IntegrationParams {
    /// Exchange period: inputs are sampled and outputs produced once per step [s].
    pub step: f64,
    /// RK4 substeps per exchange period [1]; the RK4 step is `step / substeps`.
    pub substeps: u32,
}

impl Default for IntegrationParams {
    fn default() -> Self {
        // 50 us: F_S within 0.02 % of a 4x finer step over the paper's step sequence, a
        // third of the measured RK4 stability limit, and fast enough for 400x real time.
        Self {
            step: 50e-6,
            substeps: 1,
        }
    }
}

/// Largest |spool_position| of a `valve_command` the plant accepts [m]: 100 times the
/// default 0.5 mm stroke, so any real spool (strokes up to `spool.stroke`'s 50 mm limit)
/// fits, while a diverged law is refused. The controller checks its own output against it.
pub const MAX_VALVE_COMMAND: f64 = 0.05;

/// Above this RK4 step the pad contact and hydraulic stiffness make RK4 unstable [s].
pub const MAX_STABLE_RK4_STEP: f64 = 150e-6;

impl IntegrationParams {
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        check(&join(prefix, "step"), self.step, Rule::Within(1e-7, 1.0))?;
        if self.substeps == 0 || self.substeps > 100_000 {
            return Err(ParamError::OutOfRange {
                field: join(prefix, "substeps"),
                value: self.substeps as f64,
                requirement: "must be within [1, 100000]".into(),
            });
        }
        let h = self.rk4_step();
        if h > MAX_STABLE_RK4_STEP {
            return Err(ParamError::Inconsistent {
                field: join(prefix, "substeps"),
                message: format!(
                    "RK4 step step/substeps = {h} s exceeds the stable limit {MAX_STABLE_RK4_STEP} s; raise substeps"
                ),
            });
        }
        Ok(())
    }

    /// RK4 step [s].
    pub fn rk4_step(&self) -> f64 {
        self.step / self.substeps as f64
    }
}

/// All plant parameters (the `brake_plant_sim` node's `ros__parameters`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantParams {
    pub hydraulics: HydraulicParams,
    pub metering_edges: MeteringEdgeParams,
    pub caliper: CaliperParams,
    pub linkage: LinkageParams,
    pub disc: DiscParams,
    pub integration: IntegrationParams,
}

impl brake_params::Validate for PlantParams {
    fn validate(&self) -> Result<(), ParamError> {
        PlantParams::validate(self)
    }
}

impl PlantParams {
    pub fn validate(&self) -> Result<(), ParamError> {
        self.hydraulics.validate("hydraulics")?;
        self.metering_edges.validate("metering_edges")?;
        self.caliper.validate("caliper")?;
        self.linkage.validate("linkage")?;
        self.disc.validate("disc")?;
        self.integration.validate("integration")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_match_the_brief() {
        let p = PlantParams::default();
        p.validate().unwrap();
        assert!((p.caliper.piston_area() - 5.0265e-3).abs() < 1e-7);
        // Mechanical share of the hydraulic capacity is about 86 % (docs/model.md, "Hydraulic
        // capacity").
        let c_oil = p.hydraulics.dead_volume / p.hydraulics.bulk_modulus;
        let c_mech = p.caliper.piston_area().powi(2) / p.caliper.pad_stiffness;
        let share = c_mech / (c_oil + c_mech);
        assert!((0.85..0.87).contains(&share), "share {share}");
    }

    #[test]
    fn errors_name_the_field_and_value() {
        let mut p = PlantParams::default();
        p.caliper.piston_mass = 0.0;
        let e = p.validate().unwrap_err().to_string();
        assert!(
            e.contains("caliper.piston_mass") && e.contains("= 0"),
            "{e}"
        );
    }
}
