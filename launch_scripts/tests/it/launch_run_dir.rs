//! `brake_launch --run-dir DIR` puts everything of the run in DIR (inside a private network
//! namespace): the bag, complete to the scenario's last step, the recorder's summary, the
//! analysis and the node logs; a second run into the same DIR is refused before any node
//! starts, and leaves the first run's files alone.

use crate::common::*;
use brake_test_kit::netns::rerun_test_in_netns;

#[test]
fn run_dir_holds_a_complete_bag_logs_and_analysis() {
    if !rerun_test_in_netns(
        module_path!(),
        "run_dir_holds_a_complete_bag_logs_and_analysis",
    ) {
        return;
    }
    let dir = scratch("run_dir");
    let run = dir.join("runs/first");
    let out = launch(&dir, &["--run-dir", run.to_str().unwrap()]);
    assert_success(&out, &run.join("logs"));
    assert_unit_complete(&stamps(&run.join("bag")), "/brake");
    let summary: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(run.join("recorder_summary.json"))
            .unwrap()
            .trim(),
    )
    .unwrap();
    for (topic, c) in summary["topics"].as_object().unwrap() {
        assert_eq!(c["dropped"], 0, "{topic}");
    }
    assert!(run.join("analysis/brake/report.md").is_file());
    for log in [
        "brake_recorder.log",
        "brake_brake_controller.log",
        "brake_brake_disturbance.log",
        "brake_brake_plant_sim.log",
    ] {
        let path = run.join("logs").join(log);
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{log}: {e}"));
        // A normal start and stop logs no ERROR, but for two of the DDS libraries' own,
        // which no shutdown order avoids: ros2-client's spinner declares `/clock` as
        // builtin_interfaces/Time next to the nodes' rosgraph_msgs/Clock, and RustDDS
        // leaves its multicast group on no interface, which a loopback-only host refuses.
        let ours: Vec<&str> = text
            .lines()
            .filter(|l| l.contains(" ERROR "))
            .filter(|l| !l.contains("Inconsistent topic update") || !l.contains("Clock_"))
            .filter(|l| !l.contains("leave_multicast_group"))
            .collect();
        assert!(
            ours.is_empty(),
            "{log}: ERROR lines on a normal run:\n{}",
            ours.join("\n")
        );
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains(&format!("bag {}", run.join("bag").display())),
        "says where the bag went:\n{stdout}"
    );
    assert!(
        !dir.join("out").exists(),
        "nothing outside the run directory"
    );

    let plant_log = std::fs::read(run.join("logs/brake_brake_plant_sim.log")).unwrap();
    let again = launch(&dir, &["--run-dir", run.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(!again.status.success());
    assert!(
        err.contains("already exists") && err.contains("--run-dir"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(run.join("logs/brake_brake_plant_sim.log")).unwrap(),
        plant_log,
        "the refused run overwrote the first run's log"
    );
    println!("{stdout}");
}
