//! The pure parts of `brake_bag play`: topic selection and remaps, the playback schedule
//! and `/clock` time, QoS taken from the bag, and the raw CDR pass-through that makes a
//! replayed message byte-identical to the recorded one.

use brake_bag_cli::play::{qos_from_bag, Pace, PlayError, RawCdr, Selection};
use brake_msgs::{BrakeState, Header, Time};

#[test]
fn selection_filters_then_remaps() {
    let s = Selection::new(
        vec![],
        Some("^/brake/"),
        Some("diagnostics|clock"),
        &["/brake/brake_state:=/rig/brake_state".into()],
    )
    .unwrap();
    assert!(s.selects("/brake/brake_state"));
    assert!(s.selects("/brake/supporting_force"));
    assert!(!s.selects("/car1/brake_state"));
    assert!(!s.selects("/brake/diagnostics"));
    assert_eq!(s.remap("/brake/brake_state"), "/rig/brake_state");
    assert_eq!(s.remap("/brake/pressure"), "/brake/pressure");
    let only = Selection::new(vec!["/clock".into()], None, None, &[]).unwrap();
    assert!(only.selects("/clock") && !only.selects("/brake/brake_state"));
    assert!(matches!(
        Selection::new(vec![], Some("(["), None, &[]),
        Err(PlayError::Pattern { which: "regex", .. })
    ));
    assert_eq!(
        Selection::new(vec![], None, None, &["a:=/b".into()]).err(),
        Some(PlayError::Remap("a:=/b".into()))
    );
}

#[test]
fn pace_scales_recorded_gaps_and_skips_the_offset() {
    let start = 5_000_000_000u64;
    let p = Pace {
        rate: 2.0,
        start_offset: 0.5,
        looping: false,
    };
    p.validate().unwrap();
    assert_eq!(p.due(start, start + 400_000_000), None);
    assert!((p.due(start, start + 500_000_000).unwrap() - 0.0).abs() < 1e-12);
    // 1.5 s of bag after the offset at twice the speed: 0.75 s.
    assert!((p.due(start, start + 2_000_000_000).unwrap() - 0.75).abs() < 1e-9);
    assert_eq!(p.bag_time_ns(start, 0.75), start + 2_000_000_000);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        let p = Pace {
            rate: bad,
            start_offset: 0.0,
            looping: false,
        };
        assert!(matches!(p.validate(), Err(PlayError::Rate(_))), "{bad}");
    }
    let p = Pace {
        rate: 1.0,
        start_offset: -0.1,
        looping: false,
    };
    assert_eq!(p.validate(), Err(PlayError::StartOffset(-0.1)));
}

#[test]
fn raw_cdr_reproduces_the_recorded_bytes() {
    let m = BrakeState {
        header: Header {
            stamp: Time {
                sec: 12,
                nanosec: 345,
            },
            frame_id: "car1/bogie2/disc3".into(),
        },
        pressure: 49.7e5,
        supporting_force: 1566.25,
        friction_coefficient: 0.355,
        ..Default::default()
    };
    let recorded = brake_bag::encode_cdr(&m).unwrap();
    let raw = RawCdr::from_recorded(&recorded).unwrap();
    let mut again = vec![0x00, 0x01, 0x00, 0x00];
    cdr_encoding::to_writer::<_, byteorder::LittleEndian, _>(&mut again, &raw).unwrap();
    assert_eq!(again, recorded);
    // Big-endian payloads cannot be re-framed as little endian.
    assert_eq!(RawCdr::from_recorded(&[0x00, 0x00, 0, 0, 1, 2]), None);
    assert_eq!(RawCdr::from_recorded(&[0x00]), None);
}

#[test]
fn qos_comes_from_the_bag() {
    use ros2_client::qos::{Durability, History, Reliability};
    let q = qos_from_bag(brake_bag::writer::RELIABLE_VOLATILE_10);
    assert!(matches!(q.reliability, Reliability::Reliable { .. }));
    assert_eq!(q.durability, Durability::Volatile);
    // The recorded depth, raised to the player's 1000 so bursts can be resent.
    assert_eq!(q.history, History::KeepLast { depth: 1000 });
    let q = qos_from_bag("- history: keep_last\n  depth: 1\n  reliability: best_effort\n  durability: transient_local\n");
    assert_eq!(q.reliability, Reliability::BestEffort);
    assert_eq!(q.durability, Durability::TransientLocal);
    assert_eq!(q.history, History::KeepLast { depth: 1000 });
}

#[test]
fn stamp_order_restores_step_order_within_its_window() {
    use brake_bag::BagMessage;
    use brake_bag_cli::play::StampOrder;
    let msg = |topic: &str, stamp: u64| BagMessage {
        topic: topic.into(),
        type_name: String::new(),
        log_time: 0,
        publish_time: stamp,
        data: vec![],
    };
    // Receive order of a lockstep recording: a step's demand ahead of the previous
    // step's feedback.
    let recorded = vec![
        msg("demand", 1),
        msg("force", 1),
        msg("demand", 2),
        msg("demand", 3),
        msg("force", 2),
        msg("pressure", 2),
        msg("force", 3),
    ];
    let got: Vec<(String, u64)> = StampOrder::new(recorded.into_iter().map(Ok), 8)
        .map(|m| m.unwrap())
        .map(|m| (m.topic, m.publish_time))
        .collect();
    let want: Vec<(String, u64)> = [
        ("demand", 1),
        ("force", 1),
        ("demand", 2),
        ("force", 2),
        ("pressure", 2),
        ("demand", 3),
        ("force", 3),
    ]
    .iter()
    .map(|(t, s)| (t.to_string(), *s))
    .collect();
    assert_eq!(got, want);
    // An error ends the stream after what came before it.
    let with_error = vec![
        Ok(msg("a", 2)),
        Ok(msg("b", 1)),
        Err(brake_bag::BagError::Decode("cut".into())),
    ];
    let got: Vec<_> = StampOrder::new(with_error.into_iter(), 8).collect();
    assert_eq!(got.len(), 3);
    assert_eq!(got[0].as_ref().unwrap().publish_time, 1);
    assert!(got[2].is_err());
}
