//! `brake_bag play`: publishes a bag back onto DDS, as `ros2 bag play` does: at the recorded
//! pace scaled by a rate, optionally looping, from a start offset, with a topic selection,
//! topic remaps and `/clock` (rosgraph_msgs/Clock) carrying the bag time.
//!
//! Messages go out as the bytes that were recorded: the CDR body is passed through
//! unchanged ([`RawCdr`]), so any type in the bag can be replayed, custom or not, and a
//! re-recorded bag holds identical payloads and header stamps.

use anyhow::{anyhow, Context as _};
use brake_bag::BagReader;
use brake_msgs::standard::Clock;
use brake_node::param_tree::ParamTree;
use brake_node::ros::{shutdown_signal, RosNode, Startup};
use regex::Regex;
use ros2_client::qos::{Durability, History, Reliability, WhenFull};
use ros2_client::{Publisher, QosProfile};
use std::collections::BTreeMap;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// What is wrong with a set of play options.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum PlayError {
    #[error("--rate must be a finite number > 0, not {0}")]
    Rate(f64),
    #[error("--start-offset must be a finite number >= 0 [s], not {0}")]
    StartOffset(f64),
    #[error("--clock must be a rate in (0, 10000] Hz, not {0}")]
    ClockRate(f64),
    #[error("--{which} must be within [0, 3600] s, not {value}")]
    Duration { which: &'static str, value: f64 },
    #[error("--remap `{0}`: expected FROM:=TO with two absolute topic names")]
    Remap(String),
    #[error("--{which} `{pattern}`: {message}")]
    Pattern {
        which: &'static str,
        pattern: String,
        message: String,
    },
    #[error("no topic of the bag is selected (bag topics: {0:?})")]
    NothingSelected(Vec<String>),
}

/// Which topics to play and under which names.
#[derive(Debug, Clone, Default)]
pub struct Selection {
    /// Only these topics (all if empty).
    pub topics: Vec<String>,
    /// Only topics matching this pattern.
    pub include: Option<Regex>,
    /// Never topics matching this pattern.
    pub exclude: Option<Regex>,
    /// Full-name remaps, applied after selection.
    pub remaps: Vec<(String, String)>,
}

impl Selection {
    pub fn new(
        topics: Vec<String>,
        include: Option<&str>,
        exclude: Option<&str>,
        remaps: &[String],
    ) -> Result<Self, PlayError> {
        let re = |which: &'static str, p: Option<&str>| {
            p.map(|p| {
                Regex::new(p).map_err(|e| PlayError::Pattern {
                    which,
                    pattern: p.to_string(),
                    message: e.to_string(),
                })
            })
            .transpose()
        };
        let remaps = remaps
            .iter()
            .map(|r| match r.split_once(":=") {
                Some((a, b)) if a.starts_with('/') && b.starts_with('/') && b.len() > 1 => {
                    Ok((a.to_string(), b.to_string()))
                }
                _ => Err(PlayError::Remap(r.clone())),
            })
            .collect::<Result<_, _>>()?;
        Ok(Self {
            topics,
            include: re("regex", include)?,
            exclude: re("exclude", exclude)?,
            remaps,
        })
    }

    pub fn selects(&self, topic: &str) -> bool {
        (self.topics.is_empty() || self.topics.iter().any(|t| t == topic))
            && self.include.as_ref().is_none_or(|r| r.is_match(topic))
            && !self.exclude.as_ref().is_some_and(|r| r.is_match(topic))
    }

    /// The name a selected topic is published under.
    pub fn remap(&self, topic: &str) -> String {
        self.remaps
            .iter()
            .find(|(from, _)| from == topic)
            .map_or_else(|| topic.to_string(), |(_, to)| to.clone())
    }
}

/// Pace and range of a playback.
#[derive(Debug, Clone, PartialEq)]
pub struct Pace {
    /// Playback speed relative to the recording (2 = twice as fast).
    pub rate: f64,
    /// Skip the first part of the bag [s after its first message].
    pub start_offset: f64,
    /// Play again from the offset when the end is reached.
    pub looping: bool,
}

impl Pace {
    pub fn validate(&self) -> Result<(), PlayError> {
        if !(self.rate.is_finite() && self.rate > 0.0) {
            return Err(PlayError::Rate(self.rate));
        }
        if !(self.start_offset.is_finite() && self.start_offset >= 0.0) {
            return Err(PlayError::StartOffset(self.start_offset));
        }
        Ok(())
    }

    /// When a message recorded at `log_time` goes out, after the playback started
    /// [s of wall time]; `None` before the start offset.
    pub fn due(&self, bag_start_ns: u64, log_time_ns: u64) -> Option<f64> {
        let from = bag_start_ns as f64 * 1e-9 + self.start_offset;
        let t = log_time_ns as f64 * 1e-9;
        (t >= from - 1e-12).then(|| (t - from).max(0.0) / self.rate)
    }

    /// The bag time [ns] at `elapsed` seconds of playback (what `/clock` carries).
    pub fn bag_time_ns(&self, bag_start_ns: u64, elapsed: f64) -> u64 {
        bag_start_ns + ((self.start_offset + elapsed * self.rate) * 1e9).round() as u64
    }
}

/// A recorded CDR body, published as is. CDR aligns relative to the body start, so copying
/// the body byte for byte after a fresh little-endian encapsulation header reproduces the
/// original message exactly, whatever its type.
#[derive(Debug, Clone, PartialEq)]
pub struct RawCdr(pub Vec<u8>);

impl serde::Serialize for RawCdr {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        // A tuple has no length prefix in CDR, and u8 no alignment: the bytes go out raw.
        let mut t = s.serialize_tuple(self.0.len())?;
        for b in &self.0 {
            t.serialize_element(b)?;
        }
        t.end()
    }
}

impl RawCdr {
    /// The body of a recorded message, if it is little-endian plain CDR (what every ROS 2
    /// vendor on x86 and ARM sends); big-endian or XCDR2 payloads cannot be re-framed.
    pub fn from_recorded(data: &[u8]) -> Option<Self> {
        match data {
            [0x00, 0x01, _, _, body @ ..] => Some(Self(body.to_vec())),
            _ => None,
        }
    }
}

/// The QoS a recorded topic was offered with (rosbag2 `offered_qos_profiles` YAML):
/// reliability, durability and depth of its first profile; reliable, volatile, keep-last 10
/// where the bag does not say.
pub fn qos_from_bag(yaml: &str) -> QosProfile {
    let field = |key: &str| {
        yaml.lines()
            .map(str::trim)
            .map(|l| l.trim_start_matches("- "))
            .find_map(|l| l.strip_prefix(key).map(|v| v.trim().to_string()))
    };
    let reliability = match field("reliability:").as_deref() {
        Some("best_effort") => Reliability::BestEffort,
        _ => Reliability::Reliable {
            when_full: WhenFull::Wait(Duration::from_millis(100)),
        },
    };
    let durability = match field("durability:").as_deref() {
        Some("transient_local") => Durability::TransientLocal,
        _ => Durability::Volatile,
    };
    // A deeper writer history than recorded: the player publishes a whole run's bursts and
    // a reliable writer can only resend what its history still holds (history is not a
    // matching policy, so readers match as they would the recording's publishers).
    let depth = field("depth:")
        .and_then(|d| d.parse::<usize>().ok())
        .filter(|d| (1..=10_000).contains(d))
        .unwrap_or(10)
        .max(PLAYER_DEPTH);
    QosProfile::publisher_default()
        .reliability(reliability)
        .durability(durability)
        .history(History::KeepLast { depth })
}

/// Everything `play` needs besides the bag and the node set-up.
#[derive(Debug, Clone)]
pub struct PlayOptions {
    pub pace: Pace,
    pub selection: Selection,
    /// Publish `/clock` at this rate [Hz] with the bag time (and skip the bag's own `/clock`).
    pub clock_hz: Option<f64>,
    /// Before playing, wait until every publisher has this many matched readers.
    pub wait_for_subscribers: usize,
    /// Give up waiting for readers after this long [s].
    pub wait_timeout: f64,
    /// Sleep this long after the readers are there, before the first message [s].
    pub delay: f64,
    /// Closed-loop replay: before publishing a message stamped later than the ones sent so
    /// far, wait until this topic answered the latest stamp sent (a lockstep controller
    /// stamps its `valve_command` with the step it answers). Full name and ROS type.
    pub answer: Option<(String, String)>,
    /// How long to wait for an answer before going on without it [s].
    pub answer_timeout: f64,
}

/// Any message that starts with a `std_msgs/Header`: CDR decodes the prefix and leaves
/// the rest, so one type reads the stamp of every stamped message.
#[derive(Debug, Clone, serde::Deserialize)]
struct Stamped {
    header: brake_msgs::Header,
}

/// Counts of one playback.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct PlaySummary {
    /// Published per (output) topic.
    pub published: BTreeMap<String, u64>,
    /// Messages whose payload was not little-endian CDR, or failed to publish.
    pub skipped: u64,
    /// How often the bag was played through.
    pub passes: u64,
    /// Closed-loop replay: stamps the answer topic did not answer in time.
    pub unanswered: u64,
    /// Closed-loop replay: steps sent again because their answer was late.
    pub resent: u64,
}

/// The player has no ROS parameters of its own (besides `use_sim_time`).
#[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
struct PlayerParams {}

/// `builtin_interfaces/Time` of a bag time [ns].
fn time_from_ns(ns: u64) -> brake_msgs::Time {
    brake_msgs::Time::from_nanos(i64::try_from(ns).unwrap_or(i64::MAX))
}

/// Closed-loop replay: resend a step whose answer has not come after this long (the lockstep
/// plant's resend period).
const RESEND_AFTER: Duration = Duration::from_millis(200);

/// Closed-loop replay sends steps in stamp order; the recorder's receive order can put a
/// step's demand before the previous step's feedback, by a few messages. This many
/// messages are held back to restore stamp order.
const REORDER_WINDOW: usize = 4096;

/// Yields messages in `publish_time` (stamp) order, keeping the recorded order among equal
/// stamps, as long as no message is more than `window` messages out of place.
pub struct StampOrder<I> {
    inner: I,
    window: usize,
    held: std::collections::BinaryHeap<std::cmp::Reverse<(u64, u64, HeldMessage)>>,
    seq: u64,
    failed: Option<brake_bag::BagError>,
}

/// A held message, ordered only by the key beside it.
struct HeldMessage(brake_bag::BagMessage);
impl PartialEq for HeldMessage {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}
impl Eq for HeldMessage {}
impl PartialOrd for HeldMessage {
    fn partial_cmp(&self, o: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for HeldMessage {
    fn cmp(&self, _: &Self) -> std::cmp::Ordering {
        std::cmp::Ordering::Equal
    }
}

impl<I> StampOrder<I> {
    pub fn new(inner: I, window: usize) -> Self {
        Self {
            inner,
            window: window.max(1),
            held: Default::default(),
            seq: 0,
            failed: None,
        }
    }
}

impl<I> Iterator for StampOrder<I>
where
    I: Iterator<Item = Result<brake_bag::BagMessage, brake_bag::BagError>>,
{
    type Item = Result<brake_bag::BagMessage, brake_bag::BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        while self.failed.is_none() && self.held.len() < self.window {
            match self.inner.next() {
                Some(Ok(m)) => {
                    self.seq += 1;
                    self.held.push(std::cmp::Reverse((
                        m.publish_time,
                        self.seq,
                        HeldMessage(m),
                    )));
                }
                Some(Err(e)) => self.failed = Some(e),
                None => break,
            }
        }
        match self.held.pop() {
            Some(std::cmp::Reverse((_, _, HeldMessage(m)))) => Some(Ok(m)),
            // What came before a damaged chunk is played; then the error.
            None => self.failed.take().map(Err),
        }
    }
}

/// Least history depth of the player's writers.
const PLAYER_DEPTH: usize = 1000;

type Publishers = BTreeMap<String, (String, Publisher<RawCdr>)>;

/// Plays `bag` until it ends (or forever with `looping`) or SIGINT/SIGTERM.
pub async fn play(start: &Startup, bag: &Path, opts: &PlayOptions) -> anyhow::Result<PlaySummary> {
    opts.pace.validate()?;
    if let Some(hz) = opts.clock_hz {
        if !(hz.is_finite() && hz > 0.0 && hz <= 10_000.0) {
            return Err(PlayError::ClockRate(hz).into());
        }
    }
    for (which, value) in [
        ("delay", opts.delay),
        ("wait-timeout", opts.wait_timeout),
        ("answer-timeout", opts.answer_timeout),
    ] {
        if !(value.is_finite() && (0.0..=3600.0).contains(&value)) {
            return Err(PlayError::Duration { which, value }.into());
        }
    }
    let reader = BagReader::open(bag)?;
    let info = reader.info()?;
    let tree = ParamTree::new(PlayerParams {}, |_| Ok(()))
        .map_err(anyhow::Error::msg)?
        .frozen("the player takes its options on the command line");
    let (utx, _urx) = tokio::sync::watch::channel(PlayerParams {});
    let mut node = RosNode::new(start, "brake_bag_player", Arc::new(Mutex::new(tree)), utx)?;
    let mut pubs: Publishers = BTreeMap::new();
    for (topic, t) in &info.topics {
        if !opts.selection.selects(topic) || (opts.clock_hz.is_some() && topic == "/clock") {
            continue;
        }
        let (pkg, ty) = match t.type_name.split('/').collect::<Vec<_>>()[..] {
            [pkg, "msg", ty] => (pkg.to_string(), ty.to_string()),
            _ => {
                tracing::warn!(topic, type_name = %t.type_name, "not a pkg/msg/Type message type; topic skipped");
                continue;
            }
        };
        let out = opts.selection.remap(topic);
        let p = node.publisher_of_type::<RawCdr>(
            &out,
            &pkg,
            &ty,
            &qos_from_bag(&t.offered_qos_profiles),
        )?;
        pubs.insert(topic.clone(), (out, p));
    }
    if pubs.is_empty() {
        return Err(PlayError::NothingSelected(info.topics.keys().cloned().collect()).into());
    }
    let clock_pub = match opts.clock_hz {
        Some(_) => Some(node.publisher::<Clock>("/clock", &brake_node::ros::reliable_qos())?),
        None => None,
    };
    let answered = match &opts.answer {
        Some((topic, ty)) => Some(subscribe_answers(&mut node, topic, ty)?),
        None => None,
    };
    wait_for_readers(&node, &pubs, opts).await?;
    tokio::time::sleep(Duration::from_secs_f64(opts.delay)).await;
    let stop = shutdown_signal();
    tokio::pin!(stop);
    let mut summary = PlaySummary::default();
    // Highest stamp published so far [ns], and what was sent for it (closed loop).
    let mut sent: Option<u64> = None;
    let mut pending: Vec<(&Publisher<RawCdr>, RawCdr)> = Vec::new();
    loop {
        let began = tokio::time::Instant::now();
        let mut clock_tick = opts
            .clock_hz
            .map(|hz| tokio::time::interval(Duration::from_secs_f64(1.0 / hz)));
        let selected = reader
            .messages()
            .filter(|m| m.as_ref().map_or(true, |m| pubs.contains_key(&m.topic)));
        let ordered: Box<dyn Iterator<Item = _>> = if answered.is_some() {
            Box::new(StampOrder::new(selected, REORDER_WINDOW))
        } else {
            Box::new(selected)
        };
        for m in ordered {
            let m = m.with_context(|| format!("reading {}", bag.display()))?;
            let Some((out, publisher)) = pubs.get(&m.topic) else {
                continue;
            };
            let Some(due) = opts.pace.due(info.start_ns, m.log_time) else {
                continue;
            };
            let at = began + Duration::from_secs_f64(due);
            // Keep /clock going while waiting for the next message.
            loop {
                let clock_due = async {
                    match clock_tick.as_mut() {
                        Some(t) => {
                            t.tick().await;
                        }
                        None => std::future::pending::<()>().await,
                    }
                };
                tokio::select! {
                    _ = tokio::time::sleep_until(at) => break,
                    _ = clock_due => {
                        if let Some(c) = &clock_pub {
                            let ns = opts.pace.bag_time_ns(info.start_ns, began.elapsed().as_secs_f64());
                            let _ = c.publish(Clock { clock: time_from_ns(ns) });
                        }
                    }
                    _ = &mut stop => return Ok(summary),
                }
            }
            if let (Some(rx), Some(s)) = (&answered, sent) {
                if m.publish_time > s {
                    // As the lockstep plant does: a step whose answer does not come is sent
                    // again (a lockstep controller answers a repeated stamp again).
                    let deadline =
                        tokio::time::Instant::now() + Duration::from_secs_f64(opts.answer_timeout);
                    let mut answered_in_time = false;
                    loop {
                        let left = deadline.saturating_duration_since(tokio::time::Instant::now());
                        if wait_for_answer(rx.clone(), s, left.min(RESEND_AFTER)).await {
                            answered_in_time = true;
                            break;
                        }
                        if left <= RESEND_AFTER {
                            break;
                        }
                        for (publisher, raw) in &pending {
                            let _ = publisher.async_publish(raw.clone()).await;
                        }
                        summary.resent += 1;
                    }
                    if !answered_in_time {
                        summary.unanswered += 1;
                        tracing::warn!(
                            stamp_ns = s,
                            "no answer in {} s; going on",
                            opts.answer_timeout
                        );
                    }
                    pending.clear();
                }
            }
            sent = Some(sent.map_or(m.publish_time, |s| s.max(m.publish_time)));
            let Some(raw) = RawCdr::from_recorded(&m.data) else {
                summary.skipped += 1;
                tracing::warn!(topic = %m.topic, "payload is not little-endian CDR; skipped");
                continue;
            };
            if answered.is_some() {
                pending.push((publisher, raw.clone()));
            }
            match publisher.async_publish(raw).await {
                Ok(()) => *summary.published.entry(out.clone()).or_default() += 1,
                Err(e) => {
                    summary.skipped += 1;
                    tracing::warn!(topic = %out, "publishing failed: {e:?}");
                }
            }
        }
        summary.passes += 1;
        if !opts.pace.looping {
            break;
        }
    }
    // Let reliable readers fetch the last samples before the writers go away.
    tokio::time::sleep(Duration::from_millis(300)).await;
    node.shutdown().await;
    Ok(summary)
}

/// The highest stamp [ns] seen on the answer topic, as a watch channel.
fn subscribe_answers(
    node: &mut RosNode,
    topic: &str,
    ty: &str,
) -> anyhow::Result<tokio::sync::watch::Receiver<Option<u64>>> {
    let (pkg, name) = match ty.split('/').collect::<Vec<_>>()[..] {
        [pkg, "msg", name] => (pkg.to_string(), name.to_string()),
        _ => return Err(anyhow!("--answer-type `{ty}`: expected pkg/msg/Type")),
    };
    let sub =
        node.subscription_of_type::<Stamped>(topic, &pkg, &name, &brake_node::ros::reliable_qos())?;
    let (tx, rx) = tokio::sync::watch::channel(None);
    tokio::spawn(async move {
        use futures::StreamExt;
        let mut s = Box::pin(sub.async_stream());
        while let Some(r) = s.next().await {
            if let Ok((m, _)) = r {
                let t = &m.header.stamp;
                let ns = u64::try_from(t.as_nanos()).unwrap_or(0);
                tx.send_if_modified(|cur| {
                    let newer = cur.is_none_or(|c| ns > c);
                    if newer {
                        *cur = Some(ns);
                    }
                    newer
                });
            }
        }
    });
    Ok(rx)
}

/// Waits until the answer topic reached `stamp`; false on timeout.
async fn wait_for_answer(
    mut rx: tokio::sync::watch::Receiver<Option<u64>>,
    stamp: u64,
    timeout: Duration,
) -> bool {
    let reached = rx.wait_for(|a| a.is_some_and(|a| a >= stamp));
    tokio::time::timeout(timeout, reached)
        .await
        .is_ok_and(|r| r.is_ok())
}

async fn wait_for_readers(
    node: &RosNode,
    pubs: &Publishers,
    opts: &PlayOptions,
) -> anyhow::Result<()> {
    if opts.wait_for_subscribers == 0 {
        return Ok(());
    }
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(opts.wait_timeout);
    // ros2-client has no count for a writer that never matched (and logs an error when
    // asked): wait for each writer's first match before counting. Its wait can miss the
    // match for good (it looks again only when a subscription is declared, which can come
    // before the match is recorded), so it is made anew every 250 ms.
    loop {
        let first = futures::future::join_all(
            pubs.values()
                .map(|(_, p)| p.wait_for_subscription(&node.node)),
        );
        let round = (tokio::time::Instant::now() + Duration::from_millis(250)).min(deadline);
        if tokio::time::timeout_at(round, first).await.is_ok()
            || tokio::time::Instant::now() >= deadline
        {
            break;
        }
    }
    loop {
        let missing: Vec<&str> = pubs
            .values()
            .filter(|(_, p)| p.get_subscription_count(&node.node) < opts.wait_for_subscribers)
            .map(|(out, _)| out.as_str())
            .collect();
        if missing.is_empty() {
            return Ok(());
        }
        if tokio::time::Instant::now() > deadline {
            return Err(anyhow!(
                "after {} s, fewer than {} reader(s) on {missing:?}",
                opts.wait_timeout,
                opts.wait_for_subscribers
            ));
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}
