//! Bad bags give errors that say what is wrong and where, never a panic: missing paths,
//! non-MCAP files, truncated and corrupted files, bags without `brake_state`, undecodable
//! messages, too few samples.

use brake_analysis::experiments::Setup;
use brake_analysis::recorded::{RecordedError, RecordedRun};
use brake_bag::writer::RELIABLE_VOLATILE_10;
use brake_bag::{encode_cdr, BagError, BagWriter};
use brake_msgs::{BrakeState, ForceDemand, Header, Time};
use brake_plant_sim::disturbance::Profile;
use brake_plant_sim::scenario::Scenario;
use std::path::{Path, PathBuf};

fn err(path: &Path) -> RecordedError {
    match RecordedRun::from_bag(path, None) {
        Ok(r) => panic!("{} read as a run of {} samples", path.display(), r.len()),
        Err(e) => e,
    }
}

/// A good bag of 0.1 s and the path of its .mcap file.
fn good_bag(name: &str) -> (crate::common::TmpPath, PathBuf) {
    let setup = Setup::default();
    let sc = Scenario::with_demand(
        "short",
        0.1,
        Profile::Step {
            time: 0.01,
            before: 0.0,
            after: setup.demand_for_bar(20.0),
        },
        setup.mu0,
    );
    let dir = crate::common::tmp(name);
    crate::common::write_split_bag(&dir, &setup, &sc, &["/brake"], true);
    let file = dir.join(format!(
        "{name}_0.mcap",
        name = dir.file_name().unwrap().to_string_lossy()
    ));
    (dir, file)
}

#[test]
fn missing_empty_and_foreign_files() {
    let missing = crate::common::tmp("missing");
    let e = err(&missing);
    assert!(
        matches!(e, RecordedError::Bag(BagError::Io { .. })),
        "{e:?}"
    );
    assert!(
        e.to_string().contains(&missing.display().to_string()),
        "{e}"
    );

    let empty = crate::common::tmp("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let e = err(&empty);
    assert!(
        matches!(e, RecordedError::Bag(BagError::NotABag { .. })),
        "{e:?}"
    );

    let text = crate::common::tmp("text.mcap");
    std::fs::write(&text, "name: not a bag\n").unwrap();
    let e = err(&text);
    assert!(
        matches!(e, RecordedError::Bag(BagError::NotMcap { .. })),
        "{e:?}"
    );
    assert!(e.to_string().contains("not an MCAP file"), "{e}");
}

#[test]
fn truncated_and_corrupted_files() {
    let (_dir, file) = good_bag("damaged");
    let bytes = std::fs::read(&file).unwrap();
    assert!(RecordedRun::from_bag(&file, None).is_ok());

    let cut = crate::common::tmp("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = err(&cut);
    assert!(
        matches!(e, RecordedError::Bag(BagError::Truncated { .. })),
        "{e:?}"
    );

    // Flip bytes inside the (compressed) chunk data: the chunk CRC or the decompression
    // fails, at open or while iterating.
    let mut bad = bytes.clone();
    let mid = bad.len() / 3;
    for b in &mut bad[mid..mid + 64] {
        *b ^= 0x5a;
    }
    let flipped = crate::common::tmp("flipped.mcap");
    std::fs::write(&flipped, &bad).unwrap();
    let e = err(&flipped);
    assert!(
        matches!(e, RecordedError::Bag(BagError::Corrupt { .. })),
        "{e:?}"
    );
    assert!(e.to_string().contains("flipped.mcap"), "{e}");
}

fn stamped(k: i64) -> Header {
    Header {
        stamp: Time {
            sec: 0,
            nanosec: (k * 50_000) as u32,
        },
        frame_id: String::new(),
    }
}

#[test]
fn bag_without_brake_state_says_so() {
    let dir = crate::common::tmp("nostate");
    let mut bag = BagWriter::create(&dir).unwrap();
    bag.add_topic(
        "/brake/force_demand",
        "brake_msgs/msg/ForceDemand",
        RELIABLE_VOLATILE_10,
    )
    .unwrap();
    for k in 0..10 {
        let m = ForceDemand {
            header: stamped(k),
            force: 100.0,
        };
        bag.write(
            "/brake/force_demand",
            k as u64,
            k as u64,
            &encode_cdr(&m).unwrap(),
        )
        .unwrap();
    }
    bag.finish().unwrap();
    let e = err(&dir);
    assert!(matches!(e, RecordedError::NoBrakeState { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("brake_state") && msg.contains("/brake/force_demand"),
        "{msg}"
    );
    // Asking for the namespace explicitly says the same.
    let e = RecordedRun::from_bag(&dir, Some("/brake")).unwrap_err();
    assert!(matches!(e, RecordedError::NoBrakeState { .. }), "{e:?}");
}

#[test]
fn undecodable_message_is_named_by_topic_and_index() {
    let dir = crate::common::tmp("garbage");
    let mut bag = BagWriter::create(&dir).unwrap();
    bag.add_topic(
        "/brake/brake_state",
        "brake_msgs/msg/BrakeState",
        RELIABLE_VOLATILE_10,
    )
    .unwrap();
    bag.add_topic(
        "/brake/force_demand",
        "brake_msgs/msg/ForceDemand",
        RELIABLE_VOLATILE_10,
    )
    .unwrap();
    let good = encode_cdr(&BrakeState {
        header: stamped(0),
        ..Default::default()
    })
    .unwrap();
    bag.write("/brake/brake_state", 1, 1, &good).unwrap();
    // A CDR header and a few bytes: far too short for a BrakeState.
    bag.write("/brake/brake_state", 2, 2, &[0, 1, 0, 0, 7, 7, 7])
        .unwrap();
    bag.finish().unwrap();
    let e = err(&dir);
    assert!(matches!(e, RecordedError::Decode { index: 1, .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("/brake/brake_state") && msg.contains("message 1"),
        "{msg}"
    );
}

#[test]
fn one_sample_or_no_demand_is_not_a_run() {
    let dir = crate::common::tmp("single");
    let mut bag = BagWriter::create(&dir).unwrap();
    bag.add_topic(
        "/brake/brake_state",
        "brake_msgs/msg/BrakeState",
        RELIABLE_VOLATILE_10,
    )
    .unwrap();
    let m = encode_cdr(&BrakeState {
        header: stamped(0),
        ..Default::default()
    })
    .unwrap();
    // The same stamp twice is one sample (a repeat).
    bag.write("/brake/brake_state", 1, 1, &m).unwrap();
    bag.write("/brake/brake_state", 2, 2, &m).unwrap();
    bag.finish().unwrap();
    let e = err(&dir);
    assert!(
        matches!(e, RecordedError::TooFewSamples { count: 1, .. }),
        "{e:?}"
    );

    let dir = crate::common::tmp("nodemand");
    let mut bag = BagWriter::create(&dir).unwrap();
    bag.add_topic(
        "/brake/brake_state",
        "brake_msgs/msg/BrakeState",
        RELIABLE_VOLATILE_10,
    )
    .unwrap();
    for k in 0..5 {
        let m = encode_cdr(&BrakeState {
            header: stamped(k),
            ..Default::default()
        })
        .unwrap();
        bag.write("/brake/brake_state", k as u64, k as u64, &m)
            .unwrap();
    }
    bag.finish().unwrap();
    let e = err(&dir);
    assert!(matches!(e, RecordedError::NoDemand { .. }), "{e:?}");
    assert!(e.to_string().contains("/brake/force_demand"), "{e}");
}
