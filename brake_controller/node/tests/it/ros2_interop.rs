//! Interop with real ROS 2 peers (no mocks): rclpy on Fast DDS from PyPI's ROS 2 wheels
//! (installed by `scripts/setup_ros2_env.sh`, with this repo's brake_msgs built for it)
//! and the Cyclone DDS Python binding, against the Rust nodes, inside a private network
//! namespace with only loopback. The Python scripts in `tests/interop/` hold the checks.

use brake_test_kit::netns::rerun_test_in_netns_with_ros2_env;
use brake_test_kit::nodes::{scratch, spawn_node, Procs};
use std::path::PathBuf;

/// Runs a Python check with the ROS 2 environment sourced; returns its stdout.
fn python(script: &str, logs: &[PathBuf]) -> String {
    let out = brake_test_kit::ros2_env::python(script).unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).to_string();
    let tail = |p: &PathBuf| {
        std::fs::read_to_string(p)
            .unwrap_or_default()
            .lines()
            .rev()
            .take(12)
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert!(
        out.status.success() && stdout.contains("ALL OK"),
        "{script} failed\n--- stdout\n{stdout}\n--- stderr\n{}\n{}",
        String::from_utf8_lossy(&out.stderr),
        logs.iter()
            .map(|l| format!("--- {}\n{}", l.display(), tail(l)))
            .collect::<Vec<_>>()
            .join("\n")
    );
    println!("{stdout}");
    stdout
}

#[test]
/// Also checks that live `ros2 param set`s change what the controller commands
/// (tests/interop/rclpy_closed_loop.py, check 4).
fn rclpy_drives_the_rust_loop_sees_its_graph_and_sets_its_parameters() {
    if !rerun_test_in_netns_with_ros2_env(
        module_path!(),
        "rclpy_drives_the_rust_loop_sees_its_graph_and_sets_its_parameters",
    ) {
        return;
    }
    let d = scratch("interop_rclpy");
    let logs = vec![d.join("plant.log"), d.join("controller.log")];
    let _nodes = Procs::from(vec![
        spawn_node("brake_plant_sim", &[], &logs[0]),
        spawn_node("brake_controller", &[], &logs[1]),
    ]);
    let out = python("tests/interop/rclpy_closed_loop.py", &logs);
    for check in ["graph:", "loop:", "params:", "damping:", "mode:"] {
        assert!(out.contains(check), "no `{check}` line:\n{out}");
    }
}

/// `ros2 param set`s that once stalled the loop for good (spool.moving_mass 1e-3 and
/// 1e-300, spring_stiffness 1e12, max_set_pressure 1e30, damping 0) are refused naming the
/// parameter, leave the old value and a loop that still holds the demand
/// (tests/interop/rclpy_param_admission.py).
#[test]
fn rclpy_param_sets_that_would_break_the_loop_are_refused() {
    if !rerun_test_in_netns_with_ros2_env(
        module_path!(),
        "rclpy_param_sets_that_would_break_the_loop_are_refused",
    ) {
        return;
    }
    let d = scratch("interop_admission");
    let logs = vec![d.join("plant.log"), d.join("controller.log")];
    let _nodes = Procs::from(vec![
        spawn_node("brake_plant_sim", &[], &logs[0]),
        spawn_node("brake_controller", &[], &logs[1]),
    ]);
    let out = python("tests/interop/rclpy_param_admission.py", &logs);
    assert_eq!(out.matches("refused: ").count(), 5, "{out}");
    assert!(out.contains("accepted: "), "{out}");
}

#[test]
fn cyclone_dds_as_an_independent_vendor_drives_the_rust_loop() {
    if !rerun_test_in_netns_with_ros2_env(
        module_path!(),
        "cyclone_dds_as_an_independent_vendor_drives_the_rust_loop",
    ) {
        return;
    }
    let d = scratch("interop_cyclone");
    let logs = vec![d.join("plant.log"), d.join("controller.log")];
    let _nodes = Procs::from(vec![
        spawn_node("brake_plant_sim", &[], &logs[0]),
        spawn_node("brake_controller", &[], &logs[1]),
    ]);
    let out = python("tests/interop/cyclonedds_closed_loop.py", &logs);
    assert!(out.contains("xcdr:") && out.contains("loop:"));
}

#[test]
fn rclpy_rig_driver_closes_the_loop_through_the_rust_controller() {
    if !rerun_test_in_netns_with_ros2_env(
        module_path!(),
        "rclpy_rig_driver_closes_the_loop_through_the_rust_controller",
    ) {
        return;
    }
    let d = scratch("interop_rig");
    let logs = vec![d.join("controller.log")];
    // The rig steps every 5 ms. A 5 ms exchange period is refused (the nominal plant's
    // delay margin is about 1.5 ms), so the spool advances 1 ms per rig step: that only
    // slows the spool in rig time, the rig's 0.1 s time constant still dominates.
    let _nodes = Procs::from(vec![spawn_node(
        "brake_controller",
        &[
            "--ros-args",
            "-p",
            "integration.step:=0.001",
            "-p",
            "integration.substeps:=10",
        ],
        &logs[0],
    )]);
    let out = python("tests/interop/rclpy_rig_driver.py", &logs);
    assert!(out.contains("loop:") && out.contains("rtt:"));
}
