//! A recorder that starts after the loop's nodes still records the run from its first
//! step on every plant topic: with `node.min_readers_per_topic:=2` the plant waits for a
//! second reader (after the controller's or the disturbance generator's) on each of
//! `supporting_force`, `pressure`, `brake_state` and `/clock` before it steps. The plant
//! is told to wait for only one reader of `supporting_force`, so without that parameter
//! it would start with the controller alone and the recorder would miss the run.

use crate::common::*;
use brake_test_kit::netns::rerun_test_in_netns_with_ros2_env;
use std::time::Duration;

#[test]
fn recorder_started_after_the_loop_records_from_step_zero() {
    if !rerun_test_in_netns_with_ros2_env(
        module_path!(),
        "recorder_started_after_the_loop_records_from_step_zero",
    ) {
        return;
    }
    let dir = scratch("late");
    let bag = dir.join("late");
    let mut lp = start_loop_with(&dir, 0.05, None, &["node.wait_for_subscribers:=1"]);
    // Long enough for every node to be up, matched and waiting.
    std::thread::sleep(Duration::from_millis(1500));
    assert!(lp.running(), "{}", read_log(&dir, "plant.log"));
    let rec = start_recorder(&dir, &[format!("output:={}", bag.display())]);
    let ok = lp.wait(Duration::from_secs(120));
    std::thread::sleep(Duration::from_millis(500));
    let (status, stdout) = stop_recorder(rec);
    lp.stop();
    let plant_log = read_log(&dir, "plant.log");
    let log = read_log(&dir, "recorder.log");
    assert!(ok, "plant did not finish:\n{plant_log}");
    assert!(status.is_some_and(|s| s.success()), "{log}");
    let steps: u64 = plant_log
        .lines()
        .rev()
        .find_map(|l| l.split("steps=").nth(1))
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .expect("steps in the plant's summary");
    assert_eq!(steps, 1000, "0.05 s at 50 us");
    let s = summary(&stdout, &log);
    let topics = &s["topics"];
    // Every step on each plant topic, from step 0: the stamps 0, dt, ..., (steps - 1) dt.
    // A stamp may come twice: a lockstep plant that waited 0.2 s for an answer (a loaded
    // host) says its step again, and the recorder keeps that sample like any other.
    let mut stamps: std::collections::BTreeMap<String, Vec<u64>> = Default::default();
    let reader = brake_bag::reader::BagReader::open(&bag).expect("the bag opens");
    for m in reader.messages() {
        let m = m.expect("a readable message");
        stamps.entry(m.topic).or_default().push(m.publish_time);
    }
    let dt = 50_000u64;
    let want: Vec<u64> = (0..steps).map(|k| k * dt).collect();
    for t in [
        "/brake/supporting_force",
        "/brake/pressure",
        "/brake/brake_state",
        "/clock",
    ] {
        assert_eq!(
            topics[t]["missed"].as_u64(),
            Some(0),
            "{t} lost in transport: {s}"
        );
        let mut got = stamps.get(t).cloned().unwrap_or_default();
        got.sort_unstable();
        let all = got.len();
        got.dedup();
        assert_eq!(got, want, "{t}: the steps in the bag: {s}");
        assert!(
            all - got.len() <= 5,
            "{t}: {} repeated steps: {s}",
            all - got.len()
        );
    }
    println!("late recorder: {}", s["topics"]);
}
