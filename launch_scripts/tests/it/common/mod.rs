//! Shared by the launcher's end-to-end tests: running `brake_launch` on the short scenario
//! and checking that a unit's bag holds every step of it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub const SCENARIO_NAME: &str = "short_steps";

pub fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn scenario() -> PathBuf {
    manifest_dir().join("tests/fixtures/short_steps.yaml")
}

pub fn params_dir() -> PathBuf {
    manifest_dir().join("params")
}

/// A fresh, empty scratch directory for one test, kept if the test fails.
pub fn scratch(tag: &str) -> brake_test_kit::nodes::Scratch {
    brake_test_kit::nodes::scratch(&format!("launch_{tag}"))
}

/// Runs `brake_launch` in `cwd` on the short scenario with the shipped parameters plus
/// `extra` arguments.
pub fn launch(cwd: &Path, extra: &[&str]) -> Output {
    launch_with_params(cwd, &params_dir(), extra)
}

/// [`launch`] with the parameter files in `params`.
pub fn launch_with_params(cwd: &Path, params: &Path, extra: &[&str]) -> Output {
    run_launcher(cwd, &scenario(), params, extra)
}

/// [`launch`] on the scenario file `scenario` with the parameter files in `params`.
pub fn launch_scenario(cwd: &Path, scenario: &Path, params: &Path, extra: &[&str]) -> Output {
    run_launcher(cwd, scenario, params, extra)
}

fn run_launcher(cwd: &Path, scenario: &Path, params: &Path, extra: &[&str]) -> Output {
    // A launch that hangs fails its test (exit 124) instead of hanging the suite; the
    // short scenarios take seconds.
    Command::new("timeout")
        .args(["-k", "5", "120"])
        .arg(env!("CARGO_BIN_EXE_brake_launch"))
        .current_dir(cwd)
        .arg("--scenario")
        .arg(scenario)
        .arg("--params-dir")
        .arg(params)
        .args(extra)
        .output()
        .expect("running brake_launch")
}

/// Panics with the launcher's output and its node logs when it failed.
pub fn assert_success(out: &Output, log_dir: &Path) {
    if out.status.success() {
        return;
    }
    let mut logs = String::new();
    for e in std::fs::read_dir(log_dir).into_iter().flatten().flatten() {
        let text = std::fs::read_to_string(e.path()).unwrap_or_default();
        let tail = &text[text.len().saturating_sub(1500)..];
        logs += &format!("--- {}\n{tail}\n", e.path().display());
    }
    panic!(
        "brake_launch failed ({})\n--- stdout\n{}\n--- stderr\n{}\n{logs}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The plant's exchange period in the shipped parameter file [ns].
pub fn step_ns() -> i64 {
    let text = std::fs::read_to_string(params_dir().join("brake_plant_sim.yaml")).unwrap();
    let v: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).unwrap();
    let step = v["brake_plant_sim"]["ros__parameters"]["integration"]["step"]
        .as_f64()
        .expect("integration.step in brake_plant_sim.yaml");
    (step * 1e9).round() as i64
}

/// The short scenario's end time [ns].
pub fn scenario_end_ns() -> i64 {
    let text = std::fs::read_to_string(scenario()).unwrap();
    let v: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).unwrap();
    (v["duration"].as_f64().unwrap() * 1e9).round() as i64
}

/// Steps of the short scenario: the plant steps at k * dt while k * dt < duration.
pub fn scenario_steps() -> i64 {
    let dt = step_ns();
    (scenario_end_ns() + dt - 1) / dt
}

/// Header stamps per topic of the bag at `bag` [ns], in bag order.
pub fn stamps(bag: &Path) -> BTreeMap<String, Vec<u64>> {
    let reader = brake_bag::reader::BagReader::open(bag)
        .unwrap_or_else(|e| panic!("opening {}: {e}", bag.display()));
    let mut by_topic: BTreeMap<String, Vec<u64>> = BTreeMap::new();
    for m in reader.messages() {
        let m = m.unwrap_or_else(|e| panic!("reading {}: {e}", bag.display()));
        by_topic.entry(m.topic).or_default().push(m.publish_time);
    }
    by_topic
}

/// The unit in `ns` is complete to its last step: its `brake_state` and `supporting_force`
/// hold a sample for every plant step, stamped 0, dt, ..., (N - 1) dt, and nothing else.
/// The plant publishes the state at the start of each step, so the last stamp is one step
/// before the scenario's end time and the end itself is the N-th step's end. A stamp may
/// appear twice: a lockstep plant that waited 0.2 s for the controller's answer says its
/// step again (a re-announcement, same stamp and values), which the recorder keeps like any
/// other sample; those repeats are printed.
pub fn assert_unit_complete(stamps: &BTreeMap<String, Vec<u64>>, ns: &str) {
    let n = scenario_steps();
    let dt = step_ns();
    for topic in ["brake_state", "supporting_force"] {
        let name = format!("{ns}/{topic}");
        let got = stamps
            .get(&name)
            .unwrap_or_else(|| panic!("no {name} in the bag: {:?}", stamps.keys()));
        let mut sorted = got.clone();
        sorted.sort_unstable();
        sorted.dedup();
        let repeats = got.len() - sorted.len();
        if repeats > 0 {
            println!("{name}: {repeats} re-announced step(s)");
        }
        assert_eq!(
            sorted.len() as i64,
            n,
            "{name}: steps in the bag vs the scenario's steps; steps missing: {}",
            missing(&sorted, n, dt)
        );
        for (k, &t) in sorted.iter().enumerate() {
            assert_eq!(t as i64, k as i64 * dt, "{name}: step {k} of {n}");
        }
        // The fixture's duration is a whole number of steps, so the last step ends exactly
        // at the scenario's end time.
        let last = *sorted.last().unwrap() as i64;
        assert_eq!(last + dt, scenario_end_ns(), "{name}: the last step's end");
    }
}

/// The pids the launcher reported starting (`... (pid N)` in its output).
pub fn pids(stdout: &str) -> Vec<u32> {
    stdout
        .split("(pid ")
        .skip(1)
        .filter_map(|r| r.split(')').next()?.parse().ok())
        .collect()
}

/// The steps `0..n` without a sample among the sorted `stamps`, as ranges (`12-40, 3999`).
fn missing(stamps: &[u64], n: i64, dt: i64) -> String {
    let have: std::collections::BTreeSet<i64> = stamps.iter().map(|&t| t as i64 / dt).collect();
    let mut ranges: Vec<(i64, i64)> = Vec::new();
    for k in (0..n).filter(|k| !have.contains(k)) {
        match ranges.last_mut() {
            Some(r) if r.1 + 1 == k => r.1 = k,
            _ => ranges.push((k, k)),
        }
    }
    ranges
        .iter()
        .map(|&(a, b)| {
            if a == b {
                a.to_string()
            } else {
                format!("{a}-{b}")
            }
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Per topic, the (header stamp, CDR bytes) of every message, sorted and without repeats
/// (a lockstep plant re-announces a step after a pause: same stamp, same bytes).
pub fn payloads(bag: &Path) -> BTreeMap<String, Vec<(u64, Vec<u8>)>> {
    let reader = brake_bag::reader::BagReader::open(bag)
        .unwrap_or_else(|e| panic!("opening {}: {e}", bag.display()));
    let mut by_topic: BTreeMap<String, Vec<(u64, Vec<u8>)>> = BTreeMap::new();
    for m in reader.messages() {
        let m = m.unwrap_or_else(|e| panic!("reading {}: {e}", bag.display()));
        by_topic
            .entry(m.topic)
            .or_default()
            .push((m.publish_time, m.data));
    }
    for v in by_topic.values_mut() {
        v.sort();
        v.dedup();
    }
    by_topic
}

/// Per topic, how many messages the bag holds (repeats included).
pub fn message_counts(bag: &Path) -> BTreeMap<String, usize> {
    let reader = brake_bag::reader::BagReader::open(bag)
        .unwrap_or_else(|e| panic!("opening {}: {e}", bag.display()));
    let mut n: BTreeMap<String, usize> = BTreeMap::new();
    for m in reader.messages() {
        let m = m.unwrap_or_else(|e| panic!("reading {}: {e}", bag.display()));
        *n.entry(m.topic).or_default() += 1;
    }
    n
}

/// The loop topics whose messages a lockstep run must reproduce to the byte.
pub const LOOP_TOPICS: [&str; 6] = [
    "/brake/brake_state",
    "/brake/supporting_force",
    "/brake/pressure",
    "/brake/valve_command",
    "/brake/force_demand",
    "/brake/friction",
];

/// Panics naming the first loop topic whose messages differ between the bags `a` and `b`;
/// returns how many each topic has.
pub fn assert_same_loop_messages(a: &Path, b: &Path) -> String {
    let (x, y) = (payloads(a), payloads(b));
    for t in LOOP_TOPICS {
        let (p, q) = (&x[t], &y[t]);
        assert_eq!(
            p.len(),
            q.len(),
            "{t}: messages, {} vs {}",
            a.display(),
            b.display()
        );
        let first_diff = p.iter().zip(q).position(|(m, n)| m != n);
        assert_eq!(first_diff, None, "{t}: first message that differs");
    }
    LOOP_TOPICS
        .iter()
        .map(|t| format!("{t} {}", x[*t].len()))
        .collect::<Vec<_>>()
        .join(", ")
}

/// A keystore with the suite's enclaves for `/brake`, made by the library (what the
/// launcher and `brake_keystore` do), at `now` [s since 1970].
pub fn keystore(dir: &Path, now: i64) -> brake_security::Keystore {
    let ks = brake_security::Keystore::create(dir, 0, now).unwrap();
    let policy = brake_security::product::policy_xml(&["/brake"]);
    for e in brake_security::policy::parse(&policy).unwrap() {
        ks.create_enclave(&e.path, &e.grants, 0, now).unwrap();
    }
    ks
}

pub fn unix_now() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs() as i64
}
