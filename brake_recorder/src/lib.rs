//! `brake_recorder`: records brake units' topics (one or many namespaces, an explicit list,
//! include / exclude regexes) into a rosbag2-compatible MCAP bag directory
//! (`<output>/<name>_0.mcap`, `_1.mcap`, ... + `metadata.yaml`).
//!
//! [`run`] is the core: it starts the [`pipeline::Pipeline`] (bounded queue + writer
//! thread), connects the sources to its [`pipeline::Feed`], applies `paused` parameter
//! changes, and stops on the stop signal or when the bag cannot be written any more. The
//! DDS shell ([`shell`]) feeds it from ROS 2 subscriptions; tests and benchmarks feed it
//! directly.

pub mod config;
pub mod pipeline;
pub mod shell;

pub use config::{select_topics, RecorderConfig, Selected};
pub use pipeline::{
    Feed, Offered, Pipeline, PipelineOptions, RecordSummary, TopicCounts, TopicSpec,
};

use std::future::Future;
use std::pin::Pin;
use std::time::Duration;

/// Why recording stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The bag could not be created (existing or unwritable directory, full disk).
    #[error("cannot create the bag")]
    Create(#[from] brake_bag::BagError),
    /// Writing stopped: the summary says what the bag keeps.
    #[error("recording stopped: {message}")]
    Storage {
        message: String,
        summary: Box<RecordSummary>,
    },
    #[error("connecting the sources: {0}")]
    Connect(String),
    /// A parameter outside its range (the message names it and its value).
    #[error("{0}")]
    Config(String),
}

/// The channels a recorder core runs on.
pub struct RecorderIo {
    /// Topics to record, in the order the sources offer them by index.
    pub topics: Vec<TopicSpec>,
    /// Starts the sources with the pipeline's feed (the DDS shell spawns a pump per topic).
    pub connect: Box<dyn FnOnce(Feed) -> anyhow::Result<()> + Send>,
    /// Accepted parameter sets; only `paused` is applied while running.
    pub updates: tokio::sync::watch::Receiver<RecorderConfig>,
    /// Resolves when recording should end (SIGINT / SIGTERM in the node).
    pub stop: Pin<Box<dyn Future<Output = ()> + Send>>,
    /// Log time from the latest `/clock` (`use_sim_time`).
    pub sim_time: bool,
    /// Wall-clock time [ns since the epoch].
    pub wall_clock: fn() -> u64,
}

/// The pipeline options `cfg` gives.
pub fn pipeline_options(
    cfg: &RecorderConfig,
    sim_time: bool,
    wall_clock: fn() -> u64,
) -> PipelineOptions {
    PipelineOptions {
        writer: cfg.writer_options(),
        flush_period: Duration::try_from_secs_f64(cfg.flush_period)
            .unwrap_or(Duration::from_secs(1)),
        queue_depth: cfg.queue_depth as usize,
        max_cache_size: cfg.max_cache_size,
        sim_time,
        start_paused: cfg.start_paused || cfg.paused,
        wall_clock,
    }
}

/// Records until `io.stop` resolves or the bag cannot be written; returns the per-topic
/// counts. A storage error ends recording with [`RecordError::Storage`], whose summary
/// counts what the bag kept.
pub async fn run(cfg: RecorderConfig, mut io: RecorderIo) -> Result<RecordSummary, RecordError> {
    cfg.check()
        .map_err(|e| RecordError::Config(e.to_string()))?;
    let opts = pipeline_options(&cfg, io.sim_time, io.wall_clock);
    let pipeline = Pipeline::start(std::path::Path::new(&cfg.output), &io.topics, &opts)?;
    let feed = pipeline.feed();
    tracing::info!(output = %cfg.output, topics = io.topics.len(), compression = cfg.compression.name(), paused = feed.paused(), sim_time = io.sim_time, "recording");
    let connected = (io.connect)(feed.clone());
    if let Err(e) = connected {
        let _ = tokio::task::spawn_blocking(move || pipeline.finish()).await;
        return Err(RecordError::Connect(format!("{e:#}")));
    }
    let mut dropped_seen = 0;
    let mut report = tokio::time::interval(Duration::from_secs(5));
    let progress = Progress::new(&cfg.progress_file, &io.topics);
    let mut progress_tick = tokio::time::interval(PROGRESS_EVERY);
    loop {
        tokio::select! {
            _ = &mut io.stop => {
                drain(&feed).await;
                break;
            }
            _ = pipeline.writer_stopped_wait() => break,
            r = io.updates.changed() => {
                if r.is_err() {
                    // The parameter service is gone; keep recording until stopped.
                    io.updates = tokio::sync::watch::channel(cfg.clone()).1;
                    continue;
                }
                let p = io.updates.borrow_and_update().paused;
                if p != feed.paused() {
                    feed.set_paused(p);
                    tracing::info!("recording {}", if p { "paused" } else { "resumed" });
                }
            }
            _ = progress_tick.tick(), if progress.is_some() => {
                if let Some(p) = &progress {
                    p.write(feed.progress(), false);
                }
            }
            _ = report.tick() => {
                let d = feed.dropped();
                if d > dropped_seen {
                    tracing::warn!(dropped = d - dropped_seen, "samples dropped in the last 5 s (queue full: raise max_cache_size / queue_depth)");
                    dropped_seen = d;
                }
            }
        }
    }
    // Repeats are counted at receipt only; the final summary does not carry them.
    let final_repeats = feed.progress();
    let summary = tokio::task::spawn_blocking(move || pipeline.finish())
        .await
        .map_err(|e| RecordError::Storage {
            message: format!("the writer task failed: {e}"),
            summary: Box::default(),
        })?;
    if let Some(p) = &progress {
        p.write(
            summary
                .topics
                .iter()
                .zip(final_repeats)
                .map(|((_, c), r)| pipeline::ProgressCounts {
                    received: c.received,
                    missed: c.missed,
                    repeated: r.repeated,
                })
                .collect(),
            true,
        );
    }
    match &summary.error {
        Some(e) => Err(RecordError::Storage {
            message: e.clone(),
            summary: Box::new(summary),
        }),
        None => Ok(summary),
    }
}

/// How often the progress file (`progress_file`) is rewritten.
pub const PROGRESS_EVERY: Duration = Duration::from_millis(200);

/// The progress file: per-topic received, missed and repeated counts, rewritten whole (to a
/// temporary file, then renamed, so a reader never sees half of it).
struct Progress {
    path: std::path::PathBuf,
    names: Vec<String>,
    /// A write failure is logged once, not every 0.2 s.
    warned: std::sync::atomic::AtomicBool,
}

impl Progress {
    fn new(path: &str, topics: &[TopicSpec]) -> Option<Self> {
        (!path.is_empty()).then(|| Self {
            path: path.into(),
            names: topics.iter().map(|t| t.name.clone()).collect(),
            warned: Default::default(),
        })
    }

    /// `last`: recording has ended (a clean stop); nothing is added after this.
    fn write(&self, counts: Vec<pipeline::ProgressCounts>, last: bool) {
        let topics: serde_json::Map<String, serde_json::Value> = self
            .names
            .iter()
            .zip(counts)
            .map(|(n, c)| (n.clone(), serde_json::json!(c)))
            .collect();
        let json = serde_json::json!({"topics": topics, "final": last}).to_string();
        let mut tmp = self.path.clone().into_os_string();
        tmp.push(".partial");
        let written = std::fs::write(&tmp, json).and_then(|()| std::fs::rename(&tmp, &self.path));
        if let Err(e) = written {
            if !self.warned.swap(true, std::sync::atomic::Ordering::Relaxed) {
                tracing::warn!(path = %self.path.display(), error = %e, "cannot write the progress file (progress_file)");
            }
        }
    }
}

/// How long no sample may arrive before a stopping recorder closes the bag: longer than a
/// RustDDS writer's heartbeat period while a reader is behind (0.1 s) plus a repair round.
pub const QUIET_FOR: Duration = Duration::from_millis(500);
/// The longest a stopping recorder keeps taking samples after the stop request: a
/// recorder on a loaded host can be seconds behind its writers (its socket buffers hold
/// them), and stopping it early loses those seconds.
pub const DRAIN_FOR: Duration = Duration::from_secs(10);

/// After a stop request, keeps taking samples until none arrived for [`QUIET_FOR`] (at
/// most [`DRAIN_FOR`]): what the DDS readers already hold, and the writers' last repairs,
/// go into the bag instead of being lost. This needs the writers to be alive: samples that
/// arrive after their writer left are discarded by DDS, which is why `brake_launch` keeps
/// the nodes up (`node.at_end: stay_until_signal`) until the recorder has stopped.
async fn drain(feed: &pipeline::Feed) {
    let end = tokio::time::Instant::now() + DRAIN_FOR;
    let mut seen = feed.received_total();
    tracing::info!("stopping: taking the samples still arriving");
    loop {
        tokio::time::sleep(QUIET_FOR).await;
        let now = feed.received_total();
        if now == seen || tokio::time::Instant::now() >= end {
            return;
        }
        seen = now;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn run_refuses_a_bad_config_without_touching_the_disk() {
        let dir = std::env::temp_dir().join(format!("brake_rec_badcfg_{}", std::process::id()));
        for (cfg, needle) in [
            (
                RecorderConfig {
                    output: dir.display().to_string(),
                    flush_period: f64::NAN,
                    ..Default::default()
                },
                "flush_period",
            ),
            (
                RecorderConfig {
                    output: dir.display().to_string(),
                    max_bag_duration: -3.0,
                    ..Default::default()
                },
                "max_bag_duration",
            ),
        ] {
            let io = RecorderIo {
                topics: vec![],
                connect: Box::new(|_| Ok(())),
                updates: tokio::sync::watch::channel(cfg.clone()).1,
                stop: Box::pin(async {}),
                sim_time: false,
                wall_clock: pipeline::wall_ns,
            };
            match run(cfg, io).await {
                Err(RecordError::Config(m)) => assert!(m.contains(needle), "{m}"),
                other => panic!("expected a config error, got {other:?}"),
            }
            assert!(!dir.exists());
        }
    }
}
