//! Who may write a node's input topics, and how rejections are reported without flooding:
//! one writer per loop topic ([`WriterGate`]), the writer's announced type name
//! ([`TypeCheck`]), at most one log line and one `/diagnostics` status per
//! (topic, reason) per second ([`RejectionLog`]), and the quarantine of a writer that sends
//! nothing but bad samples ([`Quarantine`]).

use crate::diagnostics::{Diagnostic, Level};
use crate::input_guard::{Rejection, WriterId};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// Who may write a topic.
#[derive(Debug, Clone, PartialEq)]
pub enum WriterGate {
    /// One writer at a time: the one named, else the first seen. Loop topics, where a
    /// second writer would take the brake over unnoticed.
    Single {
        topic: String,
        owner: Option<WriterId>,
        /// The owner was named by a parameter: it is never handed over.
        named: bool,
    },
    /// Any number of writers (demands): the latest valid sample wins.
    Many {
        topic: String,
        last: Option<WriterId>,
    },
}

impl WriterGate {
    /// One writer: `owner` if named (a parameter), else the first one seen.
    pub fn single(topic: impl Into<String>, owner: Option<WriterId>) -> Self {
        WriterGate::Single {
            topic: topic.into(),
            named: owner.is_some(),
            owner,
        }
    }

    /// True for a single-writer topic whose owner a parameter named.
    pub fn owner_named(&self) -> bool {
        matches!(self, WriterGate::Single { named: true, .. })
    }

    /// Makes `writer` the owner of a single-writer topic.
    pub fn hand_over(&mut self, writer: WriterId) {
        if let WriterGate::Single { owner, .. } = self {
            *owner = Some(writer);
        }
    }

    pub fn many(topic: impl Into<String>) -> Self {
        WriterGate::Many {
            topic: topic.into(),
            last: None,
        }
    }

    /// Admits a sample of `writer`, or says it is a foreign writer's.
    pub fn admit(&mut self, writer: WriterId) -> Result<(), Rejection> {
        match self {
            WriterGate::Single { topic, owner, .. } => match owner {
                None => {
                    tracing::info!(topic = %topic, writer = %writer, "taking this topic from its first writer");
                    *owner = Some(writer);
                    Ok(())
                }
                Some(o) if *o == writer => Ok(()),
                Some(o) => Err(Rejection::ForeignWriter {
                    topic: topic.clone(),
                    writer,
                    owner: *o,
                }),
            },
            // The node core logs a change of the writer whose demand it applies.
            WriterGate::Many { last, .. } => {
                *last = Some(writer);
                Ok(())
            }
        }
    }
}

/// Parses a writer GUID parameter: 32 hex digits (as the diagnostics print it); empty is
/// "none named".
pub fn parse_writer_id(s: &str) -> Result<Option<WriterId>, String> {
    let s = s.trim();
    if s.is_empty() {
        return Ok(None);
    }
    let hex: String = s.chars().filter(|c| *c != ':' && *c != '.').collect();
    if hex.len() != 32 || !hex.chars().all(|c| c.is_ascii_hexdigit()) {
        return Err(format!("writer GUID `{s}` is not 32 hex digits"));
    }
    let mut b = [0u8; 16];
    for (i, x) in b.iter_mut().enumerate() {
        *x = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|e| e.to_string())?;
    }
    Ok(Some(WriterId(b)))
}

/// Refuses writers whose announced DDS type name differs from the reader's (RustDDS
/// matches on the topic name only). Verdicts are cached per writer.
pub struct TypeCheck {
    topic: String,
    expected: String,
    /// The announced type name of a writer, from discovery; `None` if not (yet) known.
    lookup: Box<dyn Fn(WriterId) -> Option<String> + Send>,
    verdicts: BTreeMap<WriterId, Option<String>>,
}

impl TypeCheck {
    /// `expected`: the DDS type name the reader was created with
    /// (`pkg::msg::dds_::Type_`).
    pub fn new(
        topic: impl Into<String>,
        expected: impl Into<String>,
        lookup: Box<dyn Fn(WriterId) -> Option<String> + Send>,
    ) -> Self {
        Self {
            topic: topic.into(),
            expected: expected.into(),
            lookup,
            verdicts: BTreeMap::new(),
        }
    }

    /// `Err` if `writer` announced another type. A writer discovery does not know (yet) is
    /// looked up again at its next sample.
    pub fn check(&mut self, writer: WriterId) -> Result<(), Rejection> {
        let v = match self.verdicts.get(&writer) {
            Some(v) => v.clone(),
            None => {
                let Some(announced) = (self.lookup)(writer) else {
                    return Ok(());
                };
                let v = (announced != self.expected).then_some(announced);
                if self.verdicts.len() < 1024 {
                    self.verdicts.insert(writer, v.clone());
                }
                v
            }
        };
        match v {
            None => Ok(()),
            Some(announced) => Err(Rejection::WrongType {
                topic: self.topic.clone(),
                writer,
                announced,
                expected: self.expected.clone(),
            }),
        }
    }
}

impl TypeCheck {
    /// True if `writer` was announced in discovery once and is no longer: it left (a clean
    /// stop disposes it at once, a crashed node's writers go when its lease runs out). A
    /// writer never seen in discovery does not count as gone.
    pub fn has_left(&mut self, writer: WriterId) -> bool {
        self.verdicts.contains_key(&writer) && (self.lookup)(writer).is_none()
    }
}

/// Everything a sample pump checks about the writer before decoding matters.
pub struct WriterCheck {
    pub types: TypeCheck,
    pub gate: WriterGate,
    /// When the owner's presence was last looked up: a flood from a foreign writer must
    /// not turn into a discovery scan per sample.
    pub last_owner_lookup: Option<Instant>,
    /// Real time: an owner silent this long has lost its topic to the next writer
    /// (see [`WriterCheck::release_after_silence`]); `None` keeps it until it left.
    pub release_after: Option<Duration>,
    /// When the owner's last sample was admitted.
    pub owner_seen: Option<Instant>,
}

/// How often a foreign writer's samples make the pump ask whether the owner has left.
const OWNER_LOOKUP_EVERY: Duration = Duration::from_millis(100);

impl WriterCheck {
    pub fn new(types: TypeCheck, gate: WriterGate) -> Self {
        Self {
            types,
            gate,
            last_owner_lookup: None,
            release_after: None,
            owner_seen: None,
        }
    }

    /// Hands a one-writer topic to the next writer once its owner sent nothing for
    /// `silence` (a writer named by a parameter excepted). For real-time loops: a node
    /// killed with SIGKILL leaves discovery only when its lease runs out (5 s for our
    /// nodes, 20 s for rclpy on Fast DDS), so without this its restarted successor would be refused that long; an
    /// owner silent longer than its inputs may be old has nothing valid left to say.
    pub fn release_after_silence(mut self, silence: Duration) -> Self {
        self.release_after = Some(silence);
        self
    }

    /// The type check, then the writer gate. A loop topic whose first writer has left is
    /// handed to the next writer (a restarted node gets its topic back, WARN logged); a
    /// writer named by a parameter is never replaced.
    pub fn check(&mut self, writer: WriterId) -> Result<(), Rejection> {
        self.types.check(writer)?;
        let now = Instant::now();
        match self.gate.admit(writer) {
            Err(Rejection::ForeignWriter { topic, owner, .. }) if self.silent(now) => {
                let silent_s = self.owner_seen.map(|t| now.duration_since(t).as_secs_f64());
                tracing::warn!(topic = %topic, writer = %writer, silent = %owner, silent_s, "the topic's writer fell silent; taking it from the next one");
                self.gate.hand_over(writer);
                self.owner_seen = Some(now);
                Ok(())
            }
            Err(Rejection::ForeignWriter { topic, owner, .. }) if self.may_take_over(owner) => {
                tracing::warn!(topic = %topic, writer = %writer, left = %owner, "the topic's writer left; taking it from the next one");
                self.gate.hand_over(writer);
                self.owner_seen = Some(now);
                Ok(())
            }
            Ok(()) => {
                self.owner_seen = Some(now);
                Ok(())
            }
            r => r,
        }
    }

    /// Whether the owner has been silent past [`WriterCheck::release_after_silence`].
    fn silent(&self, now: Instant) -> bool {
        match (self.release_after, self.owner_seen) {
            (Some(limit), Some(seen)) => {
                !self.gate.owner_named() && now.duration_since(seen) >= limit
            }
            _ => false,
        }
    }

    fn may_take_over(&mut self, owner: WriterId) -> bool {
        if self.gate.owner_named() {
            return false;
        }
        let now = Instant::now();
        if self
            .last_owner_lookup
            .is_some_and(|t| now.duration_since(t) < OWNER_LOOKUP_EVERY)
        {
            return false;
        }
        self.last_owner_lookup = Some(now);
        self.types.has_left(owner)
    }
}

#[derive(Debug, Default)]
struct Entry {
    last: Option<Instant>,
    /// Rejections since the last line.
    pending: u64,
}

/// Aggregates rejections: at most one log line and one `/diagnostics` status per
/// (topic, reason) per `window`, each with the count since the last one.
#[derive(Debug)]
pub struct RejectionLog {
    window: Duration,
    entries: BTreeMap<(String, &'static str), Entry>,
}

impl Default for RejectionLog {
    fn default() -> Self {
        Self::new(Duration::from_secs(1))
    }
}

impl RejectionLog {
    pub fn new(window: Duration) -> Self {
        Self {
            window,
            entries: BTreeMap::new(),
        }
    }

    /// Notes one rejection at `now`; returns the status to publish, if this (topic,
    /// reason) is due, after logging it (WARN; ERROR for a wrong writer or type).
    pub fn note(
        &mut self,
        e: &Rejection,
        accepted: u64,
        rejected: u64,
        now: Instant,
    ) -> Option<Diagnostic> {
        let key = (e.topic().to_string(), e.kind());
        if !self.entries.contains_key(&key) && self.entries.len() >= 256 {
            // Topics are few; a bound all the same, so no input can grow this.
            self.entries.pop_first();
        }
        let entry = self.entries.entry(key).or_default();
        entry.pending += 1;
        if entry
            .last
            .is_some_and(|l| now.saturating_duration_since(l) < self.window)
        {
            return None;
        }
        let count = std::mem::take(&mut entry.pending);
        entry.last = Some(now);
        let mut d = Diagnostic::rejected_quiet(e, accepted, rejected);
        d.values
            .push(("count_since_last_report".into(), count.to_string()));
        if e.is_setup_fault() {
            d.level = Level::Error;
            tracing::error!(
                reason = e.kind(),
                count,
                accepted,
                rejected,
                "rejected sample: {e}"
            );
        } else {
            tracing::warn!(
                reason = e.kind(),
                count,
                accepted,
                rejected,
                "rejected sample: {e}"
            );
        }
        Some(d)
    }
}

/// When a writer is quarantined: `node.quarantine.rejections` rejected samples of it
/// within one second, none accepted; then for `node.quarantine.duration` its samples are
/// acknowledged and discarded by DDS on arrival (see [`Quarantine`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QuarantineSettings {
    /// Rejected samples of one writer within one second, with none of its samples
    /// accepted in that second, that quarantine it [1]; 0 = never.
    pub rejections: u64,
    /// How long a quarantine lasts [s]; then the writer is heard again (and quarantined
    /// again if it still sends nothing valid).
    pub duration: f64,
}

impl Default for QuarantineSettings {
    fn default() -> Self {
        Self {
            rejections: 1000,
            duration: 5.0,
        }
    }
}

impl QuarantineSettings {
    pub fn validate(&self, prefix: &str) -> Result<(), brake_params::ParamError> {
        use brake_params::{check, Rule};
        check(
            &format!("{prefix}quarantine.duration"),
            self.duration,
            Rule::Within(1e-3, 3600.0),
        )
    }
}

/// A writer the node has quarantined.
#[derive(Debug, Clone, PartialEq)]
pub struct Quarantined {
    pub writer: WriterId,
    pub topic: String,
    /// Its rejected samples in the second that decided it.
    pub rejected: u64,
    /// The reason of the last one (`Rejection::kind`).
    pub reason: &'static str,
    pub duration: Duration,
}

impl Quarantined {
    /// The ERROR status that reports it (also logged).
    pub fn report(&self) -> Diagnostic {
        let mut d = Diagnostic::new(
            Level::Error,
            format!(
                "quarantined writer {} on {} for {} s: {} rejected samples ({}) within 1 s, none accepted; DDS discards its samples on arrival",
                self.writer,
                self.topic,
                self.duration.as_secs_f64(),
                self.rejected,
                self.reason
            ),
        );
        d.values.extend([
            ("reason".to_string(), "quarantined_writer".to_string()),
            ("topic".to_string(), self.topic.clone()),
            ("writer".to_string(), self.writer.to_string()),
            ("rejected_within_1_s".to_string(), self.rejected.to_string()),
            ("last_rejection".to_string(), self.reason.to_string()),
            (
                "duration_s".to_string(),
                self.duration.as_secs_f64().to_string(),
            ),
        ]);
        tracing::error!(
            topic = %self.topic,
            writer = %self.writer,
            rejected = self.rejected,
            reason = self.reason,
            duration_s = self.duration.as_secs_f64(),
            "{}",
            d.message
        );
        d
    }
}

/// Rejections that say something about a writer's samples themselves. Stamps judged
/// stale, early or out of order depend on the receiver's clock and the link as much as
/// on the writer (a delayed link makes every sample of a good plant stale), so they
/// never quarantine anyone: a quarantine would only delay the recovery.
fn says_something_about_the_writer(e: &Rejection) -> bool {
    matches!(
        e,
        Rejection::NotFinite { .. }
            | Rejection::OutOfRange { .. }
            | Rejection::Malformed { .. }
            | Rejection::ForeignWriter { .. }
            | Rejection::WrongType { .. }
    )
}

#[derive(Debug, Clone, Copy)]
struct WriterWindow {
    start: Instant,
    rejected: u64,
    accepted: u64,
    /// A quarantine in force until then: samples taken before it began are still
    /// arriving and do not count again.
    until: Option<Instant>,
}

/// Writers remembered for the quarantine; beyond, the oldest window is forgotten.
const MAX_QUARANTINE_WRITERS: usize = 64;

/// Finds "babbling" writers: a writer whose samples are all rejected, many a second
/// (a flood of NaN demands, a second writer on a loop topic at a high rate). Each such
/// sample costs the node its decoding and checking, and the DDS participant its cache
/// and notifications, on the loop's own core; quarantined, it costs DDS only the
/// datagram. Only writers whose samples are all bad are quarantined, so nothing the
/// node would have used is discarded. Time is the wall clock's, given by the caller
/// (the cost is CPU time, whatever the node's clock).
#[derive(Debug)]
pub struct Quarantine {
    settings: QuarantineSettings,
    writers: BTreeMap<WriterId, WriterWindow>,
    /// Quarantines decided so far.
    pub count: u64,
}

impl Quarantine {
    pub fn new(settings: QuarantineSettings) -> Self {
        Self {
            settings,
            writers: BTreeMap::new(),
            count: 0,
        }
    }

    pub fn set_settings(&mut self, settings: QuarantineSettings) {
        self.settings = settings;
    }

    fn window(&mut self, writer: WriterId, now: Instant) -> &mut WriterWindow {
        if !self.writers.contains_key(&writer) && self.writers.len() >= MAX_QUARANTINE_WRITERS {
            let oldest = self
                .writers
                .iter()
                .min_by_key(|(_, w)| w.start)
                .map(|(k, _)| *k);
            if let Some(k) = oldest {
                self.writers.remove(&k);
            }
        }
        let w = self.writers.entry(writer).or_insert(WriterWindow {
            start: now,
            rejected: 0,
            accepted: 0,
            until: None,
        });
        if now.saturating_duration_since(w.start) >= Duration::from_secs(1) {
            w.start = now;
            w.rejected = 0;
            w.accepted = 0;
        }
        w
    }

    /// Notes an accepted sample of `writer` at `now`.
    pub fn accepted(&mut self, writer: WriterId, now: Instant) {
        if writer == WriterId::UNKNOWN || self.settings.rejections == 0 {
            return;
        }
        self.window(writer, now).accepted += 1;
    }

    /// Notes a rejected sample of `writer` at `now`; says whom to quarantine, once the
    /// writer's second is full of them.
    pub fn rejected(
        &mut self,
        writer: WriterId,
        e: &Rejection,
        now: Instant,
    ) -> Option<Quarantined> {
        let limit = self.settings.rejections;
        if writer == WriterId::UNKNOWN || limit == 0 || !says_something_about_the_writer(e) {
            return None;
        }
        let duration = Duration::from_secs_f64(self.settings.duration);
        let w = self.window(writer, now);
        if w.until.is_some_and(|u| now < u) {
            return None;
        }
        w.rejected += 1;
        if w.rejected < limit || w.accepted > 0 {
            return None;
        }
        let rejected = w.rejected;
        w.until = Some(now + duration);
        w.rejected = 0;
        self.count += 1;
        Some(Quarantined {
            writer,
            topic: e.topic().to_string(),
            rejected,
            reason: e.kind(),
            duration,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nan(topic: &str) -> Rejection {
        Rejection::NotFinite {
            topic: topic.into(),
            field: "force",
            value: f64::NAN,
        }
    }

    #[test]
    fn a_writer_sending_only_bad_samples_is_quarantined_once_per_quarantine() {
        let bad = WriterId([7; 16]);
        let mut q = Quarantine::new(QuarantineSettings {
            rejections: 100,
            duration: 2.0,
        });
        let t0 = Instant::now();
        let at = |i: u64| t0 + Duration::from_micros(100 * i);
        let mut verdicts = vec![];
        for i in 0..1000 {
            if let Some(v) = q.rejected(bad, &nan("force_demand"), at(i)) {
                verdicts.push((i, v));
            }
        }
        // The 100th rejection within the second decides; samples still arriving during
        // the quarantine do not decide again.
        assert_eq!(verdicts.len(), 1, "{verdicts:?}");
        assert_eq!(verdicts[0].0, 99);
        let v = &verdicts[0].1;
        assert_eq!((v.writer, v.rejected, v.reason), (bad, 100, "not_finite"));
        assert!(v.report().message.contains(&bad.to_string()));
        // After the quarantine it is judged afresh.
        let later = t0 + Duration::from_secs(3);
        let again = (0..100)
            .filter_map(|i| q.rejected(bad, &nan("force_demand"), later + Duration::from_micros(i)))
            .count();
        assert_eq!(again, 1);
        assert_eq!(q.count, 2);
    }

    #[test]
    fn a_writer_with_valid_samples_or_clock_rejections_is_never_quarantined() {
        let w = WriterId([8; 16]);
        let mut q = Quarantine::new(QuarantineSettings {
            rejections: 10,
            duration: 1.0,
        });
        let t0 = Instant::now();
        q.accepted(w, t0);
        for i in 0..100 {
            assert!(q
                .rejected(w, &nan("force_demand"), t0 + Duration::from_millis(i))
                .is_none());
        }
        // Stale samples say as much about the link as about the writer.
        let stale = Rejection::Stale {
            topic: "supporting_force".into(),
            stamp: 0.0,
            age: 1.0,
            limit: 0.05,
        };
        let v = WriterId([9; 16]);
        for i in 0..100 {
            assert!(q
                .rejected(v, &stale, t0 + Duration::from_millis(i))
                .is_none());
        }
        // Unknown writers (in-process, tests) and a limit of 0 quarantine nobody.
        for i in 0..100 {
            assert!(q
                .rejected(WriterId::UNKNOWN, &nan("x"), t0 + Duration::from_millis(i))
                .is_none());
        }
        let mut off = Quarantine::new(QuarantineSettings {
            rejections: 0,
            duration: 1.0,
        });
        assert!((0..100).all(|i| off
            .rejected(v, &nan("x"), t0 + Duration::from_millis(i))
            .is_none()));
    }

    #[test]
    fn a_slow_trickle_of_bad_samples_is_not_a_flood() {
        let w = WriterId([3; 16]);
        let mut q = Quarantine::new(QuarantineSettings::default());
        let t0 = Instant::now();
        // 999 a second for 5 s: just under the limit every second.
        for i in 0..4995u64 {
            let t = t0 + Duration::from_micros(i * 1_000_000 / 999 + 1);
            assert!(q.rejected(w, &nan("force_demand"), t).is_none(), "{i}");
        }
    }

    #[test]
    fn one_report_per_topic_and_reason_per_window_with_the_count() {
        let mut log = RejectionLog::default();
        let t0 = Instant::now();
        assert!(log.note(&nan("a"), 0, 1, t0).is_some());
        let mut shown = 0;
        for i in 1..10_000u64 {
            let t = t0 + Duration::from_micros(100 * i);
            if log.note(&nan("a"), 0, i + 1, t).is_some() {
                shown += 1;
            }
        }
        // 10 000 rejections over 1 s: the first at once, one more at the window's end.
        assert!(shown <= 1, "{shown}");
        // Another topic or reason has its own window.
        assert!(log.note(&nan("b"), 0, 1, t0).is_some());
        let d = log
            .note(&nan("a"), 0, 1, t0 + Duration::from_secs(2))
            .expect("due again");
        let count = d
            .values
            .iter()
            .find(|(k, _)| k == "count_since_last_report")
            .map(|(_, v)| v.parse::<u64>().unwrap())
            .unwrap();
        assert!(count >= 9_000, "{count}");
    }

    #[test]
    fn a_second_writer_is_refused_and_named() {
        let a = WriterId([1; 16]);
        let b = WriterId([2; 16]);
        let mut g = WriterGate::single("valve_command", None);
        assert!(g.admit(a).is_ok());
        let e = g.admit(b).unwrap_err();
        assert!(e.to_string().contains(&b.to_string()), "{e}");
        assert!(e.is_setup_fault());
        assert!(g.admit(a).is_ok());
        // A named owner wins over the first seen.
        let mut g = WriterGate::single("valve_command", Some(b));
        assert!(g.admit(a).is_err());
        assert!(g.admit(b).is_ok());
        let mut m = WriterGate::many("force_demand");
        assert!(m.admit(a).is_ok() && m.admit(b).is_ok() && m.admit(a).is_ok());
    }

    #[test]
    fn a_writer_of_another_type_is_refused_whatever_it_sends() {
        let good = WriterId([1; 16]);
        let bad = WriterId([2; 16]);
        let mut t = TypeCheck::new(
            "supporting_force",
            "brake_msgs::msg::dds_::SupportingForce_",
            Box::new(move |w| {
                Some(if w == bad {
                    "brake_msgs::msg::dds_::ForceDemand_".into()
                } else {
                    "brake_msgs::msg::dds_::SupportingForce_".into()
                })
            }),
        );
        assert!(t.check(good).is_ok());
        let e = t.check(bad).unwrap_err();
        assert!(e.to_string().contains("ForceDemand_"), "{e}");
        assert_eq!(e.kind(), "wrong_type");
    }

    #[test]
    fn a_loop_topic_passes_to_the_next_writer_only_once_its_owner_left() {
        use std::sync::{Arc, Mutex};
        let first = WriterId([1; 16]);
        let restarted = WriterId([2; 16]);
        // What discovery knows: both writers at first, then the first one has left.
        let known = Arc::new(Mutex::new(vec![first, restarted]));
        let k = known.clone();
        let types = || {
            let k = k.clone();
            TypeCheck::new(
                "valve_command",
                "brake_msgs::msg::dds_::ValveCommand_",
                Box::new(move |w| {
                    k.lock()
                        .unwrap()
                        .contains(&w)
                        .then(|| "brake_msgs::msg::dds_::ValveCommand_".to_string())
                }),
            )
        };
        let mut c = WriterCheck::new(types(), WriterGate::single("valve_command", None));
        assert!(c.check(first).is_ok());
        // Both present: the second writer is foreign.
        assert_eq!(c.check(restarted).unwrap_err().kind(), "foreign_writer");
        known.lock().unwrap().retain(|w| *w != first);
        // Looked up at most every 100 ms: wait for the next look.
        std::thread::sleep(OWNER_LOOKUP_EVERY);
        assert!(c.check(restarted).is_ok(), "the owner left: handed over");
        assert!(c.check(restarted).is_ok());
        // The old owner (should it write again) is now the foreign one.
        known.lock().unwrap().push(first);
        assert_eq!(c.check(first).unwrap_err().kind(), "foreign_writer");
        // A named owner is never replaced, gone or not.
        let mut named = WriterCheck::new(types(), WriterGate::single("valve_command", Some(first)));
        assert!(named.check(first).is_ok());
        known.lock().unwrap().retain(|w| *w != first);
        std::thread::sleep(OWNER_LOOKUP_EVERY);
        assert!(named.check(restarted).is_err());
    }

    #[test]
    fn a_silent_owner_loses_its_topic_to_the_next_writer_in_real_time() {
        let first = WriterId([1; 16]);
        let restarted = WriterId([2; 16]);
        // Discovery still lists both (a SIGKILLed owner stays there until its lease ends).
        let types = || {
            TypeCheck::new(
                "valve_command",
                "brake_msgs::msg::dds_::ValveCommand_",
                Box::new(|_| Some("brake_msgs::msg::dds_::ValveCommand_".to_string())),
            )
        };
        let silence = Duration::from_millis(50);
        let mut c = WriterCheck::new(types(), WriterGate::single("valve_command", None))
            .release_after_silence(silence);
        assert!(c.check(first).is_ok());
        // The owner just wrote: the other writer is foreign.
        assert_eq!(c.check(restarted).unwrap_err().kind(), "foreign_writer");
        assert!(c.check(first).is_ok());
        std::thread::sleep(silence);
        assert!(c.check(restarted).is_ok(), "owner silent: handed over");
        assert_eq!(c.check(first).unwrap_err().kind(), "foreign_writer");
        // A named owner keeps its topic however long it is silent.
        let mut named = WriterCheck::new(types(), WriterGate::single("valve_command", Some(first)))
            .release_after_silence(silence);
        assert!(named.check(first).is_ok());
        std::thread::sleep(silence);
        assert!(named.check(restarted).is_err());
        // Without the release (lockstep) silence alone hands nothing over.
        let mut kept = WriterCheck::new(types(), WriterGate::single("valve_command", None));
        assert!(kept.check(first).is_ok());
        std::thread::sleep(silence);
        assert!(kept.check(restarted).is_err());
    }

    #[test]
    fn writer_ids_parse_as_printed() {
        let w = WriterId([0xab; 16]);
        assert_eq!(parse_writer_id(&w.to_string()), Ok(Some(w)));
        assert_eq!(parse_writer_id(""), Ok(None));
        assert!(parse_writer_id("xyz").is_err());
    }
}
