//! `--help`, `-h` and `--version`, of the command and of every subcommand, print usage text
//! and exit 0 without writing anything (run in an empty working directory that must stay
//! empty).

use std::process::Command;

#[test]
fn help_and_version_exit_0_and_create_nothing() {
    let cwd = tempfile::tempdir().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (&["--help"], "Usage: brake_analysis"),
        (&["-h"], "Usage: brake_analysis"),
        (
            &["--version"],
            concat!("brake_analysis ", env!("CARGO_PKG_VERSION")),
        ),
        (&["help"], "Usage: brake_analysis"),
        (&["paper", "--help"], "Usage: brake_analysis paper"),
        (&["paper", "-h"], "Usage: brake_analysis paper"),
        (&["simulate", "--help"], "Usage: brake_analysis simulate"),
        (&["linear", "--help"], "Usage: brake_analysis linear"),
        (&["bag", "--help"], "Usage: brake_analysis bag"),
        (&["help", "bag"], "Usage: brake_analysis bag"),
    ];
    for (args, expect) in cases {
        let o = Command::new(env!("CARGO_BIN_EXE_brake_analysis"))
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

#[test]
fn an_unknown_subcommand_is_a_usage_error() {
    let o = Command::new(env!("CARGO_BIN_EXE_brake_analysis"))
        .arg("frobnicate")
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("frobnicate"));
}
