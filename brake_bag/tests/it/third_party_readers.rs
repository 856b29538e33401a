//! The project's bags open in `rosbags` and in `mcap-ros2-support` (PyPI, installed by
//! `scripts/setup_ros2_env.sh`): every message of every topic decodes, custom brake_msgs
//! types from the embedded schema alone, and the counts equal the writer's summary.

use brake_bag::writer::RELIABLE_VOLATILE_10;
use brake_bag::{encode_cdr, BagWriter};
use brake_msgs::standard::{Clock, DiagnosticArray, DiagnosticStatus, FluidPressure, KeyValue};
use brake_msgs::*;

#[test]
fn rosbags_and_mcap_ros2_decode_every_message() {
    brake_test_kit::ros2_env::ensure().unwrap_or_else(|e| panic!("{e}"));
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("run1");
    let mut w = BagWriter::create(&dir).unwrap();
    let h = |k: u32| Header {
        stamp: Time {
            sec: 1,
            nanosec: k * 1000,
        },
        frame_id: "brake".into(),
    };
    macro_rules! topic {
        ($name:expr, $ty:expr, $make:expr, $n:expr) => {{
            w.add_topic($name, $ty, RELIABLE_VOLATILE_10).unwrap();
            for k in 0..$n {
                let m = $make(k);
                w.write(
                    $name,
                    1_000_000_000 + k as u64 * 1000,
                    1_000_000_000 + k as u64 * 1000,
                    &encode_cdr(&m).unwrap(),
                )
                .unwrap();
            }
        }};
    }
    topic!(
        "/brake/brake_state",
        "brake_msgs/msg/BrakeState",
        |k: u32| BrakeState {
            header: h(k),
            supporting_force: 1570.8,
            friction_coefficient: 0.38,
            ..Default::default()
        },
        50
    );
    topic!(
        "/brake/force_demand",
        "brake_msgs/msg/ForceDemand",
        |k: u32| ForceDemand {
            header: h(k),
            force: 1570.8
        },
        5
    );
    topic!(
        "/brake/valve_command",
        "brake_msgs/msg/ValveCommand",
        |k: u32| ValveCommand {
            header: h(k),
            spool_position: 8.9e-6,
            set_force: 1580.8,
            mode: 0
        },
        50
    );
    topic!(
        "/brake/supporting_force",
        "brake_msgs/msg/SupportingForce",
        |k: u32| SupportingForce {
            header: h(k),
            force: 1566.1
        },
        50
    );
    topic!(
        "/brake/friction",
        "brake_msgs/msg/Friction",
        |k: u32| Friction {
            header: h(k),
            friction_coefficient: 0.38
        },
        7
    );
    topic!(
        "/brake/suspension",
        "brake_msgs/msg/Suspension",
        |k: u32| Suspension {
            header: h(k),
            suspension_travel: 0.004,
            arm_length_change: -0.001
        },
        7
    );
    topic!(
        "/brake/pressure",
        "sensor_msgs/msg/FluidPressure",
        |k: u32| FluidPressure {
            header: h(k),
            fluid_pressure: 31.5e5,
            variance: 0.0
        },
        50
    );
    topic!(
        "/clock",
        "rosgraph_msgs/msg/Clock",
        |k: u32| Clock {
            clock: Time {
                sec: 0,
                nanosec: k * 50_000
            }
        },
        50
    );
    topic!(
        "/diagnostics",
        "diagnostic_msgs/msg/DiagnosticArray",
        |k: u32| DiagnosticArray {
            header: h(k),
            status: vec![DiagnosticStatus {
                level: 1,
                name: "/brake/brake_controller".into(),
                message: "rejected".into(),
                hardware_id: "/brake".into(),
                values: vec![KeyValue {
                    key: "rejected".into(),
                    value: k.to_string()
                }]
            }]
        },
        3
    );
    let summary = w.finish().unwrap();
    let out = brake_test_kit::ros2_env::python(&format!(
        "tests/interop/read_bag.py \'{}\'",
        dir.display()
    ))
    .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "readers failed:\n{}\n{}",
        stdout,
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    for (topic, (_, n)) in &summary.topics {
        assert_eq!(
            v["rosbags"][topic].as_u64(),
            Some(*n),
            "rosbags count on {topic}"
        );
        assert_eq!(
            v["mcap_ros2"][topic].as_u64(),
            Some(*n),
            "mcap_ros2 count on {topic}"
        );
    }
    assert_eq!(
        v["sample"]["/brake/brake_state"]["supporting_force"].as_f64(),
        Some(1570.8)
    );
    assert_eq!(
        v["sample"]["/brake/suspension"]["arm_length_change"].as_f64(),
        Some(-0.001)
    );
    println!("readers: {}", stdout.trim());
}
