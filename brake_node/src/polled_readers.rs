//! The DDS readers of a node's loop thread, taken from directly: one mio poll woken by the
//! readers' own readiness events, so that a sample crosses no async task and no channel
//! between RustDDS's event loop and the node's core. Through `forward` (an async task per
//! reader feeding a channel that the loop thread blocks on) a sample costs two more thread
//! hand-offs, each a wake-up of a sleeping thread (docs/benchmarks.md, "Where the round
//! trip's time goes").
//!
//! Every sample passes the reader's [`WriterCheck`] (one writer per topic, right type)
//! and is decoded strictly ([`StrictCdr`]): a refused or undecodable sample becomes the
//! input's `refused` / `malformed` variant, as [`crate::ros::forward`] makes them.

use crate::ingress::WriterCheck;
use crate::input_guard::WriterId;
use crate::ros::{writer_of, MalformedInput, StrictCdr};
use ros2_client::dds::rustdds::mio1;
use ros2_client::Subscription;
use std::time::Duration;

/// At most this many samples are taken from one reader per wake-up, so that a flood on one
/// topic cannot starve the others or the loop's deadline.
pub const MAX_TAKE: usize = 256;

/// One reader with its check and its mapping into the loop's input type.
trait Take<I>: Send {
    /// Takes up to [`MAX_TAKE`] samples into `buf`; true if it stopped at the limit, so
    /// samples may remain.
    fn take(&mut self, buf: &mut Vec<I>) -> bool;
}

/// A reader whose samples (and refusals) are mapped into `J` and then wrapped into the
/// loop's input `I` (a container tags each with its unit).
struct Reader<M, F, J, W> {
    sub: Subscription<M>,
    topic: &'static str,
    check: WriterCheck,
    map: F,
    wrap: W,
    _j: std::marker::PhantomData<fn() -> J>,
}

impl<M, I, F, J, W> Take<I> for Reader<M, F, J, W>
where
    M: serde::de::DeserializeOwned + 'static,
    J: MalformedInput,
    F: FnMut(M, WriterId) -> J + Send,
    W: Fn(J) -> I + Send,
    Subscription<M>: Send,
{
    fn take(&mut self, buf: &mut Vec<I>) -> bool {
        for _ in 0..MAX_TAKE {
            match self.sub.take_seed(StrictCdr::<M>::new()) {
                Ok(Some((m, info))) => {
                    let w = writer_of(&info);
                    buf.push((self.wrap)(match self.check.check(w) {
                        Ok(()) => (self.map)(m, w),
                        Err(e) => J::refused(e),
                    }))
                }
                Ok(None) => return false,
                // RustDDS gives no writer for a sample it could not decode.
                Err(e) => buf.push((self.wrap)(J::malformed(self.topic, format!("{e:?}")))),
            }
        }
        true
    }
}

/// The readers of one loop thread, in the order they are taken from at each wake-up.
pub struct PolledReaders<I> {
    poll: mio1::Poll,
    events: mio1::Events,
    readers: Vec<Box<dyn Take<I>>>,
    /// The readers to take from, one flag per reader: set by their readiness events,
    /// kept while a reader stops at [`MAX_TAKE`] (readiness is edge-triggered, so no new
    /// event would announce the samples left behind, and the next wait does not block),
    /// cleared once a reader is empty. Taking only from these spares each wake-up the
    /// empty takes of the others (each a lock of its topic cache): with the hundreds of
    /// readers of a container of units, the take of one sample is one reader's.
    ready: Vec<bool>,
    /// How many of `ready` are set.
    ready_count: usize,
    /// Readers taken from at every wake-up without waking the loop themselves.
    unwoken: Vec<bool>,
}

impl<I: MalformedInput> PolledReaders<I> {
    /// Adds `sub` (topic name `topic` for the errors), its samples checked by `check` and
    /// mapped by `map`. With `wakes` its samples wake the loop; without, it is taken from
    /// at every wake-up of the others and at every timeout. Samples may be there before
    /// the first event, so a new reader is taken from at the next wait.
    pub fn add<M>(
        &mut self,
        sub: Subscription<M>,
        topic: &'static str,
        check: WriterCheck,
        wakes: bool,
        map: impl FnMut(M, WriterId) -> I + Send + 'static,
    ) -> anyhow::Result<()>
    where
        M: serde::de::DeserializeOwned + 'static,
        Subscription<M>: Send,
    {
        self.add_wrapped(sub, topic, check, wakes, map, |i| i)
    }
}

impl<I> PolledReaders<I> {
    pub fn new() -> anyhow::Result<Self> {
        Ok(Self {
            poll: mio1::Poll::new().map_err(|e| anyhow::anyhow!("mio poll: {e}"))?,
            events: mio1::Events::with_capacity(256),
            readers: Vec::new(),
            ready: Vec::new(),
            ready_count: 0,
            unwoken: Vec::new(),
        })
    }

    fn set_ready(&mut self, i: usize) {
        if let Some(r) = self.ready.get_mut(i) {
            if !*r {
                *r = true;
                self.ready_count += 1;
            }
        }
    }

    /// [`Self::add`] for a reader whose samples map into `J` (which names its malformed
    /// and refused samples) and are then wrapped into the loop's input by `wrap`: a
    /// container's loop tags each unit's inputs with the unit.
    pub fn add_wrapped<M, J: MalformedInput + 'static>(
        &mut self,
        mut sub: Subscription<M>,
        topic: &'static str,
        check: WriterCheck,
        wakes: bool,
        map: impl FnMut(M, WriterId) -> J + Send + 'static,
        wrap: impl Fn(J) -> I + Send + 'static,
    ) -> anyhow::Result<()>
    where
        M: serde::de::DeserializeOwned + 'static,
        Subscription<M>: Send,
        I: 'static,
    {
        let i = self.readers.len();
        if wakes {
            self.poll
                .registry()
                .register(&mut sub, mio1::Token(i), mio1::Interest::READABLE)
                .map_err(|e| anyhow::anyhow!("registering the reader of {topic}: {e}"))?;
        }
        self.unwoken.push(!wakes);
        self.ready.push(false);
        self.set_ready(i);
        self.readers.push(Box::new(Reader {
            sub,
            topic,
            check,
            map,
            wrap,
            _j: std::marker::PhantomData,
        }));
        Ok(())
    }

    /// Readers added.
    pub fn len(&self) -> usize {
        self.readers.len()
    }

    /// Whether no reader was added.
    pub fn is_empty(&self) -> bool {
        self.readers.is_empty()
    }

    /// Waits at most `timeout` for readiness events (not at all while a reader is still
    /// behind) and appends the samples of the readers that have some to `buf`. `false` if
    /// the poll failed (logged), which ends the loop.
    pub fn wait(&mut self, timeout: Duration, buf: &mut Vec<I>) -> bool {
        let timeout = if self.ready_count != 0 {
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
            // Timed out: take from every reader, a net under a readiness event that never
            // came (one round of empty takes per timeout, not per sample).
            self.ready.fill(true);
            self.ready_count = self.ready.len();
        }
        for ev in self.events.iter() {
            if let Some(r) = self.ready.get_mut(ev.token().0) {
                *r = true;
            }
        }
        self.ready_count = 0;
        for (i, r) in self.readers.iter_mut().enumerate() {
            if !(self.ready[i] || self.unwoken[i]) {
                continue;
            }
            // Still behind after MAX_TAKE: taken from again at the next wait.
            let behind = r.take(buf);
            self.ready[i] = behind;
            self.ready_count += usize::from(behind);
        }
        true
    }
}
