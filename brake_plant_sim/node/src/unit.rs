//! The composed brake unit (`brake_unit`): plant and hydromechanical valve in one node, the
//! loop closed in-process at the model's step, as in the physical caliper, where the
//! supporting-force feedback is mechanical and local. Only demands, disturbances and
//! states cross the network: it subscribes `force_demand`, `friction`, `suspension` and
//! publishes `supporting_force`, `pressure`, `brake_state` (every `unit.publish_rate`)
//! and, in lockstep, `/clock`.
//!
//! Its parameters are the plant's and the controller's law's under the names the split
//! nodes give them (`caliper.pad_stiffness`, `spool.moving_mass`, ...), plus `unit.*`.

use crate::plant::PlantNodeConfig;
use brake_controller::valve::{ControlMode, ControllerParams, OpenLoopCalibration, SpoolParams};
use brake_plant_sim::params::{check, ParamError, Rule};
use serde::{Deserialize, Serialize};

/// What only the composed unit has (`unit.*` parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UnitSettings {
    /// Rate at which `supporting_force`, `pressure` and `brake_state` go out [Hz]; 0 (and
    /// any rate at or above the exchange rate): every exchange period. The loop itself
    /// always runs at `integration.step`.
    pub publish_rate: f64,
    /// Lockstep: before each step, wait for a `force_demand` stamped with it (what the
    /// disturbance generator sends with `publish_demand`). Off: the latest demand holds.
    pub wait_for_demand: bool,
}

impl Default for UnitSettings {
    fn default() -> Self {
        Self {
            publish_rate: DEFAULT_PUBLISH_RATE,
            wait_for_demand: false,
        }
    }
}

/// How many units one `brake_unit` process hosts (`container.*` parameters): a container
/// of `cars` x `bogies_per_car` x `discs_per_bogie` units on one DDS participant, each a
/// node of its own in `<ns>/car<c>/bogie<b>/disc<d>` (`<ns>`: the `__ns` given, else
/// none), stepped by `threads` loop threads on one real-time deadline. `cars` 0: one unit
/// in the node's own namespace (default `/brake`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ContainerSettings {
    pub cars: u32,
    /// Number of the first car (a second container of the same train goes on from the
    /// last car of the first).
    pub first_car: u32,
    pub bogies_per_car: u32,
    pub discs_per_bogie: u32,
    /// Loop threads; 0: one per core, at most one per unit.
    pub threads: u32,
}

impl Default for ContainerSettings {
    fn default() -> Self {
        // A railway car: two bogies, two axles each, two discs per axle.
        Self {
            cars: 0,
            first_car: 1,
            bogies_per_car: 2,
            discs_per_bogie: 4,
            threads: 0,
        }
    }
}

/// Most units one container hosts.
pub const MAX_CONTAINER_UNITS: u32 = 4096;

impl ContainerSettings {
    /// The units' namespaces under `base` (the node's namespace when given, else `/`):
    /// `None` for a single unit in the node's own namespace (`cars` 0).
    pub fn namespaces(&self, base: Option<&str>) -> Option<Vec<String>> {
        if self.cars == 0 {
            return None;
        }
        let base = base.unwrap_or("").trim_end_matches('/');
        let mut v = Vec::new();
        for c in self.first_car..self.first_car + self.cars {
            for b in 1..=self.bogies_per_car {
                for d in 1..=self.discs_per_bogie {
                    v.push(format!("{base}/car{c}/bogie{b}/disc{d}"));
                }
            }
        }
        Some(v)
    }

    /// Units hosted (1 for `cars` 0).
    pub fn units(&self) -> u32 {
        if self.cars == 0 {
            1
        } else {
            self.cars * self.bogies_per_car * self.discs_per_bogie
        }
    }

    /// Loop threads for `cores` cores: `threads`, or one per core, never more than units.
    pub fn loop_threads(&self, cores: usize) -> usize {
        let want = if self.threads == 0 {
            cores
        } else {
            self.threads as usize
        };
        want.clamp(1, self.units() as usize)
    }

    fn validate(&self, mode: brake_node::timing::TimingMode) -> Result<(), ParamError> {
        let bad = |field: &str, message: String| ParamError::Inconsistent {
            field: format!("container.{field}"),
            message,
        };
        if self.cars > 0 {
            if self.bogies_per_car == 0 || self.bogies_per_car > 8 {
                return Err(bad(
                    "bogies_per_car",
                    format!("{} is not within 1..=8", self.bogies_per_car),
                ));
            }
            if self.discs_per_bogie == 0 || self.discs_per_bogie > 16 {
                return Err(bad(
                    "discs_per_bogie",
                    format!("{} is not within 1..=16", self.discs_per_bogie),
                ));
            }
            let units = u64::from(self.cars)
                * u64::from(self.bogies_per_car)
                * u64::from(self.discs_per_bogie);
            if units > u64::from(MAX_CONTAINER_UNITS) {
                return Err(bad(
                    "cars",
                    format!(
                        "{units} units, more than the {MAX_CONTAINER_UNITS} one container hosts"
                    ),
                ));
            }
            if self.first_car.checked_add(self.cars).is_none() {
                return Err(bad("first_car", format!("{} overflows", self.first_car)));
            }
            if mode == brake_node::timing::TimingMode::Lockstep {
                return Err(bad(
                    "cars",
                    "a container steps its units in real time (node.mode: real_time); a lockstep unit runs one per process".into(),
                ));
            }
        }
        if self.threads > 256 {
            return Err(bad("threads", format!("{} is more than 256", self.threads)));
        }
        Ok(())
    }
}

/// Default `unit.publish_rate` [Hz]: what a vehicle network carries per caliper, a tenth
/// of the slowest loop dynamics' bandwidth is not lost (the loop settles in 20-40 ms).
pub const DEFAULT_PUBLISH_RATE: f64 = 100.0;

/// Everything the composed unit is configured with (its `ros__parameters`): the plant's
/// sections, the controller's law sections (`mode`, `spool`, `open_loop`) and `unit`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UnitNodeConfig {
    pub hydraulics: brake_plant_sim::params::HydraulicParams,
    pub metering_edges: brake_plant_sim::params::MeteringEdgeParams,
    pub caliper: brake_plant_sim::params::CaliperParams,
    pub linkage: brake_plant_sim::params::LinkageParams,
    pub disc: brake_plant_sim::params::DiscParams,
    pub integration: brake_plant_sim::params::IntegrationParams,
    /// Control law of the valve (the controller's `mode`): `hydromechanical` (F_S
    /// feedback) or `open_loop` (pressure feedback).
    pub mode: ControlMode,
    pub spool: SpoolParams,
    pub open_loop: OpenLoopCalibration,
    /// The plant's node settings; `command_watchdog` has no use here (the valve is
    /// in-process), `emergency_demand` with `demand_deadman` applies as in the fallback.
    pub node: crate::plant::PlantNodeSettings,
    pub unit: UnitSettings,
    pub container: ContainerSettings,
}

impl Default for UnitNodeConfig {
    fn default() -> Self {
        let p = PlantNodeConfig::default();
        let c = ControllerParams::default();
        Self {
            hydraulics: p.hydraulics,
            metering_edges: p.metering_edges,
            caliper: p.caliper,
            linkage: p.linkage,
            disc: p.disc,
            integration: p.integration,
            mode: c.mode,
            spool: c.spool,
            open_loop: c.open_loop,
            node: p.node,
            unit: UnitSettings::default(),
            container: ContainerSettings::default(),
        }
    }
}

impl UnitNodeConfig {
    /// The plant part, as the split plant would be configured.
    pub fn plant_config(&self) -> PlantNodeConfig {
        PlantNodeConfig {
            hydraulics: self.hydraulics.clone(),
            metering_edges: self.metering_edges.clone(),
            caliper: self.caliper.clone(),
            linkage: self.linkage.clone(),
            disc: self.disc.clone(),
            integration: self.integration.clone(),
            node: self.node.clone(),
        }
    }

    /// The valve's law, as the split controller would be configured.
    pub fn law_params(&self) -> ControllerParams {
        ControllerParams {
            mode: self.mode,
            spool: self.spool.clone(),
            open_loop: self.open_loop.clone(),
        }
    }

    /// Exchange periods between two published states (at least 1).
    pub fn publish_every(&self) -> u64 {
        let r = self.unit.publish_rate;
        if r <= 0.0 {
            return 1;
        }
        ((1.0 / (r * self.integration.step)).round() as u64).max(1)
    }

    pub fn validate(&self) -> Result<(), ParamError> {
        self.plant_config().validate()?;
        self.law_params().validate()?;
        check(
            "unit.publish_rate",
            self.unit.publish_rate,
            Rule::Within(0.0, 1e6),
        )?;
        self.container.validate(self.node.mode)
    }

    /// The in-process valve the plant core steps with.
    pub fn valve(&self) -> crate::plant::InProcessValve {
        crate::plant::InProcessValve {
            law: self.law_params(),
            wait_for_demand: self.unit.wait_for_demand,
            publish_every: self.publish_every(),
        }
    }
}

impl brake_params::Validate for UnitNodeConfig {
    fn validate(&self) -> Result<(), ParamError> {
        UnitNodeConfig::validate(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_publish_rate_gives_whole_periods_and_is_checked_by_name() {
        let mut c = UnitNodeConfig::default();
        c.integration.step = 0.5e-3;
        c.integration.substeps = 10;
        c.unit.publish_rate = 100.0;
        assert_eq!(c.publish_every(), 20);
        c.unit.publish_rate = 0.0;
        assert_eq!(c.publish_every(), 1);
        c.unit.publish_rate = 1e5;
        assert_eq!(
            c.publish_every(),
            1,
            "above the exchange rate: every period"
        );
        for bad in [-1.0, f64::NAN, 1e7] {
            c.unit.publish_rate = bad;
            let e = c.validate().expect_err("refused").to_string();
            assert!(e.contains("unit.publish_rate"), "{bad}: {e}");
        }
    }

    #[test]
    fn a_container_names_its_units_by_car_bogie_and_disc() {
        let c = ContainerSettings {
            cars: 2,
            first_car: 3,
            ..Default::default()
        };
        let ns = c.namespaces(None).unwrap();
        assert_eq!(ns.len(), 16);
        assert_eq!(c.units(), 16);
        assert_eq!(ns[0], "/car3/bogie1/disc1");
        assert_eq!(ns[15], "/car4/bogie2/disc4");
        assert_eq!(
            c.namespaces(Some("/train7/"))
                .unwrap()
                .first()
                .map(String::as_str),
            Some("/train7/car3/bogie1/disc1")
        );
        assert_eq!(ContainerSettings::default().namespaces(Some("/x")), None);
        assert_eq!(c.loop_threads(2), 2);
        let one = ContainerSettings::default();
        assert_eq!(one.loop_threads(8), 1, "never more threads than units");
    }

    #[test]
    fn a_container_layout_out_of_range_or_in_lockstep_is_refused_by_name() {
        let mut c = UnitNodeConfig::default();
        c.container.cars = 1;
        let e = c.validate().expect_err("lockstep container").to_string();
        assert!(
            e.contains("container.cars") && e.contains("real_time"),
            "{e}"
        );
        c.node.mode = brake_node::timing::TimingMode::RealTime;
        c.validate().unwrap();
        c.container.discs_per_bogie = 0;
        let e = c.validate().expect_err("no discs").to_string();
        assert!(e.contains("container.discs_per_bogie"), "{e}");
        c.container.discs_per_bogie = 16;
        c.container.cars = 1000;
        let e = c.validate().expect_err("too many").to_string();
        assert!(e.contains("container.cars") && e.contains("4096"), "{e}");
    }

    #[test]
    fn a_bad_law_parameter_is_refused_by_its_controller_name() {
        let mut c = UnitNodeConfig::default();
        c.validate().unwrap();
        c.spool.moving_mass = -1.0;
        let e = c.validate().expect_err("refused").to_string();
        assert!(e.contains("spool.moving_mass"), "{e}");
    }
}
