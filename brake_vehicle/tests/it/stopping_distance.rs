//! The paper's point at vehicle level: with F_S fed back the brake torque, and so the
//! stopping distance, does not depend on the pads' mu; a pressure-controlled brake's
//! distance goes as 1/mu.

use crate::common::{closed_loop, distance, open_loop, stop, DEMAND};
use brake_plant_sim::PlantParams;
use brake_vehicle::{StopScenario, VehicleParams};

fn at(mu: f64) -> StopScenario {
    StopScenario {
        pad_friction: mu,
        ..StopScenario::default()
    }
}

#[test]
fn the_closed_loop_stops_in_the_same_distance_over_mu_0_28_to_0_45() {
    let nominal = distance(&stop(closed_loop(), &at(0.38)));
    for mu in [0.28, 0.32, 0.42, 0.45] {
        let d = distance(&stop(closed_loop(), &at(mu)));
        let dev = d / nominal - 1.0;
        assert!(
            dev.abs() < 0.02,
            "mu {mu}: {d:.2} m against {nominal:.2} m at 0.38 ({:+.2} %)",
            100.0 * dev
        );
    }
}

#[test]
fn the_open_loop_distance_goes_as_one_over_mu() {
    let nominal = distance(&stop(open_loop(), &at(0.38)));
    let mut ds = Vec::new();
    for mu in [0.28, 0.45] {
        let d = distance(&stop(open_loop(), &at(mu)));
        // Distance x mu is constant for a torque proportional to mu; the running
        // resistance (a few per cent of the brake force) and the build-up time bend it a
        // little, hence 10 %.
        let ratio = d * mu / (nominal * 0.38);
        assert!(
            (0.9..1.1).contains(&ratio),
            "mu {mu}: {d:.1} m, distance x mu off by {ratio:.3}"
        );
        ds.push(d);
    }
    assert!(
        ds[0] / ds[1] > 1.4,
        "open loop spread only {:.3}",
        ds[0] / ds[1]
    );
}

#[test]
fn the_nominal_stop_matches_the_demanded_deceleration() {
    // Rail force of the demand: F_S,set r_f / (alpha r_w); deceleration with the running
    // resistance at its mean over the stop. The build-up before the torque stands (dead
    // time and pressure rise, under 0.3 s at 20 m/s) and the valve's steady error
    // (c_f y, under 1 %) stay within 3 %.
    let plant = PlantParams::default();
    let veh = VehicleParams::default();
    let r = stop(closed_loop(), &at(0.38));
    let alpha = 0.1316;
    let r_f = 0.247;
    let rail_force = DEMAND * r_f / (alpha * plant.disc.wheel_radius);
    let v0: f64 = StopScenario::default().initial_speed;
    let rr = &veh.running_resistance;
    let mean_resistance = rr.rolling + rr.linear * v0 / 2.0 + rr.aerodynamic * v0 * v0 / 3.0;
    let m_eq = veh.mass + veh.wheel_inertia / plant.disc.wheel_radius.powi(2);
    let expected = 0.5 * m_eq * v0 * v0 / (rail_force + mean_resistance);
    let d = distance(&r);
    assert!(
        (d / expected - 1.0).abs() < 0.03,
        "{d:.2} m against {expected:.2} m from the demanded rail force"
    );
}
