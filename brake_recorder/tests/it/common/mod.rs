//! Shared pieces of the recorder's process tests: the lockstep loop (plant, controller,
//! disturbance generator as processes), the recorder process, namespaces with a private
//! mount table for disk tests, and the third-party readers.

use brake_test_kit::netns::sibling_binary;
use brake_test_kit::nodes::{Procs, Scratch};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A scratch directory for one test, kept if the test fails.
pub fn scratch(tag: &str) -> Scratch {
    brake_test_kit::nodes::scratch(&format!("rec_{tag}"))
}

pub fn log(dir: &Path, name: &str) -> std::fs::File {
    std::fs::File::create(dir.join(name)).unwrap()
}

pub fn read_log(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap_or_default()
}

/// The lockstep loop for `duration` simulated seconds (scenario: constant 50 bar demand,
/// mu ramp), started after the recorder so it sees every sample.
pub struct Loop {
    pub plant: Child,
    /// Controller and disturbance generator, killed at the latest when the loop is dropped.
    pub others: Procs,
}

pub fn start_loop(dir: &Path, duration: f64) -> Loop {
    start_loop_in(dir, duration, None)
}

/// [`start_loop`] with every node in namespace `ns` (`-r __ns:=ns`).
pub fn start_loop_in(dir: &Path, duration: f64, ns: Option<&str>) -> Loop {
    start_loop_with(dir, duration, ns, &[])
}

/// [`start_loop_in`] with `plant_params` (`name:=value`) given to the plant last, so they
/// override the defaults here.
pub fn start_loop_with(dir: &Path, duration: f64, ns: Option<&str>, plant_params: &[&str]) -> Loop {
    let ros = |extra: &[String]| {
        let mut a = vec!["--ros-args".to_string()];
        if let Some(ns) = ns {
            a.push("-r".into());
            a.push(format!("__ns:={ns}"));
        }
        a.extend(extra.iter().cloned());
        a
    };
    let scenario = dir.join("scenario.yaml");
    std::fs::write(
        &scenario,
        format!(
            "name: rec_check\nduration: {duration}\ndemand: {{constant: {{value: 1570.8}}}}\nfriction: {{ramp: {{start_time: 0.0, duration: {duration}, from: 0.38, to: 0.36}}}}\n"
        ),
    )
    .unwrap();
    let others = vec![
        Command::new(sibling_binary("brake_controller"))
            .args(ros(&["-p".into(), "node.wait_for_demand:=true".into()]))
            .stderr(log(dir, "controller.log"))
            .spawn()
            .unwrap(),
        Command::new(sibling_binary("brake_disturbance"))
            .args(ros(&[
                "-p".into(),
                format!("scenario:={}", scenario.display()),
            ]))
            .stderr(log(dir, "disturbance.log"))
            .spawn()
            .unwrap(),
    ];
    let plant = Command::new(sibling_binary("brake_plant_sim"))
        .args(ros(&[
            "-p".into(),
            "node.wait_for_disturbance:=true".into(),
            "-p".into(),
            format!("node.duration:={duration}"),
            "-p".into(),
            "node.wait_for_subscribers:=2".into(),
            // Each plant topic has one reader in the loop, and the recorder's.
            "-p".into(),
            "node.min_readers_per_topic:=2".into(),
        ]))
        .args(plant_params.iter().flat_map(|p| ["-p", p]))
        .stderr(log(dir, "plant.log"))
        .spawn()
        .unwrap();
    Loop {
        plant,
        others: others.into(),
    }
}

impl Loop {
    /// Waits for the plant to finish (true) or `limit` to pass (false, plant killed).
    pub fn wait(&mut self, limit: Duration) -> bool {
        let end = Instant::now() + limit;
        loop {
            if let Some(s) = self.plant.try_wait().unwrap() {
                return s.success();
            }
            if Instant::now() > end {
                let _ = self.plant.kill();
                let _ = self.plant.wait();
                return false;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn running(&mut self) -> bool {
        self.plant.try_wait().unwrap().is_none()
    }

    pub fn stop(mut self) {
        let _ = self.plant.kill();
        let _ = self.plant.wait();
        drop(self.others);
    }
}

/// Starts the recorder with `-p` parameters `params` (`name:=value`).
pub fn start_recorder(dir: &Path, params: &[String]) -> Child {
    let mut args = vec!["--ros-args".to_string()];
    for p in params {
        args.push("-p".into());
        args.push(p.clone());
    }
    Command::new(env!("CARGO_BIN_EXE_brake_recorder"))
        .args(&args)
        .stdout(Stdio::piped())
        .stderr(log(dir, "recorder.log"))
        .spawn()
        .unwrap()
}

/// Waits up to `limit` for `child` to exit on its own; kills it past that.
pub fn wait_exit(child: &mut Child, limit: Duration) -> Option<std::process::ExitStatus> {
    let end = Instant::now() + limit;
    loop {
        if let Some(s) = child.try_wait().unwrap() {
            return Some(s);
        }
        if Instant::now() > end {
            // Killed, so that collecting its output afterwards cannot hang the suite: a
            // child that would not stop fails its test instead.
            let _ = child.kill();
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Stops a recorder as a user would (SIGINT), waits up to 20 s for it to finish the bag,
/// and returns its exit status (`None` if it did not exit) and its stdout (the summary).
pub fn stop_recorder(mut rec: Child) -> (Option<std::process::ExitStatus>, Vec<u8>) {
    let _ = Command::new("kill")
        .args(["-INT", &rec.id().to_string()])
        .status();
    let status = wait_exit(&mut rec, Duration::from_secs(20));
    (status, rec.wait_with_output().unwrap().stdout)
}

/// Reads a bag directory with rosbags and mcap-ros2-support (every file), decoding every
/// message; returns the JSON `{"rosbags": {topic: n}, "mcap_ros2": {topic: n}, ...}`.
pub fn third_party_read(bag: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/read_bag_files.py");
    let out =
        brake_test_kit::ros2_env::python(&format!("'{}' '{}'", script.display(), bag.display()))
            .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "third-party readers failed on {}: {stdout}\n{}",
        bag.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(stdout.trim()).unwrap()
}

/// The summary JSON line the recorder printed.
pub fn summary(stdout: &[u8], log: &str) -> serde_json::Value {
    let text = String::from_utf8_lossy(stdout);
    let line = text
        .lines()
        .rev()
        .find(|l| l.starts_with('{'))
        .unwrap_or("");
    serde_json::from_str(line).unwrap_or_else(|e| panic!("summary `{text}`: {e}\n{log}"))
}

/// Waits (at most 60 s) until the bag file `file` holds more than its header, i.e. the
/// loop of `dir` is stepping and the recorder has flushed a chunk of it.
pub fn wait_until_stepping(dir: &Path, file: &Path) {
    let t0 = Instant::now();
    while std::fs::metadata(file).map_or(0, |m| m.len()) < 20_000 {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "the loop did not start:\n{}",
            read_log(dir, "plant.log")
        );
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// A lockstep loop of `duration` simulated seconds whose recorder (bag `dir/first`) was
/// SIGKILLed `stepping` after the loop began to step, with a second recorder (bag
/// `dir/second`) started at once, run until the plant finished its last step.
pub struct RecorderKilledMidRun {
    pub first: std::path::PathBuf,
    pub second: std::path::PathBuf,
    /// The loop, still up (its plant stays until signalled, so the second recorder can
    /// still get what it lacks of the end, as `brake_launch` runs it).
    pub lp: Loop,
    pub second_recorder: Child,
    /// Wall time from the kill to the plant's last step [s].
    pub kill_to_end_s: f64,
}

pub fn kill_recorder_mid_run(
    dir: &Path,
    duration: f64,
    stepping: Duration,
    limit: Duration,
) -> RecorderKilledMidRun {
    let (first, second) = (dir.join("first"), dir.join("second"));
    let done = dir.join("plant_summary.json");
    let mut rec = start_recorder(dir, &[format!("output:={}", first.display())]);
    let summary_param = format!("node.summary_file:={}", done.display());
    let mut lp = start_loop_with(
        dir,
        duration,
        None,
        &["node.at_end:=stay_until_signal", &summary_param],
    );
    wait_until_stepping(dir, &first.join("first_0.mcap"));
    std::thread::sleep(stepping);
    assert!(
        !done.exists(),
        "the run ended before the kill; make it longer"
    );
    rec.kill().unwrap(); // SIGKILL: no goodbye, its participant stays matched
    let _ = rec.wait();
    let t_kill = Instant::now();
    let second_recorder = start_recorder(dir, &[format!("output:={}", second.display())]);
    while !done.exists() {
        assert!(
            t_kill.elapsed() < limit,
            "the loop did not finish after the recorder was killed:\n{}",
            read_log(dir, "plant.log")
        );
        assert!(lp.running(), "{}", read_log(dir, "plant.log"));
        std::thread::sleep(Duration::from_millis(20));
    }
    RecorderKilledMidRun {
        first,
        second,
        lp,
        second_recorder,
        kill_to_end_s: t_kill.elapsed().as_secs_f64(),
    }
}
