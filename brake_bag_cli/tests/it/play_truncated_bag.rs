//! A bag file cut short while `brake_bag play` is replaying it ends the replay with exit
//! code 1 and an error naming the file and both sizes; the process is not killed by a
//! signal (a memory-mapped reader died of SIGBUS on the first page past the new end).

use brake_test_kit::netns::rerun_test_in_netns;
use std::process::{Command, Stdio};

#[test]
fn a_bag_truncated_during_play_is_an_error_naming_the_file_not_a_signal() {
    // `play` publishes onto DDS.
    if !rerun_test_in_netns(
        module_path!(),
        "a_bag_truncated_during_play_is_an_error_naming_the_file_not_a_signal",
    ) {
        return;
    }
    let tmp = brake_test_kit::nodes::scratch("bag_cli_truncated_play");
    let bag = tmp.path().join("long");
    // Small chunks, so most of the file is still unread when it is cut.
    let opts = brake_bag::WriterOptions {
        chunk_size: brake_bag::WriterOptions::MIN_CHUNK_SIZE,
        compression: brake_bag::Compression::None,
        ..Default::default()
    };
    let mut w = brake_bag::BagWriter::create_with(&bag, &opts).unwrap();
    w.add_topic(
        "/brake/force_demand",
        "brake_msgs/msg/ForceDemand",
        brake_bag::writer::RELIABLE_VOLATILE_10,
    )
    .unwrap();
    // 4 s of messages at 1 kHz (a few hundred kB, many times the reader's 64 KiB buffer):
    // played at rate 1, the cut at 1 s lands mid-replay.
    for k in 0..4000u64 {
        let m = brake_msgs::ForceDemand {
            header: Default::default(),
            force: k as f64,
        };
        let t = k * 1_000_000;
        w.write(
            "/brake/force_demand",
            t,
            t,
            &brake_bag::encode_cdr(&m).unwrap(),
        )
        .unwrap();
    }
    w.finish().unwrap();
    let file = bag.join("long_0.mcap");
    let full = std::fs::metadata(&file).unwrap().len();

    let child = Command::new(env!("CARGO_BIN_EXE_brake_bag"))
        .arg("play")
        .arg(&file)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_secs(1));
    let cut = full / 4;
    std::fs::OpenOptions::new()
        .write(true)
        .open(&file)
        .unwrap()
        .set_len(cut)
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    let code = out
        .status
        .code()
        .unwrap_or_else(|| panic!("play was killed by a signal: {:?}\n{err}", out.status));
    assert_eq!(code, 1, "{err}");
    assert!(err.contains(&file.display().to_string()), "{err}");
    assert!(
        err.contains(&format!("the file shrank from {full} to {cut} bytes")),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
}
