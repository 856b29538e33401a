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
    // A stamp may come twice: a lockstep plant that waited `node.lockstep_resend` for an
    // answer says its step again, and the recorder keeps that sample like any other.
    let mut stamps: std::collections::BTreeMap<String, Vec<u64>> = Default::default();
    let reader = brake_bag::reader::BagReader::open(&bag).expect("the bag opens");
    for m in reader.messages() {
        let m = m.expect("a readable message");
        stamps.entry(m.topic).or_default().push(m.publish_time);
    }
    let dt = 50_000u64;
    let want: Vec<u64> = (0..steps).map(|k| k * dt).collect();
    // The plant's resends (a loaded host makes it say a step again): every resend repeats
    // `/clock`, one that waited for the valve command repeats the step's outputs too.
    let resends = |key: &str| -> usize {
        plant_log
            .lines()
            .rev()
            .find_map(|l| l.split(&format!("{key}=")).nth(1))
            .and_then(|s| s.split_whitespace().next())
            .and_then(|s| s.parse().ok())
            .unwrap_or_else(|| panic!("{key} in the plant's summary:\n{plant_log}"))
    };
    let for_command = resends("resends_for_command");
    let all_resends = resends("resends_for_disturbance") + for_command;
    for (t, repeats) in [
        ("/brake/supporting_force", for_command),
        ("/brake/pressure", for_command),
        ("/brake/brake_state", for_command),
        ("/clock", all_resends),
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
        // Reliable and waited for before step 0: the recorder has each resend, no more.
        assert_eq!(
            all - got.len(),
            repeats,
            "{t}: repeated steps in the bag against the plant's resends: {s}"
        );
    }
    println!("late recorder: {}", s["topics"]);
}
