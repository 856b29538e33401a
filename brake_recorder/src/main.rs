//! `brake_recorder`: subscribes to one brake unit's topics (its namespace, plus `/clock` and
//! `/diagnostics`) and writes a bag directory (`<output>/<name>_0.mcap` + `metadata.yaml`).
//! The open chunk is flushed every second, so a crash loses about a second at most.
//! SIGINT/SIGTERM finalise the bag and print a per-topic summary (received, written,
//! dropped) as a JSON line on stdout.

use brake_bag::writer::RELIABLE_VOLATILE_10;
use brake_bag::{encode_cdr, BagWriter};
use brake_msgs::standard::{Clock, DiagnosticArray, FluidPressure};
use brake_msgs::*;
use brake_node::param_tree::ParamTree;
use brake_node::ros::{reliable_qos, shutdown_signal, wall_ns, RosNode};
use futures::StreamExt;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

const NODE: &str = "brake_recorder";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
struct RecorderConfig {
    /// Bag directory to create (must not exist).
    output: String,
    /// Seconds between chunk flushes [s].
    flush_period: f64,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        Self {
            output: "out/bags/brake".into(),
            flush_period: 1.0,
        }
    }
}

impl brake_plant_sim::config::Validate for RecorderConfig {
    fn validate(&self) -> Result<(), brake_plant_sim::ParamError> {
        if self.output.trim().is_empty() {
            return Err(brake_plant_sim::ParamError::Inconsistent {
                field: "output".into(),
                message: "needs a bag directory".into(),
            });
        }
        brake_plant_sim::params::check(
            "flush_period",
            self.flush_period,
            brake_plant_sim::params::Rule::Within(0.01, 60.0),
        )
    }
}

/// Per-topic counters.
#[derive(Default)]
struct Counts {
    received: AtomicU64,
    dropped: AtomicU64,
}

struct Record {
    topic: usize,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

fn stamp_ns(t: &Time) -> u64 {
    (t.sec.max(0) as u64) * 1_000_000_000 + t.nanosec as u64
}

/// Forwards one topic's samples, CDR-encoded, to the writer; a full queue drops and counts.
fn pump<M>(
    sub: ros2_client::Subscription<M>,
    idx: usize,
    tx: tokio::sync::mpsc::Sender<Record>,
    counts: Arc<Counts>,
    stamp: fn(&M) -> u64,
) where
    M: serde::de::DeserializeOwned + Serialize + Send + Sync + 'static,
{
    tokio::spawn(async move {
        let mut s = Box::pin(sub.async_stream());
        while let Some(r) = s.next().await {
            counts.received.fetch_add(1, Ordering::Relaxed);
            let rec = match r {
                Ok((m, _)) => encode_cdr(&m).ok().map(|data| Record {
                    topic: idx,
                    log_time: wall_ns() as u64,
                    publish_time: stamp(&m),
                    data,
                }),
                Err(e) => {
                    tracing::warn!("undecodable sample on topic {idx}: {e:?}");
                    None
                }
            };
            let queued = rec.is_some_and(|rec| tx.try_send(rec).is_ok());
            if !queued {
                counts.dropped.fetch_add(1, Ordering::Relaxed);
            }
        }
    });
}

fn main() -> std::process::ExitCode {
    brake_node::ros::run_node(NODE, main_inner(std::env::args().collect()))
}

async fn main_inner(args: Vec<String>) -> anyhow::Result<()> {
    let start = brake_node::ros::startup_from(args)?;
    let tree: ParamTree<RecorderConfig> = brake_node::ros::load_params(&start, NODE)?;
    let cfg = tree.config().clone();
    let mut bag = BagWriter::create(std::path::Path::new(&cfg.output))?;
    let frozen = tree.frozen("restart the recorder to change its output");
    let (utx, _urx) = tokio::sync::watch::channel(cfg.clone());
    let mut node = RosNode::new(&start, NODE, Arc::new(Mutex::new(frozen)), utx)?;
    let qos = reliable_qos();
    let (tx, mut rx) = tokio::sync::mpsc::channel::<Record>(1 << 16);
    let mut topics: Vec<(String, Arc<Counts>)> = Vec::new();
    macro_rules! record {
        ($rel:expr, $pkg:expr, $ty:expr, $m:ty, $stamp:expr) => {{
            let name = node.resolve($rel);
            bag.add_topic(
                &name,
                &format!("{}/msg/{}", $pkg, $ty),
                RELIABLE_VOLATILE_10,
            )?;
            let counts = Arc::new(Counts::default());
            pump::<$m>(
                node.subscription::<$m>($rel, $pkg, $ty, &qos)?,
                topics.len(),
                tx.clone(),
                counts.clone(),
                $stamp,
            );
            topics.push((name, counts));
        }};
    }
    record!("brake_state", "brake_msgs", "BrakeState", BrakeState, |m| {
        stamp_ns(&m.header.stamp)
    });
    record!(
        "supporting_force",
        "brake_msgs",
        "SupportingForce",
        SupportingForce,
        |m| stamp_ns(&m.header.stamp)
    );
    record!(
        "pressure",
        "sensor_msgs",
        "FluidPressure",
        FluidPressure,
        |m| stamp_ns(&m.header.stamp)
    );
    record!(
        "valve_command",
        "brake_msgs",
        "ValveCommand",
        ValveCommand,
        |m| stamp_ns(&m.header.stamp)
    );
    record!(
        "force_demand",
        "brake_msgs",
        "ForceDemand",
        ForceDemand,
        |m| stamp_ns(&m.header.stamp)
    );
    record!(
        "friction",
        "brake_msgs",
        "Friction",
        Friction,
        |m| stamp_ns(&m.header.stamp)
    );
    record!("suspension", "brake_msgs", "Suspension", Suspension, |m| {
        stamp_ns(&m.header.stamp)
    });
    record!("/clock", "rosgraph_msgs", "Clock", Clock, |m| stamp_ns(
        &m.clock
    ));
    record!(
        "/diagnostics",
        "diagnostic_msgs",
        "DiagnosticArray",
        DiagnosticArray,
        |m| stamp_ns(&m.header.stamp)
    );
    drop(tx);
    tracing::info!(output = %cfg.output, topics = topics.len(), "recording");
    let mut flush = tokio::time::interval(std::time::Duration::from_secs_f64(cfg.flush_period));
    let mut write_errors = 0u64;
    let stop = shutdown_signal();
    tokio::pin!(stop);
    loop {
        tokio::select! {
            r = rx.recv() => match r {
                Some(rec) => {
                    if let Err(e) = bag.write(&topics[rec.topic].0, rec.log_time, rec.publish_time, &rec.data) {
                        write_errors += 1;
                        tracing::error!("writing the bag: {e}");
                        topics[rec.topic].1.dropped.fetch_add(1, Ordering::Relaxed);
                        if write_errors > 100 {
                            anyhow::bail!("stopping: the bag cannot be written ({e})");
                        }
                    }
                }
                None => break,
            },
            _ = flush.tick() => {
                if let Err(e) = bag.flush() {
                    tracing::error!("flushing the bag: {e}");
                }
            }
            _ = &mut stop => break,
        }
    }
    // Write what is already queued, then close the file.
    while let Ok(rec) = rx.try_recv() {
        let _ = bag.write(
            &topics[rec.topic].0,
            rec.log_time,
            rec.publish_time,
            &rec.data,
        );
    }
    let summary = bag.finish()?;
    let report: serde_json::Map<String, serde_json::Value> = topics
        .iter()
        .map(|(name, c)| {
            let written = summary.topics.get(name).map_or(0, |t| t.1);
            (name.clone(), serde_json::json!({"received": c.received.load(Ordering::Relaxed), "written": written, "dropped": c.dropped.load(Ordering::Relaxed)}))
        })
        .collect();
    println!(
        "{}",
        serde_json::json!({"bag": summary.path, "topics": report})
    );
    node.shutdown().await;
    Ok(())
}
