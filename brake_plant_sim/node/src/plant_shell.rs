//! `brake_plant_sim`: the brake plant as a ROS 2 node. Publishes `supporting_force`,
//! `pressure` (sensor_msgs/FluidPressure), `brake_state` and, in lockstep, `/clock`;
//! subscribes `valve_command`, `friction`, `suspension`. Default namespace `/brake`.
//!
//! The same shell runs `brake_unit`, the composed unit ([`crate::unit`]): the plant with
//! its valve in-process, subscribing `force_demand` instead of `valve_command`.

use crate::plant::{PlantInput, PlantNodeConfig, PlantOutput, TimingMode};
use brake_msgs::standard::{Clock, FluidPressure};
use brake_msgs::{
    BrakeState, ControllerState, ForceDemand, Friction, Header, SupportingForce, Suspension, Time,
    ValveCommand,
};
use brake_node::polled_readers::PolledReaders;
use brake_node::ros::{reader_qos, wait_for_readers, wall_ns, wanted, writer_qos, RosNode, Wanted};
use ros2_client::{Publisher, Subscription};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

const NODE: &str = "brake_plant_sim";
pub(crate) const UNIT_NODE: &str = "brake_unit";

/// Runs the node with the process arguments `args` (program name first).
pub fn node_main(args: Vec<String>) -> std::process::ExitCode {
    if let Some(code) = brake_node::cli::answer::<PlantNodeConfig>(&USAGE, &args) {
        return code;
    }
    brake_node::ros::run_node(NODE, main_inner(args, false))
}

/// Runs the composed unit with the process arguments `args` (program name first).
pub fn unit_main(args: Vec<String>) -> std::process::ExitCode {
    if let Some(code) = brake_node::cli::answer::<crate::unit::UnitNodeConfig>(&UNIT_USAGE, &args) {
        return code;
    }
    brake_node::ros::run_node(UNIT_NODE, main_inner(args, true))
}

/// What `brake_unit --help` says.
pub const UNIT_USAGE: brake_node::cli::NodeUsage = brake_node::cli::NodeUsage {
    name: UNIT_NODE,
    version: env!("CARGO_PKG_VERSION"),
    about: "a composed brake unit: plant and hydromechanical valve in one node, the loop closed in-process at the model's step; time master in lockstep. Unlike the plant's, node.wait_for_subscribers defaults to 0 and, in lockstep, node.wait_for_disturbance to true",
    topics: "in:  force_demand (brake_msgs/ForceDemand), friction (brake_msgs/Friction),\n     suspension (brake_msgs/Suspension)\nout: supporting_force (brake_msgs/SupportingForce), pressure (sensor_msgs/FluidPressure),\n     brake_state (brake_msgs/BrakeState), every unit.publish_rate; /clock\n     (rosgraph_msgs/Clock, lockstep), /diagnostics (diagnostic_msgs/DiagnosticArray)",
};

/// What `--help` says.
pub const USAGE: brake_node::cli::NodeUsage = brake_node::cli::NodeUsage {
    name: NODE,
    version: env!("CARGO_PKG_VERSION"),
    about: "simulates the brake (hydraulics, valve edges, caliper, pads, linkage, disc); time master in lockstep",
    topics: "in:  valve_command (brake_msgs/ValveCommand), friction (brake_msgs/Friction),\n     suspension (brake_msgs/Suspension), force_demand (brake_msgs/ForceDemand, real time:\n     the demand of the pressure fallback when valve_command stops)\nout: supporting_force (brake_msgs/SupportingForce), pressure (sensor_msgs/FluidPressure),\n     brake_state (brake_msgs/BrakeState), /clock (rosgraph_msgs/Clock, lockstep),\n     /diagnostics (diagnostic_msgs/DiagnosticArray)",
};

async fn main_inner(args: Vec<String>, composed: bool) -> anyhow::Result<()> {
    let (mut node, cfg, valve, use_sim_time, state_readers) = if composed {
        let (start, tree, cfg) = load_unit(args)?;
        let base = start.ros_args.namespace.as_deref();
        if let Some(namespaces) = tree.config().container.namespaces(base) {
            return crate::container_shell::run(start, tree, cfg, namespaces).await;
        }
        let state_readers = tree.config().unit.wait_for_state_readers as usize;
        let (node, valve, sim) = unit_node(&start, tree)?;
        (node, cfg, Some(valve), sim, state_readers)
    } else {
        let (node, cfg, sim) = configure(args)?;
        (node, cfg, None, sim, 0)
    };
    let (writers, readers) = open_topics(&mut node, &cfg, composed)?;
    let mut wanted = writers.wanted(&cfg);
    if state_readers > 0 {
        wanted.push(writers.state_readers(state_readers, &node.namespace));
    }
    if !wait_for_readers(&node.participant(), &wanted).await {
        return Ok(());
    }
    let follow_clock = use_sim_time && cfg.node.mode == TimingMode::RealTime;
    let inputs = polled_inputs(&mut node, readers, follow_clock, &cfg)?;
    run(node, writers, inputs, cfg, valve, use_sim_time).await
}

/// [`configure`] for the composed unit: its parameters (the plant's, the controller's law
/// and `unit.*`), frozen while it runs as the plant's are. A unit waits for no reader of
/// `supporting_force` unless `node.wait_for_subscribers` is given (nothing in it needs
/// one), and in lockstep for each step's `friction` and `suspension` unless
/// `node.wait_for_disturbance` is given.
pub(crate) fn load_unit(
    args: Vec<String>,
) -> anyhow::Result<(
    brake_node::ros::Startup,
    brake_node::param_tree::ParamTree<crate::unit::UnitNodeConfig>,
    PlantNodeConfig,
)> {
    let start = brake_node::ros::startup_from(args)?;
    let mut tree = brake_node::ros::load_params::<crate::unit::UnitNodeConfig>(&start, UNIT_NODE)?;
    let mode = tree.config().node.mode;
    brake_node::ros::apply_realtime_step_default(&start, UNIT_NODE, mode, &mut tree)?;
    let unit = tree.config();
    let mut cfg = unit.plant_config();
    if !brake_node::ros::param_given(&start, UNIT_NODE, "node.wait_for_subscribers")? {
        cfg.node.wait_for_subscribers = 0;
    }
    // Lockstep waits for each step's disturbance unless told otherwise: with nothing to
    // wait for, the time master would run as fast as it can, for ever with duration 0.
    if !brake_node::ros::param_given(&start, UNIT_NODE, "node.wait_for_disturbance")? {
        cfg.node.wait_for_disturbance = cfg.node.mode == TimingMode::Lockstep;
    }
    tracing::info!(
        publish_every = unit.publish_every(),
        wait_for_demand = unit.unit.wait_for_demand,
        law = ?unit.mode,
        units = unit.container.units(),
        "composed unit: valve in-process"
    );
    Ok((start, tree, cfg))
}

/// A unit's parameters as its node serves them: frozen while it runs.
pub(crate) fn frozen_unit_params(
    tree: brake_node::param_tree::ParamTree<crate::unit::UnitNodeConfig>,
) -> Arc<Mutex<brake_node::param_tree::ParamTree<crate::unit::UnitNodeConfig>>> {
    Arc::new(Mutex::new(tree.frozen(
        "unit parameters are fixed while the node runs; restart it with the new value",
    )))
}

/// The node of a single composed unit, its valve and whether it runs on sim time.
fn unit_node(
    start: &brake_node::ros::Startup,
    tree: brake_node::param_tree::ParamTree<crate::unit::UnitNodeConfig>,
) -> anyhow::Result<(RosNode, crate::plant::InProcessValve, bool)> {
    let unit = tree.config().clone();
    let use_sim_time = brake_node::ros::use_sim_time(start, UNIT_NODE)?;
    let (tx, _rx) = tokio::sync::watch::channel(unit.clone());
    let node = RosNode::new(start, UNIT_NODE, frozen_unit_params(tree), tx)?;
    Ok((node, unit.valve(), use_sim_time))
}

/// Parse and configure: the arguments, the parameter file and `-p` overrides (refused if
/// invalid), and the node itself, whose model parameters are frozen while it runs.
fn configure(args: Vec<String>) -> anyhow::Result<(RosNode, PlantNodeConfig, bool)> {
    let start = brake_node::ros::startup_from(args)?;
    let mut tree = brake_node::ros::load_params::<PlantNodeConfig>(&start, NODE)?;
    let mode = tree.config().node.mode;
    brake_node::ros::apply_realtime_step_default(&start, NODE, mode, &mut tree)?;
    let cfg = tree.config().clone();
    let use_sim_time = brake_node::ros::use_sim_time(&start, NODE)?;
    // Model parameters are fixed while the plant runs: a set is refused, not half-applied.
    let frozen = tree
        .frozen("plant parameters are fixed while the node runs; restart it with the new value");
    let (tx, _rx) = tokio::sync::watch::channel(cfg.clone());
    let node = RosNode::new(&start, NODE, Arc::new(Mutex::new(frozen)), tx)?;
    Ok((node, cfg, use_sim_time))
}

/// The plant's writers.
pub(crate) struct Writers {
    /// `None` for a composed unit in real time, which never publishes it (a container's
    /// units would be as many `/clock` writers).
    clock: Option<Publisher<Clock>>,
    force: Publisher<SupportingForce>,
    pressure: Publisher<FluidPressure>,
    state: Publisher<BrakeState>,
    /// Lockstep: the controller's last state, for a restarted controller.
    held: Option<Publisher<ControllerState>>,
    /// Samples each writer could not send.
    failed: [brake_node::ros::SendFailures; 5],
}

/// The plant's readers (`/clock` is added with the polled readers, only when followed).
pub(crate) struct Readers {
    /// The split plant only (a composed unit has its valve).
    valve: Option<Subscription<ValveCommand>>,
    friction: Subscription<Friction>,
    suspension: Subscription<Suspension>,
    /// Real time: the demand the pressure fallback brakes to; a composed unit's demand.
    demand: Option<Subscription<ForceDemand>>,
    /// Lockstep only: the controller's state after each step.
    controller_state: Option<Subscription<ControllerState>>,
}

/// Node and topics: the writers and readers of the plant, on the QoS of its settings.
/// In real time writers never wait and readers are best effort, so a dead peer cannot
/// freeze the plant nor the plant a peer (`brake_node::ros::writer_qos`). A `composed`
/// unit has no `valve_command`, `controller_state` or `controller_state_held`, and takes
/// `force_demand` in both modes.
pub(crate) fn open_topics(
    node: &mut RosNode,
    cfg: &PlantNodeConfig,
    composed: bool,
) -> anyhow::Result<(Writers, Readers)> {
    let mode = cfg.node.mode;
    let split_lockstep = mode == TimingMode::Lockstep && !composed;
    let (out, inp) = (writer_qos(mode), reader_qos(mode));
    let (fast_out, fast_in) = (
        cfg.node.loop_qos.writer(mode),
        cfg.node.loop_qos.reader(mode),
    );
    let writers = Writers {
        clock: match composed && mode == TimingMode::RealTime {
            false => Some(node.publisher::<Clock>("/clock", &out)?),
            true => None,
        },
        force: node.publisher::<SupportingForce>("supporting_force", &fast_out)?,
        pressure: node.publisher::<FluidPressure>("pressure", &fast_out)?,
        state: node.publisher::<BrakeState>("brake_state", &out)?,
        held: match split_lockstep {
            true => Some(node.publisher::<ControllerState>(
                "controller_state_held",
                &brake_node::ros::held_state_qos(),
            )?),
            false => None,
        },
        failed: [
            "/clock",
            "supporting_force",
            "pressure",
            "brake_state",
            "controller_state_held",
        ]
        .map(brake_node::ros::SendFailures::new),
    };
    let readers = Readers {
        valve: match composed {
            false => Some(node.subscription::<ValveCommand>("valve_command", &fast_in)?),
            true => None,
        },
        friction: node.subscription::<Friction>("friction", &inp)?,
        suspension: node.subscription::<Suspension>("suspension", &inp)?,
        demand: match mode == TimingMode::RealTime || composed {
            // Reliable, as the controller's: a setpoint may come only once.
            true => Some(
                node.subscription::<ForceDemand>("force_demand", &brake_node::ros::reliable_qos())?,
            ),
            false => None,
        },
        controller_state: match split_lockstep {
            true => Some(node.subscription::<ControllerState>("controller_state", &inp)?),
            false => None,
        },
    };
    Ok((writers, readers))
}

impl Writers {
    /// Readers wanted before the first step, per published topic; topics nobody waits for
    /// are left out, so they are never counted.
    fn wanted(&self, cfg: &PlantNodeConfig) -> Vec<Wanted> {
        let every = cfg.node.min_readers_per_topic as usize;
        let first = (cfg.node.wait_for_subscribers as usize).max(every);
        let mut w = vec![
            wanted("supporting_force", first, &self.force),
            wanted("pressure", every, &self.pressure),
            wanted("brake_state", every, &self.state),
        ];
        if let Some(c) = &self.clock {
            w.push(wanted("/clock", every, c));
        }
        w.into_iter().filter(|(_, w, _)| *w > 0).collect()
    }

    /// `readers` readers of `brake_state` (`unit.wait_for_state_readers`), for the unit
    /// in `namespace`.
    pub(crate) fn state_readers(&self, readers: usize, namespace: &str) -> Wanted {
        wanted(format!("{namespace}/brake_state"), readers, &self.state)
    }

    /// Publishes one output of the core from the loop thread; a status goes to `diagnostics`
    /// (published by the async side; dropped if its queue is full, never blocking the loop),
    /// a quarantine verdict to `quarantiner`.
    pub(crate) fn publish(
        &self,
        frame: &str,
        o: PlantOutput,
        diagnostics: &tokio::sync::mpsc::Sender<brake_node::diagnostics::Diagnostic>,
        quarantiner: &brake_node::ros::Quarantiner,
    ) {
        match o {
            PlantOutput::Clock { stamp_ns } => {
                let clock = Time::from_nanos(stamp_ns);
                if let Some(w) = &self.clock {
                    self.failed[0].note(w.publish(Clock { clock }));
                }
            }
            PlantOutput::State {
                stamp_ns,
                outputs,
                inputs,
                state,
            } => {
                let header = Header {
                    stamp: Time::from_nanos(stamp_ns),
                    frame_id: frame.to_string(),
                };
                let r = self.force.publish(SupportingForce {
                    header: header.clone(),
                    force: outputs.supporting_force,
                });
                self.failed[1].note(r);
                let r = self.pressure.publish(FluidPressure {
                    header: header.clone(),
                    fluid_pressure: outputs.pressure,
                    variance: 0.0,
                });
                self.failed[2].note(r);
                let msg = BrakeState {
                    header,
                    pressure: outputs.pressure,
                    normal_force: outputs.normal_force,
                    friction_force: outputs.friction_force,
                    supporting_force: outputs.supporting_force,
                    brake_torque: outputs.brake_torque,
                    friction_coefficient: inputs.friction_coefficient,
                    alpha: outputs.alpha,
                    spool_position: inputs.spool_position,
                    piston_position: state.piston_position,
                    piston_velocity: state.piston_velocity,
                    angular_velocity: state.angular_velocity,
                    disc_temperature: state.disc_temperature,
                    suspension_travel: inputs.suspension_travel,
                    arm_length_change: inputs.arm_length_change,
                };
                self.failed[3].note(self.state.publish(msg));
            }
            PlantOutput::HeldControllerState(m) => {
                if let Some(p) = &self.held {
                    self.failed[4].note(p.publish(m));
                }
            }
            PlantOutput::Diagnostic(d) => {
                let _ = diagnostics.try_send(d);
            }
            PlantOutput::Quarantine(q) => quarantiner.apply(&q),
        }
    }
}

/// The plant loop's [`brake_node::driver::LoopIo`] on DDS: its readers, taken from on the
/// loop thread, and its writers, written from it.
struct DdsIo {
    readers: PolledReaders<PlantInput>,
    writers: Writers,
    frame: String,
    diagnostics: tokio::sync::mpsc::Sender<brake_node::diagnostics::Diagnostic>,
    quarantiner: brake_node::ros::Quarantiner,
    /// Set when the node stops on a signal: the loop ends within one wait.
    stop: Arc<AtomicBool>,
}

impl brake_node::driver::LoopIo<PlantInput, PlantOutput> for DdsIo {
    fn wait(&mut self, timeout: std::time::Duration, buf: &mut Vec<PlantInput>) -> bool {
        !self.stop.load(Ordering::Relaxed) && self.readers.wait(timeout, buf)
    }

    fn poll(&mut self, buf: &mut Vec<PlantInput>) -> bool {
        self.wait(std::time::Duration::ZERO, buf)
    }

    fn emit(&mut self, o: PlantOutput) -> bool {
        self.writers
            .publish(&self.frame, o, &self.diagnostics, &self.quarantiner);
        !self.stop.load(Ordering::Relaxed)
    }
}

/// The readers (and `/clock` when the plant follows it) for the loop thread, each behind its
/// writer check (one writer per topic), every one waking the loop.
fn polled_inputs(
    node: &mut RosNode,
    readers: Readers,
    follow_clock: bool,
    cfg: &PlantNodeConfig,
) -> anyhow::Result<PolledReaders<PlantInput>> {
    let mut polled = PolledReaders::new()?;
    add_inputs(&mut polled, node, readers, follow_clock, cfg, |i| i)?;
    Ok(polled)
}

/// [`polled_inputs`] into `polled`, each input wrapped by `wrap` (a container tags it with
/// its unit).
pub(crate) fn add_inputs<I: 'static>(
    polled: &mut PolledReaders<I>,
    node: &mut RosNode,
    readers: Readers,
    follow_clock: bool,
    cfg: &PlantNodeConfig,
    wrap: impl Fn(PlantInput) -> I + Clone + Send + 'static,
) -> anyhow::Result<()> {
    if let Some(sub) = readers.demand {
        let check = node.writer_check::<ForceDemand>("force_demand", false, None);
        polled.add_wrapped(
            sub,
            "force_demand",
            check,
            true,
            |m: ForceDemand, writer| PlantInput::Demand {
                writer,
                stamp_ns: m.header.stamp.as_nanos(),
                force: m.force,
            },
            wrap.clone(),
        )?;
    }
    if follow_clock {
        let clock_sub = node.subscription::<Clock>("/clock", &reader_qos(cfg.node.mode))?;
        let check = node.writer_check::<Clock>("/clock", true, None);
        polled.add_wrapped(
            clock_sub,
            "/clock",
            check,
            true,
            |m: Clock, _| PlantInput::Clock {
                stamp_ns: m.clock.as_nanos(),
            },
            wrap.clone(),
        )?;
    }
    // A SIGKILLed node stays in discovery for its lease (5 s by default): in real time its restarted
    // successor takes a one-writer topic once the old writer was silent for the watchdog
    // time.
    // In lockstep the loop stands still without a command, so a restarted controller's
    // new writer takes valve_command and controller_state once the old one was silent
    // for node.input_timeout (docs/fail_safe.md, "Restart in lockstep").
    let silence = std::time::Duration::from_secs_f64(match cfg.node.mode {
        TimingMode::RealTime => cfg.node.command_watchdog,
        TimingMode::Lockstep => cfg.node.input_timeout,
    });
    let one_writer = |check: brake_node::ingress::WriterCheck| match cfg.node.mode {
        TimingMode::RealTime => check.release_after_silence(silence),
        TimingMode::Lockstep => check,
    };
    let controller_writer =
        |check: brake_node::ingress::WriterCheck| check.release_after_silence(silence);
    if let Some(sub) = readers.controller_state {
        let check =
            controller_writer(node.writer_check::<ControllerState>("controller_state", true, None));
        polled.add_wrapped(
            sub,
            "controller_state",
            check,
            true,
            |m, _| PlantInput::ControllerState(m),
            wrap.clone(),
        )?;
    }
    if let Some(sub) = readers.valve {
        let check =
            controller_writer(node.writer_check::<ValveCommand>("valve_command", true, None));
        polled.add_wrapped(
            sub,
            "valve_command",
            check,
            true,
            |m: ValveCommand, _| PlantInput::Valve {
                stamp_ns: m.header.stamp.as_nanos(),
                spool_position: m.spool_position,
            },
            wrap.clone(),
        )?;
    }
    let check = one_writer(node.writer_check::<Friction>("friction", true, None));
    polled.add_wrapped(
        readers.friction,
        "friction",
        check,
        true,
        |m: Friction, _| PlantInput::Friction {
            stamp_ns: m.header.stamp.as_nanos(),
            friction_coefficient: m.friction_coefficient,
        },
        wrap.clone(),
    )?;
    let check = one_writer(node.writer_check::<Suspension>("suspension", true, None));
    polled.add_wrapped(
        readers.suspension,
        "suspension",
        check,
        true,
        |m: Suspension, _| PlantInput::Suspension {
            stamp_ns: m.header.stamp.as_nanos(),
            suspension_travel: m.suspension_travel,
            arm_length_change: m.arm_length_change,
        },
        wrap.clone(),
    )?;
    Ok(())
}

/// Run and summary: the core on its own thread, taking from `readers` and writing to
/// `writers` itself (only `/diagnostics` goes through the async side), until the duration
/// is run (then `node.at_end`) or a signal; the summary is logged and written to
/// `node.summary_file`.
async fn run(
    node: RosNode,
    writers: Writers,
    readers: PolledReaders<PlantInput>,
    cfg: PlantNodeConfig,
    valve: Option<crate::plant::InProcessValve>,
    use_sim_time: bool,
) -> anyhow::Result<()> {
    let name = if valve.is_some() { UNIT_NODE } else { NODE };
    let frame = node.namespace.trim_start_matches('/').to_string();
    // Who the lockstep loop waits on, for its stall report.
    let writers_of = Some(node.writer_lookup());
    let (diag_tx, mut diag_rx) = tokio::sync::mpsc::channel(256);
    let stop = Arc::new(AtomicBool::new(false));
    let io = DdsIo {
        readers,
        writers,
        frame,
        diagnostics: diag_tx,
        quarantiner: node.quarantiner(),
        stop: stop.clone(),
    };
    let node = Arc::new(node);
    let diag_node = node.clone();
    let publisher = tokio::spawn(async move {
        while let Some(d) = diag_rx.recv().await {
            diag_node.diagnose(&d, brake_node::ros::wall_stamp()).await;
        }
    });
    tracing::info!(mode = ?cfg.node.mode, step = cfg.integration.step, substeps = cfg.integration.substeps, composed = valve.is_some(), "plant running");
    let lockstep = cfg.node.mode == TimingMode::Lockstep;
    let at_end = cfg.node.at_end;
    let summary_file = cfg.node.summary_file.clone();
    brake_node::ros::run_until_signal(
        name,
        node,
        publisher,
        brake_node::driver::run_on_thread("plant loop", stop, io, move |io| {
            crate::plant::drive_with(cfg, valve, io, wall_ns, use_sim_time, writers_of)
        }),
        at_end,
        |ended| {
            let s = &ended.result;
            tracing::info!(
                steps = s.steps,
                accepted = s.accepted,
                rejected = s.rejected,
                lockstep,
                resends_for_disturbance = s.resends_for_disturbance,
                resends_for_command = s.resends_for_command,
                supporting_force_n = s.last.supporting_force,
                pressure_bar = s.last.pressure / 1e5,
                "plant finished"
            );
            // After the log line: the launcher reads it once the file appears.
            write_summary(&summary_file, s);
        },
    )
    .await
}

/// Writes `summary` as JSON to `path` (nothing if empty): to a temporary file first, then
/// renamed, so that a reader never sees half of it. A failure is logged, not fatal: the
/// run itself succeeded.
pub(crate) fn write_summary(path: &str, summary: &impl serde::Serialize) {
    if path.is_empty() {
        return;
    }
    let tmp = format!("{path}.partial");
    let written = serde_json::to_vec(summary)
        .map_err(std::io::Error::other)
        .and_then(|json| std::fs::write(&tmp, json))
        .and_then(|()| std::fs::rename(&tmp, path));
    if let Err(e) = written {
        tracing::warn!(path, error = %e, "cannot write the run summary (node.summary_file)");
    }
}
