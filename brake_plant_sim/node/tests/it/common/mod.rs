//! Helpers for the plant tests that drive `run(config, io)` through its channels.

use brake_plant_sim_node::plant::{PlantInput, PlantIo, PlantOutput};
use tokio::sync::mpsc;

/// A wall clock stopped at 0 (lockstep time comes from the steps, not the wall).
pub fn clock() -> i64 {
    0
}

/// The plant's next output; panics if none comes within 5 s.
pub async fn next(rx: &mut mpsc::Receiver<PlantOutput>) -> PlantOutput {
    tokio::time::timeout(std::time::Duration::from_secs(5), rx.recv())
        .await
        .expect("plant answered")
        .expect("open")
}

/// A plant's channels: the sender of its inputs (capacity 64), the receiver of its outputs
/// (capacity `out_capacity`) and the [`PlantIo`] to hand to `run`, on the stopped [`clock`].
pub fn plant_io(
    out_capacity: usize,
) -> (
    mpsc::Sender<PlantInput>,
    mpsc::Receiver<PlantOutput>,
    PlantIo,
) {
    let (tx, inputs) = mpsc::channel(64);
    let (outputs, rx) = mpsc::channel(out_capacity);
    let io = PlantIo {
        inputs,
        outputs,
        wall_clock: clock,
    };
    (tx, rx, io)
}

/// The scenario the lockstep equality tests run (`name`, `duration` [s]): a demand ramp to
/// 50 bar of set pressure, mu swinging at 50 Hz, suspension at 30 Hz, a growing support
/// arm, recorded every 50 us step.
pub fn check_scenario(name: &str, duration: f64) -> String {
    format!(
        "
name: {name}
duration: {duration}
record_period: 0.00005
demand: {{ramp: {{start_time: 0.0, duration: 0.02, from: 0.0, to: 1570.8}}}}
friction: {{sinusoid: {{offset: 0.36, amplitude: 0.02, frequency: 50.0}}}}
suspension_travel: {{sinusoid: {{offset: 0.0, amplitude: 0.004, frequency: 30.0}}}}
arm_length_change: {{ramp: {{start_time: 0.0, duration: 0.1, from: 0.0, to: 0.003}}}}
"
    )
}

/// A `brake_state` reader (real-time QoS) on `node` for each unit namespace of `namespaces`.
pub fn brake_state_readers(
    node: &mut ros2_client::Node,
    namespaces: &[String],
) -> Vec<ros2_client::Subscription<brake_msgs::BrakeState>> {
    namespaces
        .iter()
        .map(|ns| {
            let t = node
                .create_topic(
                    &ros2_client::Name::new(ns, "brake_state").unwrap(),
                    ros2_client::MessageTypeName::new("brake_msgs", "BrakeState"),
                    &brake_node::ros::realtime_reader_qos(),
                )
                .unwrap();
            node.create_subscription(&t, None).unwrap()
        })
        .collect()
}
