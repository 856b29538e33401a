//! Stops to standstill: the brake unit on its wheel of the vehicle (`brake_vehicle`,
//! docs/model.md, "Vehicle"), from the speeds a railway brake is rated at, over the pads'
//! mu and the rail condition, with the hydromechanical loop and with the conventional
//! pressure-controlled brake at the same set pressure. The point of the paper in one
//! number: the closed loop stops in the same distance whatever mu the pads have.

use crate::experiments::Setup;
use brake_controller::valve::ControlMode;
use brake_controller::ControllerParams;
use brake_vehicle::params::RailCondition;
use brake_vehicle::{run_stop, StopError, StopResult, StopScenario};
use serde::Serialize;

/// Speeds the stops start from [km/h]: a high-speed coach's rated speed and half of it.
pub const STOP_SPEEDS_KMH: [f64; 2] = [160.0, 80.0];
/// Rail conditions the stops run on. At the 50 bar demand the brake asks the rail for an
/// adhesion of 0.10 to 0.14, inside what dry and wet rail give at every speed; with leaves
/// it is not, the wheel slides and the wheel-slide protection, not the brake, sets the
/// distance of both brakes alike.
pub const STOP_RAILS: [RailCondition; 3] = [
    RailCondition::Dry,
    RailCondition::Wet,
    RailCondition::Leaves,
];
/// Pads' cold friction coefficients [1]: the range of sintered and organic railway pads
/// the margins are also given for (`experiments::MU_RANGE`), and the nominal 0.38.
pub const STOP_MUS: [f64; 5] = [0.28, 0.32, 0.38, 0.42, 0.45];

/// Simulated time after standstill with the demand still applied [s]: enough to see the
/// hold, short enough to keep the reproduction fast.
const HOLD_DURATION: f64 = 0.5;
/// A stop that takes longer is a failure of the experiment [s] (the slowest, open loop
/// at mu 0.28 from 160 km/h, takes about 60 s).
const MAX_DURATION: f64 = 300.0;

/// One stop, as run.
#[derive(Debug, Clone)]
pub struct StopRun {
    pub speed_kmh: f64,
    pub rail: RailCondition,
    pub mu: f64,
    pub mode: ControlMode,
    pub result: StopResult,
}

/// A stop that did not come to rest within [`MAX_DURATION`].
#[derive(Debug, thiserror::Error)]
pub enum StoppingError {
    #[error(transparent)]
    Stop(#[from] StopError),
    #[error(
        "the stop from {speed_kmh} km/h on {rail:?} rail at mu {mu} ({mode:?}) had not come \
         to rest after {max_duration} s"
    )]
    DidNotStop {
        speed_kmh: f64,
        rail: RailCondition,
        mu: f64,
        mode: ControlMode,
        max_duration: f64,
    },
}

/// Stops the vehicle from `speed_kmh` with the demand of the paper's steps (50 bar at the
/// nominal mu) applied at t = 0.
pub fn stop(
    setup: &Setup,
    speed_kmh: f64,
    rail: RailCondition,
    mu: f64,
    mode: ControlMode,
) -> Result<StopRun, StoppingError> {
    let scenario = StopScenario {
        initial_speed: speed_kmh / 3.6,
        demand: setup.demand_for_bar(50.0),
        pad_friction: mu,
        rail,
        max_duration: MAX_DURATION,
        hold_duration: HOLD_DURATION,
        ..StopScenario::default()
    };
    let controller = ControllerParams {
        mode,
        ..setup.controller.clone()
    };
    let result = run_stop(setup.plant.clone(), controller, &setup.vehicle, &scenario)?;
    if result.stopping_distance.is_none() {
        return Err(StoppingError::DidNotStop {
            speed_kmh,
            rail,
            mu,
            mode,
            max_duration: MAX_DURATION,
        });
    }
    Ok(StopRun {
        speed_kmh,
        rail,
        mu,
        mode,
        result,
    })
}

/// One row of `results.json`'s `stopping`: closed and open loop at one speed, rail and mu.
#[derive(Debug, Clone, Serialize)]
pub struct StoppingRow {
    pub speed_kmh: f64,
    pub rail: RailCondition,
    pub mu: f64,
    pub closed_loop_distance_m: f64,
    pub open_loop_distance_m: f64,
    pub closed_loop_time_s: f64,
    pub open_loop_time_s: f64,
}

/// Pairs the closed-loop and open-loop runs of every (speed, rail, mu), in the order of
/// [`STOP_SPEEDS_KMH`], [`STOP_RAILS`], [`STOP_MUS`]. A combination missing either run is
/// left out.
pub fn rows(runs: &[StopRun]) -> Vec<StoppingRow> {
    let find = |v: f64, rail: RailCondition, mu: f64, mode: ControlMode| {
        runs.iter()
            .find(|r| r.speed_kmh == v && r.rail == rail && r.mu == mu && r.mode == mode)
            .map(|r| &r.result)
    };
    let mut out = Vec::new();
    for &v in &STOP_SPEEDS_KMH {
        for &rail in &STOP_RAILS {
            for &mu in &STOP_MUS {
                let (Some(c), Some(o)) = (
                    find(v, rail, mu, ControlMode::Hydromechanical),
                    find(v, rail, mu, ControlMode::OpenLoop),
                ) else {
                    continue;
                };
                out.push(StoppingRow {
                    speed_kmh: v,
                    rail,
                    mu,
                    closed_loop_distance_m: c.stopping_distance.unwrap_or(f64::NAN),
                    open_loop_distance_m: o.stopping_distance.unwrap_or(f64::NAN),
                    closed_loop_time_s: c.stopping_time.unwrap_or(f64::NAN),
                    open_loop_time_s: o.stopping_time.unwrap_or(f64::NAN),
                });
            }
        }
    }
    out
}

/// Largest relative deviation [%] of the distances over mu from their value at
/// `nominal_mu`, per (speed, rail): how much mu moves the stop. NaN when no row has
/// `nominal_mu` (a setup whose nominal mu is not one of [`STOP_MUS`]).
pub fn spread_pct(
    rows: &[StoppingRow],
    speed_kmh: f64,
    rail: RailCondition,
    closed: bool,
    nominal_mu: f64,
) -> f64 {
    let d = |r: &StoppingRow| {
        if closed {
            r.closed_loop_distance_m
        } else {
            r.open_loop_distance_m
        }
    };
    let sel: Vec<&StoppingRow> = rows
        .iter()
        .filter(|r| r.speed_kmh == speed_kmh && r.rail == rail)
        .collect();
    let Some(nominal) = sel.iter().find(|r| r.mu == nominal_mu).map(|r| d(r)) else {
        return f64::NAN;
    };
    sel.iter()
        .map(|r| (d(r) / nominal - 1.0).abs() * 100.0)
        .fold(0.0, f64::max)
}
