//! `brake_controller`: the hydromechanical controller as a ROS 2 node. Subscribes
//! `force_demand` (reliable, keep-last 10: what `ros2 topic pub` sends), `supporting_force`
//! and `pressure`; publishes `valve_command`. `mode` (hydromechanical / open_loop) can be
//! switched with `ros2 param set` while running.

use crate::{run, ControllerInput, ControllerIo, ControllerNodeConfig, ControllerOutput};
use brake_msgs::standard::FluidPressure;
use brake_msgs::{ForceDemand, Header, SupportingForce, ValveCommand};
use brake_node::ros::{reliable_qos, wall_ns, RosNode};
use brake_plant_sim_node::{stamp_nanos, stamp_of_nanos};
use futures::StreamExt;
use serde::de::DeserializeOwned;
use std::sync::{Arc, Mutex};

const NODE: &str = "brake_controller";

/// Forwards one subscription into the input channel, decoding errors as `Malformed`.
fn pump<M: DeserializeOwned + Send + Sync + 'static>(
    sub: ros2_client::Subscription<M>,
    topic: &'static str,
    tx: tokio::sync::mpsc::Sender<ControllerInput>,
    map: fn(M) -> ControllerInput,
) {
    tokio::spawn(async move {
        let mut s = Box::pin(sub.async_stream());
        while let Some(r) = s.next().await {
            let i = match r {
                Ok((m, _)) => map(m),
                Err(e) => ControllerInput::Malformed {
                    topic: topic.into(),
                    message: format!("{e:?}"),
                },
            };
            if tx.send(i).await.is_err() {
                break;
            }
        }
    });
}

/// Runs the node with the process arguments `args` (program name first).
pub fn node_main(args: Vec<String>) -> std::process::ExitCode {
    brake_node::ros::run_node(NODE, main_inner(args))
}

async fn main_inner(args: Vec<String>) -> anyhow::Result<()> {
    let start = brake_node::ros::startup_from(args)?;
    let tree = brake_node::ros::load_params::<ControllerNodeConfig>(&start, NODE)?;
    let cfg = tree.config().clone();
    let (tx, updates) = tokio::sync::watch::channel(cfg.clone());
    let mut node = RosNode::new(&start, NODE, Arc::new(Mutex::new(tree)), tx)?;
    let qos = reliable_qos();
    let cmd_pub =
        node.publisher::<ValveCommand>("valve_command", "brake_msgs", "ValveCommand", &qos)?;
    let (in_tx, in_rx) = tokio::sync::mpsc::channel(1024);
    pump(
        node.subscription::<ForceDemand>("force_demand", "brake_msgs", "ForceDemand", &qos)?,
        "force_demand",
        in_tx.clone(),
        |m| ControllerInput::Demand {
            stamp_ns: stamp_nanos(&m.header.stamp),
            force: m.force,
        },
    );
    pump(
        node.subscription::<SupportingForce>(
            "supporting_force",
            "brake_msgs",
            "SupportingForce",
            &qos,
        )?,
        "supporting_force",
        in_tx.clone(),
        |m| ControllerInput::SupportingForce {
            stamp_ns: stamp_nanos(&m.header.stamp),
            force: m.force,
        },
    );
    pump(
        node.subscription::<FluidPressure>("pressure", "sensor_msgs", "FluidPressure", &qos)?,
        "pressure",
        in_tx,
        |m| ControllerInput::Pressure {
            stamp_ns: stamp_nanos(&m.header.stamp),
            pressure: m.fluid_pressure,
        },
    );
    let (out_tx, mut out_rx) = tokio::sync::mpsc::channel::<ControllerOutput>(1024);
    let frame = node.namespace.trim_start_matches('/').to_string();
    let node = Arc::new(node);
    let diag_node = node.clone();
    let publisher = tokio::spawn(async move {
        while let Some(o) = out_rx.recv().await {
            match o {
                ControllerOutput::Command {
                    stamp_ns,
                    spool_position,
                    set_force,
                    mode,
                } => {
                    let msg = ValveCommand {
                        header: Header {
                            stamp: stamp_of_nanos(stamp_ns),
                            frame_id: frame.clone(),
                        },
                        spool_position,
                        set_force,
                        mode,
                    };
                    let _ = cmd_pub.async_publish(msg).await;
                }
                ControllerOutput::Diagnostic {
                    level,
                    message,
                    values,
                } => {
                    diag_node
                        .diagnose(level, &message, &values, brake_node::ros::wall_stamp())
                        .await;
                }
            }
        }
    });
    let io = ControllerIo {
        inputs: in_rx,
        outputs: out_tx,
        updates,
        wall_clock: wall_ns,
    };
    tracing::info!(law = ?cfg.mode, timing = ?cfg.node.mode, "controller running");
    brake_node::ros::run_until_signal(NODE, node, publisher, run(cfg, io), |s| {
        tracing::info!(
            steps = s.steps,
            accepted = s.accepted,
            rejected = s.rejected,
            "controller finished"
        )
    })
    .await
}
