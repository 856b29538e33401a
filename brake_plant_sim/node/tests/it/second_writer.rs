//! A second writer on `supporting_force` (4000 N, stamped far in the future: wall time on a
//! sim-time loop) is dropped: the loop follows the scenario step for step as undisturbed,
//! and the controller's diagnostics name the second writer's GUID and the topic.

use super::ingress_rig::run_with_second_writer;
use brake_msgs::{Header, SupportingForce};
use brake_test_kit::netns::rerun_test_in_netns;
use std::time::Duration;

#[test]
fn a_second_feedback_writer_is_refused_and_named() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_second_feedback_writer_is_refused_and_named",
    ) {
        return;
    }
    let (out, guid) = run_with_second_writer(
        "second_writer",
        "supporting_force",
        "SupportingForce",
        200,
        Duration::from_millis(5),
        |_| SupportingForce {
            header: Header {
                stamp: brake_node::ros::wall_stamp(),
                frame_id: String::new(),
            },
            force: 4000.0,
        },
    );
    // Dropped before it could act: every step equals the undisturbed in-process loop.
    assert_eq!(out.force.len(), super::ingress_rig::STEPS, "{}", out.tail());
    let mut worst = 0.0f64;
    for (k, f) in out.force.values().enumerate() {
        let r = out.reference[k];
        worst = worst.max((f - r).abs() / r.abs().max(1.0));
    }
    assert!(
        worst <= 1e-9,
        "worst relative difference {worst:e}\n{}",
        out.tail()
    );
    let named = out.diagnostics.iter().find(|(level, msg, _)| {
        *level == 2 && msg.contains(&guid) && msg.contains("supporting_force")
    });
    assert!(
        named.is_some(),
        "no ERROR status names writer {guid} on supporting_force: {:?}\n{}",
        out.diagnostics,
        out.tail()
    );
}
