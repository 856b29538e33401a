//! `--help`, `-h` and `--version`, of the command and of every subcommand, print usage text
//! and exit 0 without opening DDS or writing anything (run in an empty working directory,
//! inside a loopback-only namespace in case a regression starts a node).

use brake_test_kit::netns::rerun_test_in_netns;
use std::process::Command;

#[test]
fn help_and_version_exit_0_and_create_nothing() {
    if !rerun_test_in_netns(module_path!(), "help_and_version_exit_0_and_create_nothing") {
        return;
    }
    let cwd = tempfile::tempdir().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (&["--help"], "Usage: brake_bag"),
        (&["-h"], "Usage: brake_bag"),
        (
            &["--version"],
            concat!("brake_bag ", env!("CARGO_PKG_VERSION")),
        ),
        (&["help"], "Usage: brake_bag"),
        (&["info", "--help"], "Usage: brake_bag info"),
        (&["recover", "-h"], "Usage: brake_bag recover"),
        (&["play", "--help"], "Usage: brake_bag play"),
        (&["regress", "--help"], "Usage: brake_bag regress"),
        (&["help", "play"], "Usage: brake_bag play"),
    ];
    for (args, expect) in cases {
        let o = Command::new(env!("CARGO_BIN_EXE_brake_bag"))
            .args(*args)
            .current_dir(cwd.path())
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert_eq!(
            o.status.code(),
            Some(0),
            "{args:?}\n{stdout}\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(stdout.contains(expect), "{args:?}: {stdout}");
    }
    let left: Vec<_> = std::fs::read_dir(cwd.path()).unwrap().collect();
    assert!(left.is_empty(), "help created files: {left:?}");
}
