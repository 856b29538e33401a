//! rclpy on Fast DDS as the bogie software beside a train of composed units
//! (`tests/interop/rclpy_train.py`): one container of 8 cars x 2 bogies x 4 discs = 64
//! units in real time (a 1 kHz exchange, states at 20 Hz: the rclpy subscriber takes
//! 1 280 a second), the script sees all 64 nodes in the graph, commands a train brake step
//! (10 then 50 bar of set pressure to every unit) and receives every unit's state until
//! each holds 50 bar within 2 %.

use brake_test_kit::netns::{inside, rerun_test_in_netns};
use brake_test_kit::nodes::{scratch, spawn_node, Procs};

#[test]
fn rclpy_bogie_software_sees_64_units_and_brakes_the_whole_train() {
    if !inside() {
        brake_test_kit::ros2_env::ensure().unwrap_or_else(|e| panic!("{e}"));
    }
    if !rerun_test_in_netns(
        module_path!(),
        "rclpy_bogie_software_sees_64_units_and_brakes_the_whole_train",
    ) {
        return;
    }
    let dir = scratch("rclpy_train");
    let log = dir.join("unit.log");
    let _units = Procs::from(vec![spawn_node(
        "brake_unit",
        &[
            "--ros-args",
            "-p",
            "node.mode:=real_time",
            "-p",
            "integration.step:=0.001",
            "-p",
            "integration.substeps:=20",
            "-p",
            "unit.publish_rate:=20.0",
            "-p",
            "container.cars:=8",
        ],
        &log,
    )]);
    let out = brake_test_kit::ros2_env::python("tests/interop/rclpy_train.py 8").unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let tail: Vec<String> = std::fs::read_to_string(&log)
        .unwrap_or_default()
        .lines()
        .rev()
        .take(15)
        .map(str::to_string)
        .collect();
    assert!(
        out.status.success() && stdout.contains("ALL OK"),
        "rclpy_train.py failed\n--- stdout\n{stdout}\n--- stderr\n{}\n--- unit.log (last lines, newest first)\n{}",
        String::from_utf8_lossy(&out.stderr),
        tail.join("\n")
    );
    println!("{stdout}");
}
