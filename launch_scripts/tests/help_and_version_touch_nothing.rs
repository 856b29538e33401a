//! `brake_launch --help`, `-h` and `--version` print their text and exit 0 without starting
//! a node or creating a file (run inside a private network namespace all the same, in case
//! they ever did open DDS).

use brake_node::netns::rerun_test_in_netns;
use std::process::Command;

#[test]
fn help_and_version_exit_zero_and_create_nothing() {
    if !rerun_test_in_netns("help_and_version_exit_zero_and_create_nothing") {
        return;
    }
    let dir = std::env::temp_dir().join(format!("brake_launch_help_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for (flag, wanted) in [
        ("--help", "--run-dir"),
        ("-h", "--units"),
        ("--version", env!("CARGO_PKG_VERSION")),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_brake_launch"))
            .arg(flag)
            .current_dir(&dir)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{flag}: {}", out.status);
        assert!(stdout.contains(wanted), "{flag}:\n{stdout}");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().collect();
        assert!(left.is_empty(), "{flag} created {left:?}");
    }
    let bad = Command::new(env!("CARGO_BIN_EXE_brake_launch"))
        .args(["--units", "0"])
        .current_dir(&dir)
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2), "a usage error");
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--units"));
    assert!(std::fs::read_dir(&dir).unwrap().next().is_none());
    let _ = std::fs::remove_dir_all(&dir);
}
