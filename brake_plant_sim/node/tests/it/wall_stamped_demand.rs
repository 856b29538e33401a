//! A `ForceDemand{force: 0}` stamped with the wall clock from a second writer during a
//! lockstep (sim time) run applies at receipt and locks nothing out: the scenario's later
//! demands still apply and F_S ends within 1 % of the undisturbed run.

use super::ingress_rig::run_with_second_writer;
use brake_msgs::{ForceDemand, Header};
use brake_test_kit::netns::rerun_test_in_netns;
use std::time::Duration;

#[test]
fn a_wall_stamped_demand_does_not_lock_out_the_scenario() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_wall_stamped_demand_does_not_lock_out_the_scenario",
    ) {
        return;
    }
    // A few, as a user with rclpy would send; each one alone locked the loop before.
    let (out, _) = run_with_second_writer(
        "wall_demand",
        "force_demand",
        "ForceDemand",
        5,
        Duration::from_millis(20),
        |_| ForceDemand {
            header: Header {
                stamp: brake_node::ros::wall_stamp(),
                frame_id: String::new(),
            },
            force: 0.0,
        },
    );
    let ctl = &out.logs["controller"];
    // The rogue demands reached the controller (the change of writer is logged) ...
    assert!(
        ctl.contains("applying demands of another writer"),
        "the second demand writer was never seen\n{}",
        out.tail()
    );
    // ... and none was judged against sim time.
    assert!(
        !ctl.contains("out_of_order") && !ctl.contains("reason=\"future\""),
        "{}",
        out.tail()
    );
    out.assert_final_within(0.01);
}
