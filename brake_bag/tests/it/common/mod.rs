//! A small bag of brake topics for the reader and recovery tests.

use brake_bag::writer::RELIABLE_VOLATILE_10;
use brake_bag::{encode_cdr, BagWriter};
use brake_msgs::{BrakeState, Header, Time, ValveCommand};
use std::path::{Path, PathBuf};

/// A fresh directory, removed with everything in it when the guard drops.
pub fn temp_dir(tag: &str) -> tempfile::TempDir {
    tempfile::Builder::new()
        .prefix(&format!("brake_bag_{tag}_"))
        .tempdir()
        .unwrap()
}

/// Message `k` of the sample run: a 2 kHz brake state and valve command [ns stamps].
pub fn stamp_ns(k: u64) -> u64 {
    1_000_000_000 + k * 500_000
}

pub fn state(k: u64) -> BrakeState {
    let t = stamp_ns(k);
    BrakeState {
        header: Header {
            stamp: Time {
                sec: (t / 1_000_000_000) as i32,
                nanosec: (t % 1_000_000_000) as u32,
            },
            frame_id: "brake".into(),
        },
        supporting_force: 1570.8 + k as f64,
        friction_coefficient: 0.38,
        pressure: 50e5,
        ..Default::default()
    }
}

/// Writes `n` brake states and `n` valve commands; calls `after_flush(k)` right after the
/// writer flushed the chunk that ended with message `k` (every `flush_every` messages).
pub fn write_sample(
    dir: &Path,
    n: u64,
    flush_every: u64,
    mut after_flush: impl FnMut(u64),
) -> brake_bag::BagSummary {
    let mut w = BagWriter::create(dir).unwrap();
    w.add_topic(
        "/brake/brake_state",
        "brake_msgs/msg/BrakeState",
        RELIABLE_VOLATILE_10,
    )
    .unwrap();
    w.add_topic(
        "/brake/valve_command",
        "brake_msgs/msg/ValveCommand",
        RELIABLE_VOLATILE_10,
    )
    .unwrap();
    for k in 0..n {
        let s = state(k);
        let c = ValveCommand {
            header: s.header.clone(),
            spool_position: 1e-6 * k as f64,
            set_force: 1580.0,
            mode: 0,
        };
        let t = stamp_ns(k);
        w.write("/brake/brake_state", t, t, &encode_cdr(&s).unwrap())
            .unwrap();
        w.write("/brake/valve_command", t, t, &encode_cdr(&c).unwrap())
            .unwrap();
        if (k + 1) % flush_every == 0 {
            w.flush().unwrap();
            after_flush(k);
        }
    }
    w.finish().unwrap()
}

pub fn mcap_file(dir: &Path) -> PathBuf {
    dir.join(format!(
        "{}_0.mcap",
        dir.file_name().unwrap().to_string_lossy()
    ))
}
