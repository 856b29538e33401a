//! `brake_unit` as a container (`container.cars` > 0): many composed units in one process
//! on one DDS participant (ROS 2 composition), each a node of its own in its namespace
//! with its own topics, parameters and `/diagnostics`, stepped by a few loop threads on one
//! real-time deadline ([`crate::container::drive_units`]). Each loop thread takes from its
//! units' readers on one poll and writes their outputs itself, as a single unit's does.

use crate::plant::{PlantInput, PlantNodeConfig, PlantOutput, PlantSummary};
use crate::plant_shell::{
    add_inputs, frozen_unit_params, open_topics, write_summary, Writers, UNIT_NODE,
};
use crate::unit::UnitNodeConfig;
use brake_node::diagnostics::Diagnostic;
use brake_node::param_tree::ParamTree;
use brake_node::polled_readers::PolledReaders;
use brake_node::ros::{wall_ns, wall_stamp, RosNode, SharedContext, Startup};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// Where one unit's outputs go.
struct UnitOut {
    writers: Writers,
    frame: String,
    diagnostics: tokio::sync::mpsc::Sender<Diagnostic>,
    quarantiner: brake_node::ros::Quarantiner,
}

/// One loop thread's I/O: the readers of its units on one poll, their writers.
struct ContainerIo {
    readers: PolledReaders<(usize, PlantInput)>,
    units: Vec<UnitOut>,
    stop: Arc<AtomicBool>,
}

impl brake_node::driver::LoopIo<(usize, PlantInput), (usize, PlantOutput)> for ContainerIo {
    fn wait(&mut self, timeout: std::time::Duration, buf: &mut Vec<(usize, PlantInput)>) -> bool {
        !self.stop.load(Ordering::Relaxed) && self.readers.wait(timeout, buf)
    }

    fn poll(&mut self, buf: &mut Vec<(usize, PlantInput)>) -> bool {
        self.wait(std::time::Duration::ZERO, buf)
    }

    fn emit(&mut self, (u, o): (usize, PlantOutput)) -> bool {
        if let Some(out) = self.units.get(u) {
            out.writers
                .publish(&out.frame, o, &out.diagnostics, &out.quarantiner);
        }
        !self.stop.load(Ordering::Relaxed)
    }
}

/// Runs the units named by `namespaces`, all with the parameters of `tree` (`cfg` its
/// plant part), until `node.duration` has passed or a signal.
pub(crate) async fn run(
    start: Startup,
    tree: ParamTree<UnitNodeConfig>,
    cfg: PlantNodeConfig,
    namespaces: Vec<String>,
) -> anyhow::Result<()> {
    let unit = tree.config().clone();
    anyhow::ensure!(
        !brake_node::ros::use_sim_time(&start, UNIT_NODE)?,
        "use_sim_time: a container of units runs on the wall clock (container.cars > 0)"
    );
    let valve = unit.valve();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = unit.container.loop_threads(cores);
    let created = std::time::Instant::now();
    let shared = SharedContext::new(&start)?;
    // One frozen tree serves every unit: they share their parameters.
    let params = frozen_unit_params(tree);
    let (updates, _rx) = tokio::sync::watch::channel(unit.clone());
    let stop = Arc::new(AtomicBool::new(false));
    let mut groups = Vec::with_capacity(threads);
    for _ in 0..threads {
        groups.push(ContainerIo {
            readers: PolledReaders::new()?,
            units: Vec::new(),
            stop: stop.clone(),
        });
    }
    let mut nodes = Vec::with_capacity(namespaces.len());
    let mut publishers = Vec::with_capacity(namespaces.len());
    // Readers each unit's state waits for (`unit.wait_for_state_readers`).
    let state_readers = unit.unit.wait_for_state_readers as usize;
    let mut wanted = Vec::new();
    for (i, ns) in namespaces.iter().enumerate() {
        let mut node = RosNode::on_context(
            &shared,
            &start,
            UNIT_NODE,
            Some(ns),
            params.clone(),
            updates.clone(),
        )?;
        let (writers, readers) = open_topics(&mut node, &cfg, true)?;
        wanted.push(writers.state_readers(state_readers, ns));
        let group = &mut groups[i % threads];
        let local = group.units.len();
        add_inputs(
            &mut group.readers,
            &mut node,
            readers,
            false,
            &cfg,
            move |x| (local, x),
        )?;
        let (diagnostics, mut diag_rx) = tokio::sync::mpsc::channel(64);
        let quarantiner = node.quarantiner();
        let node = Arc::new(node);
        let diag_node = node.clone();
        publishers.push(tokio::spawn(async move {
            while let Some(d) = diag_rx.recv().await {
                diag_node.diagnose(&d, wall_stamp()).await;
            }
        }));
        group.units.push(UnitOut {
            writers,
            frame: ns.trim_start_matches('/').to_string(),
            diagnostics,
            quarantiner,
        });
        nodes.push(node);
    }
    if !brake_node::ros::wait_for_readers(&shared.context().domain_participant(), &wanted).await {
        return Ok(());
    }
    tracing::info!(
        units = namespaces.len(),
        threads,
        first = %namespaces.first().map(String::as_str).unwrap_or_default(),
        created_s = created.elapsed().as_secs_f64(),
        step = cfg.integration.step,
        "container running: every unit's node and topics created"
    );
    // Loops that ended: on a signal the nodes stop while the loops finish their last wait,
    // and the process waits for them (their timing lines) before it exits.
    let ended = Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let realtime = unit.unit.realtime.clone();
    let loops = groups.into_iter().map(|io| {
        let (cfg, valve, n, ended) = (cfg.clone(), valve.clone(), io.units.len(), ended.clone());
        let realtime = realtime.clone();
        brake_node::driver::run_on_thread("units loop", stop.clone(), io, move |io| {
            let scheduling = realtime.apply_to_current_thread();
            tracing::info!(units = n, %scheduling, "container loop thread");
            let spin_ns = brake_node::timing::nanos_of_secs(realtime.spin);
            let r = crate::container::drive_units(&cfg, &valve, n, io, wall_ns, spin_ns);
            ended.fetch_add(1, Ordering::Release);
            r
        })
    });
    let at_end = cfg.node.at_end;
    let summary_file = cfg.node.summary_file.clone();
    let run = brake_node::ros::run_nodes_until_signal(
        UNIT_NODE,
        nodes,
        publishers,
        futures::future::try_join_all(loops),
        at_end,
        |ended: &Vec<brake_node::driver::LoopEnded<Vec<PlantSummary>, ContainerIo>>| {
            let groups: Vec<&Vec<PlantSummary>> = ended.iter().map(|e| &e.result).collect();
            let all: Vec<&PlantSummary> = groups.iter().copied().flatten().collect();
            tracing::info!(
                units = all.len(),
                steps = all.iter().map(|s| s.steps).max().unwrap_or(0),
                accepted = all.iter().map(|s| s.accepted).sum::<u64>(),
                rejected = all.iter().map(|s| s.rejected).sum::<u64>(),
                "container finished"
            );
            // After the log line: a launcher reads it once the file appears.
            write_summary(
                &summary_file,
                &ContainerSummary::of(&namespaces, threads, &groups),
            );
        },
    )
    .await;
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(1);
    while ended.load(Ordering::Acquire) < threads && std::time::Instant::now() < deadline {
        tokio::time::sleep(std::time::Duration::from_millis(10)).await;
    }
    run
}

/// How a container's run ended (the JSON of its `node.summary_file`): each unit's summary
/// by namespace.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ContainerSummary {
    pub units: std::collections::BTreeMap<String, PlantSummary>,
}

impl ContainerSummary {
    /// From the loops' summaries: unit `i` of `namespaces` ran as unit `i / threads` of
    /// loop `i % threads`.
    fn of(namespaces: &[String], threads: usize, groups: &[&Vec<PlantSummary>]) -> Self {
        let units = namespaces
            .iter()
            .enumerate()
            .filter_map(|(i, ns)| {
                let s = groups.get(i % threads)?.get(i / threads)?;
                Some((ns.clone(), s.clone()))
            })
            .collect();
        Self { units }
    }
}
