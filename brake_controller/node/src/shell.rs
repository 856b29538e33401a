//! `brake_controller`: the hydromechanical controller as a ROS 2 node. Subscribes
//! `force_demand` (reliable, keep-last 10: what `ros2 topic pub` sends), `supporting_force`
//! and `pressure` (and `/clock` with `use_sim_time`); publishes `valve_command`. `mode`
//! (hydromechanical / open_loop) can be switched with `ros2 param set` while running.
//!
//! The control loop runs on its own thread ([`crate::run_loop`]): it `take`s samples straight from
//! the DDS readers ([`brake_node::polled_readers`]: woken by the readers' mio events in
//! lockstep, polled at each deadline in real time) and publishes `valve_command` itself, so a
//! sample crosses no async task or channel between the DDS event loop and the law. Only
//! `/diagnostics` goes through the async side.

use crate::{run_loop_with, ControllerInput, ControllerNodeConfig, ControllerOutput, LoopIo};
use brake_msgs::standard::{Clock, FluidPressure};
use brake_msgs::{ControllerState, ForceDemand, Header, SupportingForce, Time, ValveCommand};
use brake_node::ingress::WriterCheck;
use brake_node::polled_readers::PolledReaders;
use brake_node::ros::{held_state_qos, reader_qos, reliable_qos, wall_ns, AtEnd, RosNode};
use brake_node::timing::TimingMode;
use ros2_client::Publisher;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

const NODE: &str = "brake_controller";

/// The loop's [`LoopIo`] on DDS: the readers, the command writer, and a channel to the
/// async task that publishes `/diagnostics`.
struct DdsIo {
    /// `controller_state_held` (lockstep), `/clock` (with `use_sim_time`), `force_demand`,
    /// `supporting_force`, `pressure`, taken in that order at each wake-up: the demand
    /// before the feedback of the same wake. In lockstep the demand does not wake the loop
    /// (a flood of demands would wake it sample by sample, two thread switches each on the
    /// loop's core, although a demand only matters at the next step): it is taken at every
    /// wake of the others and within the loop's idle wait (0.1 s) when no step comes.
    readers: PolledReaders<ControllerInput>,
    cmd_pub: Publisher<ValveCommand>,
    /// Lockstep: `controller_state`, the state after each step.
    state_pub: Option<Publisher<ControllerState>>,
    /// Commands that could not be sent (counted, WARN once a second).
    cmd_failed: brake_node::ros::SendFailures,
    state_failed: brake_node::ros::SendFailures,
    frame: String,
    diagnostics: tokio::sync::mpsc::Sender<ControllerOutput>,
    /// Carries out the core's quarantine verdicts at this node's participant.
    quarantiner: brake_node::ros::Quarantiner,
    stop: Arc<AtomicBool>,
}

impl DdsIo {
    fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

impl LoopIo<ControllerInput, ControllerOutput> for DdsIo {
    fn wait(&mut self, timeout: Duration, buf: &mut Vec<ControllerInput>) -> bool {
        !self.stopped() && self.readers.wait(timeout, buf) && !self.stopped()
    }

    fn poll(&mut self, buf: &mut Vec<ControllerInput>) -> bool {
        self.wait(Duration::ZERO, buf)
    }

    fn emit(&mut self, o: ControllerOutput) -> bool {
        match o {
            ControllerOutput::Command {
                stamp_ns,
                spool_position,
                set_force,
                mode,
            } => {
                let msg = ValveCommand {
                    header: Header {
                        stamp: Time::from_nanos(stamp_ns),
                        frame_id: self.frame.clone(),
                    },
                    spool_position,
                    set_force,
                    mode,
                };
                self.cmd_failed.note(self.cmd_pub.publish(msg));
            }
            ControllerOutput::State(st) => {
                if let Some(p) = &self.state_pub {
                    let msg = ControllerState {
                        header: Header {
                            stamp: Time::from_nanos(st.stamp_ns),
                            frame_id: self.frame.clone(),
                        },
                        spool_position: st.spool_position,
                        spool_velocity: st.spool_velocity,
                        set_force: st.set_force,
                        mode: st.mode,
                        demand: st.demand,
                    };
                    self.state_failed.note(p.publish(msg));
                }
            }
            ControllerOutput::Quarantine(q) => self.quarantiner.apply(&q),
            d @ ControllerOutput::Diagnostic(_) => {
                // Never block the loop on /diagnostics: drop a status if the queue is full.
                if let Err(tokio::sync::mpsc::error::TrySendError::Closed(_)) =
                    self.diagnostics.try_send(d)
                {
                    return false;
                }
            }
        }
        !self.stop.load(Ordering::Relaxed)
    }
}

/// Runs the node with the process arguments `args` (program name first).
pub fn node_main(args: Vec<String>) -> std::process::ExitCode {
    if let Some(code) = brake_node::cli::answer::<ControllerNodeConfig>(&USAGE, &args) {
        return code;
    }
    brake_node::ros::run_node(NODE, main_inner(args))
}

/// What `--help` says.
pub const USAGE: brake_node::cli::NodeUsage = brake_node::cli::NodeUsage {
    name: NODE,
    version: env!("CARGO_PKG_VERSION"),
    about: "the hydromechanical controller: valve spool force balance with F_S feedback (or the open-loop baseline)",
    topics: "in:  force_demand (brake_msgs/ForceDemand), supporting_force (brake_msgs/SupportingForce),\n     pressure (sensor_msgs/FluidPressure), /clock (rosgraph_msgs/Clock),\n     controller_state_held (brake_msgs/ControllerState, lockstep)\nout: valve_command (brake_msgs/ValveCommand), controller_state (brake_msgs/ControllerState,\n     lockstep), /diagnostics",
};

async fn main_inner(args: Vec<String>) -> anyhow::Result<()> {
    let start = brake_node::ros::startup_from(args)?;
    let mut tree = brake_node::ros::load_params::<ControllerNodeConfig>(&start, NODE)?;
    let use_sim_time = brake_node::ros::use_sim_time(&start, NODE)?;
    let mode = tree.config().node.mode;
    brake_node::ros::apply_realtime_step_default(&start, NODE, mode, &mut tree)?;
    let cfg = tree.config().clone();
    // Before joining the graph: the pre-solve takes up to about 1 s.
    let margins = crate::margin_cache(&cfg)?;
    let (tx, updates) = tokio::sync::watch::channel(cfg.clone());
    let mut node = RosNode::new(&start, NODE, Arc::new(Mutex::new(tree)), tx)?;
    // In real time writers never wait and readers are best effort, so a dead peer cannot
    // freeze the controller nor the controller a peer (`brake_node::ros::writer_qos`).
    let mode = cfg.node.mode;
    let qos = reader_qos(mode);
    let cmd_pub =
        node.publisher::<ValveCommand>("valve_command", &cfg.node.loop_qos.writer(mode))?;
    let fast = cfg.node.loop_qos.reader(mode);
    // The demand stays reliable in every mode: it is a setpoint that may come once
    // (`ros2 topic pub --once`), so a lost sample would hold a wrong force for good. A
    // demand writer at tens of Hz fills RustDDS's 8192-sample window only long after a
    // dead reader's lease (5 s by default) has ended, so this reader cannot freeze it.
    let demand = node.subscription::<ForceDemand>("force_demand", &reliable_qos())?;
    let force = node.subscription::<SupportingForce>("supporting_force", &fast)?;
    let pressure = node.subscription::<FluidPressure>("pressure", &fast)?;
    let clock = if use_sim_time {
        Some(node.subscription::<Clock>("/clock", &qos)?)
    } else {
        None
    };
    // Lockstep restart (docs/fail_safe.md, "Restart in lockstep"): the state after each
    // step goes to the plant, which sends the last one back while it waits for a command,
    // so a restarted controller continues where the killed one stopped.
    let (state_pub, held) = match mode {
        TimingMode::Lockstep => (
            Some(node.publisher::<ControllerState>("controller_state", &reliable_qos())?),
            Some(node.subscription::<ControllerState>("controller_state_held", &held_state_qos())?),
        ),
        TimingMode::RealTime => (None, None),
    };
    let every = cfg.node.min_readers_per_topic as usize;
    let mut wanted = vec![brake_node::ros::wanted("valve_command", every, &cmd_pub)];
    if let Some(p) = &state_pub {
        wanted.push(brake_node::ros::wanted("controller_state", every, p));
    }
    if !brake_node::ros::wait_for_readers(&node.participant(), &wanted).await {
        return Ok(());
    }
    // Demands may come from several writers; every loop topic and /clock from one.
    // In real time a SIGKILLed plant stays in discovery for its lease (5 s by default): a restarted
    // one takes the feedback topics once the old writer was silent for max_input_age.
    let silence = std::time::Duration::from_secs_f64(cfg.node.max_input_age);
    let one_writer = |check: WriterCheck| match mode {
        TimingMode::RealTime => check.release_after_silence(silence),
        TimingMode::Lockstep => check,
    };
    let mut readers = PolledReaders::new()?;
    if let Some(h) = held {
        let check = node.writer_check::<ControllerState>("controller_state_held", true, None);
        readers.add(h, "controller_state_held", check, true, |m, _| {
            ControllerInput::HeldState(crate::StateSnapshot {
                stamp_ns: m.header.stamp.as_nanos(),
                spool_position: m.spool_position,
                spool_velocity: m.spool_velocity,
                set_force: m.set_force,
                mode: m.mode,
                demand: m.demand,
            })
        })?;
    }
    if let Some(c) = clock {
        let check = node.writer_check::<Clock>("/clock", true, None);
        readers.add(c, "/clock", check, true, |m: Clock, _| {
            ControllerInput::Clock {
                stamp_ns: m.clock.as_nanos(),
            }
        })?;
    }
    let check = node.writer_check::<ForceDemand>("force_demand", false, None);
    let demand_wakes = mode == TimingMode::RealTime;
    readers.add(
        demand,
        "force_demand",
        check,
        demand_wakes,
        |m: ForceDemand, writer| ControllerInput::Demand {
            writer,
            stamp_ns: m.header.stamp.as_nanos(),
            force: m.force,
        },
    )?;
    let check = one_writer(node.writer_check::<SupportingForce>("supporting_force", true, None));
    readers.add(
        force,
        "supporting_force",
        check,
        true,
        |m: SupportingForce, _| ControllerInput::SupportingForce {
            stamp_ns: m.header.stamp.as_nanos(),
            force: m.force,
        },
    )?;
    let check = one_writer(node.writer_check::<FluidPressure>("pressure", true, None));
    readers.add(pressure, "pressure", check, true, |m: FluidPressure, _| {
        ControllerInput::Pressure {
            stamp_ns: m.header.stamp.as_nanos(),
            pressure: m.fluid_pressure,
        }
    })?;
    let (diag_tx, mut diag_rx) = tokio::sync::mpsc::channel::<ControllerOutput>(256);
    let stop = Arc::new(AtomicBool::new(false));
    let io = DdsIo {
        readers,
        cmd_pub,
        state_pub,
        cmd_failed: brake_node::ros::SendFailures::new("valve_command"),
        state_failed: brake_node::ros::SendFailures::new("controller_state"),
        frame: node.namespace.trim_start_matches('/').to_string(),
        diagnostics: diag_tx,
        quarantiner: node.quarantiner(),
        stop: stop.clone(),
    };
    let node = Arc::new(node);
    let diag_node = node.clone();
    let publisher = tokio::spawn(async move {
        while let Some(o) = diag_rx.recv().await {
            if let ControllerOutput::Diagnostic(d) = o {
                diag_node.diagnose(&d, brake_node::ros::wall_stamp()).await;
            }
        }
    });
    tracing::info!(law = ?cfg.mode, timing = ?cfg.node.mode, use_sim_time, loop_qos = ?cfg.node.loop_qos, "controller running");
    // The loop thread owns its readers; on a signal (the core future is dropped) it is told
    // to stop and ends within one wait (at most 100 ms).
    let core = brake_node::driver::run_on_thread("controller loop", stop, io, move |io| {
        let (summary, stats) = run_loop_with(cfg, margins, io, updates, wall_ns, use_sim_time)?;
        if stats.ticks > 0 {
            tracing::info!(values = ?stats.values(), "real-time loop timing");
        }
        Ok(summary)
    });
    brake_node::ros::run_until_signal(NODE, node, publisher, core, AtEnd::Exit, |ended| {
        let s = &ended.result;
        tracing::info!(
            steps = s.steps,
            accepted = s.accepted,
            rejected = s.rejected,
            invalid_outputs = s.invalid_outputs,
            "controller finished"
        )
    })
    .await
}
