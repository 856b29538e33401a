//! The plant as the rig's valve driver when the controller is lost (real-time mode): with
//! no valid `valve_command` for `node.command_watchdog` the spool is driven by the
//! conventional pressure-controlled brake (the open-loop law of `brake_controller`, fed
//! back with the brake pressure in-process), at the last demand or at
//! `node.emergency_demand`; the first command of a (re)started controller hands the valve
//! back. Pure: time comes in as parameters. Reasoning: docs/fail_safe.md.

use brake_controller::valve::{
    ControlMode, ControllerParams, Feedback, OpenLoopCalibration, ValveController,
};
use brake_node::diagnostics::{Diagnostic, Level};
use brake_plant_sim::params::ParamError;
use brake_plant_sim::plant::PlantOutputs;
use brake_plant_sim::PlantParams;

/// Demands below this are a release [N]: the controller's rule (`RELEASE_BELOW_DEMAND` of
/// brake_controller_node), so both act alike on the same `force_demand`.
pub const RELEASE_BELOW_DEMAND: f64 = 1.0;

/// Largest RK4 step of the spool in the fallback [s]: a tenth of what the stiffest spool
/// mode (the end stop, |lambda| about 7 400 1/s at the default parameters) allows.
const MAX_SPOOL_STEP: f64 = 50e-6;

/// The watchdog's settings, from `node.*` (validated by the plant's config).
#[derive(Debug, Clone, PartialEq)]
pub struct WatchdogSettings {
    /// No valid command for this long enters the fallback [ns].
    pub limit_ns: i64,
    /// Demand when none was received or the last one is older than `deadman_ns` [N].
    pub emergency_demand: f64,
    /// Age of a demand after which `emergency_demand` replaces it [ns]; `None`: never.
    pub deadman_ns: Option<i64>,
    /// One exchange period [s] and the plant's RK4 substeps per period.
    pub period: f64,
    pub substeps: u32,
}

/// Which demand the fallback brakes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DemandSource {
    /// The last valid `force_demand`.
    LastDemand,
    /// `node.emergency_demand`: no demand ever came, or it is older than the deadman time.
    Emergency,
}

impl DemandSource {
    fn name(self) -> &'static str {
        match self {
            DemandSource::LastDemand => "last force_demand",
            DemandSource::Emergency => "node.emergency_demand",
        }
    }
}

#[derive(Debug, Clone)]
struct Active {
    valve: ValveController,
    since_ns: i64,
    source: DemandSource,
    last_report_ns: i64,
}

/// The watchdog on `valve_command` and the conventional brake it falls back to.
#[derive(Debug, Clone)]
pub struct CommandWatchdog {
    settings: WatchdogSettings,
    /// The conventional brake: the rig's valve with pressure feedback, calibrated for the
    /// plant's parameters at its initial (nominal) friction coefficient.
    params: ControllerParams,
    started_ns: Option<i64>,
    active: Option<Active>,
    /// Times the fallback was entered.
    pub entries: u64,
}

/// How often the ERROR status is repeated while the fallback lasts [ns], so a late
/// `/diagnostics` reader sees it too.
const REPORT_EVERY_NS: i64 = 1_000_000_000;

impl CommandWatchdog {
    pub fn new(
        settings: WatchdogSettings,
        plant: &PlantParams,
        nominal_mu: f64,
    ) -> Result<Self, ParamError> {
        let params = fallback_params(plant, nominal_mu);
        // Checks the calibration once, so `step` cannot meet an invalid law.
        ValveController::new(params.clone())?;
        Ok(Self {
            settings,
            params,
            started_ns: None,
            active: None,
            entries: 0,
        })
    }

    /// Whether the fallback drives the valve now.
    pub fn active(&self) -> bool {
        self.active.is_some()
    }

    /// Brake pressure the conventional brake sets for `demand` [N] -> [Pa].
    pub fn pressure_for(&self, demand: f64) -> f64 {
        self.params.open_loop.pressure_for(demand)
    }

    /// One period at `t_ns`, after the plant published `last` (its outputs at `t_ns`).
    /// `command_at` is when the last valid command was accepted (plant time [ns]),
    /// `demand` the last valid demand [N] and when it was received. Returns the spool
    /// position the plant is to integrate with while the fallback is active, and the
    /// statuses to publish.
    pub fn supervise(
        &mut self,
        t_ns: i64,
        periods: i64,
        last: &PlantOutputs,
        command_at: Option<i64>,
        demand: Option<(i64, f64)>,
        spool_now: f64,
    ) -> (Option<f64>, Vec<Diagnostic>) {
        let mut out = Vec::new();
        let start = *self.started_ns.get_or_insert(t_ns);
        let heard = command_at.unwrap_or(start);
        let silent_ns = t_ns.saturating_sub(heard);
        if let Some(a) = &self.active {
            if command_at.is_some_and(|c| c > a.since_ns) {
                out.push(self.resumed(t_ns));
                self.active = None;
                return (None, out);
            }
        } else if silent_ns > self.settings.limit_ns {
            let Ok(mut valve) = ValveController::new(self.params.clone()) else {
                return (None, out);
            };
            // The spool goes on from where the controller left it.
            valve.set_state(brake_controller::valve::SpoolState {
                position: spool_now,
                velocity: 0.0,
            });
            let (d, source) = self.demand(t_ns, demand);
            self.entries += 1;
            self.active = Some(Active {
                valve,
                since_ns: t_ns,
                source,
                last_report_ns: t_ns,
            });
            out.push(self.lost(t_ns, silent_ns, command_at.is_none(), d, source));
        }
        let (d, source) = self.demand(t_ns, demand);
        let Some(a) = self.active.as_mut() else {
            return (None, out);
        };
        let changed = a.source != source;
        let due = t_ns.saturating_sub(a.last_report_ns) >= REPORT_EVERY_NS;
        a.source = source;
        let dt = self.settings.period * periods.max(1) as f64;
        let substeps =
            (self.settings.substeps.max(1)).max((dt / MAX_SPOOL_STEP).ceil().min(1e6) as u32);
        let fb = Feedback {
            supporting_force: last.supporting_force,
            pressure: last.pressure,
        };
        let y = a.valve.step(d, &fb, dt, substeps).position;
        let bound = brake_plant_sim::params::MAX_VALVE_COMMAND;
        let y = if y.is_finite() {
            y.clamp(-bound, bound)
        } else {
            0.0
        };
        if changed || due {
            let silent_ns = t_ns.saturating_sub(command_at.unwrap_or(start));
            let never = command_at.is_none();
            if let Some(a) = self.active.as_mut() {
                a.last_report_ns = t_ns;
            }
            out.push(self.lost(t_ns, silent_ns, never, d, source));
        }
        (Some(y), out)
    }

    /// The demand the fallback brakes to at `t_ns`, and where it comes from.
    fn demand(&self, t_ns: i64, demand: Option<(i64, f64)>) -> (f64, DemandSource) {
        match demand {
            Some((at, d))
                if self
                    .settings
                    .deadman_ns
                    .is_none_or(|dead| t_ns.saturating_sub(at) <= dead) =>
            {
                (d, DemandSource::LastDemand)
            }
            _ => (self.settings.emergency_demand, DemandSource::Emergency),
        }
    }

    fn lost(
        &self,
        t_ns: i64,
        silent_ns: i64,
        never: bool,
        demand: f64,
        source: DemandSource,
    ) -> Diagnostic {
        let silent_s = silent_ns as f64 * 1e-9;
        let p = self.pressure_for(demand);
        let what = if never {
            format!("no valve_command received in {silent_s:.3} s")
        } else {
            format!("no valve_command for {silent_s:.3} s")
        };
        tracing::error!(
            silent_s,
            demand_n = demand,
            pressure_bar = p / 1e5,
            source = source.name(),
            "controller lost: conventional pressure-controlled brake"
        );
        let mut d = Diagnostic::new(
            Level::Error,
            format!(
                "controller lost: {what} (node.command_watchdog {} s); valve driven as a \
                 conventional pressure-controlled brake at {demand:.1} N ({:.2} bar, {})",
                self.settings.limit_ns as f64 * 1e-9,
                p / 1e5,
                source.name()
            ),
        );
        d.values = vec![
            ("mode".into(), "pressure_fallback".into()),
            ("missing_topic".into(), "valve_command".into()),
            ("silent_s".into(), format!("{silent_s:.4}")),
            ("demand_n".into(), format!("{demand}")),
            ("pressure_set_pa".into(), format!("{p}")),
            ("demand_source".into(), source.name().into()),
            ("time_s".into(), format!("{}", t_ns as f64 * 1e-9)),
        ];
        d
    }

    fn resumed(&self, t_ns: i64) -> Diagnostic {
        let since = self.active.as_ref().map_or(t_ns, |a| a.since_ns);
        let held_s = t_ns.saturating_sub(since) as f64 * 1e-9;
        tracing::info!(held_s, "valve_command back: hydromechanical loop resumed");
        let mut d = Diagnostic::new(
            Level::Ok,
            format!(
                "valve_command back after {held_s:.3} s in the pressure fallback: the \
                 controller drives the valve again"
            ),
        );
        d.values = vec![
            ("mode".into(), "controller".into()),
            ("fallback_s".into(), format!("{held_s:.4}")),
            ("time_s".into(), format!("{}", t_ns as f64 * 1e-9)),
        ];
        d
    }
}

/// The conventional brake's law: open loop (pressure feedback) on the default spool,
/// calibrated for `plant` at friction coefficient `nominal_mu`.
pub fn fallback_params(plant: &PlantParams, nominal_mu: f64) -> ControllerParams {
    ControllerParams {
        mode: ControlMode::OpenLoop,
        open_loop: OpenLoopCalibration::from_plant(plant, nominal_mu),
        ..Default::default()
    }
}

/// The demand acted on for an accepted `ForceDemand.force` [N].
pub fn effective_demand(force: f64) -> f64 {
    if force < RELEASE_BELOW_DEMAND {
        0.0
    } else {
        force
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use brake_plant_sim::plant::{Plant, PlantInputs};

    fn settings() -> WatchdogSettings {
        WatchdogSettings {
            limit_ns: 20_000_000,
            emergency_demand: 0.0,
            deadman_ns: None,
            period: 0.5e-3,
            substeps: 10,
        }
    }

    /// The fallback alone, closed around the plant in-process at nominal mu: pressure
    /// near what the open-loop law sets for the demand, F_S near the demand.
    #[test]
    fn the_fallback_brakes_to_the_open_loop_pressure_of_the_last_demand() {
        let p = PlantParams {
            integration: brake_plant_sim::params::IntegrationParams {
                step: 0.5e-3,
                substeps: 10,
            },
            ..Default::default()
        };
        let plant = Plant::new(p.clone()).unwrap();
        let pose = plant.pose(0.0, 0.0).unwrap();
        let mut wd = CommandWatchdog::new(settings(), &p, 0.38).unwrap();
        let mut x = plant.initial_state();
        let demand = 1570.8;
        let mut u = PlantInputs {
            spool_position: 0.0,
            friction_coefficient: 0.38,
            suspension_travel: 0.0,
            arm_length_change: 0.0,
            drive_torque: 0.0,
        };
        let mut entered = None;
        let mut out = plant.outputs(&x, &u, &pose);
        for k in 0..4000i64 {
            let t = k * 500_000;
            out = plant.outputs(&x, &u, &pose);
            let (y, d) = wd.supervise(t, 1, &out, None, Some((0, demand)), u.spool_position);
            if !d.is_empty() && entered.is_none() {
                entered = Some(t);
                assert_eq!(d[0].level, Level::Error);
                assert!(d[0].message.contains("valve_command"), "{}", d[0].message);
            }
            if let Some(y) = y {
                u.spool_position = y;
            }
            x = plant.step(&x, &u, &pose);
        }
        // Entered after the watchdog time (20 ms = 40 periods), not before.
        assert_eq!(entered, Some(20_500_000));
        let p_set = wd.pressure_for(demand);
        // 0.5 % of p: the spool's spring and leakage flow need a few um of opening
        // (c_f y / A_valve, about 0.15 bar at 50 bar).
        assert!(
            (out.pressure - p_set).abs() < 0.005 * p_set,
            "p {} vs {p_set}",
            out.pressure
        );
        // At nominal mu and alpha the calibrated pressure gives the demand: within 1 %.
        assert!(
            (out.supporting_force - demand).abs() < 0.01 * demand,
            "F_S {}",
            out.supporting_force
        );
        // A command accepted after entering hands the valve back.
        let (y, d) = wd.supervise(2_000_000_000, 1, &out, Some(1_999_000_000), None, 0.0);
        assert!(y.is_none() && !wd.active());
        assert_eq!(d[0].level, Level::Ok, "{d:?}");
        assert_eq!(wd.entries, 1);
    }

    #[test]
    fn the_emergency_demand_applies_without_a_demand_or_past_the_deadman() {
        let mut s = settings();
        s.emergency_demand = 800.0;
        s.deadman_ns = Some(100_000_000);
        let wd = CommandWatchdog::new(s, &PlantParams::default(), 0.38).unwrap();
        assert_eq!(wd.demand(0, None), (800.0, DemandSource::Emergency));
        let recent = Some((50_000_000, 1500.0));
        assert_eq!(
            wd.demand(150_000_000, recent),
            (1500.0, DemandSource::LastDemand)
        );
        assert_eq!(
            wd.demand(150_000_001, recent),
            (800.0, DemandSource::Emergency)
        );
    }
}
