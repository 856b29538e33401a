//! A non-MCAP, empty, truncated or corrupted file is reported as such with its path, never
//! a panic; any cut or flipped byte anywhere in a bag gives either the messages or an error.

use brake_bag::{BagError, BagReader};
use proptest::prelude::*;

fn open_and_read(path: &std::path::Path) -> Result<u64, BagError> {
    let r = BagReader::open(path)?;
    let mut n = 0;
    for m in r.messages() {
        m?;
        n += 1;
    }
    r.info()?;
    Ok(n)
}

#[test]
fn a_good_bag_reads_back_whole() {
    let tmp = crate::common::temp_dir("good");
    let dir = tmp.path().join("run");
    let summary = crate::common::write_sample(&dir, 400, 100, |_| {});
    let r = BagReader::open(&dir).unwrap();
    let info = r.info().unwrap();
    assert_eq!(info.message_count(), 800);
    assert_eq!(info.profile, "ros2");
    assert_eq!(info.compression, "zstd");
    let st = &info.topics["/brake/brake_state"];
    assert_eq!(st.type_name, "brake_msgs/msg/BrakeState");
    assert_eq!(st.count, summary.topics["/brake/brake_state"].1);
    // 2 kHz stamps: 399 intervals of 0.5 ms.
    assert!((st.rate_hz() - 2000.0).abs() < 1e-6, "{}", st.rate_hz());
    assert!((info.duration_s() - 0.1995).abs() < 1e-9);
    assert!(st.offered_qos_profiles.contains("reliability: reliable"));
    let first: brake_msgs::BrakeState = brake_bag::decode_cdr(
        &r.messages()
            .find(|m| m.as_ref().unwrap().topic == "/brake/brake_state")
            .unwrap()
            .unwrap()
            .data,
    )
    .unwrap();
    assert_eq!(first, crate::common::state(0));
    // The .mcap file alone opens as well.
    assert_eq!(open_and_read(&crate::common::mcap_file(&dir)).unwrap(), 800);
}

#[test]
fn each_kind_of_bad_file_is_named() {
    let tmp = crate::common::temp_dir("bad");
    let dir = tmp.path().to_path_buf();
    let good = dir.join("good");
    crate::common::write_sample(&good, 200, 50, |_| {});
    let bytes = std::fs::read(crate::common::mcap_file(&good)).unwrap();

    let text = dir.join("notes.mcap");
    std::fs::write(&text, "this is a text file, not a bag\n").unwrap();
    let e = BagReader::open(&text).err().unwrap();
    assert!(matches!(e, BagError::NotMcap { .. }), "{e}");
    assert!(e.to_string().contains("notes.mcap"), "{e}");

    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    assert!(matches!(
        BagReader::open(&empty).err().unwrap(),
        BagError::NotMcap { .. }
    ));

    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let e = BagReader::open(&cut).err().unwrap();
    assert!(matches!(e, BagError::Truncated { .. }), "{e}");
    assert!(e.to_string().contains("brake_bag recover"), "{e}");

    // A flipped byte inside the second chunk's compressed records: the chunk CRC catches it.
    let chunk = &mcap::Summary::read(&bytes).unwrap().unwrap().chunk_indexes[1];
    let mut flipped = bytes.clone();
    flipped[(chunk.chunk_start_offset + chunk.chunk_length / 2) as usize] ^= 0x5a;
    let bad = dir.join("flipped.mcap");
    std::fs::write(&bad, &flipped).unwrap();
    let e = open_and_read(&bad).err().unwrap();
    assert!(
        matches!(e, BagError::Corrupt { .. } | BagError::Truncated { .. }),
        "{e}"
    );

    let missing = dir.join("nowhere");
    assert!(matches!(
        BagReader::open(&missing).err().unwrap(),
        BagError::Io { .. }
    ));
    let no_bag = dir.join("emptydir");
    std::fs::create_dir_all(&no_bag).unwrap();
    assert!(matches!(
        BagReader::open(&no_bag).err().unwrap(),
        BagError::NotABag { .. }
    ));
}

fn sample_bytes() -> &'static [u8] {
    static BYTES: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    BYTES.get_or_init(|| {
        let tmp = crate::common::temp_dir("prop");
        let dir = tmp.path().join("run");
        crate::common::write_sample(&dir, 120, 40, |_| {});
        std::fs::read(crate::common::mcap_file(&dir)).unwrap()
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Cutting the file anywhere or overwriting a few bytes never panics: open, iterate and
    /// info either succeed or return an error.
    #[test]
    fn damage_anywhere_is_an_error_not_a_panic(
        cut in 0usize..=1,
        at in 0.0f64..1.0,
        edits in proptest::collection::vec((0.0f64..1.0, any::<u8>()), 0..4),
    ) {
        let mut b = sample_bytes().to_vec();
        for (pos, v) in edits {
            let i = ((b.len() - 1) as f64 * pos) as usize;
            b[i] = v;
        }
        if cut == 1 {
            b.truncate((b.len() as f64 * at) as usize);
        }
        let tmp = crate::common::temp_dir("prop_case");
        let dir = tmp.path().to_path_buf();
        let path = dir.join("case.mcap");
        std::fs::write(&path, &b).unwrap();
        let _ = open_and_read(&path);
        let out = dir.join("recovered");
        let _ = brake_bag::recover(&path, &out);
    }
}
