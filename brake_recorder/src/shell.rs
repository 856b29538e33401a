//! The DDS shell of the recorder: parameters, one subscription per selected topic, a pump
//! task per subscription that CDR-encodes each sample into the pipeline, `/clock` for sim
//! time, SIGINT/SIGTERM to finish, and the summary JSON line on stdout.

use crate::config::{select_topics, set_running, RecorderConfig, Selected};
use crate::pipeline::{Feed, TopicSpec};
use crate::{run, RecordError, RecorderIo};
use brake_bag::writer::RELIABLE_VOLATILE_10;
use brake_msgs::standard::{Clock, DiagnosticArray, FluidPressure};
use brake_msgs::*;
use brake_node::param_tree::ParamTree;
use brake_node::ros::{reliable_qos, shutdown_signal, RosNode};
use futures::StreamExt;
use std::sync::{Arc, Mutex};

pub const NODE: &str = "brake_recorder";

/// A source stamp as a bag time [ns]; stamps before the epoch become 0.
fn stamp_ns(t: &Time) -> u64 {
    u64::try_from(t.as_nanos()).unwrap_or(0)
}

/// Samples each reader holds before the oldest not yet taken is overwritten.
const READER_DEPTH: usize = 1000;

/// A subscription waiting for the pipeline's feed.
type Starter = Box<dyn FnOnce(Feed) + Send>;

/// Forwards one topic's samples, CDR-encoded, to the feed. `record` is the topic's index
/// in the pipeline, `None` for a `/clock` read only for sim time.
fn pump<M: RosMessage>(sub: ros2_client::Subscription<M>, record: Option<usize>) -> Starter {
    // The recorder's sim time comes from whatever `rosgraph_msgs/Clock` topic it reads.
    let is_clock = M::NAME == Clock::NAME && M::PACKAGE == Clock::PACKAGE;
    Box::new(move |feed: Feed| {
        tokio::spawn(async move {
            let mut s = Box::pin(sub.async_stream());
            let mut gaps = crate::pipeline::SequenceGaps::default();
            // Each publisher's last stamp [ns]: an equal one is a repeat (a resend).
            let mut last_stamps = std::collections::HashMap::new();
            while let Some(r) = s.next().await {
                match r {
                    Ok((m, info)) => {
                        let n = gaps.observe(info.publisher_gid(), info.sequence_number());
                        if let (Some(i), true) = (record, n > 0) {
                            feed.missed(i, n);
                        }
                        let t = stamp_ns(&m.stamp());
                        if let Some(i) = record {
                            if last_stamps.insert(info.publisher_gid(), t) == Some(t) {
                                feed.repeated(i);
                            }
                        }
                        if is_clock {
                            feed.set_clock(t);
                        }
                        let Some(i) = record else { continue };
                        let mut data = feed.buffer();
                        data.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
                        match cdr_encoding::to_writer::<M, byteorder::LittleEndian, _>(
                            &mut data, &m,
                        ) {
                            Ok(()) => {
                                feed.offer(i, t, data);
                            }
                            Err(e) => {
                                tracing::warn!("cannot encode a sample of topic {i}: {e}");
                                feed.lost(i);
                            }
                        }
                    }
                    Err(e) => {
                        tracing::warn!("undecodable sample: {e:?}");
                        if let Some(i) = record {
                            feed.lost(i);
                        }
                    }
                }
            }
        });
    })
}

/// Creates the subscription for `sel` (typed by its ROS type).
fn subscribe(node: &mut RosNode, sel: &Selected, record: Option<usize>) -> anyhow::Result<Starter> {
    // Reliable, volatile like every publisher here, but a deep reader history: samples the
    // pumps have not taken yet are not overwritten by newer ones during a burst (history
    // is not a matching policy, so this still matches keep-last-10 writers).
    let qos = reliable_qos().history(ros2_client::qos::History::KeepLast {
        depth: READER_DEPTH,
    });
    macro_rules! typed {
        ($($m:ty),*) => {
            $(if sel.type_name == <$m>::NAME {
                let sub = node.subscription::<$m>(&sel.name, &qos)?;
                return Ok(pump::<$m>(sub, record));
            })*
        };
    }
    typed!(
        BrakeState,
        SupportingForce,
        FluidPressure,
        ValveCommand,
        ControllerState,
        ForceDemand,
        Friction,
        Suspension,
        DiagnosticArray,
        Clock
    );
    anyhow::bail!(
        "topic {}: no subscriber for type {}",
        sel.name,
        sel.type_name
    )
}

/// The recorder process: exit code 0 after a clean stop, 1 on any error (the summary JSON
/// is printed in both cases once recording started).
pub fn node_main(args: Vec<String>) -> std::process::ExitCode {
    if let Some(code) = brake_node::cli::answer::<RecorderConfig>(&USAGE, &args) {
        return code;
    }
    return_large_blocks_when_freed();
    brake_node::ros::run_node(NODE, main_inner(args))
}

/// Hands the pages of freed memory in every malloc arena back to the system. Called after
/// a split bag closed a file: the closed file's chunk index (one entry per chunk, kept
/// until the file's summary is written) and its writer were freed in the middle of an
/// arena, where glibc keeps the pages resident; without it the recorder kept the largest
/// file's worth for good. A few milliseconds, once per file, on the writer thread.
pub(crate) fn release_freed_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: malloc_trim only returns free pages of the allocator's own arenas.
        unsafe { libc::malloc_trim(0) };
    }
}

/// Blocks [B] from which glibc's malloc maps memory of its own for each one.
const MMAP_THRESHOLD: i32 = 128 * 1024;

/// Keeps the bag writer's large buffers out of the malloc arenas. glibc raises its mmap
/// threshold each time a mapped block is freed (up to 32 MiB), and blocks below the
/// threshold come from an arena, whose pages stay resident after a free. Each file of a
/// split bag frees its writer (a 3.7 MB zstd context, chunk buffers of up to
/// `chunk_size`), so every rotation raised the threshold and put the next file's buffers
/// in an arena. A fixed threshold (it also fixes the trim threshold) maps every block of
/// 128 KiB or more on its own and unmaps it when freed. (The larger part of the steps the
/// split-bag soak showed at each rotation was the writer's stall while the closed file
/// was synced; `brake_bag` now syncs it on a thread of its own.) Other allocators are left
/// alone.
fn return_large_blocks_when_freed() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    {
        // SAFETY: mallopt only changes the allocator's tuning; called before any thread
        // of this node starts.
        if unsafe { libc::mallopt(libc::M_MMAP_THRESHOLD, MMAP_THRESHOLD) } != 1 {
            // Logging is not set up yet.
            eprintln!("{NODE}: mallopt(M_MMAP_THRESHOLD, {MMAP_THRESHOLD}) refused");
        }
    }
}

/// What `--help` says.
pub const USAGE: brake_node::cli::NodeUsage = brake_node::cli::NodeUsage {
    name: NODE,
    version: env!("CARGO_PKG_VERSION"),
    about: "records the brake topics of one or many units into a rosbag2-compatible MCAP bag",
    topics: "in:  every selected brake topic, /clock, /diagnostics (see the topics and namespaces parameters)\nout: a bag directory (<name>_0.mcap and metadata.yaml) under the output parameter",
};

async fn main_inner(args: Vec<String>) -> anyhow::Result<()> {
    let start = brake_node::ros::startup_from(args)?;
    let mut tree: ParamTree<RecorderConfig> = brake_node::ros::load_params(&start, NODE)?;
    if tree.config().start_paused {
        // `ros2 param get paused` tells the truth from the start.
        tree.set("paused", &brake_node::param_tree::ParamValue::Bool(true))
            .map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    let cfg = tree.config().clone();
    let sim_time = brake_node::ros::use_sim_time(&start, NODE)?;
    // From here on a parameter set may change only `paused`.
    set_running(Some(cfg.clone()));
    let (utx, urx) = tokio::sync::watch::channel(cfg.clone());
    let mut node = RosNode::new(&start, NODE, Arc::new(Mutex::new(tree)), utx)?;
    let selected = select_topics(&cfg, &node.namespace, |t| node.resolve(t))?;
    let mut starters = Vec::new();
    for (i, s) in selected.iter().enumerate() {
        starters.push(subscribe(&mut node, s, Some(i))?);
    }
    if sim_time && !selected.iter().any(|s| s.name == node.resolve("/clock")) {
        let clock = Selected {
            name: node.resolve("/clock"),
            package: "rosgraph_msgs",
            type_name: "Clock",
        };
        starters.push(subscribe(&mut node, &clock, None)?);
    }
    let topics: Vec<TopicSpec> = selected
        .iter()
        .map(|s| TopicSpec {
            name: s.name.clone(),
            ros_type: s.ros_type(),
            qos: RELIABLE_VOLATILE_10.to_string(),
        })
        .collect();
    let io = RecorderIo {
        topics,
        connect: Box::new(move |feed| {
            for s in starters {
                s(feed.clone());
            }
            Ok(())
        }),
        updates: urx,
        stop: Box::pin(shutdown_signal()),
        sim_time,
        wall_clock: crate::pipeline::wall_ns,
    };
    let result = run(cfg, io).await;
    let printed = match &result {
        Ok(s) => Some(s.clone()),
        Err(RecordError::Storage { summary, .. }) => Some((**summary).clone()),
        Err(_) => None,
    };
    if let Some(s) = printed {
        println!("{}", s.to_json());
    }
    node.shutdown().await;
    set_running(None);
    result.map(|_| ()).map_err(anyhow::Error::from)
}
