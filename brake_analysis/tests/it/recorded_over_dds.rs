//! `brake_analysis bag` on a bag recorded over DDS: the plant, controller, disturbance and
//! recorder run as processes in lockstep (loopback-only namespace), and the step figures the
//! command reports (step time, final value, steady-state error, rise time, overshoot) equal
//! the ones this test computes from the bag's raw samples with its own plain code: the
//! recorded F_S against the newest recorded demand, first crossings of 10 % / 90 %, the
//! maximum, and the mean of the window's last 10 % (the definition the report documents).

use brake_bag::{decode_cdr, BagReader};
use brake_msgs::{BrakeState, ForceDemand};
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, spawn_node, Procs};
use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// Released, 10 bar, then 50 bar (1 bar = 31.4159 N of F_S,set): the second step is the
/// one measured, from a settled 10 bar.
const SCENARIO: &str = "
name: dds_step
duration: 0.12
demand: {steps: {points: [[0.0, 0.0], [0.01, 314.159], [0.06, 1570.796]]}}
friction: {constant: {value: 0.38}}
";
const FROM: f64 = 314.159;
const TO: f64 = 1570.796;

fn tail(dir: &Path, name: &str) -> String {
    let s = std::fs::read_to_string(dir.join(format!("{name}.log"))).unwrap_or_default();
    let lines: Vec<&str> = s.lines().collect();
    format!(
        "--- {name}\n{}",
        lines[lines.len().saturating_sub(20)..].join("\n")
    )
}

/// Starts `bin` with ROS arguments `args`, logging to `dir/<bin>.log`.
fn node(dir: &Path, bin: &str, args: &[&str]) -> Child {
    let mut a = vec!["--ros-args"];
    a.extend_from_slice(args);
    spawn_node(bin, &a, &dir.join(format!("{bin}.log")))
}

/// Records the scenario in lockstep into `dir/bag`.
fn record(dir: &Path) -> std::path::PathBuf {
    let scenario = dir.join("scenario.yaml");
    std::fs::write(&scenario, SCENARIO).unwrap();
    let bag = dir.join("bag");
    let mut recorder = Procs::from(vec![node(
        dir,
        "brake_recorder",
        &["-p", &format!("output:={}", bag.display())],
    )]);
    // The plant waits for the recorder's brake_state reader; the recorder's readers of the
    // other nodes' topics need a head start to match before the first message.
    std::thread::sleep(Duration::from_secs(1));
    let _others = Procs::from(vec![
        node(
            dir,
            "brake_controller",
            &["-p", "node.wait_for_demand:=true"],
        ),
        node(
            dir,
            "brake_disturbance",
            &["-p", &format!("scenario:={}", scenario.display())],
        ),
    ]);
    let mut plant = Procs::from(vec![node(
        dir,
        "brake_plant_sim",
        &[
            "-p",
            "node.wait_for_disturbance:=true",
            "-p",
            "node.duration:=0.12",
            "-p",
            // the controller and the recorder
            "node.wait_for_subscribers:=2",
        ],
    )]);
    let end = Instant::now() + Duration::from_secs(180);
    let ok = loop {
        if let Some(s) = plant.0[0].try_wait().unwrap() {
            break s.success();
        }
        if Instant::now() > end {
            break false;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(
        ok,
        "the plant did not finish\n{}",
        tail(dir, "brake_plant_sim")
    );
    // Let the last samples reach the recorder, then stop it the way a user does (SIGINT
    // finalises the bag).
    std::thread::sleep(Duration::from_millis(500));
    let rec = recorder.0.pop().unwrap();
    let _ = Command::new("kill")
        .args(["-INT", &rec.id().to_string()])
        .status();
    let out = rec.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "recorder failed\n{}",
        tail(dir, "brake_recorder")
    );
    drop(plant);
    bag
}

/// (t [s] from the first sample, F_S [N], demand [N]) per recorded brake state: one
/// sample per stamp (a lockstep plant may send a stamp again), the demand being the newest
/// force_demand stamped at or before it.
fn raw_samples(bag: &Path) -> Vec<(f64, f64, f64)> {
    let reader = BagReader::open(bag).unwrap();
    let mut states: Vec<(i64, f64)> = Vec::new();
    let mut demands: Vec<(i64, f64)> = Vec::new();
    let ns = |sec: i32, nsec: u32| i64::from(sec) * 1_000_000_000 + i64::from(nsec);
    for m in reader.messages() {
        let m = m.unwrap();
        match m.topic.as_str() {
            "/brake/brake_state" => {
                let s: BrakeState = decode_cdr(&m.data).unwrap();
                let st = s.header.stamp;
                states.push((ns(st.sec, st.nanosec), s.supporting_force));
            }
            "/brake/force_demand" => {
                let d: ForceDemand = decode_cdr(&m.data).unwrap();
                let st = d.header.stamp;
                demands.push((ns(st.sec, st.nanosec), d.force));
            }
            _ => {}
        }
    }
    states.sort_by_key(|s| s.0);
    states.dedup_by_key(|s| s.0);
    demands.sort_by_key(|d| d.0);
    assert!(
        states.len() > 100 && !demands.is_empty(),
        "{} states",
        states.len()
    );
    let t0 = states[0].0;
    states
        .iter()
        .map(|&(stamp, fs)| {
            let demand = demands
                .iter()
                .rev()
                .find(|d| d.0 <= stamp)
                .unwrap_or(&demands[0])
                .1;
            ((stamp - t0) as f64 * 1e-9, fs, demand)
        })
        .collect()
}

struct Expected {
    step_time: f64,
    final_value: f64,
    ss_error_pct: f64,
    rise_ms: f64,
    overshoot_pct: f64,
    sample_period: f64,
}

fn expected(s: &[(f64, f64, f64)]) -> Expected {
    let k = (1..s.len())
        .find(|&i| (s[i].2 - TO).abs() < 1e-6 && (s[i - 1].2 - FROM).abs() < 1e-6)
        .expect("the step to 50 bar is in the recording");
    let w = &s[k..];
    let tail = &w[w.len() - w.len() / 10..];
    let final_value = tail.iter().map(|x| x.1).sum::<f64>() / tail.len() as f64;
    let y0 = w[0].1;
    let first_at = |frac: f64| {
        let level = y0 + frac * (final_value - y0);
        w.iter().find(|x| x.1 >= level).map(|x| x.0).unwrap()
    };
    let peak = w.iter().map(|x| x.1).fold(f64::MIN, f64::max);
    Expected {
        step_time: w[0].0,
        final_value,
        ss_error_pct: (final_value - TO) / TO * 100.0,
        rise_ms: (first_at(0.9) - first_at(0.1)) * 1e3,
        overshoot_pct: ((peak - final_value) / (TO - FROM) * 100.0).max(0.0),
        sample_period: (s[s.len() - 1].0 - s[0].0) / (s.len() - 1) as f64,
    }
}

#[test]
fn bag_command_figures_match_the_raw_samples_of_a_dds_recording() {
    if !rerun_test_in_netns(
        module_path!(),
        "bag_command_figures_match_the_raw_samples_of_a_dds_recording",
    ) {
        return;
    }
    let tmp = scratch("analysis_dds");
    let dir = tmp.path();
    let bag = record(dir);
    let out = dir.join("report");
    let o = Command::new(env!("CARGO_BIN_EXE_brake_analysis"))
        .arg("bag")
        .arg(&bag)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let j: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("analysis.json")).unwrap()).unwrap();
    let rec = &j["recorded"];
    let samples = raw_samples(&bag);
    assert_eq!(rec["samples"].as_u64(), Some(samples.len() as u64));
    let steps = rec["steps"].as_array().unwrap();
    assert_eq!(steps.len(), 2, "released -> 10 bar -> 50 bar: {steps:?}");
    let st = &steps[1];
    let m = &st["metrics"];
    let num = |v: &serde_json::Value| v.as_f64().unwrap_or(f64::NAN);
    let e = expected(&samples);
    println!(
        "lockstep over DDS: {} samples, dt {:.1} us; step at {:.4} s: final {:.3} N, ss error {:.3} %, rise {:.2} ms, overshoot {:.2} %",
        samples.len(),
        e.sample_period * 1e6,
        e.step_time,
        e.final_value,
        e.ss_error_pct,
        e.rise_ms,
        e.overshoot_pct
    );
    // Same samples, same definitions: the figures agree to rounding, except that a
    // crossing time can differ by one sample where a sample sits exactly on the level.
    assert!((num(&st["time"]) - e.step_time).abs() < 1e-9, "{st}");
    assert!((num(&st["from"]) - FROM).abs() < 1e-6 && (num(&st["to"]) - TO).abs() < 1e-6);
    let reported_final = TO * (1.0 + num(&m["ss_error_pct"]) / 100.0);
    assert!(
        (reported_final - e.final_value).abs() < 1e-6,
        "final {reported_final} vs {}",
        e.final_value
    );
    assert!(
        (num(&m["ss_error_pct"]) - e.ss_error_pct).abs() < 1e-6,
        "{m}"
    );
    assert!(
        (num(&m["rise_ms"]) - e.rise_ms).abs() <= e.sample_period * 1e3 + 1e-9,
        "rise {} vs {}",
        m["rise_ms"],
        e.rise_ms
    );
    assert!(
        (num(&m["overshoot_pct"]) - e.overshoot_pct).abs() < 1e-6,
        "{m}"
    );
    // And the loop behaved like the brake: the in-process model gives 9.8 ms rise and
    // -0.3 % error for this step (the paper reproduction's fig. 9a table).
    assert!(e.ss_error_pct.abs() < 1.0, "{}", e.ss_error_pct);
    assert!((5.0..20.0).contains(&e.rise_ms), "{}", e.rise_ms);
}
