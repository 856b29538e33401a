//! A `ForceDemand{force: 0}` stamped with the wall clock from a second writer during a
//! lockstep (sim time) run applies at receipt and locks nothing out: the scenario's later
//! demands still apply and F_S ends within 1 % of the undisturbed run.

use super::ingress_rig::{publisher, run};
use brake_msgs::{ForceDemand, Header};
use brake_test_kit::netns::rerun_test_in_netns;

#[test]
fn a_wall_stamped_demand_does_not_lock_out_the_scenario() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_wall_stamped_demand_does_not_lock_out_the_scenario",
    ) {
        return;
    }
    let out = run(
        "wall_demand",
        300,
        Box::new(|node| {
            let p = publisher::<ForceDemand>(node, "force_demand", "brake_msgs", "ForceDemand");
            Box::pin(async move {
                // A few, as a user with rclpy would send; each one alone locked the loop before.
                for _ in 0..5 {
                    let _ = p
                        .async_publish(ForceDemand {
                            header: Header {
                                stamp: brake_node::ros::wall_stamp(),
                                frame_id: String::new(),
                            },
                            force: 0.0,
                        })
                        .await;
                    tokio::time::sleep(std::time::Duration::from_millis(20)).await;
                }
            })
        }),
        &[],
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
