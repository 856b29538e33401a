//! Every joule of a stop is accounted for: kinetic energy and gravity's work end up as disc
//! heat (the plant's thermal state), running resistance and slip at the rail, within 1 %.

use crate::common::{closed_loop, stop, DEMAND};
use brake_vehicle::params::RailCondition;
use brake_vehicle::StopScenario;

fn check(name: &str, sc: &StopScenario) -> brake_vehicle::StopResult {
    let r = stop(closed_loop(), sc);
    let e = r.energy;
    assert!(
        e.residual().abs() < 0.01,
        "{name}: {:.3} % unaccounted of {:.0} J ({e:?})",
        100.0 * e.residual(),
        e.kinetic_start + e.gravity_work
    );
    r
}

#[test]
fn a_dry_stop_heats_the_disc_with_nearly_all_its_energy() {
    let r = check("dry", &StopScenario::default());
    let e = r.energy;
    assert!(e.disc_heat > 0.9 * e.kinetic_start, "{e:?}");
    assert!(e.rail_slip < 0.01 * e.kinetic_start, "{e:?}");
}

#[test]
fn downhill_and_sliding_stops_balance_too() {
    check(
        "downhill",
        &StopScenario {
            gradient: -0.02,
            ..StopScenario::default()
        },
    );
    let r = check(
        "leaves",
        &StopScenario {
            rail: RailCondition::Leaves,
            demand: DEMAND,
            ..StopScenario::default()
        },
    );
    // On leaves the wheel slides: part of the energy goes to the rail, not the disc.
    assert!(
        r.energy.rail_slip > 0.01 * r.energy.kinetic_start,
        "{:?}",
        r.energy
    );
}
