//! `brake_disturbance`: plays a scenario file's friction coefficient (`friction`),
//! suspension travel and arm length change (`suspension`) and optionally its demand
//! (`force_demand`). In lockstep it answers every `/clock` tick of the plant.

use crate::{
    run_with_clock, DisturbanceInput, DisturbanceIo, DisturbanceNodeConfig, DisturbanceOutput,
};
use anyhow::Context as _;
use brake_msgs::standard::Clock;
use brake_msgs::{BrakeState, ForceDemand, Friction, Header, Suspension, Time};
use brake_node::ros::{forward, reader_qos, wall_ns, writer_qos, RosNode};
use brake_node::timing::TimingMode;
use brake_params::{read_file, Validate};
use brake_plant_sim::scenario::Scenario;
use std::sync::{Arc, Mutex};

const NODE: &str = "brake_disturbance";

/// Runs the node with the process arguments `args` (program name first).
pub fn node_main(args: Vec<String>) -> std::process::ExitCode {
    if let Some(code) = brake_node::cli::answer::<DisturbanceNodeConfig>(&USAGE, &args) {
        return code;
    }
    brake_node::ros::run_node(NODE, main_inner(args))
}

/// What `--help` says.
pub const USAGE: brake_node::cli::NodeUsage = brake_node::cli::NodeUsage {
    name: NODE,
    version: env!("CARGO_PKG_VERSION"),
    about: "plays a scenario file (-p scenario:=FILE): friction coefficient, suspension travel, arm length change and demand",
    topics: "in:  /clock (rosgraph_msgs/Clock), brake_state (brake_msgs/BrakeState)\nout: friction (brake_msgs/Friction), suspension (brake_msgs/Suspension),\n     force_demand (brake_msgs/ForceDemand, with publish_demand), /diagnostics",
};

async fn main_inner(args: Vec<String>) -> anyhow::Result<()> {
    let start = brake_node::ros::startup_from(args)?;
    let tree = brake_node::ros::load_params::<DisturbanceNodeConfig>(&start, NODE)?;
    let cfg = tree.config().clone();
    let use_sim_time = brake_node::ros::use_sim_time(&start, NODE)?;
    cfg.validate().context("brake_disturbance parameters")?;
    let path = std::path::Path::new(&cfg.scenario);
    let scenario = Scenario::from_yaml(&read_file(path)?, &cfg.scenario)?;
    let frozen = tree.frozen("restart the node to play another scenario");
    let (tx, _rx) = tokio::sync::watch::channel(cfg.clone());
    let base = start.ros_args.namespace.as_deref();
    if let Some(namespaces) = cfg.container.namespaces(base) {
        anyhow::ensure!(
            !use_sim_time,
            "use_sim_time: a container's generator runs on the wall clock (container.cars > 0)"
        );
        let params = Arc::new(Mutex::new(frozen));
        return run_container(start, params, tx, cfg, scenario, namespaces).await;
    }
    let mut node = RosNode::new(&start, NODE, Arc::new(Mutex::new(frozen)), tx)?;
    // Real time: writers that never wait on a reader that stopped acknowledging, and
    // best-effort readers, so a dead peer cannot hold this node back (docs/fail_safe.md,
    // "Liveness"); lockstep keeps reliable delivery everywhere.
    let (wq, rq) = (writer_qos(cfg.mode), reader_qos(cfg.mode));
    let mu_pub = node.publisher::<Friction>("friction", &wq)?;
    let geo_pub = node.publisher::<Suspension>("suspension", &wq)?;
    let demand_pub = node.publisher::<ForceDemand>("force_demand", &wq)?;
    let clock_sub = node.subscription::<Clock>("/clock", &rq)?;
    let state_sub = node.subscription::<BrakeState>("brake_state", &rq)?;
    let every = cfg.min_readers_per_topic as usize;
    let mut wanted = vec![
        brake_node::ros::wanted("friction", every, &mu_pub),
        brake_node::ros::wanted("suspension", every, &geo_pub),
    ];
    if cfg.publish_demand {
        wanted.push(brake_node::ros::wanted("force_demand", every, &demand_pub));
    }
    if !brake_node::ros::wait_for_readers(&node.participant(), &wanted).await {
        return Ok(());
    }
    let (in_tx, in_rx) = tokio::sync::mpsc::channel(1024);
    // A SIGKILLed plant stays in discovery for its lease (5 s by default): in real time its restarted
    // successor takes the one-writer inputs once the old writer was silent for longer than
    // an input may be old.
    let silence = std::time::Duration::from_secs_f64(cfg.max_input_age);
    let one_writer = |check: brake_node::ingress::WriterCheck| match cfg.mode {
        TimingMode::RealTime => check.release_after_silence(silence),
        TimingMode::Lockstep => check,
    };
    let check = one_writer(node.writer_check::<Clock>("/clock", true, None));
    forward(clock_sub, "/clock", check, in_tx.clone(), |m: Clock| {
        DisturbanceInput::Clock {
            stamp_ns: m.clock.as_nanos(),
        }
    });
    let check = one_writer(node.writer_check::<BrakeState>("brake_state", true, None));
    forward(state_sub, "brake_state", check, in_tx, plant_state);
    let (out_tx, mut out_rx) = tokio::sync::mpsc::channel::<DisturbanceOutput>(1024);
    let frame = node.namespace.trim_start_matches('/').to_string();
    let node = Arc::new(node);
    let diag_node = node.clone();
    let writers = SampleWriters {
        friction: mu_pub,
        suspension: geo_pub,
        demand: demand_pub,
        frame,
    };
    let publisher = tokio::spawn(async move {
        while let Some(o) = out_rx.recv().await {
            writers.output(o, &diag_node).await;
        }
    });
    tracing::info!(scenario = %scenario.name, timing = ?cfg.mode, "disturbance generator running");
    let at_end = cfg.at_end;
    let io = DisturbanceIo {
        inputs: in_rx,
        outputs: out_tx,
        wall_clock: wall_ns,
    };
    brake_node::ros::run_until_signal(
        NODE,
        node,
        publisher,
        run_with_clock(cfg, scenario, io, use_sim_time),
        at_end,
        |n| tracing::info!(samples = n, "disturbance generator finished"),
    )
    .await
}

/// One unit's sample writers and the frame its samples are stamped with.
struct SampleWriters {
    friction: ros2_client::Publisher<Friction>,
    suspension: ros2_client::Publisher<Suspension>,
    demand: ros2_client::Publisher<ForceDemand>,
    frame: String,
}

impl SampleWriters {
    /// Publishes one output of a core: a sample on the unit's topics, a status on
    /// `node`'s `/diagnostics`, a quarantine at its participant.
    async fn output(&self, o: DisturbanceOutput, node: &RosNode) {
        let x = match o {
            DisturbanceOutput::Sample(x) => x,
            DisturbanceOutput::Diagnostic(d) => {
                node.diagnose(&d, brake_node::ros::wall_stamp()).await;
                return;
            }
            DisturbanceOutput::Quarantine(q) => {
                node.quarantiner().apply(&q);
                return;
            }
        };
        let header = Header {
            stamp: Time::from_nanos(x.stamp_ns),
            frame_id: self.frame.clone(),
        };
        if let Some(d) = x.demand {
            let _ = self
                .demand
                .async_publish(ForceDemand {
                    header: header.clone(),
                    force: d,
                })
                .await;
        }
        let _ = self
            .suspension
            .async_publish(Suspension {
                header: header.clone(),
                suspension_travel: x.suspension_travel,
                arm_length_change: x.arm_length_change,
            })
            .await;
        let _ = self
            .friction
            .async_publish(Friction {
                header,
                friction_coefficient: x.friction_coefficient,
            })
            .await;
    }
}

/// The generator of a container of units (`container.cars` > 0): one node per unit in its
/// namespace on one participant, each unit's scenario reseeded with its index, one loop
/// ([`crate::drive_units`]) sampling them all at `publish_rate` on the wall clock. It
/// reads each unit's `brake_state` only when a profile depends on speed or temperature.
async fn run_container(
    start: brake_node::ros::Startup,
    params: Arc<Mutex<brake_node::param_tree::ParamTree<DisturbanceNodeConfig>>>,
    updates: tokio::sync::watch::Sender<DisturbanceNodeConfig>,
    cfg: DisturbanceNodeConfig,
    scenario: Scenario,
    namespaces: Vec<String>,
) -> anyhow::Result<()> {
    let shared = brake_node::ros::SharedContext::new(&start)?;
    let (wq, rq) = (writer_qos(cfg.mode), reader_qos(cfg.mode));
    let silence = std::time::Duration::from_secs_f64(cfg.max_input_age);
    let (in_tx, in_rx) = tokio::sync::mpsc::channel::<(usize, DisturbanceInput)>(4096);
    let (out_tx, mut out_rx) = tokio::sync::mpsc::channel::<(usize, DisturbanceOutput)>(4096);
    let mut nodes = Vec::with_capacity(namespaces.len());
    let mut units = Vec::with_capacity(namespaces.len());
    let context = scenario.uses_plant_state();
    tracing::info!(
        reads_brake_state = context,
        "brake_state is read only for profiles of speed or temperature"
    );
    for (u, ns) in namespaces.iter().enumerate() {
        let mut node = RosNode::on_context(
            &shared,
            &start,
            NODE,
            Some(ns),
            params.clone(),
            updates.clone(),
        )?;
        units.push(SampleWriters {
            friction: node.publisher::<Friction>("friction", &wq)?,
            suspension: node.publisher::<Suspension>("suspension", &wq)?,
            demand: node.publisher::<ForceDemand>("force_demand", &wq)?,
            frame: ns.trim_start_matches('/').to_string(),
        });
        // brake_state only gives the context of speed- and temperature-dependent
        // profiles: without one, reading 100 states a second per unit would cost the
        // generator more than all it sends.
        if context {
            let state_sub = node.subscription::<BrakeState>("brake_state", &rq)?;
            let check = node
                .writer_check::<BrakeState>("brake_state", true, None)
                .release_after_silence(silence);
            // Each unit's inputs through a channel of its own, tagged on the way into the
            // loop's (one more hand-off costs nothing that matters at these rates).
            let (unit_tx, mut unit_rx) = tokio::sync::mpsc::channel(64);
            forward(state_sub, "brake_state", check, unit_tx, plant_state);
            let all = in_tx.clone();
            tokio::spawn(async move {
                while let Some(i) = unit_rx.recv().await {
                    if all.send((u, i)).await.is_err() {
                        break;
                    }
                }
            });
        }
        nodes.push(Arc::new(node));
    }
    // Without brake_state readers nothing else holds the loop's inputs open, and a loop
    // whose inputs closed ends.
    let _inputs_open = (!context).then(|| in_tx.clone());
    drop(in_tx);
    // Every unit's topics get their readers (`min_readers_per_topic`) before any sample.
    let every = cfg.min_readers_per_topic as usize;
    let mut wanted = Vec::new();
    for (ns, w) in namespaces.iter().zip(&units) {
        wanted.push(brake_node::ros::wanted(
            format!("{ns}/friction"),
            every,
            &w.friction,
        ));
        wanted.push(brake_node::ros::wanted(
            format!("{ns}/suspension"),
            every,
            &w.suspension,
        ));
        if cfg.publish_demand {
            wanted.push(brake_node::ros::wanted(
                format!("{ns}/force_demand"),
                every,
                &w.demand,
            ));
        }
    }
    if !brake_node::ros::wait_for_readers(&shared.context().domain_participant(), &wanted).await {
        return Ok(());
    }
    let scenarios: Vec<Scenario> = (0..namespaces.len() as u64)
        .map(|u| scenario.for_unit(u))
        .collect();
    let out_nodes = nodes.clone();
    let publisher = tokio::spawn(async move {
        while let Some((u, o)) = out_rx.recv().await {
            if let (Some(w), Some(n)) = (units.get(u), out_nodes.get(u)) {
                w.output(o, n).await;
            }
        }
    });
    tracing::info!(
        scenario = %scenario.name,
        units = namespaces.len(),
        first = %namespaces.first().map(String::as_str).unwrap_or_default(),
        rate_hz = cfg.publish_rate,
        "disturbance generator running for a container"
    );
    let at_end = cfg.at_end;
    let core = brake_node::driver::run_on_channels("disturbance", in_rx, out_tx, move |io| {
        Ok(crate::drive_units(&cfg, &scenarios, io, wall_ns))
    });
    brake_node::ros::run_nodes_until_signal(NODE, nodes, vec![publisher], core, at_end, |n| {
        tracing::info!(samples = n, "disturbance generator finished")
    })
    .await
}

/// The sampling context a plant's `brake_state` gives: vehicle speed |omega| r and disc
/// temperature. NaN and inf pass through unchanged and are rejected by the core.
fn plant_state(m: BrakeState) -> DisturbanceInput {
    let wheel_radius = brake_plant_sim::params::DiscParams::default().wheel_radius;
    DisturbanceInput::PlantState {
        stamp_ns: m.header.stamp.as_nanos(),
        speed: m.angular_velocity.abs() * wheel_radius,
        temperature: m.disc_temperature,
    }
}
