//! A full disk stops the recorder with a clear error and a non-zero exit, and what it
//! wrote before stays readable: the bag directory sits on a 256 KiB tmpfs (private mount
//! and network namespace), a lockstep run fills it, the recorder exits on its own with
//! "No space left on device" naming the file, and rosbags and mcap-ros2-support decode the
//! kept messages with counts equal to the recorder's summary.

use crate::common::*;
use brake_test_kit::netns::{rerun_test_isolated, Isolation};
use std::time::Duration;

const MOUNT: &str = "/tmp/brake_rec_full_disk_mnt";

#[test]
fn full_disk_stops_recording_and_keeps_what_was_written() {
    if std::env::var_os("BRAKE_IN_PRIVATE_MOUNT_NS").is_none() {
        brake_test_kit::ros2_env::ensure().unwrap_or_else(|e| panic!("{e}"));
    }
    if !rerun_test_isolated(
        module_path!(),
        "full_disk_stops_recording_and_keeps_what_was_written",
        &Isolation {
            private_mounts: true,
            setup: &format!("mkdir -p {MOUNT} && mount -t tmpfs -o size=256k tmpfs {MOUNT}"),
        },
    ) {
        return;
    }
    let dir = scratch("full_disk");
    let bag = std::path::Path::new(MOUNT).join("run");
    // Uncompressed 16 KiB chunks fill 256 KiB within a few seconds of the loop.
    let mut rec = start_recorder(
        &dir,
        &[
            format!("output:={}", bag.display()),
            "compression:=none".into(),
            "chunk_size:=16384".into(),
            "flush_period:=0.2".into(),
        ],
    );
    let lp = start_loop(&dir, 2.0);
    let status = wait_exit(&mut rec, Duration::from_secs(60));
    let out = rec.wait_with_output().unwrap();
    lp.stop();
    let log = read_log(&dir, "recorder.log");
    let status =
        status.unwrap_or_else(|| panic!("the recorder kept running on a full disk:\n{log}"));
    assert!(!status.success(), "exit status {status}:\n{log}");
    let file = bag.join("run_0.mcap");
    assert!(
        log.contains("No space left on device") && log.contains(&file.display().to_string()),
        "the error does not say what and where:\n{log}"
    );
    let s = summary(&out.stdout, &log);
    assert!(
        s["error"]
            .as_str()
            .is_some_and(|e| e.contains("No space left")),
        "{s}"
    );
    let topics = s["topics"].as_object().unwrap();
    let written: u64 = topics
        .values()
        .map(|t| t["written"].as_u64().unwrap())
        .sum();
    println!(
        "recorder exit {status}; kept {written} messages in {} B; error: {}",
        std::fs::metadata(&file).map_or(0, |m| m.len()),
        s["error"]
    );
    assert!(written > 500, "{s}");
    for (name, t) in topics {
        let (r, w, d, p) = (
            t["received"].as_u64().unwrap(),
            t["written"].as_u64().unwrap(),
            t["dropped"].as_u64().unwrap(),
            t["paused"].as_u64().unwrap(),
        );
        assert_eq!(r, w + d + p, "{name}: {t}");
    }
    // Already valid: the broken file was cut back to its last complete chunk and given a
    // footer, and metadata.yaml lists it, so the project's reader and both third-party
    // readers open the bag as it is.
    let reader = brake_bag::BagReader::open(&bag).unwrap_or_else(|e| panic!("{e}"));
    let info = reader.info().unwrap();
    assert_eq!(info.message_count(), written);
    let v = third_party_read(&bag);
    for (name, t) in topics {
        let w = t["written"].as_u64().unwrap();
        if w > 0 {
            assert_eq!(v["rosbags"][name].as_u64(), Some(w), "rosbags on {name}");
            assert_eq!(
                v["mcap_ros2"][name].as_u64(),
                Some(w),
                "mcap_ros2 on {name}"
            );
        }
    }
}
