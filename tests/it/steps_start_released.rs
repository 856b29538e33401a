//! Fig. 9a's steps from released start from a released brake: the zero-demand window before
//! each is long enough for the piston to return to its rear stop (the release takes about
//! 2 s: the return spring's preload is all that drains the chamber; docs/model.md, "The
//! laminar transition and the release time"). A step that started with the pads still
//! close to the disc would show a fraction of the clearance take-up's dead time.

use brake_analysis::experiments::{steps, STEP_SCHEDULE_BAR};
use brake_system_tests::setup;

#[test]
fn every_step_from_released_starts_with_the_piston_on_its_rear_stop() {
    let s = setup();
    let result = steps(&s).unwrap();
    let t = &result.trace;
    let clearance = s.plant.caliper.running_clearance;
    let released = t.piston_position[0];
    let mut checked = 0;
    for w in STEP_SCHEDULE_BAR.windows(2) {
        let ((_, from), (t0, to)) = (w[0], w[1]);
        if from != 0.0 || to == 0.0 {
            continue;
        }
        // The last sample before the step.
        let k = t.time.partition_point(|&x| x < t0) - 1;
        let x = t.piston_position[k];
        // 1 % of the clearance: the take-up then lasts within 1 % of a released brake's.
        assert!(
            (x - released).abs() < 0.01 * clearance,
            "step to {to} bar at {t0} s starts with the piston {:.1} um from its released \
             position ({:.1} um of clearance)",
            (x - released).abs() * 1e6,
            clearance * 1e6
        );
        checked += 1;
    }
    assert_eq!(checked, 2, "the schedule has two steps from released");
}
