//! `-p use_sim_time:=true` over DDS (private network namespace): the recorder stamps each
//! message's log time with the latest `/clock` of a lockstep run, so log times are
//! simulated seconds (the run's 0.05 s), not the wall clock, and every `/clock` message's
//! log time is its own value.

use crate::common::*;
use brake_test_kit::netns::rerun_test_in_netns_with_ros2_env;
use std::time::Duration;

#[test]
fn use_sim_time_stamps_log_times_from_clock() {
    if !rerun_test_in_netns_with_ros2_env(
        module_path!(),
        "use_sim_time_stamps_log_times_from_clock",
    ) {
        return;
    }
    let dir = scratch("simtime_dds");
    let bag = dir.join("sim");
    let rec = start_recorder(
        &dir,
        &[
            format!("output:={}", bag.display()),
            "use_sim_time:=true".into(),
        ],
    );
    let mut lp = start_loop(&dir, 0.05);
    let ok = lp.wait(Duration::from_secs(120));
    std::thread::sleep(Duration::from_millis(500));
    let (status, stdout) = stop_recorder(rec);
    lp.stop();
    let log = read_log(&dir, "recorder.log");
    assert!(ok, "plant did not finish:\n{}", read_log(&dir, "plant.log"));
    assert!(status.is_some_and(|s| s.success()), "{log}");
    let s = summary(&stdout, &log);
    let reader = brake_bag::BagReader::open(&bag).unwrap();
    let (mut n, mut clocks, mut max_log) = (0u64, 0u64, 0u64);
    for m in reader.messages() {
        let m = m.unwrap();
        n += 1;
        max_log = max_log.max(m.log_time);
        if m.topic == "/clock" {
            clocks += 1;
            assert_eq!(
                m.log_time, m.publish_time,
                "a /clock message is stamped with itself"
            );
        }
    }
    println!(
        "{n} messages, {clocks} /clock, last log time {} s",
        max_log as f64 * 1e-9
    );
    assert!(clocks >= 1000, "{s}");
    // simulated time: at most the run's 0.05 s (+ the steps the plant may take past it)
    assert!(
        max_log < 100_000_000,
        "log times are not sim time: {max_log} ns"
    );
    let written: u64 = s["topics"]
        .as_object()
        .unwrap()
        .values()
        .map(|t| t["written"].as_u64().unwrap())
        .sum();
    assert_eq!(n, written);
}
