//! Standstill on the test rig: below `disc.stick_speed` the pads stick. A drive torque
//! below the break-away torque (static_friction_ratio n mu F_N r_f) is held with the disc
//! at rest, where the old regularised Coulomb law let it creep for ever; above it the disc
//! turns. With the disc held, F_S is the transmitted torque's, not the clamping force's.

use brake_plant_sim::linkage::LinkagePose;
use brake_plant_sim::params::DiscMode;
use brake_plant_sim::plant::{Plant, PlantInputs, PlantState};
use brake_plant_sim::PlantParams;

struct Run {
    omega_end: f64,
    turned: f64,
    supporting_force: f64,
    breakaway: f64,
    pose: LinkagePose,
}

/// Spool held open: the chamber fills to near supply pressure while the rig motor pulls
/// with `drive` [N m] from rest for `seconds`.
fn rig(drive: f64, seconds: f64) -> Run {
    let mut p = PlantParams::default();
    p.disc.mode = DiscMode::Inertia;
    p.disc.initial_angular_velocity = 0.0;
    let plant = Plant::new(p.clone()).unwrap();
    let pose = plant.pose(0.0, 0.0).unwrap();
    let mut s: PlantState = plant.initial_state();
    let mut u = PlantInputs {
        spool_position: 50e-6,
        drive_torque: 0.0,
        ..PlantInputs::default()
    };
    // Apply the brake first, then the motor.
    for _ in 0..20_000 {
        s = plant.step(&s, &u, &pose);
    }
    u.drive_torque = drive;
    let dt = p.integration.step;
    let mut turned = 0.0;
    for _ in 0..(seconds / dt) as usize {
        s = plant.step(&s, &u, &pose);
        turned += s.angular_velocity * dt;
    }
    let out = plant.outputs(&s, &u, &pose);
    let breakaway = p.disc.static_friction_ratio
        * p.caliper.pad_count
        * u.friction_coefficient
        * out.normal_force
        * pose.friction_radius;
    Run {
        omega_end: s.angular_velocity,
        turned,
        supporting_force: out.supporting_force,
        breakaway,
        pose,
    }
}

#[test]
fn a_drive_below_the_break_away_torque_is_held_without_creep() {
    let drive = 2_000.0;
    let r = rig(drive, 2.0);
    assert!(
        drive < 0.5 * r.breakaway,
        "break-away only {} N m",
        r.breakaway
    );
    assert!(r.omega_end.abs() < 1e-9, "omega {} rad/s", r.omega_end);
    assert!(r.turned.abs() < 1e-6, "turned {} rad in 2 s", r.turned);
    // F_S carries the transmitted torque: alpha M / r_f.
    let expected = r.pose.alpha * drive / r.pose.friction_radius;
    assert!(
        (r.supporting_force - expected).abs() < 1e-6 * expected,
        "F_S {} N, transmitted {expected} N",
        r.supporting_force
    );
}

#[test]
fn a_drive_above_the_break_away_torque_turns_the_disc() {
    let held = rig(0.0, 0.1);
    let r = rig(1.2 * held.breakaway, 0.5);
    assert!(r.omega_end > 0.05, "omega {} rad/s", r.omega_end);
}
