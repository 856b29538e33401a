//! A second writer on `supporting_force` (4000 N, stamped far in the future: wall time on a
//! sim-time loop) is dropped: the loop follows the scenario step for step as undisturbed,
//! and the controller's diagnostics name the second writer's GUID and the topic.

use super::ingress_rig::{guid_text, publisher, run};
use brake_msgs::{Header, SupportingForce};
use brake_test_kit::netns::rerun_test_in_netns;
use std::sync::{Arc, Mutex};

#[test]
fn a_second_feedback_writer_is_refused_and_named() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_second_feedback_writer_is_refused_and_named",
    ) {
        return;
    }
    let guid = Arc::new(Mutex::new(String::new()));
    let g2 = guid.clone();
    let out = run(
        "second_writer",
        300,
        Box::new(move |node| {
            let p = publisher::<SupportingForce>(
                node,
                "supporting_force",
                "brake_msgs",
                "SupportingForce",
            );
            *g2.lock().unwrap() = guid_text(&p);
            Box::pin(async move {
                for _ in 0..200 {
                    let _ = p
                        .async_publish(SupportingForce {
                            header: Header {
                                stamp: brake_node::ros::wall_stamp(),
                                frame_id: String::new(),
                            },
                            force: 4000.0,
                        })
                        .await;
                    tokio::time::sleep(std::time::Duration::from_millis(5)).await;
                }
            })
        }),
        &[],
    );
    let guid = guid.lock().unwrap().clone();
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
