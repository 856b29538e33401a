//! Vehicle parameters of one brake unit, SI units, defaults with their reasoning in
//! docs/model.md ("Vehicle"). Every struct denies unknown fields; validation names the
//! dotted field and never clamps.

use brake_params::{check_all, join, ParamError, Rule};
use serde::{Deserialize, Serialize};

/// Standard gravity [m/s^2].
pub const GRAVITY: f64 = 9.806_65;

/// Everything about the vehicle that one brake unit sees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleParams {
    /// Mass share of the unit [kg]: vehicle mass over its brake discs (a 50 t coach on 8
    /// discs: 6 250 kg). It is also the wheel's load share: one disc per wheel.
    pub mass: f64,
    /// Rotational inertia on the unit's wheel [kg m^2]: half a wheelset with its discs.
    pub wheel_inertia: f64,
    pub running_resistance: RunningResistanceParams,
    pub adhesion: AdhesionParams,
    pub pad_friction: PadFrictionParams,
    pub wheel_slide_protection: WheelSlideProtectionParams,
    /// Below this speed [m/s] of both vehicle and wheel circumference the vehicle counts as
    /// stopped and is held, as long as brake and adhesion can hold it.
    pub hold_speed: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            mass: 6_250.0,
            wheel_inertia: 40.0,
            running_resistance: RunningResistanceParams::default(),
            adhesion: AdhesionParams::default(),
            pad_friction: PadFrictionParams::default(),
            wheel_slide_protection: WheelSlideProtectionParams::default(),
            hold_speed: 0.02,
        }
    }
}

impl VehicleParams {
    pub fn validate(&self) -> Result<(), ParamError> {
        check_all(
            "",
            &[
                ("mass", self.mass, Rule::Within(1.0, 1e6)),
                ("wheel_inertia", self.wheel_inertia, Rule::Within(0.01, 1e4)),
                ("hold_speed", self.hold_speed, Rule::Within(1e-4, 1.0)),
            ],
        )?;
        self.running_resistance.validate("running_resistance")?;
        self.adhesion.validate("adhesion")?;
        self.pad_friction.validate("pad_friction")?;
        self.wheel_slide_protection
            .validate("wheel_slide_protection")
    }
}

/// Running resistance of the unit's mass share, Davis form `A + B |v| + C v^2` [N].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunningResistanceParams {
    /// A: rolling and bearing resistance [N] (1.5 N per kN of the share's weight).
    pub rolling: f64,
    /// B: speed-proportional term [N s/m].
    pub linear: f64,
    /// C: aerodynamic term [N s^2/m^2] (a trailing coach, 2 kN at 100 km/h, over 8 discs).
    pub aerodynamic: f64,
}

impl Default for RunningResistanceParams {
    fn default() -> Self {
        Self {
            rolling: 92.0,
            linear: 1.0,
            aerodynamic: 0.32,
        }
    }
}

impl RunningResistanceParams {
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        check_all(
            prefix,
            &[
                ("rolling", self.rolling, Rule::Within(0.0, 1e5)),
                ("linear", self.linear, Rule::Within(0.0, 1e5)),
                ("aerodynamic", self.aerodynamic, Rule::Within(0.0, 1e3)),
            ],
        )
    }
}

/// State of the rail head.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RailCondition {
    Dry,
    Wet,
    /// Leaf film: the railway's worst common case.
    Leaves,
}

/// Wheel-rail adhesion: level over speed and rail condition, creep curve over slip, and a
/// seeded variation along the track.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdhesionParams {
    /// Dry rail: `mu_max(v) = dry_base + dry_speed_term / (v + dry_speed_offset)`, the
    /// Curtius-Kniffler curve (0.161 + 7.5 / (V + 44), V in km/h) in m/s. [1]
    pub dry_base: f64,
    /// [m/s]
    pub dry_speed_term: f64,
    /// [m/s]
    pub dry_speed_offset: f64,
    /// Wet rail over dry [1].
    pub wet_factor: f64,
    /// Leaf film over dry [1].
    pub leaves_factor: f64,
    /// Slip at the adhesion peak [1] (slip = (v - omega r) / v).
    pub peak_slip: f64,
    /// Adhesion of a fully sliding wheel over the peak [1].
    pub sliding_ratio: f64,
    /// Slip beyond the peak over which adhesion falls halfway to the sliding level [1].
    pub slide_decay_slip: f64,
    /// Slip is referred to at least this speed [m/s], so the creep law stays finite (and
    /// the wheel's slip dynamics integrable) near standstill.
    pub slip_reference_speed: f64,
    /// Relative standard deviation of the adhesion level along the track [1].
    pub variation: f64,
    /// Distance between independent samples of the variation [m] (linear in between).
    pub variation_length: f64,
    /// Seed of the variation.
    pub seed: u64,
}

impl Default for AdhesionParams {
    fn default() -> Self {
        Self {
            dry_base: 0.161,
            dry_speed_term: 7.5 / 3.6,
            dry_speed_offset: 44.0 / 3.6,
            wet_factor: 0.6,
            leaves_factor: 0.25,
            peak_slip: 0.01,
            sliding_ratio: 0.6,
            slide_decay_slip: 0.1,
            slip_reference_speed: 1.0,
            variation: 0.0,
            variation_length: 20.0,
            seed: 1,
        }
    }
}

impl AdhesionParams {
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        check_all(
            prefix,
            &[
                ("dry_base", self.dry_base, Rule::Within(0.0, 1.0)),
                (
                    "dry_speed_term",
                    self.dry_speed_term,
                    Rule::Within(0.0, 100.0),
                ),
                (
                    "dry_speed_offset",
                    self.dry_speed_offset,
                    Rule::Within(0.1, 1000.0),
                ),
                ("wet_factor", self.wet_factor, Rule::Within(0.01, 1.0)),
                ("leaves_factor", self.leaves_factor, Rule::Within(0.01, 1.0)),
                ("peak_slip", self.peak_slip, Rule::Within(1e-4, 0.5)),
                ("sliding_ratio", self.sliding_ratio, Rule::Within(0.05, 1.0)),
                (
                    "slide_decay_slip",
                    self.slide_decay_slip,
                    Rule::Within(1e-3, 1.0),
                ),
                (
                    "slip_reference_speed",
                    self.slip_reference_speed,
                    Rule::Within(0.01, 10.0),
                ),
                ("variation", self.variation, Rule::Within(0.0, 0.3)),
                (
                    "variation_length",
                    self.variation_length,
                    Rule::Within(0.1, 1e4),
                ),
            ],
        )?;
        // The level must stay below 1 at standstill, where it is largest.
        let top = self.dry_base + self.dry_speed_term / self.dry_speed_offset;
        if top > 1.0 {
            return Err(ParamError::Inconsistent {
                field: join(prefix, "dry_base"),
                message: format!(
                    "dry adhesion at standstill dry_base + dry_speed_term / dry_speed_offset = {top} exceeds 1"
                ),
            });
        }
        Ok(())
    }

    /// Rail condition's factor on the dry level [1].
    pub fn condition_factor(&self, rail: RailCondition) -> f64 {
        match rail {
            RailCondition::Dry => 1.0,
            RailCondition::Wet => self.wet_factor,
            RailCondition::Leaves => self.leaves_factor,
        }
    }
}

/// Pad friction coefficient over sliding speed and disc temperature:
/// `mu = mu_ref (1 + low_speed_rise exp(-|v| / rise_speed)) f_T`, with
/// `f_T = max(min_fade_factor, 1 - fade_rate max(0, T - fade_temperature))`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PadFrictionParams {
    /// Rise of mu from high speed to standstill [1].
    pub low_speed_rise: f64,
    /// Vehicle speed over which the rise decays [m/s].
    pub rise_speed: f64,
    /// Disc temperature above which mu fades [K] (350 degC).
    pub fade_temperature: f64,
    /// Relative loss of mu per kelvin above `fade_temperature` [1/K].
    pub fade_rate: f64,
    /// Lowest fade factor [1].
    pub min_fade_factor: f64,
}

impl Default for PadFrictionParams {
    fn default() -> Self {
        Self {
            low_speed_rise: 0.15,
            rise_speed: 8.0,
            fade_temperature: 623.15,
            fade_rate: 1e-3,
            min_fade_factor: 0.5,
        }
    }
}

impl PadFrictionParams {
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        check_all(
            prefix,
            &[
                (
                    "low_speed_rise",
                    self.low_speed_rise,
                    Rule::Within(0.0, 1.0),
                ),
                ("rise_speed", self.rise_speed, Rule::Within(0.01, 1000.0)),
                (
                    "fade_temperature",
                    self.fade_temperature,
                    Rule::Within(200.0, 2000.0),
                ),
                ("fade_rate", self.fade_rate, Rule::Within(0.0, 0.1)),
                (
                    "min_fade_factor",
                    self.min_fade_factor,
                    Rule::Within(0.05, 1.0),
                ),
            ],
        )
    }
}

/// Wheel-slide protection (dump, hold, reapply on the unit's slip): above `release_slip`
/// the demand is vented, between the thresholds it is held, below `reapply_slip` it comes
/// back at `reapply_rate`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WheelSlideProtectionParams {
    pub enabled: bool,
    /// [1]
    pub release_slip: f64,
    /// [1]
    pub reapply_slip: f64,
    /// Share of the demand restored per second [1/s].
    pub reapply_rate: f64,
    /// Below this vehicle speed the protection stands aside [m/s] (slip is not measurable
    /// from speed sensors near standstill).
    pub min_speed: f64,
}

impl Default for WheelSlideProtectionParams {
    fn default() -> Self {
        Self {
            enabled: true,
            release_slip: 0.08,
            reapply_slip: 0.03,
            reapply_rate: 2.0,
            min_speed: 1.0,
        }
    }
}

impl WheelSlideProtectionParams {
    pub fn validate(&self, prefix: &str) -> Result<(), ParamError> {
        check_all(
            prefix,
            &[
                ("release_slip", self.release_slip, Rule::Within(1e-3, 1.0)),
                ("reapply_slip", self.reapply_slip, Rule::Within(0.0, 1.0)),
                ("reapply_rate", self.reapply_rate, Rule::Within(1e-3, 1e3)),
                ("min_speed", self.min_speed, Rule::Within(0.0, 100.0)),
            ],
        )?;
        if self.reapply_slip >= self.release_slip {
            return Err(ParamError::Inconsistent {
                field: join(prefix, "reapply_slip"),
                message: format!(
                    "reapply_slip {} must be below release_slip {}",
                    self.reapply_slip, self.release_slip
                ),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_dry_adhesion_matches_curtius_kniffler() {
        let p = VehicleParams::default();
        p.validate().unwrap();
        let a = &p.adhesion;
        // 0.161 + 7.5 / (V + 44) at V = 0 and 100 km/h.
        let at = |v_kmh: f64| a.dry_base + a.dry_speed_term / (v_kmh / 3.6 + a.dry_speed_offset);
        assert!((at(0.0) - (0.161 + 7.5 / 44.0)).abs() < 1e-12);
        assert!((at(100.0) - (0.161 + 7.5 / 144.0)).abs() < 1e-12);
    }

    #[test]
    fn errors_name_the_field() {
        let mut p = VehicleParams::default();
        p.wheel_slide_protection.reapply_slip = 0.2;
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("wheel_slide_protection.reapply_slip"), "{e}");
        let mut p = VehicleParams::default();
        p.adhesion.peak_slip = -1.0;
        let e = p.validate().unwrap_err().to_string();
        assert!(e.contains("adhesion.peak_slip") && e.contains("-1"), "{e}");
        let p = VehicleParams {
            mass: f64::NAN,
            ..VehicleParams::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("`mass`"));
    }

    #[test]
    fn unknown_fields_are_refused() {
        let e = serde_json_like("{\"mass\": 1.0, \"masss\": 2.0}");
        assert!(e.contains("masss"), "{e}");
    }

    fn serde_json_like(text: &str) -> String {
        // YAML is a superset of this JSON; the nodes read parameters as YAML.
        serde_yaml_ng::from_str::<VehicleParams>(text)
            .unwrap_err()
            .to_string()
    }
}
