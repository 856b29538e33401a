//! The path from a received sample to the bag: DDS pumps (or a benchmark's producer
//! thread) [`Feed::offer`] CDR bytes into one bounded queue; a writer thread takes them in
//! batches, writes them with [`BagWriter`], and closes a chunk every `flush_period` so a
//! crash loses at most about that much. A full queue drops the sample and counts it; the
//! producer never blocks.

use brake_bag::writer::{BagFile, BagWriter, TopicId, WriterOptions};
use brake_bag::BagError;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// A topic to record: resolved name, `pkg/msg/Type`, offered QoS (rosbag2 YAML).
#[derive(Debug, Clone, PartialEq)]
pub struct TopicSpec {
    pub name: String,
    pub ros_type: String,
    pub qos: String,
}

/// One sample on its way to the bag.
pub struct Record {
    pub topic: u32,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Vec<u8>,
}

/// The bounded queue: producers push under a short lock; the writer takes everything
/// queued in one swap, so it pays one lock per batch, not per sample.
struct Queue {
    state: Mutex<QueueState>,
    wake: Condvar,
    depth: usize,
    max_bytes: u64,
}

#[derive(Default)]
struct QueueState {
    records: Vec<Record>,
    bytes: u64,
    /// The writer sleeps and wants a wake-up.
    waiting: bool,
    /// Finish: write what is queued, then close the bag.
    stop: bool,
    /// The writer is gone; everything offered is dropped.
    closed: bool,
    /// Emptied sample buffers for producers to reuse (saves an allocation per sample and
    /// the cross-thread free).
    spare: Vec<Vec<u8>>,
}

/// Spare buffers kept at most, and their capacity in all [B].
const SPARE: usize = 8192;
const SPARE_BYTES: usize = 8 << 20;
/// A buffer larger than this [B] is freed, not kept as a spare. Buffers go to whichever
/// topic's sample comes next, so without this bound every rare large sample (a
/// `/diagnostics` array of a few kB) left one spare inflated for good, and the pool grew
/// towards 8192 of the largest size seen: the recorder's resident memory rose by about
/// 10 % over the first 20 minutes of a soak. The loop's samples are 40-200 B of CDR.
const SPARE_MAX_CAPACITY: usize = 512;

/// Live counters of one topic (own cache line: pumps of different topics run on
/// different threads).
#[derive(Default)]
#[repr(align(64))]
struct Counters {
    received: AtomicU64,
    paused: AtomicU64,
    /// Queue full or writer gone.
    dropped: AtomicU64,
    /// Published but never received (gaps in a publisher's sequence numbers).
    missed: AtomicU64,
    /// Received with the same stamp as that publisher's previous sample: a lockstep
    /// resend, an exact repeat (also in `received`).
    repeated: AtomicU64,
}

struct Shared {
    counters: Vec<Counters>,
    paused: AtomicBool,
    sim_time: bool,
    /// Latest `/clock` [ns]; 0 before the first.
    clock_ns: AtomicU64,
    wall_clock: fn() -> u64,
    queue: Queue,
}

/// What became of an offered sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Offered {
    Queued,
    /// Recording is paused: received, not written.
    Paused,
    /// The queue was full (or the writer stopped).
    Dropped,
    /// Recording had finished (a clean stop): not counted, as if it came after the end.
    AfterStop,
}

/// The producer side of the pipeline; cheap to clone, one per pump.
#[derive(Clone)]
pub struct Feed {
    shared: Arc<Shared>,
}

impl Feed {
    /// Samples received so far on every topic (the dropped, paused and undecodable ones
    /// included).
    pub fn received_total(&self) -> u64 {
        self.shared
            .counters
            .iter()
            .map(|c| c.received.load(Ordering::Relaxed))
            .sum()
    }

    /// Offers one received sample of topic `topic` (index into the pipeline's topics) with
    /// its source stamp [ns]; its log time is the receive time now (wall clock, or the
    /// latest `/clock` with sim time; before the first `/clock` the source stamp).
    ///
    /// Counting and queueing happen under the queue's lock, with the stop flag checked
    /// there: a sample is either counted as received and reaches the writer's last batch,
    /// or it came after the stop and is not counted at all. So a clean stop drops nothing
    /// it counted (before, samples arriving during the writer's last batch were counted
    /// and then cleared with the queue: 19-20 per topic next to a running lockstep loop).
    pub fn offer(&self, topic: usize, publish_time: u64, data: Vec<u8>) -> Offered {
        let s = &*self.shared;
        let Some(c) = s.counters.get(topic) else {
            return Offered::Dropped;
        };
        let q = &s.queue;
        let Ok(mut g) = q.state.lock() else {
            c.received.fetch_add(1, Ordering::Relaxed);
            c.dropped.fetch_add(1, Ordering::Relaxed);
            return Offered::Dropped;
        };
        if g.stop {
            return Offered::AfterStop;
        }
        c.received.fetch_add(1, Ordering::Relaxed);
        if s.paused.load(Ordering::Relaxed) {
            c.paused.fetch_add(1, Ordering::Relaxed);
            return Offered::Paused;
        }
        let len = data.len() as u64;
        if g.closed || g.records.len() >= q.depth || g.bytes + len > q.max_bytes {
            drop(g);
            c.dropped.fetch_add(1, Ordering::Relaxed);
            return Offered::Dropped;
        }
        let log_time = if s.sim_time {
            match s.clock_ns.load(Ordering::Relaxed) {
                0 => publish_time,
                t => t,
            }
        } else {
            (s.wall_clock)()
        };
        g.records.push(Record {
            topic: topic as u32,
            log_time,
            publish_time,
            data,
        });
        g.bytes += len;
        if g.waiting {
            g.waiting = false;
            drop(g);
            q.wake.notify_one();
        }
        Offered::Queued
    }

    /// An empty buffer for the next sample (a reused one when the writer has spares).
    pub fn buffer(&self) -> Vec<u8> {
        self.shared
            .queue
            .state
            .lock()
            .ok()
            .and_then(|mut g| g.spare.pop())
            .unwrap_or_default()
    }

    /// Counts a sample that arrived but could not be used (undecodable).
    pub fn lost(&self, topic: usize) {
        if let Some(c) = self.shared.counters.get(topic) {
            c.received.fetch_add(1, Ordering::Relaxed);
            c.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Counts `n` samples a publisher sent on `topic` that never arrived here: DDS lost
    /// them before the recorder saw them (a keep-last history overwritten under load), so
    /// they are in neither `received` nor the bag.
    pub fn missed(&self, topic: usize, n: u64) {
        if let Some(c) = self.shared.counters.get(topic) {
            c.missed.fetch_add(n, Ordering::Relaxed);
        }
    }

    /// Counts a sample of `topic` that repeats its publisher's previous stamp.
    pub fn repeated(&self, topic: usize) {
        if let Some(c) = self.shared.counters.get(topic) {
            c.repeated.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// The latest simulated time from `/clock` [ns].
    pub fn set_clock(&self, ns: u64) {
        self.shared.clock_ns.store(ns, Ordering::Relaxed);
    }

    pub fn set_paused(&self, paused: bool) {
        self.shared.paused.store(paused, Ordering::Relaxed);
    }

    pub fn paused(&self) -> bool {
        self.shared.paused.load(Ordering::Relaxed)
    }

    /// Counts so far per topic, in the pipeline's topic order.
    pub fn progress(&self) -> Vec<ProgressCounts> {
        self.shared
            .counters
            .iter()
            .map(|c| ProgressCounts {
                received: c.received.load(Ordering::Relaxed),
                missed: c.missed.load(Ordering::Relaxed),
                repeated: c.repeated.load(Ordering::Relaxed),
            })
            .collect()
    }

    /// Samples dropped so far on all topics.
    pub fn dropped(&self) -> u64 {
        self.shared
            .counters
            .iter()
            .map(|c| c.dropped.load(Ordering::Relaxed))
            .sum()
    }
}

/// How the pipeline runs.
#[derive(Debug, Clone)]
pub struct PipelineOptions {
    pub writer: WriterOptions,
    /// Longest time a message waits in an open chunk.
    pub flush_period: Duration,
    /// Samples the queue holds.
    pub queue_depth: usize,
    /// Bytes the queue holds [B].
    pub max_cache_size: u64,
    /// Log time from the latest `/clock` instead of the wall clock.
    pub sim_time: bool,
    pub start_paused: bool,
    /// Wall-clock time [ns since the epoch].
    pub wall_clock: fn() -> u64,
}

impl Default for PipelineOptions {
    fn default() -> Self {
        Self {
            writer: WriterOptions::default(),
            flush_period: Duration::from_secs(1),
            queue_depth: 1 << 20,
            max_cache_size: 100 << 20,
            sim_time: false,
            start_paused: false,
            wall_clock: wall_ns,
        }
    }
}

/// Wall-clock time since the Unix epoch [ns].
pub fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Samples lost in transport, from the sequence numbers DDS gives every sample of a
/// publisher (1, 2, 3, ...): a jump from n to n + k means k - 1 samples never arrived. A
/// reliable keep-last publisher overwrites samples a slow reader has not fetched yet, and
/// neither side reports it otherwise.
#[derive(Debug, Default)]
pub struct SequenceGaps<K> {
    last: std::collections::HashMap<K, i64>,
}

impl<K: std::hash::Hash + Eq> SequenceGaps<K> {
    /// Samples missing before `seq` of `publisher`; 0 for its first sample and for a
    /// repeated or older number (a late repair, already counted as missing, is not undone).
    pub fn observe(&mut self, publisher: K, seq: i64) -> u64 {
        match self.last.get_mut(&publisher) {
            None => {
                self.last.insert(publisher, seq);
                0
            }
            Some(prev) if seq > *prev => {
                let missing = (seq - *prev - 1) as u64;
                *prev = seq;
                missing
            }
            Some(_) => 0,
        }
    }
}

#[cfg(test)]
mod sequence_gap_tests {
    use super::SequenceGaps;

    #[test]
    fn counts_jumps_per_publisher() {
        let mut g = SequenceGaps::default();
        assert_eq!(g.observe('a', 1), 0);
        assert_eq!(g.observe('a', 2), 0);
        assert_eq!(g.observe('b', 7), 0, "first sample of another publisher");
        assert_eq!(g.observe('a', 6), 3, "3, 4, 5 never arrived");
        assert_eq!(g.observe('a', 6), 0, "a repeat");
        assert_eq!(g.observe('a', 4), 0, "older than the last");
        assert_eq!(g.observe('b', 9), 1);
        assert_eq!(g.observe('a', 7), 0);
    }
}

/// Live counts of one topic for the progress file: `received - repeated + missed` is the
/// number of distinct samples its publishers have sent so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct ProgressCounts {
    pub received: u64,
    pub missed: u64,
    pub repeated: u64,
}

/// Final counts of one topic: `received = written + paused + dropped`; `missed` were
/// published but never arrived (gaps in the publishers' sequence numbers).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct TopicCounts {
    pub received: u64,
    pub written: u64,
    pub dropped: u64,
    pub paused: u64,
    pub missed: u64,
}

/// What a recording left behind.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RecordSummary {
    pub bag: PathBuf,
    pub files: Vec<BagFile>,
    /// In the pipeline's topic order.
    pub topics: Vec<(String, TopicCounts)>,
    /// The storage error that stopped recording.
    pub error: Option<String>,
}

impl RecordSummary {
    /// The JSON line the recorder prints:
    /// `{"bag", "topics": {name: {received, written, dropped, paused}}, "files", "error"}`.
    pub fn to_json(&self) -> serde_json::Value {
        let topics: serde_json::Map<String, serde_json::Value> = self
            .topics
            .iter()
            .map(|(n, c)| (n.clone(), serde_json::json!(c)))
            .collect();
        let files: Vec<serde_json::Value> = self
            .files
            .iter()
            .map(|f| {
                serde_json::json!({"path": f.path, "start_ns": f.start_ns,
                    "duration_ns": f.duration_ns, "message_count": f.message_count})
            })
            .collect();
        serde_json::json!({"bag": self.bag, "topics": topics, "files": files, "error": self.error})
    }

    pub fn total(&self) -> TopicCounts {
        self.topics
            .iter()
            .fold(TopicCounts::default(), |a, (_, c)| TopicCounts {
                received: a.received + c.received,
                written: a.written + c.written,
                dropped: a.dropped + c.dropped,
                paused: a.paused + c.paused,
                missed: a.missed + c.missed,
            })
    }
}

/// The running pipeline: the queue and its writer thread.
pub struct Pipeline {
    feed: Feed,
    topics: Vec<TopicSpec>,
    writer: Option<std::thread::JoinHandle<WriterEnd>>,
    done: Arc<tokio::sync::Notify>,
    finished: Arc<AtomicBool>,
}

struct WriterEnd {
    /// The bag's counts are what is in its files: after a storage error only the
    /// messages of complete chunks.
    closed: brake_bag::writer::Closed,
}

impl Pipeline {
    /// Creates the bag at `dir` with `topics` and starts the writer thread. Errors creating
    /// the bag (existing directory, unwritable path, full disk) come back here.
    pub fn start(
        dir: &Path,
        topics: &[TopicSpec],
        opts: &PipelineOptions,
    ) -> Result<Self, BagError> {
        let mut bag = BagWriter::create_with(dir, &opts.writer)?;
        let mut ids = Vec::with_capacity(topics.len());
        for t in topics {
            ids.push(bag.add_topic_id(&t.name, &t.ros_type, &t.qos)?);
        }
        // Schemas and channels reach the disk before the first sample.
        bag.flush()?;
        let shared = Arc::new(Shared {
            counters: topics.iter().map(|_| Counters::default()).collect(),
            paused: AtomicBool::new(opts.start_paused),
            sim_time: opts.sim_time,
            clock_ns: AtomicU64::new(0),
            wall_clock: opts.wall_clock,
            queue: Queue {
                state: Mutex::new(QueueState {
                    records: Vec::with_capacity(opts.queue_depth.clamp(1, 1 << 16)),
                    ..Default::default()
                }),
                wake: Condvar::new(),
                depth: opts.queue_depth.max(1),
                max_bytes: opts.max_cache_size,
            },
        });
        let done = Arc::new(tokio::sync::Notify::new());
        let finished = Arc::new(AtomicBool::new(false));
        let (d, f, sh, period) = (
            done.clone(),
            finished.clone(),
            shared.clone(),
            opts.flush_period,
        );
        let writer = std::thread::Builder::new()
            .name("bag-writer".into())
            .spawn(move || {
                let end = write_loop(bag, ids, &sh, period);
                f.store(true, Ordering::SeqCst);
                d.notify_one();
                end
            })
            .map_err(|e| {
                BagError::io_msg(dir, e.kind(), format!("starting the writer thread: {e}"))
            })?;
        Ok(Self {
            feed: Feed { shared },
            topics: topics.to_vec(),
            writer: Some(writer),
            done,
            finished,
        })
    }

    pub fn feed(&self) -> Feed {
        self.feed.clone()
    }

    pub fn topics(&self) -> &[TopicSpec] {
        &self.topics
    }

    /// True once the writer thread ended on its own (a storage error).
    pub fn writer_stopped(&self) -> bool {
        self.finished.load(Ordering::SeqCst)
    }

    /// Resolves when the writer thread ended on its own.
    pub async fn writer_stopped_wait(&self) {
        if !self.writer_stopped() {
            self.done.notified().await;
        }
    }

    /// Writes what is queued, finishes the bag and returns the counts. Blocks until the
    /// writer thread is done.
    pub fn finish(mut self) -> RecordSummary {
        if let Ok(mut g) = self.feed.shared.queue.state.lock() {
            g.stop = true;
        }
        self.feed.shared.queue.wake.notify_one();
        let end = self.writer.take().map(|h| h.join());
        let shared = &self.feed.shared;
        let closed = match end {
            Some(Ok(e)) => Some(e.closed),
            _ => None,
        };
        let topics = self
            .topics
            .iter()
            .zip(&shared.counters)
            .map(|(t, c)| {
                let w = closed
                    .as_ref()
                    .and_then(|c| c.summary.topics.get(&t.name))
                    .map_or(0, |x| x.1);
                let received = c.received.load(Ordering::SeqCst);
                let paused = c.paused.load(Ordering::SeqCst);
                let missed = c.missed.load(Ordering::SeqCst);
                // Everything received that is neither in the bag nor paused was lost: a
                // full queue, a storage error, or still queued when the writer stopped.
                let dropped = received.saturating_sub(w + paused);
                (
                    t.name.clone(),
                    TopicCounts {
                        received,
                        written: w,
                        dropped,
                        paused,
                        missed,
                    },
                )
            })
            .collect();
        match closed {
            Some(c) => RecordSummary {
                bag: c.summary.path,
                files: c.files,
                topics,
                error: c.error.map(|e| e.to_string()),
            },
            None => RecordSummary {
                bag: PathBuf::new(),
                files: Vec::new(),
                topics,
                error: Some("the bag writer thread panicked".into()),
            },
        }
    }
}

fn write_loop(
    mut bag: BagWriter,
    ids: Vec<TopicId>,
    shared: &Shared,
    period: Duration,
) -> WriterEnd {
    let q = &shared.queue;
    let mut batch: Vec<Record> = Vec::with_capacity(q.depth.min(1 << 16));
    let mut last_log_time = 0u64;
    let mut spare: Vec<Vec<u8>> = Vec::with_capacity(SPARE);
    let mut next_flush = Instant::now() + period;
    let mut files_closed = bag.files().len();
    'run: loop {
        let stop = {
            let Ok(mut g) = q.state.lock() else { break };
            while g.records.is_empty() && !g.stop {
                let wait = next_flush.saturating_duration_since(Instant::now());
                if wait.is_zero() {
                    break;
                }
                g.waiting = true;
                g = match q.wake.wait_timeout(g, wait) {
                    Ok((g, _)) => g,
                    Err(_) => break 'run,
                };
                g.waiting = false;
            }
            std::mem::swap(&mut g.records, &mut batch);
            g.bytes = 0;
            // Hand back the buffers emptied in the previous round.
            let room = SPARE.saturating_sub(g.spare.len());
            let give = spare.len().min(room);
            g.spare.extend(spare.drain(..give));
            g.stop
        };
        spare.clear();
        let mut spare_bytes = 0usize;
        for r in batch.drain(..) {
            let i = r.topic as usize;
            // Log times never go back in file order: pump threads take the receive time
            // just before they race for the queue, so a sample can be a few microseconds
            // behind the one queued before it. Readers that scan without the index (and a
            // file cut short by a full disk or a kill has none) need time order.
            let log_time = r.log_time.max(last_log_time);
            last_log_time = log_time;
            if let Err(e) = bag.write_id(ids[i], log_time, r.publish_time, &r.data) {
                tracing::error!("writing the bag: {e}");
                break 'run;
            }
            if spare.len() < SPARE
                && spare_bytes < SPARE_BYTES
                && r.data.capacity() <= SPARE_MAX_CAPACITY
            {
                let mut d = r.data;
                spare_bytes += d.capacity();
                d.clear();
                spare.push(d);
            }
        }
        if bag.files().len() != files_closed {
            files_closed = bag.files().len();
            crate::shell::release_freed_memory();
        }
        if stop {
            break;
        }
        if Instant::now() >= next_flush {
            if let Err(e) = bag.flush() {
                tracing::error!("flushing the bag: {e}");
                break;
            }
            next_flush = Instant::now() + period;
        }
    }
    if let Ok(mut g) = q.state.lock() {
        g.closed = true;
        g.records.clear();
        g.spare.clear();
    }
    WriterEnd {
        closed: bag.close(),
    }
}
