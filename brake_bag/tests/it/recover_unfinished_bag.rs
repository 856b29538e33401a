//! A bag whose writer was killed (no summary, no footer, maybe a cut chunk) is recovered
//! into a complete bag holding every message up to the last flush.

use brake_bag::{BagError, BagReader};

/// The bytes on disk right after flush `k` are what a SIGKILL at that moment leaves.
#[test]
fn killed_after_a_flush_keeps_every_flushed_message() {
    let tmp = crate::common::temp_dir("recover");
    let dir = tmp.path().to_path_buf();
    let live = dir.join("live");
    let file = crate::common::mcap_file(&live);
    let mut snapshots = Vec::new();
    crate::common::write_sample(&live, 1000, 200, |k| {
        snapshots.push((k, std::fs::read(&file).unwrap()));
    });
    for (k, bytes) in &snapshots[..snapshots.len() - 1] {
        let killed = dir.join(format!("killed_{k}.mcap"));
        // Unflushed bytes of the next chunk would sit in the process's buffer; a torn
        // write can leave part of one on disk, simulated by appending a record header.
        let mut torn = bytes.clone();
        torn.extend_from_slice(&[0x06, 0xff, 0x00, 0x00]);
        std::fs::write(&killed, &torn).unwrap();
        let e = BagReader::open(&killed).err().unwrap();
        assert!(matches!(e, BagError::Truncated { .. }), "{e}");

        let out = dir.join(format!("recovered_{k}"));
        let report = brake_bag::recover(&killed, &out).unwrap();
        let flushed = k + 1;
        assert_eq!(report.topics["/brake/brake_state"], flushed);
        assert_eq!(report.topics["/brake/valve_command"], flushed);
        assert_eq!(report.last_log_time, crate::common::stamp_ns(*k));
        assert_eq!(report.damaged.len(), 1, "{:?}", report.damaged);

        let r = BagReader::open(&out).unwrap();
        let states: Vec<brake_msgs::BrakeState> = r
            .messages()
            .map(|m| m.unwrap())
            .filter(|m| m.topic == "/brake/brake_state")
            .map(|m| brake_bag::decode_cdr(&m.data).unwrap())
            .collect();
        assert_eq!(states.len() as u64, flushed);
        for (i, s) in states.iter().enumerate() {
            assert_eq!(s, &crate::common::state(i as u64));
        }
        let meta = std::fs::read_to_string(out.join("metadata.yaml")).unwrap();
        assert!(
            meta.contains(&format!("message_count: {}", 2 * flushed)),
            "{meta}"
        );
    }
}

#[test]
fn a_cut_inside_a_chunk_keeps_the_chunks_before_it() {
    let tmp = crate::common::temp_dir("recover_cut");
    let dir = tmp.path().to_path_buf();
    let good = dir.join("good");
    crate::common::write_sample(&good, 1000, 100, |_| {});
    let bytes = std::fs::read(crate::common::mcap_file(&good)).unwrap();
    let mut last = 0;
    // Cutting later never keeps fewer messages.
    for frac in [0.2, 0.4, 0.6, 0.8] {
        let cut = dir.join(format!("cut_{frac}.mcap"));
        std::fs::write(&cut, &bytes[..(bytes.len() as f64 * frac) as usize]).unwrap();
        let out = dir.join(format!("out_{frac}"));
        let report = brake_bag::recover(&cut, &out).unwrap();
        let n = report.message_count();
        assert!(n >= last && n < 2000, "cut at {frac}: {n} after {last}");
        assert_eq!(n % 200, 0, "whole 100-step chunks only: {n}");
        last = n;
        assert_eq!(
            BagReader::open(&out)
                .unwrap()
                .info()
                .unwrap()
                .message_count(),
            n
        );
    }
    assert!(last > 0);
    // A finished bag recovers whole, with nothing reported damaged.
    let report = brake_bag::recover(&good, &dir.join("whole")).unwrap();
    assert_eq!(report.message_count(), 2000);
    assert!(report.damaged.is_empty(), "{:?}", report.damaged);
    // Not MCAP at all is not "recovered" into an empty bag.
    let text = dir.join("text.mcap");
    std::fs::write(&text, "hello").unwrap();
    assert!(matches!(
        brake_bag::recover(&text, &dir.join("x")),
        Err(BagError::NotMcap { .. })
    ));
}
