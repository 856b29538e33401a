//! The recorder bags a lockstep run of the node suite (inside a private network namespace):
//! SIGINT finalises the bag, nothing is dropped, and `rosbags` and `mcap-ros2-support`
//! decode every message with counts equal to the recorder's summary.

use brake_test_kit::netns::{rerun_test_in_netns_with_ros2_env, sibling_binary};
use brake_test_kit::nodes::Procs;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const SCENARIO: &str = "
name: bag_check
duration: 0.05
demand: {constant: {value: 1570.8}}
friction: {ramp: {start_time: 0.0, duration: 0.05, from: 0.38, to: 0.36}}
";

#[test]
fn recorder_bags_a_lockstep_run_that_third_party_readers_decode() {
    if !rerun_test_in_netns_with_ros2_env(
        module_path!(),
        "recorder_bags_a_lockstep_run_that_third_party_readers_decode",
    ) {
        return;
    }
    let dir = crate::common::scratch("record");
    let scenario = dir.join("scenario.yaml");
    std::fs::write(&scenario, SCENARIO).unwrap();
    let bag = dir.join("run");
    let log = |n: &str| std::fs::File::create(dir.join(n)).unwrap();
    let recorder = Command::new(env!("CARGO_BIN_EXE_brake_recorder"))
        .args(["--ros-args", "-p", &format!("output:={}", bag.display())])
        .stdout(Stdio::piped())
        .stderr(log("recorder.log"))
        .spawn()
        .unwrap();
    let others = Procs::from(vec![
        Command::new(sibling_binary("brake_controller"))
            .args(["--ros-args", "-p", "node.wait_for_demand:=true"])
            .stderr(log("controller.log"))
            .spawn()
            .unwrap(),
        Command::new(sibling_binary("brake_disturbance"))
            .args([
                "--ros-args",
                "-p",
                &format!("scenario:={}", scenario.display()),
            ])
            .stderr(log("disturbance.log"))
            .spawn()
            .unwrap(),
    ]);
    let mut plant = Command::new(sibling_binary("brake_plant_sim"))
        .args([
            "--ros-args",
            "-p",
            "node.wait_for_disturbance:=true",
            "-p",
            "node.duration:=0.05",
            "-p",
            "node.wait_for_subscribers:=2",
        ])
        .stderr(log("plant.log"))
        .spawn()
        .unwrap();
    let end = Instant::now() + Duration::from_secs(120);
    let ok = loop {
        if let Some(s) = plant.try_wait().unwrap() {
            break s.success();
        }
        if Instant::now() > end {
            let _ = plant.kill();
            break false;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    std::thread::sleep(Duration::from_millis(500));
    let (status, stdout) = crate::common::stop_recorder(recorder);
    let status = status.expect("the recorder did not stop within 20 s of SIGINT");
    drop(others);
    let rec_log = std::fs::read_to_string(dir.join("recorder.log")).unwrap_or_default();
    assert!(
        ok,
        "plant did not finish:\n{}",
        std::fs::read_to_string(dir.join("plant.log")).unwrap_or_default()
    );
    assert!(status.success(), "recorder failed:\n{rec_log}");
    let summary: serde_json::Value = serde_json::from_str(String::from_utf8_lossy(&stdout).trim())
        .unwrap_or_else(|e| panic!("summary: {e}\n{rec_log}"));
    let topics = summary["topics"].as_object().unwrap();
    for (name, t) in topics {
        assert_eq!(t["dropped"].as_u64(), Some(0), "{name} dropped samples");
        assert_eq!(t["received"], t["written"], "{name}");
    }
    assert!(
        topics["/brake/supporting_force"]["written"]
            .as_u64()
            .unwrap()
            >= 1000,
        "{summary}"
    );
    assert!(
        topics["/brake/brake_state"]["written"].as_u64().unwrap() >= 1000,
        "{summary}"
    );
    let read = brake_test_kit::ros2_env::python(&format!(
        "tests/interop/read_bag.py \'{}\'",
        bag.display()
    ))
    .unwrap();
    let stdout = String::from_utf8_lossy(&read.stdout);
    assert!(
        read.status.success(),
        "readers failed: {stdout}\n{}",
        String::from_utf8_lossy(&read.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    for (name, t) in topics {
        let written = t["written"].as_u64().unwrap();
        if written > 0 {
            assert_eq!(
                v["rosbags"][name].as_u64(),
                Some(written),
                "rosbags on {name}"
            );
            assert_eq!(
                v["mcap_ros2"][name].as_u64(),
                Some(written),
                "mcap_ros2 on {name}"
            );
        }
    }
    println!("recorded: {summary}");
}
