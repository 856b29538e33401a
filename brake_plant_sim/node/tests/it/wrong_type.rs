//! A writer announcing `brake_msgs/msg/ForceDemand` on `supporting_force` (same payload
//! size as SupportingForce, so it decodes) is refused for its type and reported.

use super::ingress_rig::run_with_second_writer;
use brake_msgs::{ForceDemand, Header};
use brake_test_kit::netns::rerun_test_in_netns;
use std::time::Duration;

#[test]
fn a_writer_of_another_type_is_refused_and_reported() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_writer_of_another_type_is_refused_and_reported",
    ) {
        return;
    }
    let (out, guid) = run_with_second_writer(
        "wrong_type",
        "supporting_force",
        "ForceDemand",
        200,
        Duration::from_millis(5),
        |i| ForceDemand {
            header: Header {
                stamp: brake_msgs::Time::from_nanos(1_000_000 + i),
                frame_id: String::new(),
            },
            force: 4000.0,
        },
    );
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
