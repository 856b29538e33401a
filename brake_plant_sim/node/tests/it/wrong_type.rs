//! A writer announcing `brake_msgs/msg/ForceDemand` on `supporting_force` (same payload
//! size as SupportingForce, so it decodes) is refused for its type and reported.

use super::ingress_rig::{guid_text, publisher, run};
use brake_msgs::{ForceDemand, Header};
use brake_test_kit::netns::rerun_test_in_netns;
use std::sync::{Arc, Mutex};

#[test]
fn a_writer_of_another_type_is_refused_and_reported() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_writer_of_another_type_is_refused_and_reported",
    ) {
        return;
    }
    let guid = Arc::new(Mutex::new(String::new()));
    let g2 = guid.clone();
    let out = run(
        "wrong_type",
        300,
        Box::new(move |node| {
            let p = publisher::<ForceDemand>(node, "supporting_force", "brake_msgs", "ForceDemand");
            *g2.lock().unwrap() = guid_text(&p);
            Box::pin(async move {
                for i in 0..200 {
                    let _ = p
                        .async_publish(ForceDemand {
                            header: Header {
                                stamp: brake_msgs::Time::from_nanos(1_000_000 + i),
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
    let refused = out
        .diagnostics
        .iter()
        .find(|(level, msg, _)| *level == 2 && msg.contains(&guid) && msg.contains("ForceDemand_"));
    assert!(
        refused.is_some(),
        "no ERROR status refuses writer {guid} for its type: {:?}\n{}",
        out.diagnostics,
        out.tail()
    );
    assert!(
        out.logs["controller"].contains("wrong_type"),
        "{}",
        out.tail()
    );
    out.assert_final_within(0.01);
}
