//! The recorder options a `ros2 bag record` user reaches for, end to end over DDS (private
//! network namespace): a unit in `/car1/bogie1/disc1`, the recorder told to record two
//! unit namespaces minus `/diagnostics` and the force demand (exclude regex), lz4 chunks,
//! split every 64 KiB. The bag holds exactly the selected topics, spread over several
//! complete files that metadata.yaml lists, and rosbags and mcap-ros2-support decode every
//! message of every file with the recorder's counts.

use crate::common::*;
use brake_test_kit::netns::rerun_test_in_netns_with_ros2_env;
use std::time::Duration;

#[test]
fn selected_units_with_lz4_and_size_split_decode_in_both_readers() {
    if !rerun_test_in_netns_with_ros2_env(
        module_path!(),
        "selected_units_with_lz4_and_size_split_decode_in_both_readers",
    ) {
        return;
    }
    let dir = scratch("units");
    let bag = dir.join("units");
    let rec = start_recorder(
        &dir,
        &[
            format!("output:={}", bag.display()),
            "namespaces:=/car1/bogie1/disc1,/car1/bogie1/disc2".into(),
            "exclude_regex:=^/diagnostics$|force_demand".into(),
            "compression:=lz4".into(),
            "max_bag_size:=65536".into(),
            "chunk_size:=16384".into(),
        ],
    );
    let mut lp = start_loop_in(&dir, 0.1, Some("/car1/bogie1/disc1"));
    let ok = lp.wait(Duration::from_secs(120));
    std::thread::sleep(Duration::from_millis(500));
    let (status, stdout) = stop_recorder(rec);
    lp.stop();
    let log = read_log(&dir, "recorder.log");
    assert!(ok, "plant did not finish:\n{}", read_log(&dir, "plant.log"));
    assert!(status.is_some_and(|s| s.success()), "{log}");
    let s = summary(&stdout, &log);
    let topics = s["topics"].as_object().unwrap();
    let mut names: Vec<&str> = topics.keys().map(String::as_str).collect();
    names.sort_unstable();
    let mut want = vec!["/clock".to_string()];
    for ns in ["/car1/bogie1/disc1", "/car1/bogie1/disc2"] {
        for t in [
            "brake_state",
            "controller_state",
            "friction",
            "pressure",
            "supporting_force",
            "suspension",
            "valve_command",
        ] {
            want.push(format!("{ns}/{t}"));
        }
    }
    want.sort_unstable();
    assert_eq!(names, want, "{s}");
    for (name, t) in topics {
        assert_eq!(t["dropped"].as_u64(), Some(0), "{name}: {t}");
        assert_eq!(t["received"], t["written"], "{name}: {t}");
        let w = t["written"].as_u64().unwrap();
        if name.starts_with("/car1/bogie1/disc1/") && name != "/car1/bogie1/disc1/suspension" {
            assert!(w > 0, "{name} recorded nothing: {t}");
        }
        if name.starts_with("/car1/bogie1/disc2/") {
            assert_eq!(w, 0, "{name}: nobody publishes there");
        }
    }
    let files = s["files"].as_array().unwrap();
    assert!(files.len() >= 3, "expected a split bag: {s}");
    let yaml = std::fs::read_to_string(bag.join("metadata.yaml")).unwrap();
    let mut total = 0;
    for f in files {
        let p = f["path"].as_str().unwrap();
        assert!(yaml.contains(&format!("- path: {p}\n")), "{yaml}");
        let bytes = std::fs::read(bag.join(p)).unwrap();
        let summary = mcap::Summary::read(&bytes)
            .unwrap()
            .expect("a complete file");
        assert!(summary.chunk_indexes.iter().all(|c| c.compression == "lz4"));
        assert_eq!(
            summary.channels.len(),
            topics.len(),
            "{p}: every channel declared"
        );
        total += f["message_count"].as_u64().unwrap();
    }
    let v = third_party_read(&bag);
    let mut seen = 0;
    for (name, t) in topics {
        let w = t["written"].as_u64().unwrap();
        seen += w;
        if w > 0 {
            assert_eq!(v["rosbags"][name].as_u64(), Some(w), "rosbags on {name}");
            assert_eq!(
                v["mcap_ros2"][name].as_u64(),
                Some(w),
                "mcap_ros2 on {name}"
            );
        }
    }
    assert_eq!(seen, total);
    println!("{} files, {total} messages: {}", files.len(), s["topics"]);
}
