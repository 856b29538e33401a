//! `brake_launch --no-record` runs the loop without a recorder (inside a private network
//! namespace): the plant still runs the whole scenario, the run directory under the current
//! directory holds only the three nodes' logs, and no bag or analysis is written.

use crate::common::*;
use brake_test_kit::netns::rerun_test_in_netns;

#[test]
fn no_record_runs_the_scenario_and_leaves_only_logs() {
    if !rerun_test_in_netns(
        module_path!(),
        "no_record_runs_the_scenario_and_leaves_only_logs",
    ) {
        return;
    }
    let dir = scratch("no_record");
    let out = launch(&dir, &["--no-record"]);
    let runs: Vec<_> = std::fs::read_dir(dir.join("out/runs"))
        .map(|d| d.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    assert_eq!(runs.len(), 1, "one default run directory: {runs:?}");
    let run = &runs[0];
    assert_success(&out, &run.join("logs"));
    let name = run.file_name().unwrap().to_string_lossy().to_string();
    assert!(
        name.starts_with(&format!("{SCENARIO_NAME}-")),
        "out/runs/<scenario>-<unix time>: {name}"
    );
    let mut entries: Vec<String> = std::fs::read_dir(run)
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .collect();
    entries.sort();
    assert_eq!(entries, ["logs"], "no bag, summary or analysis");
    let mut logs: Vec<String> = std::fs::read_dir(run.join("logs"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .collect();
    logs.sort();
    assert_eq!(
        logs,
        [
            "brake_brake_controller.log",
            "brake_brake_disturbance.log",
            "brake_brake_plant_sim.log",
            "brake_brake_plant_sim.summary.json"
        ]
    );
    // The plant's end-of-run summary: every step, in SI units.
    let summary: serde_json::Value = serde_json::from_slice(
        &std::fs::read(run.join("logs/brake_brake_plant_sim.summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(summary["steps"].as_i64(), Some(scenario_steps()));
    assert_eq!(summary["rejected"].as_u64(), Some(0));
    assert!(summary["last"]["supporting_force"]
        .as_f64()
        .is_some_and(f64::is_finite));
    // The plant took every step of the scenario, as its own summary says.
    let stdout = String::from_utf8_lossy(&out.stdout);
    let steps = format!("steps={}", scenario_steps());
    assert!(
        stdout.contains("/brake/brake_plant_sim finished, sim time 0.2000 s")
            && stdout.contains(&steps),
        "{stdout}"
    );
    assert!(!stdout.contains("brake_recorder"), "{stdout}");
    println!("{stdout}");
}
