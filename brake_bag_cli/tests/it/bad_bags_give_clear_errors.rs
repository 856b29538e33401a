//! Every `brake_bag` command given a missing, non-MCAP, truncated or corrupted bag exits
//! with code 1 and a message naming the file and what is wrong; never a panic. Bad options
//! are usage errors (code 2) or name the option.

use brake_test_kit::netns::rerun_test_in_netns;

#[test]
fn bad_bags_and_options_give_clear_errors_and_exit_codes() {
    // `play` opens the bag before DDS, but run where DDS could not leak anyway.
    if !rerun_test_in_netns(
        module_path!(),
        "bad_bags_and_options_give_clear_errors_and_exit_codes",
    ) {
        return;
    }
    let tmp = brake_test_kit::nodes::scratch("bag_cli_bad");
    let dir = tmp.path().to_path_buf();
    let text = dir.join("notes.mcap");
    std::fs::write(&text, "not a bag\n").unwrap();
    let good = dir.join("good");
    let mut w = brake_bag::BagWriter::create(&good).unwrap();
    w.add_topic(
        "/brake/force_demand",
        "brake_msgs/msg/ForceDemand",
        brake_bag::writer::RELIABLE_VOLATILE_10,
    )
    .unwrap();
    for k in 0..500u64 {
        let m = brake_msgs::ForceDemand {
            header: Default::default(),
            force: k as f64,
        };
        w.write(
            "/brake/force_demand",
            k,
            k,
            &brake_bag::encode_cdr(&m).unwrap(),
        )
        .unwrap();
    }
    w.finish().unwrap();
    let file = good.join("good_0.mcap");
    let bytes = std::fs::read(&file).unwrap();
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let missing = dir.join("nowhere");

    let cases: [(&std::path::Path, &str); 3] = [
        (&text, "not an MCAP file"),
        (&cut, "brake_bag recover"),
        (&missing, "No such file"),
    ];
    for (path, why) in cases {
        let p = path.to_str().unwrap();
        for args in [vec!["info", p], vec!["play", p], vec!["regress", p]] {
            let (code, out, err) = crate::common::brake_bag(&args);
            assert_eq!(code, 1, "{args:?}: {out}\n{err}");
            assert!(err.contains(p) && err.contains(why), "{args:?}: {err}");
            assert!(!err.contains("panicked"), "{args:?}: {err}");
        }
    }
    // The good bag: info works, and regress says what is missing for a comparison.
    let (code, out, err) = crate::common::brake_bag(&["info", file.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        out.contains("/brake/force_demand") && out.contains("500 msgs"),
        "{out}"
    );
    let (code, _, err) = crate::common::brake_bag(&["regress", good.to_str().unwrap()]);
    assert_eq!(code, 1);
    assert!(err.contains("valve_command"), "{err}");
    // recover of the cut file works; of the text file it refuses.
    let (code, out, err) = crate::common::brake_bag(&[
        "recover",
        cut.to_str().unwrap(),
        dir.join("rec").to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("\"messages\""), "{out}");
    let (code, _, err) = crate::common::brake_bag(&[
        "recover",
        text.to_str().unwrap(),
        dir.join("rec2").to_str().unwrap(),
    ]);
    assert_eq!(code, 1);
    assert!(err.contains("not an MCAP file"), "{err}");
    // Options.
    let g = good.to_str().unwrap();
    for (args, why) in [
        (vec!["play", g, "--rate", "0"], "--rate"),
        (vec!["play", g, "--rate", "nan"], "--rate"),
        (vec!["play", g, "--start-offset=-1"], "--start-offset"),
        (vec!["play", g, "--regex", "(["], "--regex"),
        (vec!["play", g, "--delay=-1"], "--delay"),
        (vec!["play", g, "--wait-timeout", "inf"], "--wait-timeout"),
        (
            vec!["play", g, "--answer-topic", "/a", "--answer-timeout", "nan"],
            "--answer-timeout",
        ),
        (vec!["play", g, "--clock", "0"], "--clock"),
        (vec!["play", g, "--remap", "brake_state"], "--remap"),
        (
            vec!["play", g, "--topics", "/nope"],
            "no topic of the bag is selected",
        ),
        (vec!["regress", g, "--tolerance=-1"], "--tolerance"),
    ] {
        let (code, _, err) = crate::common::brake_bag(&args);
        assert_eq!(code, 1, "{args:?}: {err}");
        assert!(err.contains(why), "{args:?}: {err}");
    }
    let (code, _, err) = crate::common::brake_bag(&["play"]);
    assert_eq!(code, 2, "{err}");
    let (code, _, err) = crate::common::brake_bag(&["frobnicate"]);
    assert_eq!(code, 2, "{err}");
}
