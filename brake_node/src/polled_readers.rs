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

struct Reader<M, F> {
    sub: Subscription<M>,
    topic: &'static str,
    check: WriterCheck,
    map: F,
}

impl<M, I, F> Take<I> for Reader<M, F>
where
    M: serde::de::DeserializeOwned + 'static,
    I: MalformedInput,
    F: FnMut(M, WriterId) -> I + Send,
    Subscription<M>: Send,
{
    fn take(&mut self, buf: &mut Vec<I>) -> bool {
        for _ in 0..MAX_TAKE {
            match self.sub.take_seed(StrictCdr::<M>::new()) {
                Ok(Some((m, info))) => {
                    let w = writer_of(&info);
                    buf.push(match self.check.check(w) {
                        Ok(()) => (self.map)(m, w),
                        Err(e) => I::refused(e),
                    })
                }
                Ok(None) => return false,
                // RustDDS gives no writer for a sample it could not decode.
                Err(e) => buf.push(I::malformed(self.topic, format!("{e:?}"))),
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
    /// The readers to take from, bit `i` for reader `i`: set by their readiness events,
    /// kept while a reader stops at [`MAX_TAKE`] (readiness is edge-triggered, so no new
    /// event would announce the samples left behind, and the next wait does not block),
    /// cleared once a reader is empty. Taking only from these spares each wake-up the
    /// empty takes of the others (each a lock of its topic cache).
    ready: u64,
    /// Readers taken from at every wake-up without waking the loop themselves.
    unwoken: u64,
}

impl<I: MalformedInput> PolledReaders<I> {
    pub fn new() -> anyhow::Result<Self> {
        Ok(Self {
            poll: mio1::Poll::new().map_err(|e| anyhow::anyhow!("mio poll: {e}"))?,
            events: mio1::Events::with_capacity(16),
            readers: Vec::new(),
            ready: 0,
            unwoken: 0,
        })
    }

    /// Adds `sub` (topic name `topic` for the errors), its samples checked by `check` and
    /// mapped by `map`. With `wakes` its samples wake the loop; without, it is taken from
    /// at every wake-up of the others and at every timeout. Samples may be there before
    /// the first event, so a new reader is taken from at the next wait.
    pub fn add<M>(
        &mut self,
        mut sub: Subscription<M>,
        topic: &'static str,
        check: WriterCheck,
        wakes: bool,
        map: impl FnMut(M, WriterId) -> I + Send + 'static,
    ) -> anyhow::Result<()>
    where
        M: serde::de::DeserializeOwned + 'static,
        Subscription<M>: Send,
    {
        let i = self.readers.len();
        anyhow::ensure!(i < 64, "more than 64 readers on one loop thread");
        if wakes {
            self.poll
                .registry()
                .register(&mut sub, mio1::Token(i), mio1::Interest::READABLE)
                .map_err(|e| anyhow::anyhow!("registering the reader of {topic}: {e}"))?;
        } else {
            self.unwoken |= 1 << i;
        }
        self.ready |= 1 << i;
        self.readers.push(Box::new(Reader {
            sub,
            topic,
            check,
            map,
        }));
        Ok(())
    }

    /// Waits at most `timeout` for readiness events (not at all while a reader is still
    /// behind) and appends the samples of the readers that have some to `buf`. `false` if
    /// the poll failed (logged), which ends the loop.
    pub fn wait(&mut self, timeout: Duration, buf: &mut Vec<I>) -> bool {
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
            // Timed out: take from every reader, a net under a readiness event that never
            // came (one round of empty takes per timeout, not per sample).
            self.ready = u64::MAX;
        }
        for ev in self.events.iter() {
            if ev.token().0 < 64 {
                self.ready |= 1 << ev.token().0;
            }
        }
        let ready = self.ready | self.unwoken;
        let mut behind = 0u64;
        for (i, r) in self.readers.iter_mut().enumerate() {
            if ready & (1 << i) != 0 && r.take(buf) {
                behind |= 1 << i;
            }
        }
        self.ready = behind;
        true
    }
}
