//! Scenario files: the demand, the disturbances and the rig drive over a run, in YAML.
//!
//! ```yaml
//! name: mu_ramp_50bar
//! duration: 7.0                     # [s]
//! demand: {constant: {value: 1570.8}}          # F_S,set [N]
//! friction: {ramp: {start_time: 1.0, duration: 5.0, from: 0.38, to: 0.28}}
//! suspension_travel: {constant: {value: 0.0}}  # dy [m]
//! arm_length_change: {constant: {value: 0.0}}  # dx [m]
//! ```

use crate::disturbance::Profile;
use crate::params::{check, ParamError, Rule};
use brake_params::Validate;
use serde::{Deserialize, Serialize};

/// Largest supporting-force demand a scenario may ask for [N] (far above any real brake).
pub const MAX_DEMAND: f64 = 1e6;

/// Most time-series samples a run may record (`duration / record_period`): 4 million
/// samples of the 13 recorded f64 columns are about 420 MB, and 4000 s at the default
/// 1 ms. The check comes before anything is allocated, so a long run with a tiny period
/// fails as a validation error instead of aborting on allocation failure.
pub const MAX_RECORD_SAMPLES: f64 = 4e6;

/// Rig motor on the disc (inertia mode).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Drive {
    /// No drive torque: the disc coasts (or the speed is imposed).
    #[default]
    None,
    /// Drive torque profile [N m].
    Torque { torque: Profile },
    /// Proportional speed control to `target_speed` [rad/s] with `gain` [N m s/rad],
    /// torque limited to `max_torque` [N m] (only drives, never brakes).
    SpeedControl {
        target_speed: Profile,
        gain: f64,
        max_torque: f64,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Simulated duration [s].
    pub duration: f64,
    /// Supporting-force demand F_S,set [N].
    pub demand: Profile,
    /// Friction coefficient mu [1].
    pub friction: Profile,
    /// Suspension travel dy [m].
    #[serde(default)]
    pub suspension_travel: Profile,
    /// Support-arm length change dx [m].
    #[serde(default)]
    pub arm_length_change: Profile,
    /// Rig drive (inertia mode only).
    #[serde(default)]
    pub drive: Drive,
    /// Period at which the run's time series are recorded [s].
    #[serde(default = "default_record_period")]
    pub record_period: f64,
}

fn default_record_period() -> f64 {
    1e-3
}

impl Scenario {
    /// Whether any of its profiles depends on the plant's state (speed, disc
    /// temperature), which a generator then reads from `brake_state`.
    pub fn uses_plant_state(&self) -> bool {
        [
            &self.demand,
            &self.friction,
            &self.suspension_travel,
            &self.arm_length_change,
        ]
        .iter()
        .any(|p| p.uses_context())
    }

    /// The scenario of unit `index` of a container: friction, suspension travel and arm
    /// length change with their random walks reseeded per unit (`Profile::reseeded`), the
    /// demand and everything else the same. Unit 0 plays the scenario as written.
    pub fn for_unit(&self, index: u64) -> Scenario {
        Scenario {
            friction: self.friction.reseeded(index),
            suspension_travel: self.suspension_travel.reseeded(index),
            arm_length_change: self.arm_length_change.reseeded(index),
            ..self.clone()
        }
    }
}

impl Validate for Scenario {
    fn validate(&self) -> Result<(), ParamError> {
        if self.name.trim().is_empty() {
            return Err(ParamError::Inconsistent {
                field: "name".into(),
                message: "must not be empty".into(),
            });
        }
        check("duration", self.duration, Rule::Within(1e-6, 1e6))?;
        check(
            "record_period",
            self.record_period,
            Rule::Within(1e-7, 10.0),
        )?;
        let samples = self.duration / self.record_period;
        if samples > MAX_RECORD_SAMPLES {
            return Err(ParamError::Inconsistent {
                field: "record_period".into(),
                message: format!(
                    "duration {} s / record_period {} s = {samples:.3e} recorded samples, \
                     more than the limit of {MAX_RECORD_SAMPLES:.0}; raise record_period",
                    self.duration, self.record_period
                ),
            });
        }
        self.demand.validate_within("demand", 0.0, MAX_DEMAND)?;
        self.friction.validate_within("friction", 0.0, 1.0)?;
        self.suspension_travel
            .validate_within("suspension_travel", -0.1, 0.1)?;
        self.arm_length_change
            .validate_within("arm_length_change", -0.05, 0.05)?;
        match &self.drive {
            Drive::None => Ok(()),
            Drive::Torque { torque } => torque.validate("drive.torque.torque"),
            Drive::SpeedControl {
                target_speed,
                gain,
                max_torque,
            } => {
                target_speed.validate("drive.speed_control.target_speed")?;
                check("drive.speed_control.gain", *gain, Rule::Positive)?;
                check(
                    "drive.speed_control.max_torque",
                    *max_torque,
                    Rule::Positive,
                )
            }
        }
    }
}

impl Scenario {
    /// Parses and validates a scenario from YAML text.
    pub fn from_yaml(text: &str, source_name: &str) -> Result<Self, brake_params::ConfigError> {
        brake_params::load_yaml(text, source_name)
    }

    /// A constant-mu, constant-geometry scenario with the given demand profile.
    pub fn with_demand(name: &str, duration: f64, demand: Profile, mu: f64) -> Self {
        Self {
            name: name.into(),
            description: String::new(),
            duration,
            demand,
            friction: Profile::Constant { value: mu },
            suspension_travel: Profile::default(),
            arm_length_change: Profile::default(),
            drive: Drive::None,
            record_period: default_record_period(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_unit_walks_its_own_seeded_path_and_unit_zero_the_written_one() {
        let s = Scenario::from_yaml(
            "
name: walks
duration: 1.0
demand: {constant: {value: 1000.0}}
friction:
  sum:
    - {random_walk: {initial: 0.38, sigma: 0.05, sample_period: 0.01, min: 0.3, max: 0.45, seed: 7}}
    - {ramp: {start_time: 0.0, duration: 1.0, from: 0.0, to: 0.02}}
suspension_travel: {random_walk: {initial: 0.0, sigma: 0.002, sample_period: 0.01, min: -0.005, max: 0.005, seed: 8}}
",
            "inline",
        )
        .unwrap();
        let ctx = crate::disturbance::SampleContext {
            speed: 0.0,
            temperature: 293.15,
        };
        let trace = |sc: &Scenario| -> Vec<(f64, f64)> {
            let (mut mu, mut dy) = (sc.friction.sampler(), sc.suspension_travel.sampler());
            (0..100)
                .map(|k| {
                    let t = k as f64 * 0.01;
                    (mu.sample(t, &ctx), dy.sample(t, &ctx))
                })
                .collect()
        };
        assert_eq!(s.for_unit(0), s, "unit 0 is the scenario as written");
        let (a, b, a_again) = (
            trace(&s.for_unit(1)),
            trace(&s.for_unit(2)),
            trace(&s.for_unit(1)),
        );
        assert_eq!(a, a_again, "deterministic per unit");
        assert_ne!(a, b, "units walk different paths");
        assert_ne!(a, trace(&s));
        // Still within the walk's bounds plus the ramp, and the demand untouched.
        assert!(a
            .iter()
            .all(|(m, d)| (0.3..=0.47).contains(m) && d.abs() <= 0.005));
        assert_eq!(s.for_unit(5).demand, s.demand);
    }

    const BASE: &str =
        "name: t\ndemand: {constant: {value: 1000.0}}\nfriction: {constant: {value: 0.38}}\n";

    #[test]
    fn a_long_run_at_a_tiny_record_period_is_refused_by_its_sample_count() {
        // Both values are inside their own ranges; together they ask for 1e10 samples.
        let text = format!("{BASE}duration: 1000.0\nrecord_period: 1.0e-7\n");
        let e = Scenario::from_yaml(&text, "long.yaml")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("long.yaml: parameter `record_period`"), "{e}");
        assert!(e.contains("1.000e10 recorded samples"), "{e}");
        assert!(e.contains("limit of 4000000"), "{e}");
        // At the limit itself the scenario is accepted.
        let text = format!("{BASE}duration: 4000.0\nrecord_period: 1.0e-3\n");
        Scenario::from_yaml(&text, "ok.yaml").unwrap();
    }

    #[test]
    fn a_piecewise_profile_over_the_point_limit_is_refused() {
        let n = crate::disturbance::MAX_PROFILE_POINTS + 1;
        let points: Vec<String> = (0..n).map(|i| format!("[{i}, 0.3]")).collect();
        let text = format!(
            "name: t\nduration: 1.0\ndemand: {{constant: {{value: 1.0}}}}\nfriction: {{piecewise: {{points: [{}]}}}}\n",
            points.join(", ")
        );
        let e = Scenario::from_yaml(&text, "pw.yaml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("friction.piecewise.points") && e.contains("100001 points"),
            "{e}"
        );
    }
}
