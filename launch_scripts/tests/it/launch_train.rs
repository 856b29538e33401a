//! `brake_launch --train 1` runs a car of eight composed brake units beside bogie software
//! (inside a private network namespace): a container of the units, its disturbance
//! generator playing the train's brake step with each unit's own mu, and the recorder of
//! every unit's `brake_state` and `force_demand` into one bag. Every unit's F_S holds its
//! demand within 2 % once settled while its own mu falls by a fifth, and the bag holds
//! every state each unit published.
//!
//! The composed unit integrates the model in sim time whatever the host's load (a missed
//! deadline only batches steps), so the 2 % holds on a loaded CI host too; what load can
//! change is when each mu sample arrives, and mu moves at most 0.004 per 50 ms.

use crate::common::*;
use brake_test_kit::netns::rerun_test_in_netns;
use std::path::{Path, PathBuf};

/// The shipped parameters, in `dir/params`, but the normal scheduler: SCHED_FIFO loop
/// threads of a debug build on a shared CI host could take the cores from everything else
/// there.
fn normal_scheduler_params(dir: &std::path::Path) -> std::path::PathBuf {
    let params = dir.join("params");
    std::fs::create_dir_all(&params).unwrap();
    for e in std::fs::read_dir(params_dir()).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), params.join(e.file_name())).unwrap();
    }
    let unit = std::fs::read_to_string(params.join("brake_unit.yaml")).unwrap();
    let normal = unit.replacen("fifo_priority: 20", "fifo_priority: 0", 1);
    assert_ne!(normal, unit, "the fixture edit applies");
    std::fs::write(params.join("brake_unit.yaml"), normal).unwrap();
    params
}

/// The launcher's output of the short train scenario (`tests/fixtures/train_short.yaml`)
/// with `extra` arguments, run in the scratch directory `tag` with the normal scheduler;
/// asserted successful. Returns the scratch directory, the run directory, stdout and
/// stderr.
fn launch_short_train(
    tag: &str,
    extra: &[&str],
) -> (brake_test_kit::nodes::Scratch, PathBuf, String, String) {
    let dir = scratch(tag);
    let run = dir.join("run");
    let params = normal_scheduler_params(&dir);
    let scenario = manifest_dir().join("tests/fixtures/train_short.yaml");
    let mut args = extra.to_vec();
    args.extend(["--run-dir", run.to_str().unwrap()]);
    let out = launch_scenario(&dir, &scenario, &params, &args);
    assert_success(&out, &run.join("logs"));
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    println!("{stdout}\n{stderr}");
    (dir, run, stdout, stderr)
}

/// Asserts that every state each unit of the containers `cars` (their end summaries)
/// published is in the run's bag, and returns each unit's end summary by namespace.
fn assert_every_state_in_the_bag(
    run: &Path,
    cars: &[&str],
    stderr: &str,
) -> Vec<(String, serde_json::Value)> {
    let counts = message_counts(&run.join("bag"));
    let mut units = Vec::new();
    for car in cars {
        let path = run.join(format!("logs/{car}_brake_unit.summary.json"));
        let end: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        for (ns, u) in end["units"].as_object().unwrap() {
            let published = u["states_published"].as_u64().unwrap() as usize;
            assert!(
                published >= 280,
                "{ns}: {published} states in 3 s at 100 Hz"
            );
            let in_bag = counts
                .get(&format!("{ns}/brake_state"))
                .copied()
                .unwrap_or(0);
            // Every state: a unit's writers outlive its loop, so its last states are
            // repaired while the launcher waits for the recorder, and it starts only
            // once the recorder's reader has answered its writer.
            assert_eq!(
                in_bag, published,
                "{ns}: {in_bag} of {published} states in the bag\n{stderr}"
            );
            assert!(
                counts
                    .get(&format!("{ns}/force_demand"))
                    .copied()
                    .unwrap_or(0)
                    > 0,
                "{ns}: no demand in the bag"
            );
            units.push((ns.clone(), u.clone()));
        }
    }
    assert!(
        !counts.keys().any(|t| t.ends_with("/supporting_force")),
        "only the train topics"
    );
    units
}

#[test]
fn a_car_of_units_holds_its_brake_force_while_each_mu_falls() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_car_of_units_holds_its_brake_force_while_each_mu_falls",
    ) {
        return;
    }
    let (dir, run, stdout, stderr) = launch_short_train("train", &["--train", "1"]);
    assert!(
        stdout.contains("/car1/brake_unit finished: 8 units"),
        "{stdout}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("train_report.json")).unwrap())
            .unwrap();
    let units = report["units"].as_array().unwrap();
    assert_eq!(units.len(), 8);
    let mut lowest_mu = Vec::new();
    for u in units {
        let ns = u["namespace"].as_str().unwrap();
        assert!(u["error"].is_null(), "{ns}: {u}");
        let off = u["max_off_demand"].as_f64().unwrap();
        assert!(off <= 0.02, "{ns}: F_S {:.2} % off its demand", 100.0 * off);
        // Settled: from 0.6 s (0.3 s after the step) to the end, at 100 Hz.
        assert!(u["settled_samples"].as_u64().unwrap() >= 200, "{ns}: {u}");
        let mu = u["friction_coefficient"].as_array().unwrap();
        let (lo, hi) = (mu[0].as_f64().unwrap(), mu[1].as_f64().unwrap());
        assert!(hi - lo >= 0.06, "{ns}: mu moved only {lo}..{hi}");
        lowest_mu.push(lo);
    }
    lowest_mu.sort_by(f64::total_cmp);
    lowest_mu.dedup();
    assert_eq!(lowest_mu.len(), 8, "each unit has a mu of its own");
    for (ns, u) in assert_every_state_in_the_bag(&run, &["car1"], &stderr) {
        // The units integrate the periods a late tick skipped: sim time keeps wall time
        // (3 s at the train's 1 kHz exchange), losing only ticks over 100 periods late.
        let steps = u["steps"].as_u64().unwrap();
        assert!(steps >= 2700, "{ns}: {steps} steps in 3 s");
    }
    assert!(
        !dir.join("out").exists(),
        "nothing outside the run directory"
    );
}

/// `--two-hosts`: two cars on two simulated hosts (network namespaces of the launcher's own,
/// loopback and one veth link), the recorder on the second. Every state of the first car
/// reaches the bag across the link, and the hosts are gone when the launcher ends. (Each
/// unit's tracking is the one-car test's; here a loaded debug host may delay a demand by a
/// sample, which is not what this test is about.)
#[test]
fn a_train_split_over_two_hosts_records_every_state_across_the_link() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_train_split_over_two_hosts_records_every_state_across_the_link",
    ) {
        return;
    }
    let (_dir, run, stdout, stderr) =
        launch_short_train("train_two_hosts", &["--train", "2", "--two-hosts"]);
    let hosts: Vec<&str> = stdout
        .split_whitespace()
        .filter(|w| w.starts_with("brake_host"))
        .collect();
    assert_eq!(hosts.len(), 2, "the hosts are named:\n{stdout}");
    assert!(stdout.contains("discovery SUBNET"), "{stdout}");
    let units = assert_every_state_in_the_bag(&run, &["car1", "car2"], &stderr);
    assert_eq!(units.len(), 16);
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("train_report.json")).unwrap())
            .unwrap();
    for u in report["units"].as_array().unwrap() {
        assert!(
            u["error"].is_null() && u["settled_samples"].as_u64() > Some(0),
            "{u}"
        );
    }
    let left = std::process::Command::new("ip")
        .args(["netns", "list"])
        .output()
        .unwrap();
    let left = String::from_utf8_lossy(&left.stdout);
    for h in hosts {
        assert!(!left.contains(h), "{h} was not removed:\n{left}");
    }
}
