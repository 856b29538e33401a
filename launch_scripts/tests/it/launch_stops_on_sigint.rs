//! SIGINT to `brake_launch` mid-run stops every node it started and makes it exit non-zero
//! saying it was interrupted (inside a private network namespace), and the recorder still
//! finalises the bag it had begun.

use crate::common::*;
use brake_test_kit::netns::rerun_test_in_netns;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[test]
fn sigint_stops_every_node() {
    if !rerun_test_in_netns(module_path!(), "sigint_stops_every_node") {
        return;
    }
    let dir = scratch("sigint");
    let run = dir.join("run");
    // The paper run takes tens of seconds: long enough to interrupt it in the middle.
    let mut child = Command::new(env!("CARGO_BIN_EXE_brake_launch"))
        .current_dir(&dir)
        .arg("--scenario")
        .arg(manifest_dir().join("scenarios/paper_steps.yaml"))
        .args(["--run-dir", run.to_str().unwrap()])
        .arg("--params-dir")
        .arg(params_dir())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let mut seen = String::new();
    let deadline = Instant::now() + Duration::from_secs(60);
    while !seen.contains("started /brake:") {
        assert!(Instant::now() < deadline, "no unit started:\n{seen}");
        let line = lines.next().expect("launcher output").unwrap();
        seen += &line;
        seen.push('\n');
    }
    // Let the plant get going, then interrupt the launcher alone (not its process group).
    std::thread::sleep(Duration::from_secs(2));
    let interrupted = Instant::now();
    let pid = nix::unistd::Pid::from_raw(child.id() as i32);
    nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGINT).unwrap();
    for line in lines {
        seen += &line.unwrap();
        seen.push('\n');
    }
    let status = child.wait().unwrap();
    let mut stderr = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut stderr).unwrap();
    assert_eq!(status.code(), Some(1), "{seen}\n{stderr}");
    assert!(stderr.contains("interrupted"), "{stderr}");
    assert!(
        !seen.contains("finished"),
        "the plant was still running:\n{seen}"
    );
    // The nodes stop on SIGINT within the stop timeout (3 s default) plus the poll.
    assert!(
        interrupted.elapsed() < Duration::from_secs(6),
        "{:?}",
        interrupted.elapsed()
    );
    for pid in pids(&seen) {
        assert!(
            !std::path::Path::new(&format!("/proc/{pid}")).exists(),
            "pid {pid} outlived the launcher"
        );
    }
    // The recorder stopped cleanly: its bag opens and holds the first steps.
    let stamps = stamps(&run.join("bag"));
    assert!(
        stamps
            .get("/brake/brake_state")
            .is_some_and(|s| s.len() > 100),
        "{:?}",
        stamps.iter().map(|(k, v)| (k, v.len())).collect::<Vec<_>>()
    );
}
