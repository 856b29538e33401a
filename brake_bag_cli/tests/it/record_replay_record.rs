//! Record -> replay -> record: a lockstep run's bag played back onto DDS and recorded again
//! gives the same messages on every topic: identical CDR payloads (so identical header
//! stamps) in the same order, and identical source times (`publish_time`).

use brake_bag::BagReader;
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::Procs;
use std::collections::BTreeMap;

/// Per topic: (publish_time, payload) in recorded order.
fn messages(bag: &std::path::Path) -> BTreeMap<String, Vec<(u64, Vec<u8>)>> {
    let mut m: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for msg in BagReader::open(bag).unwrap().messages() {
        let msg = msg.unwrap();
        m.entry(msg.topic)
            .or_default()
            .push((msg.publish_time, msg.data));
    }
    m
}

#[test]
fn a_replayed_bag_records_to_the_same_payloads_and_stamps() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_replayed_bag_records_to_the_same_payloads_and_stamps",
    ) {
        return;
    }
    let tmp = brake_test_kit::nodes::scratch("bag_cli_rrr");
    let dir = tmp.path().to_path_buf();
    let (first, summary) = crate::common::record_lockstep_run(&dir, "first");
    let original = messages(&first);
    let steps = original["/brake/supporting_force"].len();
    assert!(steps >= 1000, "{summary}");

    let second = dir.join("second");
    let mut recorder = Procs::from(vec![crate::common::start_recorder(
        &dir,
        &second,
        "recorder_b",
    )]);
    let played = crate::common::play(&dir, "play", &first, &["--wait-for-subscribers", "1"]);
    std::thread::sleep(std::time::Duration::from_millis(500));
    let summary2 = crate::common::stop_recorder(&dir, "recorder_b", &mut recorder.0[0]);
    let replayed = messages(&second);

    for (topic, msgs) in &original {
        let got = replayed.get(topic).map_or(&[][..], |v| &v[..]);
        assert_eq!(
            played["published"][topic].as_u64().unwrap_or(0),
            msgs.len() as u64,
            "{topic}: player published"
        );
        assert_eq!(got.len(), msgs.len(), "{topic}: {summary2}");
        for (k, (a, b)) in msgs.iter().zip(got).enumerate() {
            assert_eq!(a.0, b.0, "{topic} message {k}: publish_time");
            assert_eq!(a.1, b.1, "{topic} message {k}: payload");
        }
    }
    assert_eq!(
        replayed.keys().collect::<Vec<_>>(),
        original.keys().collect::<Vec<_>>()
    );
    println!(
        "record->replay->record: {} topics, {} messages identical",
        original.len(),
        original.values().map(Vec::len).sum::<usize>()
    );
}
