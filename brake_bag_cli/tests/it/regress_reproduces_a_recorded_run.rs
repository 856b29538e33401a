//! `brake_bag regress` feeds a recorded lockstep run's inputs through the controller
//! offline: with the parameters the run used, every recorded valve command is reproduced
//! exactly; with a changed spool damping it reports where the commands now differ and
//! exits with code 3.

use brake_test_kit::netns::rerun_test_in_netns;

#[test]
fn regress_reproduces_a_recorded_lockstep_run_and_flags_a_changed_law() {
    if !rerun_test_in_netns(
        module_path!(),
        "regress_reproduces_a_recorded_lockstep_run_and_flags_a_changed_law",
    ) {
        return;
    }
    let tmp = brake_test_kit::nodes::scratch("bag_cli_regress");
    let dir = tmp.path().to_path_buf();
    let (bag, summary) = crate::common::record_lockstep_run(&dir, "run");
    let bag = bag.to_str().unwrap();

    let (code, out, err) = crate::common::brake_bag(&["regress", bag, "--json"]);
    assert_eq!(code, 0, "{out}\n{err}\n{summary}");
    let r: serde_json::Value = serde_json::from_str(&out).unwrap();
    let recorded = r["recorded_commands"].as_u64().unwrap();
    assert!(recorded >= 1000, "{r}");
    assert_eq!(r["compared"].as_u64(), Some(recorded), "{r}");
    assert_eq!(r["differing"].as_u64(), Some(0), "{r}");
    // Lockstep is deterministic: the same build answers bit for bit.
    assert_eq!(r["max_spool_difference"].as_f64(), Some(0.0), "{r}");
    assert_eq!(r["rejected_inputs"].as_u64(), Some(0), "{r}");

    // A softer spool damping (1650 -> 1200 N s/m) changes the answer from the first step:
    // the release bias already moves the spool towards the tank edge at zero demand.
    let (code, out, err) = crate::common::brake_bag(&[
        "regress",
        bag,
        "--json",
        "--ros-args",
        "-p",
        "spool.damping:=1200.0",
    ]);
    assert_eq!(code, 3, "{out}\n{err}");
    let r: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert!(r["differing"].as_u64().unwrap() > 100, "{r}");
    assert_eq!(r["first_differences"].as_array().unwrap().len(), 10, "{r}");
    assert_eq!(
        r["first_differences"][0]["stamp_ns"].as_i64(),
        Some(0),
        "{r}"
    );
    // Well above numerical noise: a micrometre-scale change of the spool travel.
    assert!(r["max_spool_difference"].as_f64().unwrap() > 1e-7, "{r}");

    // The text report says where.
    let (code, out, _) =
        crate::common::brake_bag(&["regress", bag, "--ros-args", "-p", "spool.damping:=1200.0"]);
    assert_eq!(code, 3);
    assert!(
        out.contains("DIFFERS") && out.contains("recorded y ="),
        "{out}"
    );
    // A bad parameter is refused with its name.
    let (code, _, err) =
        crate::common::brake_bag(&["regress", bag, "--ros-args", "-p", "spool.damping:=-5.0"]);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("damping"), "{err}");
}
