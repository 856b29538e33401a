//! SIGKILL the recorder in the middle of a lockstep run (inside a private network
//! namespace), recover the bag with `brake_bag::recover`, and check that at most the last
//! flush period (1 s) of messages is missing: the recovered `supporting_force` samples are
//! every step from the first one up to at most 1 s (+ scheduling slack) before the kill,
//! without a gap, and the recovered bag opens and decodes in rosbags and mcap-ros2-support.

use crate::common::*;
use brake_test_kit::netns::rerun_test_in_netns_with_ros2_env;
use std::time::Duration;

/// The recorder's flush period [s] and the slack allowed on top for scheduling and
/// delivery [s].
const FLUSH: f64 = 1.0;
const SLACK: f64 = 0.35;

#[test]
fn sigkill_mid_run_loses_at_most_the_last_flush_period() {
    if !rerun_test_in_netns_with_ros2_env(
        module_path!(),
        "sigkill_mid_run_loses_at_most_the_last_flush_period",
    ) {
        return;
    }
    let dir = scratch("sigkill");
    let bag = dir.join("run");
    let mut rec = start_recorder(
        &dir,
        &[
            format!("output:={}", bag.display()),
            format!("flush_period:={FLUSH}"),
        ],
    );
    // About 6 s of wall time at ~1350 steps/s.
    let mut lp = start_loop(&dir, 0.4);
    // Wait until the loop is stepping (the first file holds more than its header), then
    // let it run for 3 s: several flushes.
    let file = bag.join("run_0.mcap");
    wait_until_stepping(&dir, &file);
    std::thread::sleep(Duration::from_secs(3));
    assert!(
        lp.running(),
        "the run ended before the kill; make it longer"
    );
    let kill_ns = brake_recorder::pipeline::wall_ns();
    rec.kill().unwrap(); // SIGKILL
    let _ = rec.wait();
    lp.stop();
    let size = std::fs::metadata(&file).unwrap().len();
    // The killed file is unfinished: readers that need a footer refuse it.
    assert!(brake_bag::BagReader::open(&bag).is_err());

    let out = dir.join("recovered");
    let report = brake_bag::recover(&bag, &out).unwrap_or_else(|e| panic!("recover: {e}"));
    let force = "/brake/supporting_force";
    let kept = report.topics.get(force).copied().unwrap_or(0);
    let missing_s = (kill_ns as f64 - report.last_log_time as f64) * 1e-9;
    println!(
        "killed after {size} B; recovered {} messages ({kept} on {force}); last kept message {missing_s:.3} s before the kill; damaged: {:?}",
        report.message_count(),
        report.damaged
    );
    assert!(kept > 1000, "{report:?}");
    assert!(
        missing_s <= FLUSH + SLACK,
        "lost {missing_s:.3} s of messages (more than the flush period {FLUSH} s)"
    );

    // Both readers decode every recovered message; counts equal the report's.
    let v = third_party_read(&out);
    for (topic, n) in &report.topics {
        assert_eq!(v["rosbags"][topic].as_u64(), Some(*n), "rosbags on {topic}");
        assert_eq!(
            v["mcap_ros2"][topic].as_u64(),
            Some(*n),
            "mcap_ros2 on {topic}"
        );
    }
    // No hole: one supporting_force per 50 us step from the first kept to the last kept.
    let stamps: Vec<u64> = v["stamps"][force]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_u64().unwrap())
        .collect();
    // (a step whose sample the plant was asked for again may be there twice)
    let mut sorted = stamps;
    sorted.sort_unstable();
    sorted.dedup();
    let step = sorted[1] - sorted[0];
    for w in sorted.windows(2) {
        assert_eq!(
            w[1] - w[0],
            step,
            "a gap in the recovered steps at {} ns",
            w[0]
        );
    }
}
