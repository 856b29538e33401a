//! The driving side of a sans-I/O node core: how its loop gets inputs and sends outputs
//! ([`LoopIo`], on DDS readers in a shell or on channels in tests), and the real-time
//! pacing every node shares ([`Pace`]: wall-clock deadlines on a [`Ticker`], or periods on
//! `/clock` with `use_sim_time`).
//!
//! A core is a plain struct with `accept(input, now)` and `step(now)`; it reads no clock and
//! owns no thread. The lockstep loops are not here: the plant is the time master (it
//! announces each step and waits, re-announcing, for the answers), the controller answers
//! each trigger sample at once, and the disturbance generator answers each `/clock` tick;
//! one generic lockstep loop would need a flag for each of those differences.

use crate::diagnostics::Diagnostic;
use crate::ingress::RejectionLog;
use crate::input_guard::Rejection;
use crate::rt::Ticker;
use crate::timing::SimPeriods;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc;

/// What a node loop runs on: its inputs `I` and outputs `O`, without async.
pub trait LoopIo<I, O> {
    /// Waits at most `timeout` for inputs and appends every one available to `buf`; returns
    /// `false` when the inputs are closed and the loop must stop.
    fn wait(&mut self, timeout: Duration, buf: &mut Vec<I>) -> bool;
    /// Appends every input available now to `buf` without blocking; `false` as in `wait`.
    fn poll(&mut self, buf: &mut Vec<I>) -> bool;
    /// Sends one output; `false` when the outputs are closed.
    fn emit(&mut self, o: O) -> bool;
}

/// [`LoopIo`] on tokio channels, for a loop on a blocking thread of the runtime `rt`
/// (`spawn_blocking`); the channels' other ends stay async.
pub struct ChannelIo<I, O> {
    pub inputs: mpsc::Receiver<I>,
    pub outputs: mpsc::Sender<O>,
    pub rt: tokio::runtime::Handle,
    /// Set when whoever awaits the loop gave up on it (a signal dropped the node's core
    /// future): the loop then ends within one wait, dropping its output sender, so that the
    /// shell's publisher task ends and the node can shut down in order.
    pub stop: Arc<AtomicBool>,
}

impl<I, O> ChannelIo<I, O> {
    fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

impl<I, O> LoopIo<I, O> for ChannelIo<I, O> {
    fn wait(&mut self, timeout: Duration, buf: &mut Vec<I>) -> bool {
        if self.stopped() {
            return false;
        }
        let first = self
            .rt
            .block_on(async { tokio::time::timeout(timeout, self.inputs.recv()).await });
        match first {
            Ok(Some(i)) => buf.push(i),
            Ok(None) => return false,
            Err(_) => return true,
        }
        self.poll(buf)
    }

    fn poll(&mut self, buf: &mut Vec<I>) -> bool {
        if self.stopped() {
            return false;
        }
        loop {
            match self.inputs.try_recv() {
                Ok(i) => buf.push(i),
                Err(mpsc::error::TryRecvError::Empty) => return true,
                // The inputs taken still count; the next call reports the close.
                Err(mpsc::error::TryRecvError::Disconnected) => return !buf.is_empty(),
            }
        }
    }

    fn emit(&mut self, o: O) -> bool {
        !self.stopped() && self.outputs.blocking_send(o).is_ok()
    }
}

/// Sets its flag when dropped: how a loop learns that whoever awaited it gave up (a
/// signal dropped the node's core future).
struct StopOnDrop(Arc<AtomicBool>);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
}

/// Runs the synchronous loop `f` on a blocking thread of the current runtime with a
/// [`ChannelIo`] on `inputs` and `outputs`: how each node's async `run` drives its core.
/// Dropping the returned future tells the loop to stop (see [`ChannelIo::stop`]).
pub async fn run_on_channels<I, O, R>(
    name: &'static str,
    inputs: mpsc::Receiver<I>,
    outputs: mpsc::Sender<O>,
    f: impl FnOnce(&mut ChannelIo<I, O>) -> anyhow::Result<R> + Send + 'static,
) -> anyhow::Result<R>
where
    I: Send + 'static,
    O: Send + 'static,
    R: Send + 'static,
{
    let stop = Arc::new(AtomicBool::new(false));
    let _stop_on_drop = StopOnDrop(stop.clone());
    let mut io = ChannelIo {
        inputs,
        outputs,
        rt: tokio::runtime::Handle::current(),
        stop,
    };
    tokio::task::spawn_blocking(move || f(&mut io))
        .await
        .map_err(|e| anyhow::anyhow!("{name} loop thread: {e}"))?
}

/// What a loop thread hands back: the loop's result and its I/O, kept by the caller until
/// the node shuts down (see [`run_on_thread`]).
pub struct LoopEnded<R, T> {
    pub result: R,
    pub io: T,
}

/// Runs the synchronous loop `f` on a thread of its own named `name` (a loop thread that
/// takes from its DDS readers itself, [`crate::polled_readers`]) and awaits its result.
/// Dropping the returned future (a signal) sets `stop`, which the loop's I/O checks at
/// every wait, so that it ends within one wait.
///
/// The loop's I/O `io` comes back with the result ([`LoopEnded`]): its DDS writers must
/// outlive the loop, since RustDDS stops sending and repairing a writer's samples when the
/// writer is dropped, so samples a reader has not acknowledged yet would be lost with it.
pub async fn run_on_thread<T: Send + 'static, R: Send + 'static>(
    name: &'static str,
    stop: Arc<AtomicBool>,
    mut io: T,
    f: impl FnOnce(&mut T) -> anyhow::Result<R> + Send + 'static,
) -> anyhow::Result<LoopEnded<R, T>> {
    let _stop_on_drop = StopOnDrop(stop);
    let (done_tx, done_rx) = tokio::sync::oneshot::channel();
    std::thread::Builder::new()
        .name(name.into())
        .spawn(move || {
            let ended = f(&mut io).map(|result| LoopEnded { result, io });
            let _ = done_tx.send(ended);
        })
        .map_err(|e| anyhow::anyhow!("starting the {name} thread: {e}"))?;
    done_rx
        .await
        .map_err(|_| anyhow::anyhow!("the {name} thread died"))?
}

/// One unit's outputs through the I/O of a loop that runs many (a container), for the
/// code a single unit runs with (its rejection reports): emits go out tagged with `unit`;
/// waiting is the container loop's, never a unit's, so `wait` and `poll` take nothing.
pub struct UnitView<'a, 'b, I, O> {
    pub io: &'a mut (dyn LoopIo<(usize, I), (usize, O)> + 'b),
    pub unit: usize,
}

impl<I, O> LoopIo<I, O> for UnitView<'_, '_, I, O> {
    fn wait(&mut self, _: Duration, _: &mut Vec<I>) -> bool {
        true
    }

    fn poll(&mut self, _: &mut Vec<I>) -> bool {
        true
    }

    fn emit(&mut self, o: O) -> bool {
        self.io.emit((self.unit, o))
    }
}

/// Notes a rejected input in `log` with the core's running counts and emits the status it
/// is due (at most one per (topic, reason) per report interval) wrapped by `wrap`. `false`
/// when the outputs closed.
pub fn report<I, O>(
    io: &mut dyn LoopIo<I, O>,
    log: &mut RejectionLog,
    (accepted, rejected): (u64, u64),
    e: &Rejection,
    wrap: fn(Diagnostic) -> O,
) -> bool {
    match log.note(e, accepted, rejected, std::time::Instant::now()) {
        Some(d) => io.emit(wrap(d)),
        None => true,
    }
}

/// A node's time for judging an input in real-time mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Now {
    /// The wall clock [ns] at the tick the input is taken on.
    Wall(i64),
    /// The latest `/clock` [ns] (`None` before the first), with the wall clock [ns] for
    /// recognising wall stamps.
    Sim { now_ns: Option<i64>, wall_ns: i64 },
}

impl Now {
    /// The node's time [ns], if it has one.
    pub fn ns(self) -> Option<i64> {
        match self {
            Now::Wall(t) => Some(t),
            Now::Sim { now_ns, .. } => now_ns,
        }
    }
}

/// What waiting for the next real-time period gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Period {
    /// The inputs or outputs closed.
    Closed,
    /// No period fell due (sim time: no `/clock` past the next period within the wait).
    NotYet,
    /// Step now, at `now_ns` [ns].
    Due {
        now_ns: i64,
        /// Whole periods since the previous step (sim time; 1 on the wall clock, where a
        /// late tick skips deadlines instead).
        periods: i64,
        /// Periods that passed without a step since the previous one.
        missed: u64,
        /// How late the tick woke after its deadline [ns] (wall clock only).
        late_ns: Option<i64>,
    },
}

/// What a real-time loop does with one input: `Clock(stamp)` for a `/clock` reading that
/// paces the loop (sim time), `Taken` for anything else (accepted or rejected by the core),
/// `Stop` when an output closed.
pub enum Taken {
    Clock(i64),
    Taken,
    Stop,
}

/// Real-time pacing: wall-clock deadlines on a [`Ticker`], or periods on `/clock`.
pub enum Pace {
    Wall(Ticker),
    Sim {
        periods: SimPeriods,
        /// A period is due at each `/clock` that reaches it, the inputs after that clock
        /// waiting for the next call (the plant and the disturbance generator: each sim
        /// period is owed its outputs); otherwise once per batch of inputs, at the newest
        /// clock (the controller: a backlog of clocks is one late step, not a burst).
        each_clock: bool,
    },
}

impl Pace {
    /// Periods of `period_ns` [ns]: on `/clock` with `use_sim_time`, else on wall-clock
    /// deadlines (spinning the last `spin_ns` before each).
    pub fn new(period_ns: i64, spin_ns: i64, use_sim_time: bool) -> Self {
        if use_sim_time {
            Pace::Sim {
                periods: SimPeriods::new(period_ns),
                each_clock: false,
            }
        } else {
            Pace::Wall(Ticker::new(period_ns, spin_ns))
        }
    }

    /// On sim time, a period falls due at each `/clock` that reaches it rather than once
    /// per batch of inputs (see [`Pace::Sim`]).
    pub fn each_clock(mut self) -> Self {
        if let Pace::Sim { each_clock, .. } = &mut self {
            *each_clock = true;
        }
        self
    }

    /// Waits for the next period (the wall-clock deadline, or a `/clock` past it, waiting
    /// at most `idle` for inputs) and hands every input that arrived meanwhile to `take`
    /// with the node's time. `wall_clock` gives the wall time [ns]. `left` keeps the
    /// inputs not yet taken between calls; pass the same one each time.
    pub fn next<I, O>(
        &mut self,
        io: &mut dyn LoopIo<I, O>,
        left: &mut Vec<I>,
        idle: Duration,
        wall_clock: fn() -> i64,
        mut take: impl FnMut(&mut dyn LoopIo<I, O>, I, Now) -> Taken,
    ) -> Period {
        match self {
            Pace::Wall(ticker) => {
                let missed_before = ticker.missed;
                let late = ticker.wait();
                if !io.poll(left) {
                    return Period::Closed;
                }
                let now = wall_clock();
                for input in left.drain(..) {
                    if let Taken::Stop = take(io, input, Now::Wall(now)) {
                        return Period::Closed;
                    }
                }
                Period::Due {
                    now_ns: now,
                    periods: 1,
                    missed: ticker.missed - missed_before,
                    late_ns: Some(late),
                }
            }
            Pace::Sim {
                periods: sim,
                each_clock,
            } => {
                // Inputs left after the clock that made the last period due come first.
                let mut pending = std::mem::take(left);
                if pending.is_empty() && !io.wait(idle, &mut pending) {
                    return Period::Closed;
                }
                let mut inputs = pending.into_iter();
                let mut due = None;
                while let Some(input) = inputs.next() {
                    // Before the first /clock no input is stale or ahead.
                    let now = Now::Sim {
                        now_ns: sim.now(),
                        wall_ns: wall_clock(),
                    };
                    match take(io, input, now) {
                        Taken::Clock(stamp_ns) => {
                            sim.observe(stamp_ns);
                            if *each_clock {
                                due = sim.due();
                                if due.is_some() {
                                    left.extend(inputs);
                                    break;
                                }
                            }
                        }
                        Taken::Taken => {}
                        Taken::Stop => return Period::Closed,
                    }
                }
                if !*each_clock {
                    due = sim.due();
                }
                match due {
                    Some(due) => Period::Due {
                        now_ns: due.now_ns,
                        periods: due.periods,
                        missed: (due.periods - 1).max(0) as u64,
                        late_ns: None,
                    },
                    None => Period::NotYet,
                }
            }
        }
    }

    /// The clock the sim-time periods started from [ns] (the first `/clock`, or the last
    /// jump back); `None` on the wall clock.
    pub fn sim_start(&self) -> Option<i64> {
        match self {
            Pace::Wall(_) => None,
            Pace::Sim { periods, .. } => Some(periods.first()),
        }
    }

    /// Deadlines the wall-clock ticker skipped so far (0 on sim time).
    pub fn wall_missed(&self) -> u64 {
        match self {
            Pace::Wall(t) => t.missed,
            Pace::Sim { .. } => 0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A scripted [`LoopIo`]: each `wait` hands out the next batch.
    struct Script {
        batches: std::collections::VecDeque<Vec<i64>>,
        out: Vec<&'static str>,
    }

    impl LoopIo<i64, &'static str> for Script {
        fn wait(&mut self, _: Duration, buf: &mut Vec<i64>) -> bool {
            match self.batches.pop_front() {
                Some(b) => {
                    buf.extend(b);
                    true
                }
                None => false,
            }
        }
        fn poll(&mut self, buf: &mut Vec<i64>) -> bool {
            self.wait(Duration::ZERO, buf)
        }
        fn emit(&mut self, o: &'static str) -> bool {
            self.out.push(o);
            true
        }
    }

    #[test]
    fn sim_pace_is_due_on_a_clock_past_the_period_and_counts_skipped_ones() {
        // Negative values stand for samples, others for /clock readings [ns].
        let mut io = Script {
            batches: [vec![0], vec![-1, 5], vec![10], vec![45]].into(),
            out: vec![],
        };
        let mut pace = Pace::new(10, 0, true);
        let mut buf = Vec::new();
        let mut seen = Vec::new();
        let mut next = |io: &mut Script| {
            pace.next(
                io,
                &mut buf,
                Duration::ZERO,
                || 0,
                |_, i, now| {
                    seen.push((i, now.ns()));
                    if i >= 0 {
                        Taken::Clock(i)
                    } else {
                        Taken::Taken
                    }
                },
            )
        };
        assert!(
            matches!(
                next(&mut io),
                Period::Due {
                    now_ns: 0,
                    periods: 1,
                    ..
                }
            ),
            "the first clock starts the grid with a step"
        );
        assert_eq!(
            next(&mut io),
            Period::NotYet,
            "5 ns is before the first period"
        );
        assert!(matches!(
            next(&mut io),
            Period::Due {
                now_ns: 10,
                periods: 1,
                missed: 0,
                late_ns: None
            }
        ));
        assert!(matches!(
            next(&mut io),
            Period::Due {
                now_ns: 45,
                periods: 3,
                missed: 2,
                ..
            }
        ));
        assert_eq!(next(&mut io), Period::Closed);
        // The sample is judged against the clock before it, the first clock against none.
        assert_eq!(seen[0], (0, None));
        assert_eq!(seen[1], (-1, Some(0)));
    }

    #[test]
    fn each_clock_pace_is_due_at_every_clock_reaching_a_period_of_one_batch() {
        let mut io = Script {
            batches: [vec![0, 5, 10, -1, 20]].into(),
            out: vec![],
        };
        let mut pace = Pace::new(10, 0, true).each_clock();
        let mut left = Vec::new();
        let mut seen = Vec::new();
        let mut due = Vec::new();
        loop {
            let p = pace.next(
                &mut io,
                &mut left,
                Duration::ZERO,
                || 0,
                |_, i, now| {
                    seen.push((i, now.ns()));
                    if i >= 0 {
                        Taken::Clock(i)
                    } else {
                        Taken::Taken
                    }
                },
            );
            match p {
                Period::Due { now_ns, .. } => due.push(now_ns),
                Period::NotYet => {}
                Period::Closed => break,
            }
        }
        assert_eq!(due, vec![0, 10, 20], "one period per clock reaching it");
        // The sample after the 10 ns clock is judged against it, not against 20 ns.
        assert!(seen.contains(&(-1, Some(10))), "{seen:?}");
    }

    #[tokio::test]
    async fn dropping_the_run_stops_the_loop_and_drops_its_outputs() {
        let (_tx, inputs) = mpsc::channel::<i64>(4);
        let (outputs, mut rx) = mpsc::channel::<i64>(4);
        let run = run_on_channels("test", inputs, outputs, |io| {
            // Inputs stay open: only the stop ends this loop.
            let mut buf = Vec::new();
            while io.wait(Duration::from_millis(10), &mut buf) {}
            Ok(())
        });
        // Dropped unfinished, as `run_until_signal` drops a node's core on a signal.
        assert!(tokio::time::timeout(Duration::from_millis(50), run)
            .await
            .is_err());
        let closed = tokio::time::timeout(Duration::from_secs(10), rx.recv()).await;
        assert_eq!(
            closed.ok(),
            Some(None),
            "the loop ended and dropped its sender"
        );
    }

    /// Counts its drops: stands for a loop's I/O and its DDS writers.
    struct Writers(Arc<std::sync::atomic::AtomicUsize>);

    impl Drop for Writers {
        fn drop(&mut self) {
            self.0.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        }
    }

    #[tokio::test]
    async fn a_finished_loop_hands_its_io_back_undropped() {
        let drops = Arc::new(std::sync::atomic::AtomicUsize::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let ended = run_on_thread("test", stop, Writers(drops.clone()), |_io| Ok(7))
            .await
            .unwrap();
        assert_eq!(ended.result, 7);
        // The writers outlive the loop: their last samples can still be repaired.
        assert_eq!(drops.load(std::sync::atomic::Ordering::SeqCst), 0);
        drop(ended);
        assert_eq!(drops.load(std::sync::atomic::Ordering::SeqCst), 1);
    }
}
