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
    /// Before the first step, wait until `brake_state` has this many readers (a recorder,
    /// bogie software), in a container for every unit; 0: do not wait. The vehicle-network
    /// topic of a unit: `brake_launch --train` records it and makes the units wait for
    /// the recorder, so every unit's bag starts at its first state.
    pub wait_for_state_readers: u32,
    /// Scheduling of a container's loop threads (`container.cars` > 0): `SCHED_FIFO` at
    /// `fifo_priority` (and the DDS threads one below), a spin before each deadline. Beside
    /// a recorder and generators on two cores the normal scheduler lets a loop thread wait
    /// behind them for whole periods.
    pub realtime: brake_node::rt::RealTimeSettings,
}

impl Default for UnitSettings {
    fn default() -> Self {
        Self {
            publish_rate: DEFAULT_PUBLISH_RATE,
            wait_for_demand: false,
            wait_for_state_readers: 0,
            realtime: Default::default(),
        }
    }
}

pub use brake_node::layout::ContainerLayout as ContainerSettings;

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
        self.unit
            .realtime
            .validate("unit.realtime")
            .map_err(|message| ParamError::Inconsistent {
                field: "unit.realtime".into(),
                message,
            })?;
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

    #[test]
    fn the_shipped_train_unit_file_keeps_the_model_and_sets_the_train_settings() {
        let text = include_str!("../../../launch_scripts/params/brake_unit.yaml");
        let c: UnitNodeConfig =
            brake_params::load_ros_parameters(text, "brake_unit", "brake_unit.yaml").unwrap();
        assert_eq!(c.node.mode, brake_node::timing::TimingMode::RealTime);
        assert_eq!(c.node.input_hold, crate::plant::InputHold::FirstOrder);
        assert_eq!(c.unit.realtime.fifo_priority, 20);
        c.validate().unwrap();
        // The loop integrates at the default RK4 step (1 ms in 20 substeps = 50 us).
        let d = UnitNodeConfig::default();
        let rk4 = |c: &UnitNodeConfig| c.integration.step / f64::from(c.integration.substeps);
        assert!((rk4(&c) - rk4(&d)).abs() < 1e-15, "{}", rk4(&c));
        // The model and the law are the built-in defaults the split nodes' files list.
        let mut model = c.plant_config().plant_params();
        model.integration = d.integration.clone();
        assert_eq!(model, d.plant_config().plant_params());
        assert_eq!(c.law_params(), d.law_params());
        assert_eq!(c.unit.publish_rate, d.unit.publish_rate);
    }
}
