//! `brake_launch --help`, `-h`, `--version` and `brake_launch node --help` print their text
//! and exit 0 without starting a node or creating a file (run inside a private network
//! namespace all the same, in case they ever did open DDS); usage errors exit 2.

use brake_test_kit::netns::rerun_test_in_netns;
use std::process::Command;

#[test]
fn help_and_version_exit_zero_and_create_nothing() {
    if !rerun_test_in_netns(
        module_path!(),
        "help_and_version_exit_zero_and_create_nothing",
    ) {
        return;
    }
    let dir = std::env::temp_dir().join(format!("brake_launch_help_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for (flag, wanted) in [
        (&["--help"][..], "--run-dir"),
        (&["-h"], "--units"),
        (&["--version"], env!("CARGO_PKG_VERSION")),
        (&["node", "--help"], "brake_recorder"),
        (&["node", "-h"], "brake_plant_sim"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_brake_launch"))
            .args(flag)
            .current_dir(&dir)
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{flag:?}: {}", out.status);
        assert!(stdout.contains(wanted), "{flag:?}:\n{stdout}");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().flatten().collect();
        assert!(left.is_empty(), "{flag:?} created {left:?}");
    }
    for (bad, named) in [
        (&["--units", "0"][..], "--units"),
        (&["node"], "name a node"),
        (&["node", "brake_nope"], "unknown node `brake_nope`"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_brake_launch"))
            .args(bad)
            .current_dir(&dir)
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(2), "{bad:?}: a usage error");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(named), "{bad:?}: {err}");
        assert!(std::fs::read_dir(&dir).unwrap().next().is_none());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
