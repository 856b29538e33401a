//! The paper's point as a stopping distance (`brake_analysis::stopping`, the reproduction's
//! "Stopping distance"): from 160 km/h the hydromechanical loop stops in the same distance
//! whatever mu the pads have, the pressure-controlled brake in a distance that goes roughly
//! as 1/mu, and on a leaf film the rail, not the brake, sets the distance of both.

use brake_analysis::experiments::Setup;
use brake_analysis::stopping::{rows, stop, StopRun};
use brake_controller::valve::ControlMode;
use brake_vehicle::params::RailCondition;

fn run(rail: RailCondition, mu: f64, mode: ControlMode) -> StopRun {
    stop(&Setup::default(), 160.0, rail, mu, mode).unwrap()
}

fn distance(r: &StopRun) -> f64 {
    r.result.stopping_distance.unwrap()
}

#[test]
fn the_closed_loop_stops_alike_over_pad_mu_and_the_open_loop_as_one_over_mu() {
    let runs: Vec<StopRun> = [0.28, 0.45]
        .into_iter()
        .flat_map(|mu| {
            [ControlMode::Hydromechanical, ControlMode::OpenLoop]
                .map(|mode| run(RailCondition::Dry, mu, mode))
        })
        .collect();
    let (closed_low, open_low, closed_high, open_high) = (&runs[0], &runs[1], &runs[2], &runs[3]);
    // The criterion: the closed loop within +-2 % over mu 0.28-0.45.
    let closed_change = distance(closed_low) / distance(closed_high) - 1.0;
    assert!(
        closed_change.abs() < 0.02,
        "closed loop: {:.1} m at mu 0.28, {:.1} m at mu 0.45",
        distance(closed_low),
        distance(closed_high)
    );
    // The open loop holds the pressure, so the brake force, and with it the deceleration,
    // scales with mu: the distance ratio would be 0.45 / 0.28 = 1.61 for the brake alone.
    // The running resistance (the same at both mu) and the pads' mu rising at low speed
    // pull it towards 1; 15 % of the way is more than both give at this demand.
    let open_ratio = distance(open_low) / distance(open_high);
    let ideal = 0.45 / 0.28;
    assert!(
        open_ratio > 1.0 + 0.85 * (ideal - 1.0) && open_ratio < ideal,
        "open loop: {:.1} m at mu 0.28, {:.1} m at mu 0.45 (ratio {open_ratio:.3}, 1/mu \
         gives {ideal:.3})",
        distance(open_low),
        distance(open_high)
    );
    // Both come to rest and hold: after the stop the vehicle does not creep.
    for r in &runs {
        assert!(r.result.creep_after_stop < 1e-3, "{:?}", r.mode);
    }
    // The rows of results.json pair closed and open loop per (speed, rail, mu).
    let table = rows(&runs);
    assert_eq!(table.len(), 2);
    assert_eq!(table[0].mu, 0.28);
    assert_eq!(table[0].closed_loop_distance_m, distance(closed_low));
    assert_eq!(table[0].open_loop_distance_m, distance(open_low));
}

#[test]
fn on_leaves_the_rail_sets_the_distance_of_both_brakes() {
    let dry = run(RailCondition::Dry, 0.38, ControlMode::Hydromechanical);
    let closed = run(RailCondition::Leaves, 0.28, ControlMode::Hydromechanical);
    let open = run(RailCondition::Leaves, 0.28, ControlMode::OpenLoop);
    // A leaf film gives a quarter of dry adhesion: the wheel slides, the protection vents
    // the demand, and the stop takes about twice as long as the brake alone would need.
    assert!(
        distance(&closed) > 1.5 * distance(&dry),
        "{:.1} m on leaves against {:.1} m dry",
        distance(&closed),
        distance(&dry)
    );
    assert!(closed.result.wheel_slide_protection_releases > 0);
    // The open loop at mu 0.28 asks the rail for less than the closed loop does, so it
    // slides less; still the two stop within 5 % of each other (on dry rail they differ by
    // a third at this mu).
    let gap = distance(&open) / distance(&closed) - 1.0;
    assert!(
        gap.abs() < 0.05,
        "leaves: closed {:.1} m, open {:.1} m",
        distance(&closed),
        distance(&open)
    );
}
