//! Usage errors of `brake_launch` exit 2, name what was wrong and create nothing (its
//! `--help` and `--version` are checked with every other binary's in brake_test_kit).

use brake_test_kit::netns::rerun_test_in_netns;
use std::process::Command;

#[test]
fn usage_errors_exit_2_name_the_argument_and_create_nothing() {
    if !rerun_test_in_netns(
        module_path!(),
        "usage_errors_exit_2_name_the_argument_and_create_nothing",
    ) {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    for (bad, named) in [
        (&["--units", "0"][..], "--units"),
        (&["node"], "name a node"),
        (&["node", "brake_nope"], "unknown node `brake_nope`"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_brake_launch"))
            .args(bad)
            .current_dir(dir)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{bad:?}: a usage error");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(named), "{bad:?}: {err}");
        assert!(std::fs::read_dir(dir).unwrap().next().is_none());
    }
}
