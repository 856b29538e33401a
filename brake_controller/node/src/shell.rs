//! `brake_controller`: the hydromechanical controller as a ROS 2 node. Subscribes
//! `force_demand` (reliable, keep-last 10: what `ros2 topic pub` sends), `supporting_force`
//! and `pressure` (and `/clock` with `use_sim_time`); publishes `valve_command`. `mode`
//! (hydromechanical / open_loop) can be switched with `ros2 param set` while running.
//!
//! The control loop runs on its own thread ([`crate::run_loop`]): it `take`s samples straight from
//! the DDS readers (woken by the readers' mio events in lockstep, polled at each deadline in
//! real time) and publishes `valve_command` itself, so a sample crosses no async task or
//! channel between the DDS event loop and the law. Only `/diagnostics` goes through the
//! async side.

use crate::{run_loop_with, ControllerInput, ControllerNodeConfig, ControllerOutput, LoopIo};
use brake_msgs::standard::{Clock, FluidPressure};
use brake_msgs::{ControllerState, ForceDemand, Header, SupportingForce, Time, ValveCommand};
use brake_node::ingress::WriterCheck;
use brake_node::input_guard::WriterId;
use brake_node::ros::{
    held_state_qos, reader_qos, reliable_qos, wall_ns, writer_of, AtEnd, RosNode, StrictCdr,
};
use brake_node::timing::TimingMode;
use ros2_client::dds::rustdds::mio1;
use ros2_client::{Publisher, Subscription};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

const NODE: &str = "brake_controller";

/// At most this many samples are taken from one reader per wake-up (a flood cannot starve
/// the other readers or the deadline).
const MAX_TAKE: usize = 256;

/// Takes the available samples of `sub`, up to [`MAX_TAKE`], into `buf` (decode errors,
/// including payloads of the wrong size, become `Malformed`). True if it stopped at the
/// limit, so samples may remain.
/// A sample whose writer `check` refuses (wrong type, second writer on a one-writer
/// topic) becomes `Refused`.
fn drain<M: serde::de::DeserializeOwned + 'static>(
    sub: &Subscription<M>,
    topic: &str,
    check: &mut WriterCheck,
    buf: &mut Vec<ControllerInput>,
    map: fn(M, WriterId) -> ControllerInput,
) -> bool {
    for _ in 0..MAX_TAKE {
        match sub.take_seed(StrictCdr::<M>::new()) {
            Ok(Some((m, info))) => {
                let w = writer_of(&info);
                buf.push(match check.check(w) {
                    Ok(()) => map(m, w),
                    Err(e) => ControllerInput::Refused(e),
                })
            }
            Ok(None) => return false,
            Err(e) => buf.push(ControllerInput::Malformed {
                topic: topic.into(),
                message: format!("{e:?}"),
            }),
        }
    }
    true
}

/// The loop's [`LoopIo`] on DDS: the readers, the command writer, and a channel to the
/// async task that publishes `/diagnostics`.
struct DdsIo {
    poll: mio1::Poll,
    events: mio1::Events,
    demand: Subscription<ForceDemand>,
    force: Subscription<SupportingForce>,
    pressure: Subscription<FluidPressure>,
    clock: Option<Subscription<Clock>>,
    /// Lockstep: `controller_state_held`, the plant's copy of the last state published.
    held: Option<Subscription<ControllerState>>,
    /// Writer checks of `demand`, `force`, `pressure`, `clock`, `held`, in that order.
    checks: [WriterCheck; 5],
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
    /// The readers to take from, bit `i` for token `i`: set by their readiness events,
    /// kept while a reader stops at [`MAX_TAKE`] (readiness is edge-triggered, so no new
    /// event would announce the samples left behind; the next wait then does not block),
    /// cleared once a reader is empty. Taking only from these spares every wake-up (one
    /// per sample under a flood of demands) the empty takes of the other readers, each a
    /// lock of its topic cache and reads of its notification socket.
    ready: u8,
    /// Readers that are not registered for wake-ups and are taken from at every wake:
    /// in lockstep the demand, which a flood would otherwise wake the loop for sample by
    /// sample (two thread switches each on the loop's core), although a demand only
    /// matters at the next step. It is taken before the feedback of the same wake, as
    /// when it woke the loop itself, and within the loop's idle wait (0.1 s) when no step
    /// comes.
    unwoken: u8,
}

/// Reader tokens (bits of [`DdsIo::ready`]).
const DEMAND: usize = 0;
const FORCE: usize = 1;
const PRESSURE: usize = 2;
const CLOCK: usize = 3;
const HELD: usize = 4;
/// Every reader: samples may be there before the first event.
const ALL_READERS: u8 = 0b1_1111;

impl DdsIo {
    /// Waits at most `timeout` for readiness events (none if a reader is still behind)
    /// and marks their readers.
    fn collect(&mut self, timeout: Duration) -> bool {
        let timeout = if self.ready != 0 {
            Duration::ZERO
        } else {
            timeout
        };
        if let Err(e) = self.poll.poll(&mut self.events, Some(timeout)) {
            if e.kind() != std::io::ErrorKind::Interrupted {
                tracing::error!("waiting on the DDS readers: {e}");
                return false;
            }
        }
        if self.events.is_empty() && !timeout.is_zero() {
            // Timed out: take from every reader, as a net under a readiness event that
            // never came (it costs one round of empty takes per timeout, not per sample).
            self.ready = ALL_READERS;
        }
        for ev in self.events.iter() {
            if ev.token().0 < 8 {
                self.ready |= 1 << ev.token().0;
            }
        }
        self.ready |= self.unwoken;
        true
    }

    /// Takes from the marked readers; a reader that stopped at [`MAX_TAKE`] stays marked.
    fn take_ready(&mut self, buf: &mut Vec<ControllerInput>) -> bool {
        if self.stop.load(Ordering::Relaxed) {
            return false;
        }
        let ready = self.ready;
        let mut behind = 0u8;
        let on = |token: usize| ready & (1 << token) != 0;
        let [cd, cf, cp, cc, ch] = &mut self.checks;
        if let Some(h) = self.held.as_ref().filter(|_| on(HELD)) {
            let more = drain(h, "controller_state_held", ch, buf, |m, _| {
                ControllerInput::HeldState(crate::StateSnapshot {
                    stamp_ns: m.header.stamp.as_nanos(),
                    spool_position: m.spool_position,
                    spool_velocity: m.spool_velocity,
                    set_force: m.set_force,
                    mode: m.mode,
                    demand: m.demand,
                })
            });
            behind |= u8::from(more) << HELD;
        }
        if let Some(c) = self.clock.as_ref().filter(|_| on(CLOCK)) {
            let more = drain(c, "/clock", cc, buf, |m, _| ControllerInput::Clock {
                stamp_ns: m.clock.as_nanos(),
            });
            behind |= u8::from(more) << CLOCK;
        }
        if on(DEMAND) {
            let more = drain(&self.demand, "force_demand", cd, buf, |m, writer| {
                ControllerInput::Demand {
                    writer,
                    stamp_ns: m.header.stamp.as_nanos(),
                    force: m.force,
                }
            });
            behind |= u8::from(more) << DEMAND;
        }
        if on(FORCE) {
            let more = drain(&self.force, "supporting_force", cf, buf, |m, _| {
                ControllerInput::SupportingForce {
                    stamp_ns: m.header.stamp.as_nanos(),
                    force: m.force,
                }
            });
            behind |= u8::from(more) << FORCE;
        }
        if on(PRESSURE) {
            let more = drain(&self.pressure, "pressure", cp, buf, |m, _| {
                ControllerInput::Pressure {
                    stamp_ns: m.header.stamp.as_nanos(),
                    pressure: m.fluid_pressure,
                }
            });
            behind |= u8::from(more) << PRESSURE;
        }
        self.ready = behind;
        true
    }
}

impl LoopIo<ControllerInput, ControllerOutput> for DdsIo {
    fn wait(&mut self, timeout: Duration, buf: &mut Vec<ControllerInput>) -> bool {
        self.collect(timeout) && self.take_ready(buf)
    }

    fn poll(&mut self, buf: &mut Vec<ControllerInput>) -> bool {
        self.collect(Duration::ZERO) && self.take_ready(buf)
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

fn register<S: mio1::event::Source>(
    poll: &mio1::Poll,
    s: &mut S,
    token: usize,
) -> anyhow::Result<()> {
    poll.registry()
        .register(s, mio1::Token(token), mio1::Interest::READABLE)
        .map_err(|e| anyhow::anyhow!("registering a DDS reader: {e}"))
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
    let poll = mio1::Poll::new().map_err(|e| anyhow::anyhow!("mio poll: {e}"))?;
    // The demand stays reliable in every mode: it is a setpoint that may come once
    // (`ros2 topic pub --once`), so a lost sample would hold a wrong force for good. A
    // demand writer at tens of Hz fills RustDDS's 8192-sample window only long after a
    // dead reader's lease (5 s by default) has ended, so this reader cannot freeze it.
    let mut demand = node.subscription::<ForceDemand>("force_demand", &reliable_qos())?;
    let mut force = node.subscription::<SupportingForce>("supporting_force", &fast)?;
    let mut pressure = node.subscription::<FluidPressure>("pressure", &fast)?;
    let mut clock = if use_sim_time {
        Some(node.subscription::<Clock>("/clock", &qos)?)
    } else {
        None
    };
    let unwoken = match mode {
        TimingMode::Lockstep => 1 << DEMAND,
        TimingMode::RealTime => {
            register(&poll, &mut demand, DEMAND)?;
            0
        }
    };
    register(&poll, &mut force, FORCE)?;
    register(&poll, &mut pressure, PRESSURE)?;
    if let Some(c) = clock.as_mut() {
        register(&poll, c, CLOCK)?;
    }
    // Lockstep restart (docs/fail_safe.md, "Restart in lockstep"): the state after each
    // step goes to the plant, which sends the last one back while it waits for a command,
    // so a restarted controller continues where the killed one stopped.
    let (state_pub, mut held) = match mode {
        TimingMode::Lockstep => (
            Some(node.publisher::<ControllerState>("controller_state", &reliable_qos())?),
            Some(node.subscription::<ControllerState>("controller_state_held", &held_state_qos())?),
        ),
        TimingMode::RealTime => (None, None),
    };
    if let Some(h) = held.as_mut() {
        register(&poll, h, HELD)?;
    }
    let every = cfg.node.min_readers_per_topic as usize;
    let mut wanted = vec![brake_node::ros::wanted(
        "valve_command",
        every,
        &cmd_pub,
        &node.node,
    )];
    if let Some(p) = &state_pub {
        wanted.push(brake_node::ros::wanted(
            "controller_state",
            every,
            p,
            &node.node,
        ));
    }
    wanted.retain(|(_, w, _, _)| *w > 0);
    if !brake_node::ros::wait_for_readers(wanted).await {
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
    let checks = [
        node.writer_check::<ForceDemand>("force_demand", false, None),
        one_writer(node.writer_check::<SupportingForce>("supporting_force", true, None)),
        one_writer(node.writer_check::<FluidPressure>("pressure", true, None)),
        node.writer_check::<Clock>("/clock", true, None),
        node.writer_check::<ControllerState>("controller_state_held", true, None),
    ];
    let (diag_tx, mut diag_rx) = tokio::sync::mpsc::channel::<ControllerOutput>(256);
    let stop = Arc::new(AtomicBool::new(false));
    let mut io = DdsIo {
        poll,
        events: mio1::Events::with_capacity(16),
        demand,
        force,
        pressure,
        clock,
        held,
        checks,
        cmd_pub,
        state_pub,
        cmd_failed: brake_node::ros::SendFailures::new("valve_command"),
        state_failed: brake_node::ros::SendFailures::new("controller_state"),
        frame: node.namespace.trim_start_matches('/').to_string(),
        diagnostics: diag_tx,
        quarantiner: node.quarantiner(),
        stop: stop.clone(),
        ready: ALL_READERS,
        unwoken,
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
    let (done_tx, done_rx) = tokio::sync::oneshot::channel();
    std::thread::Builder::new()
        .name("controller loop".into())
        .spawn(move || {
            let r = run_loop_with(cfg, margins, &mut io, updates, wall_ns, use_sim_time);
            if let Ok((_, stats)) = &r {
                if stats.ticks > 0 {
                    tracing::info!(values = ?stats.values(), "real-time loop timing");
                }
            }
            let _ = done_tx.send(r.map(|(s, _)| s));
        })
        .map_err(|e| anyhow::anyhow!("starting the controller loop thread: {e}"))?;
    // The loop thread owns its readers; on a signal (the core future is dropped) it is told
    // to stop and ends within one wait (at most 100 ms).
    struct StopOnDrop(Arc<AtomicBool>);
    impl Drop for StopOnDrop {
        fn drop(&mut self) {
            self.0.store(true, Ordering::Relaxed);
        }
    }
    let core = async move {
        let _stop = StopOnDrop(stop);
        done_rx
            .await
            .map_err(|_| anyhow::anyhow!("the controller loop thread died"))?
    };
    brake_node::ros::run_until_signal(NODE, node, publisher, core, AtEnd::Exit, |s| {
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
