//! Running the node suite in lockstep with a recorder, for the replay tests. Call only
//! inside the test's private network namespace.

use brake_test_kit::netns::sibling_binary;
use brake_test_kit::nodes::{interrupt, Procs};
use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub const SCENARIO: &str = "
name: replay_check
duration: 0.05
demand: {steps: {points: [[0.0, 0.0], [0.005, 1570.8], [0.03, 942.5]]}}
friction: {ramp: {start_time: 0.0, duration: 0.05, from: 0.38, to: 0.34}}
suspension_travel: {sinusoid: {offset: 0.0, amplitude: 0.003, frequency: 40.0}}
";

pub fn log(dir: &Path, name: &str) -> std::fs::File {
    std::fs::File::create(dir.join(format!("{name}.log"))).unwrap()
}

pub fn tail(dir: &Path, name: &str) -> String {
    let s = std::fs::read_to_string(dir.join(format!("{name}.log"))).unwrap_or_default();
    let lines: Vec<&str> = s.lines().collect();
    format!(
        "--- {name}\n{}",
        lines[lines.len().saturating_sub(20)..].join("\n")
    )
}

/// Starts a recorder writing `bag`; it prints its JSON summary on stdout when stopped.
pub fn start_recorder(dir: &Path, bag: &Path, name: &str) -> Child {
    Command::new(sibling_binary("brake_recorder"))
        .args([
            "--ros-args",
            "-r",
            &format!("__node:={name}"),
            "-p",
            &format!("output:={}", bag.display()),
        ])
        .stdout(Stdio::piped())
        .stderr(log(dir, name))
        .spawn()
        .unwrap()
}

/// SIGINT, then the recorder's summary line. A recorder that does not stop within 20 s
/// (it finishes the bag in well under one) is killed and fails the test.
pub fn stop_recorder(dir: &Path, name: &str, rec: &mut Child) -> serde_json::Value {
    let status = interrupt(rec, Duration::from_secs(20));
    assert!(
        status.is_some_and(|s| s.success()),
        "recorder did not stop cleanly on SIGINT: {status:?}\n{}",
        tail(dir, name)
    );
    let mut out = String::new();
    rec.stdout
        .take()
        .expect("start_recorder pipes stdout")
        .read_to_string(&mut out)
        .unwrap();
    serde_json::from_str(out.trim())
        .unwrap_or_else(|e| panic!("recorder summary: {e}\n{}", tail(dir, name)))
}

/// Runs the scenario in lockstep (plant, controller, disturbance as processes) while the
/// recorder bags it into `dir/name`; returns the bag and the recorder's summary.
pub fn record_lockstep_run(dir: &Path, name: &str) -> (PathBuf, serde_json::Value) {
    let scenario = dir.join("scenario.yaml");
    std::fs::write(&scenario, SCENARIO).unwrap();
    let bag = dir.join(name);
    let mut recorder = Procs::from(vec![start_recorder(dir, &bag, "recorder_a")]);
    // A head start: the plant waits for the recorder's supporting_force reader, but the
    // recorder's readers of the controller's and disturbance's topics match on their own.
    std::thread::sleep(Duration::from_secs(1));
    let others = Procs(vec![
        Command::new(sibling_binary("brake_controller"))
            .args(["--ros-args", "-p", "node.wait_for_demand:=true"])
            .stderr(log(dir, "controller"))
            .spawn()
            .unwrap(),
        Command::new(sibling_binary("brake_disturbance"))
            .args([
                "--ros-args",
                "-p",
                &format!("scenario:={}", scenario.display()),
            ])
            .stderr(log(dir, "disturbance"))
            .spawn()
            .unwrap(),
    ]);
    let mut plant = Command::new(sibling_binary("brake_plant_sim"))
        .args([
            "--ros-args",
            "-p",
            "node.wait_for_disturbance:=true",
            "-p",
            "node.duration:=0.05",
            "-p",
            // controller and recorder
            "node.wait_for_subscribers:=2",
        ])
        .stderr(log(dir, "plant"))
        .spawn()
        .unwrap();
    let end = Instant::now() + Duration::from_secs(120);
    let ok = loop {
        if let Some(s) = plant.try_wait().unwrap() {
            break s.success();
        }
        if Instant::now() > end {
            let _ = plant.kill();
            break false;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(ok, "plant did not finish\n{}", tail(dir, "plant"));
    // The last samples reach the recorder.
    std::thread::sleep(Duration::from_millis(500));
    let summary = stop_recorder(dir, "recorder_a", &mut recorder.0[0]);
    drop(others);
    (bag, summary)
}

/// `brake_bag play BAG ARGS...` to completion (log in `dir/<label>.log`); its JSON summary.
pub fn play(dir: &Path, label: &str, bag: &Path, args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_brake_bag"))
        .arg("play")
        .arg(bag)
        .args(args)
        .stdout(Stdio::piped())
        .stderr(log(dir, label))
        .output()
        .unwrap();
    assert!(out.status.success(), "play failed\n{}", tail(dir, label));
    serde_json::from_str(String::from_utf8_lossy(&out.stdout).trim()).unwrap()
}

/// Runs `brake_bag` with `args`; returns (exit code, stdout, stderr).
pub fn brake_bag(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_brake_bag"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    )
}
