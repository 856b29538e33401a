//! Wheel slide appears only when the demand's rail force exceeds the adhesion, and the
//! wheel-slide protection keeps the wheel turning.

use crate::common::{closed_loop, stop, stop_with, DEMAND};
use brake_vehicle::params::RailCondition;
use brake_vehicle::{StopScenario, VehicleParams};

fn leaves(demand: f64) -> StopScenario {
    StopScenario {
        rail: RailCondition::Leaves,
        demand,
        ..StopScenario::default()
    }
}

fn unprotected() -> VehicleParams {
    let mut v = VehicleParams::default();
    v.wheel_slide_protection.enabled = false;
    v
}

#[test]
fn within_the_adhesion_the_wheel_rolls() {
    // On leaves at 20 m/s the adhesion is about 0.056 of the wheel load (3.4 kN); 500 N of
    // F_S asks for about 2.0 kN at the rail.
    let r = stop_with(closed_loop(), &unprotected(), &leaves(500.0));
    assert!(r.stopping_time.is_some());
    assert_eq!(r.slide_time, 0.0, "slid with max slip {}", r.max_slip);
    assert_eq!(r.locked_time, 0.0);
    // Dry rail and the full demand: no slide either.
    let r = stop_with(closed_loop(), &unprotected(), &StopScenario::default());
    assert_eq!(
        r.slide_time, 0.0,
        "slid on dry rail, max slip {}",
        r.max_slip
    );
}

#[test]
fn beyond_the_adhesion_the_wheel_locks_and_the_protection_keeps_it_turning() {
    // 1 571 N of F_S asks for 6.4 kN at the rail: twice what leaves give.
    let locked = stop_with(closed_loop(), &unprotected(), &leaves(DEMAND));
    assert!(
        locked.locked_time > 1.0,
        "locked only {} s",
        locked.locked_time
    );
    let protected = stop(closed_loop(), &leaves(DEMAND));
    assert!(protected.stopping_time.is_some());
    assert!(protected.wheel_slide_protection_releases >= 1);
    assert_eq!(
        protected.locked_time, 0.0,
        "locked {} s with the protection",
        protected.locked_time
    );
    assert!(protected.max_slip < 0.3, "max slip {}", protected.max_slip);
    // Both stop far later than on dry rail: leaves, not the protection, set the distance.
    let dry = stop(closed_loop(), &StopScenario::default());
    let d = |r: &brake_vehicle::StopResult| r.stopping_distance.unwrap();
    assert!(d(&protected) > 1.3 * d(&dry));
    assert!(d(&locked) > 1.3 * d(&dry));
}
