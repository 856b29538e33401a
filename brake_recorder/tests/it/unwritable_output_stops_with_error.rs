//! An output the recorder cannot write — on a read-only mount, or under a regular file —
//! stops it at once with an error naming the path and exit code 1, and leaves nothing
//! half-made behind (private mount and network namespace).

use crate::common::*;
use brake_test_kit::netns::{rerun_test_isolated, Isolation};
use std::time::Duration;

const RO: &str = "/tmp/brake_rec_readonly_mnt";

#[test]
fn unwritable_output_stops_with_an_error_naming_the_path() {
    if !rerun_test_isolated(
        module_path!(),
        "unwritable_output_stops_with_an_error_naming_the_path",
        &Isolation {
            private_mounts: true,
            setup: &format!("mkdir -p {RO} && mount -t tmpfs -o ro,size=64k tmpfs {RO}"),
        },
    ) {
        return;
    }
    let dir = scratch("unwritable");
    let file = dir.join("a_file");
    std::fs::write(&file, "not a directory").unwrap();
    for (bag, why) in [
        (
            std::path::Path::new(RO).join("run"),
            "Read-only file system",
        ),
        (file.join("run"), "Not a directory"),
    ] {
        let mut rec = start_recorder(&dir, &[format!("output:={}", bag.display())]);
        let status = wait_exit(&mut rec, Duration::from_secs(30));
        let out = rec.wait_with_output().unwrap();
        let log = read_log(&dir, "recorder.log");
        let status = status.unwrap_or_else(|| panic!("recorder kept running:\n{log}"));
        assert_eq!(status.code(), Some(1), "{log}");
        assert!(
            log.contains(why) && log.contains(&bag.display().to_string()),
            "the error does not name the path and the reason ({why}):\n{log}"
        );
        assert!(out.stdout.is_empty(), "no summary without a bag");
        assert!(!bag.exists());
        println!("{}: {}", bag.display(), log.lines().last().unwrap_or(""));
    }
}
