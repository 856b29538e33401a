//! The stopping-distance table of docs/model.md ("Vehicle"): closed loop against the
//! pressure-controlled brake over the pads' mu, then the rail conditions, the gradient and
//! the wheel-slide protection. `cargo run --release -p brake_vehicle --example stops`.

use brake_controller::valve::{ControlMode, ControllerParams};
use brake_plant_sim::PlantParams;
use brake_vehicle::params::RailCondition;
use brake_vehicle::{run_stop, StopResult, StopScenario, VehicleParams};

fn row(label: &str, r: &StopResult) {
    let e = &r.energy;
    println!(
        "| {label} | {} | {} | {:.1} | {:.3} | {:.2} | {:.2} | {} | {:.1} | {:.2} | {:+.4} |",
        r.stopping_distance
            .map_or("-".into(), |d| format!("{d:.1}")),
        r.stopping_time.map_or("-".into(), |t| format!("{t:.2}")),
        r.max_pressure / 1e5,
        r.max_slip,
        r.slide_time,
        r.locked_time,
        r.wheel_slide_protection_releases,
        r.trace.disc_temperature.last().copied().unwrap_or(0.0) - 273.15,
        e.rail_slip / e.kinetic_start * 100.0,
        e.residual() * 100.0,
    );
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let closed = ControllerParams::default();
    let open = ControllerParams {
        mode: ControlMode::OpenLoop,
        ..ControllerParams::default()
    };
    let veh = VehicleParams::default();
    let mut unprotected = veh.clone();
    unprotected.wheel_slide_protection.enabled = false;
    let run = |c: &ControllerParams, v: &VehicleParams, s: &StopScenario| {
        run_stop(PlantParams::default(), c.clone(), v, s)
    };
    println!("| case | distance [m] | time [s] | max p [bar] | max slip | sliding [s] | locked [s] | WSP releases | disc at end [degC] | rail slip [% of E_kin] | energy residual [%] |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for mu in [0.28, 0.32, 0.38, 0.42, 0.45] {
        let s = StopScenario {
            pad_friction: mu,
            ..StopScenario::default()
        };
        row(&format!("closed loop, mu {mu}"), &run(&closed, &veh, &s)?);
        row(&format!("open loop, mu {mu}"), &run(&open, &veh, &s)?);
    }
    for (name, rail) in [
        ("wet", RailCondition::Wet),
        ("leaves", RailCondition::Leaves),
    ] {
        let s = StopScenario {
            rail,
            ..StopScenario::default()
        };
        row(
            &format!("closed loop, {name}, protected"),
            &run(&closed, &veh, &s)?,
        );
        row(
            &format!("closed loop, {name}, unprotected"),
            &run(&closed, &unprotected, &s)?,
        );
    }
    for g in [-0.04, 0.04] {
        let s = StopScenario {
            gradient: g,
            ..StopScenario::default()
        };
        row(
            &format!("closed loop, gradient {g}"),
            &run(&closed, &veh, &s)?,
        );
    }
    Ok(())
}
