//! Every binary of the suite answers `--help` and `--version` with exit 0 and usage text,
//! without touching the network or the file system: run inside a network namespace whose
//! only interface (loopback) is down, from an empty working directory that must stay
//! empty. A binary that opened DDS would fail or hang there (caught by the timeout); one
//! that created its output directory would leave it behind.

use brake_test_kit::netns::sibling_binary;
use std::process::Command;

const BINARIES: [&str; 7] = [
    "brake_plant_sim",
    "brake_controller",
    "brake_disturbance",
    "brake_recorder",
    "brake_bag",
    "brake_analysis",
    "brake_launch",
];

/// Runs `binary args` in a namespace with no interface up, in `cwd`, with a time limit.
fn offline(binary: &str, arg: &str, cwd: &std::path::Path) -> std::process::Output {
    let exe = sibling_binary(binary);
    Command::new("unshare")
        .args(["-n", "timeout", "20"])
        .arg(exe)
        .arg(arg)
        .current_dir(cwd)
        // Logs would go to stderr; keep them quiet so stdout is the answer alone.
        .env("RUST_LOG", "warn")
        .output()
        .expect("running unshare -n (needs root or user namespaces)")
}

#[test]
fn every_binary_answers_help_and_version_offline_without_creating_files() {
    for binary in BINARIES {
        let cwd = tempfile::tempdir().expect("temporary directory");
        for (arg, want) in [
            ("--help", "Usage"),
            ("-h", "Usage"),
            ("--version", env!("CARGO_PKG_VERSION")),
        ] {
            let out = offline(binary, arg, cwd.path());
            let stdout = String::from_utf8_lossy(&out.stdout);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert!(
                out.status.success(),
                "`{binary} {arg}` exited {:?}\n{stdout}\n{stderr}",
                out.status.code()
            );
            assert!(
                stdout.contains(want),
                "`{binary} {arg}` printed no `{want}`:\n{stdout}\n{stderr}"
            );
        }
        let left: Vec<_> = std::fs::read_dir(cwd.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert!(left.is_empty(), "`{binary} --help` created {left:?}");
    }
}

#[test]
fn a_node_refuses_an_argument_it_does_not_take_and_names_it() {
    let cwd = tempfile::tempdir().unwrap();
    for binary in ["brake_plant_sim", "brake_disturbance", "brake_recorder"] {
        let out = offline(binary, "scenario.yaml", cwd.path());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{binary}: {stderr}");
        assert!(
            stderr.contains("`scenario.yaml`") && stderr.contains("--ros-args"),
            "{binary}: {stderr}"
        );
    }
}
