//! Every binary of the suite, and every subcommand, answers `--help` (and the binaries
//! `--version`) with exit 0 and usage text,
//! without touching the network or the file system: run inside a network namespace whose
//! only interface (loopback) is down, from an empty working directory that must stay
//! empty. A binary that opened DDS would fail or hang there (caught by the timeout); one
//! that created its output directory would leave it behind.

use brake_test_kit::netns::sibling_binary;
use std::process::Command;

const BINARIES: [&str; 8] = [
    "brake_plant_sim",
    "brake_unit",
    "brake_controller",
    "brake_disturbance",
    "brake_recorder",
    "brake_bag",
    "brake_analysis",
    "brake_launch",
];

/// Runs `binary args` in a namespace with no interface up, in `cwd`, with a time limit.
fn offline(binary: &str, args: &[&str], cwd: &std::path::Path) -> std::process::Output {
    let exe = sibling_binary(binary);
    Command::new("unshare")
        .args(["-n", "timeout", "20"])
        .arg(exe)
        .args(args)
        .current_dir(cwd)
        // Logs would go to stderr; keep them quiet so stdout is the answer alone.
        .env("RUST_LOG", "warn")
        .output()
        .expect("running unshare -n (needs root or user namespaces)")
}

/// Subcommands whose own help must answer too, as `(binary, args, expected text)`.
const SUBCOMMAND_HELP: &[(&str, &[&str], &str)] = &[
    ("brake_bag", &["help"], "Usage: brake_bag"),
    ("brake_bag", &["info", "--help"], "Usage: brake_bag info"),
    ("brake_bag", &["recover", "-h"], "Usage: brake_bag recover"),
    ("brake_bag", &["play", "--help"], "Usage: brake_bag play"),
    (
        "brake_bag",
        &["regress", "--help"],
        "Usage: brake_bag regress",
    ),
    ("brake_bag", &["help", "play"], "Usage: brake_bag play"),
    ("brake_analysis", &["help"], "Usage: brake_analysis"),
    (
        "brake_analysis",
        &["paper", "--help"],
        "Usage: brake_analysis paper",
    ),
    (
        "brake_analysis",
        &["simulate", "--help"],
        "Usage: brake_analysis simulate",
    ),
    (
        "brake_analysis",
        &["linear", "--help"],
        "Usage: brake_analysis linear",
    ),
    (
        "brake_analysis",
        &["bag", "--help"],
        "Usage: brake_analysis bag",
    ),
    (
        "brake_analysis",
        &["help", "bag"],
        "Usage: brake_analysis bag",
    ),
    ("brake_launch", &["node", "--help"], "brake_recorder"),
    ("brake_launch", &["node", "-h"], "brake_plant_sim"),
];

/// Runs one case offline in an empty directory and checks exit 0, the text, and that the
/// directory stayed empty.
fn answers(binary: &str, args: &[&str], want: &str) {
    let cwd = tempfile::tempdir().expect("temporary directory");
    let out = offline(binary, args, cwd.path());
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "`{binary} {args:?}` exited {:?}\n{stdout}\n{stderr}",
        out.status.code()
    );
    assert!(
        stdout.contains(want),
        "`{binary} {args:?}` printed no `{want}`:\n{stdout}\n{stderr}"
    );
    let left: Vec<_> = std::fs::read_dir(cwd.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(left.is_empty(), "`{binary} {args:?}` created {left:?}");
}

#[test]
fn every_binary_answers_help_and_version_offline_without_creating_files() {
    for binary in BINARIES {
        answers(binary, &["--help"], "Usage");
        answers(binary, &["-h"], "Usage");
        answers(binary, &["--version"], env!("CARGO_PKG_VERSION"));
    }
    for (binary, args, want) in SUBCOMMAND_HELP {
        answers(binary, args, want);
    }
}

#[test]
fn a_node_refuses_an_argument_it_does_not_take_and_names_it() {
    let cwd = tempfile::tempdir().unwrap();
    for binary in ["brake_plant_sim", "brake_disturbance", "brake_recorder"] {
        let out = offline(binary, &["scenario.yaml"], cwd.path());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{binary}: {stderr}");
        assert!(
            stderr.contains("`scenario.yaml`") && stderr.contains("--ros-args"),
            "{binary}: {stderr}"
        );
    }
}
