//! Start paused, then `paused` toggled at runtime through the parameter service (what
//! `ros2 param set /brake/brake_recorder paused false` sends), from rclpy inside a private
//! network namespace: samples that arrive while paused are counted as received, neither
//! written nor dropped; other parameters are refused while recording.

use crate::common::*;
use brake_test_kit::netns::rerun_test_in_netns_with_ros2_env;

#[test]
fn paused_parameter_toggles_recording_and_paused_samples_are_received_not_written() {
    if !rerun_test_in_netns_with_ros2_env(
        module_path!(),
        "paused_parameter_toggles_recording_and_paused_samples_are_received_not_written",
    ) {
        return;
    }
    let dir = scratch("pause");
    let bag = dir.join("paused");
    let rec = start_recorder(
        &dir,
        &[
            format!("output:={}", bag.display()),
            "topics:=force_demand".into(),
            "start_paused:=true".into(),
        ],
    );
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/pause_by_param_set.py");
    let driver = brake_test_kit::ros2_env::python(&format!("'{}'", script.display())).unwrap();
    let (status, stdout) = stop_recorder(rec);
    let log = read_log(&dir, "recorder.log");
    let d_out = String::from_utf8_lossy(&driver.stdout);
    assert!(
        driver.status.success(),
        "driver failed: {d_out}\n{}\n{log}",
        String::from_utf8_lossy(&driver.stderr)
    );
    assert!(status.is_some_and(|s| s.success()), "{log}");
    let d: serde_json::Value = serde_json::from_str(d_out.trim()).unwrap();
    println!("driver: {d}");
    assert_eq!(d["paused_at_start"], true, "{d}");
    assert_eq!(d["resume"], true, "{d}");
    assert_eq!(d["pause"], true, "{d}");
    assert_eq!(d["paused_after_set"], true, "{d}");
    assert_eq!(d["resume_again"], true, "{d}");
    assert_eq!(d["compression_refused"], true, "{d}");
    assert!(
        d["compression_reason"]
            .as_str()
            .unwrap()
            .contains("fixed while recording"),
        "{d}"
    );
    let s = summary(&stdout, &log);
    let t = &s["topics"]["/brake/force_demand"];
    println!("summary: {t}");
    assert_eq!(t["received"].as_u64(), Some(70), "{s}");
    assert_eq!(t["paused"].as_u64(), Some(40), "{s}");
    assert_eq!(t["written"].as_u64(), Some(30), "{s}");
    assert_eq!(t["dropped"].as_u64(), Some(0), "{s}");
    let v = third_party_read(&bag);
    assert_eq!(
        v["rosbags"]["/brake/force_demand"].as_u64(),
        Some(30),
        "{v}"
    );
    assert_eq!(
        v["mcap_ros2"]["/brake/force_demand"].as_u64(),
        Some(30),
        "{v}"
    );
}
