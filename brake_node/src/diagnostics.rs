//! One status for `/diagnostics` (diagnostic_msgs/DiagnosticStatus), as every node core
//! reports it: a level, a message and key/value pairs.

use crate::input_guard::Rejection;

/// `diagnostic_msgs/DiagnosticStatus` levels (the message's `byte level`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    Ok,
    Warn,
    Error,
    Stale,
}

impl Level {
    /// The value on the wire: OK = 0, WARN = 1, ERROR = 2, STALE = 3.
    pub const fn as_byte(self) -> u8 {
        match self {
            Level::Ok => brake_msgs::standard::DiagnosticStatus::OK,
            Level::Warn => brake_msgs::standard::DiagnosticStatus::WARN,
            Level::Error => brake_msgs::standard::DiagnosticStatus::ERROR,
            Level::Stale => brake_msgs::standard::DiagnosticStatus::STALE,
        }
    }
}

/// A status a node core wants published on `/diagnostics`.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    pub level: Level,
    pub message: String,
    pub values: Vec<(String, String)>,
}

impl Diagnostic {
    pub fn new(level: Level, message: impl Into<String>) -> Self {
        Self {
            level,
            message: message.into(),
            values: Vec::new(),
        }
    }

    /// A rejected input sample (WARN), with the node's running accepted/rejected counts;
    /// also logged, with the rejection's kind as a structured field.
    pub fn rejected(e: &Rejection, accepted: u64, rejected: u64) -> Self {
        tracing::warn!(
            reason = e.kind(),
            accepted,
            rejected,
            "rejected sample: {e}"
        );
        Self::rejected_quiet(e, accepted, rejected)
    }

    /// [`Self::rejected`] without the log line (the caller aggregates them, see
    /// [`crate::ingress::RejectionLog`]).
    pub fn rejected_quiet(e: &Rejection, accepted: u64, rejected: u64) -> Self {
        Self {
            level: Level::Warn,
            message: e.to_string(),
            values: vec![
                ("accepted".into(), accepted.to_string()),
                ("rejected".into(), rejected.to_string()),
            ],
        }
    }
}

/// The rate limit of one component's `/diagnostics` status: at most one per `interval`,
/// except that a level above the last one sent goes out at once, so an ERROR is never
/// held back by a recent OK. Within a level a component may rank its states
/// ([`StatusGate::admit_ranked`]): a rise in rank goes out at once too (the controller's
/// "plant lost" after its "feedback stale", both ERROR). A new rise after the state came
/// down below the last status sent (lost, recovered, lost again) goes out at once as
/// well, once a tenth of the interval has passed since that status: otherwise a
/// "plant lost" at start-up would hold back the next real loss for up to the interval.
/// Changes in between are counted and go out with the next periodic status. A state
/// flapping at the loop's rate thus gives at most about a dozen statuses a second (the
/// periodic one and the rises), not one per change. Pure: time comes in as a parameter
/// [ns].
#[derive(Debug, Clone)]
pub struct StatusGate {
    interval_ns: i64,
    last_periodic_ns: Option<i64>,
    /// (level, rank) of the last status sent.
    sent: (Level, u8),
    /// Lowest (level, rank) seen since the last status sent.
    low: (Level, u8),
    last_sent_ns: i64,
    held: u64,
}

impl StatusGate {
    pub fn new(interval_ns: i64) -> Self {
        Self {
            interval_ns: interval_ns.max(1),
            last_periodic_ns: None,
            sent: (Level::Ok, 0),
            low: (Level::Ok, 0),
            last_sent_ns: i64::MIN,
            held: 0,
        }
    }

    /// Whether the periodic status is due at `now`.
    pub fn due(&self, now: i64) -> bool {
        self.last_periodic_ns
            .is_none_or(|t| now.saturating_sub(t) >= self.interval_ns)
    }

    /// Whether a status of `level` goes out at `now`; `changed`: the component's state
    /// differs from its previous step's. `Some(n)`: send it, `n` changes were held back
    /// since the last status sent; `None`: hold it (a change is counted).
    pub fn admit(&mut self, now: i64, level: Level, changed: bool) -> Option<u64> {
        self.admit_ranked(now, level, 0, changed)
    }

    /// [`StatusGate::admit`] with a `rank` within the level: a status above the last
    /// (level, rank) sent goes out at once.
    pub fn admit_ranked(&mut self, now: i64, level: Level, rank: u8, changed: bool) -> Option<u64> {
        let periodic = self.due(now);
        let state = (level, rank);
        let rearmed = now.saturating_sub(self.last_sent_ns) >= self.interval_ns / 10;
        if periodic || (changed && (state > self.sent || (state > self.low && rearmed))) {
            if periodic {
                self.last_periodic_ns = Some(now);
            }
            self.sent = state;
            self.low = state;
            self.last_sent_ns = now;
            return Some(std::mem::take(&mut self.held));
        }
        self.low = self.low.min(state);
        if changed {
            self.held += 1;
        }
        None
    }
}

/// The rate limit of a node's `/diagnostics` arrays: the statuses its components emit
/// (each already limited by a [`StatusGate`] or a rejection log) are gathered and sent
/// together, at most one array per `interval`, so a node sends about one array a second
/// however many of its components report. A status that goes out at once opens an
/// interval; what comes within it waits for its end and goes out in one array, in the
/// order it came (nothing is dropped or merged). The exception is an ERROR (or STALE):
/// it goes out at once, with what waits, unless an ERROR went out less than a tenth of
/// the interval ago, so a lost plant is on `/diagnostics` as soon as the node knows it,
/// also right after its "feedback stale" (the [`StatusGate`]'s rise in rank). Rises into
/// ERROR are already spaced by each component's gate, so they add at most about ten
/// arrays a second in the worst case, and the rest stays at one. Pure: time comes in as
/// a parameter [ns].
#[derive(Debug, Clone)]
pub struct ArrayBatch<T> {
    interval_ns: i64,
    last_sent_ns: Option<i64>,
    last_error_sent_ns: Option<i64>,
    pending: Vec<T>,
    pending_error: bool,
}

impl<T> ArrayBatch<T> {
    pub fn new(interval_ns: i64) -> Self {
        Self {
            interval_ns: interval_ns.max(1),
            last_sent_ns: None,
            last_error_sent_ns: None,
            pending: Vec::new(),
            pending_error: false,
        }
    }

    /// Adds one status of `level`.
    pub fn offer(&mut self, status: T, level: Level) {
        self.pending_error |= level >= Level::Error;
        self.pending.push(status);
    }

    fn since(&self, t: Option<i64>, now: i64) -> bool {
        t.is_none_or(|t| now.saturating_sub(t) >= self.interval_ns)
    }

    /// The statuses to send as one array at `now`, if an array is due.
    pub fn take(&mut self, now: i64) -> Option<Vec<T>> {
        if self.pending.is_empty() {
            return None;
        }
        let urgent = self.pending_error
            && self
                .last_error_sent_ns
                .is_none_or(|t| now.saturating_sub(t) >= self.interval_ns / 10);
        if !urgent && !self.since(self.last_sent_ns, now) {
            return None;
        }
        self.last_sent_ns = Some(now);
        if std::mem::take(&mut self.pending_error) {
            self.last_error_sent_ns = Some(now);
        }
        Some(std::mem::take(&mut self.pending))
    }

    /// Everything waiting, due or not (a node shutting down sends it).
    pub fn take_all(&mut self) -> Vec<T> {
        self.pending_error = false;
        std::mem::take(&mut self.pending)
    }

    /// When the waiting statuses are due [ns]; `None` when nothing waits.
    pub fn next_due(&self) -> Option<i64> {
        if self.pending.is_empty() {
            return None;
        }
        let periodic = self
            .last_sent_ns
            .map_or(i64::MIN, |t| t.saturating_add(self.interval_ns));
        if !self.pending_error {
            return Some(periodic);
        }
        let error = self
            .last_error_sent_ns
            .map_or(i64::MIN, |t| t.saturating_add(self.interval_ns / 10));
        Some(periodic.min(error))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Within ERROR, a higher rank goes out at once (plant lost after feedback stale);
    /// a lower one or the same waits for the periodic status.
    #[test]
    fn a_rise_in_rank_within_a_level_goes_out_at_once() {
        let ms = 1_000_000;
        let mut g = StatusGate::new(1000 * ms);
        assert_eq!(
            g.admit_ranked(0, Level::Ok, 0, false),
            Some(0),
            "first periodic"
        );
        assert_eq!(
            g.admit_ranked(10 * ms, Level::Error, 1, true),
            Some(0),
            "stale"
        );
        assert_eq!(
            g.admit_ranked(110 * ms, Level::Error, 2, true),
            Some(0),
            "lost"
        );
        assert_eq!(
            g.admit_ranked(200 * ms, Level::Error, 1, true),
            None,
            "back to stale"
        );
        assert_eq!(
            g.admit_ranked(250 * ms, Level::Error, 2, true),
            Some(1),
            "lost again, 140 ms after the last status: news"
        );
        assert_eq!(
            g.admit_ranked(260 * ms, Level::Error, 1, true),
            None,
            "stale"
        );
        assert_eq!(
            g.admit_ranked(300 * ms, Level::Error, 2, true),
            None,
            "lost again within a tenth of the interval: held"
        );
        assert_eq!(
            g.admit_ranked(1000 * ms, Level::Error, 2, false),
            Some(2),
            "periodic"
        );
        // Plain `admit` is rank 0: an ERROR after an ERROR of rank 0 waits.
        assert_eq!(g.admit(1100 * ms, Level::Error, true), None);
        // Start-up: "lost" sent, then OK (held), then a real loss 500 ms later goes out at
        // once although "lost" was already sent in this interval.
        let mut g = StatusGate::new(1000 * ms);
        assert_eq!(g.admit_ranked(0, Level::Error, 1, false), Some(0));
        assert_eq!(g.admit_ranked(100 * ms, Level::Error, 2, true), Some(0));
        assert_eq!(g.admit_ranked(120 * ms, Level::Ok, 0, true), None);
        assert_eq!(g.admit_ranked(600 * ms, Level::Error, 1, true), Some(1));
        // Lost 98 ms after that stale (the lost age after the margin): a rise over the
        // last status sent, so at once, rearmed or not (was held up to the interval).
        assert_eq!(g.admit_ranked(698 * ms, Level::Error, 2, true), Some(0));
    }

    /// A state flapping every tick at 2 kHz for 10 s gives at most a few statuses a
    /// second, every rise above what was sent goes out at once, and the held changes are
    /// all counted.
    #[test]
    fn a_flapping_state_is_sent_at_most_a_few_times_a_second_and_rises_at_once() {
        const S: i64 = 1_000_000_000;
        let mut g = StatusGate::new(S);
        let (mut sent, mut held_total, mut changes) = (0u64, 0u64, 0u64);
        for k in 0..20_000i64 {
            let now = k * 500_000;
            let level = if k % 2 == 0 { Level::Ok } else { Level::Error };
            let changed = k > 0;
            changes += u64::from(changed);
            if let Some(h) = g.admit(now, level, changed) {
                sent += 1;
                held_total += h;
            }
        }
        // Per second: the periodic status and at most one rise (OK -> ERROR) per tenth of
        // a second.
        assert!(sent <= 11 * 10 + 1, "{sent} statuses in 10 s");
        assert!(sent >= 10, "{sent}");
        // Every change was either sent or counted as held (the last few may still wait).
        assert!(
            changes - (held_total + sent) < 2 * 2000,
            "{changes} {held_total} {sent}"
        );
        // A rise after a quiet OK goes out at the same tick.
        let mut g = StatusGate::new(S);
        assert_eq!(g.admit(0, Level::Ok, false), Some(0));
        assert_eq!(g.admit(1_000, Level::Ok, false), None);
        assert_eq!(g.admit(2_000, Level::Error, true), Some(0));
        assert_eq!(g.admit(3_000, Level::Ok, true), None);
        assert_eq!(
            g.admit(4_000, Level::Error, true),
            None,
            "not above ERROR sent"
        );
        assert_eq!(
            g.admit(S, Level::Error, false),
            Some(2),
            "periodic, two held"
        );
    }

    #[test]
    fn levels_are_the_message_bytes_in_order() {
        let bytes: Vec<u8> = [Level::Ok, Level::Warn, Level::Error, Level::Stale]
            .iter()
            .map(|l| l.as_byte())
            .collect();
        assert_eq!(bytes, [0, 1, 2, 3]);
        assert!(Level::Warn < Level::Error);
    }

    #[test]
    fn a_rejection_carries_its_counts() {
        let d = Diagnostic::rejected(
            &Rejection::NotFinite {
                topic: "friction".into(),
                field: "friction_coefficient",
                value: f64::NAN,
            },
            7,
            2,
        );
        assert_eq!(d.level, Level::Warn);
        assert!(d.message.contains("friction"), "{}", d.message);
        assert_eq!(
            d.values,
            [
                ("accepted".into(), "7".into()),
                ("rejected".into(), "2".into())
            ]
        );
    }

    /// One array a second however many statuses come; an ERROR goes out at once unless
    /// one went out in the last second; nothing is dropped.
    #[test]
    fn arrays_are_one_a_second_and_an_error_goes_out_at_once() {
        let ms = 1_000_000;
        let mut b = ArrayBatch::new(1000 * ms);
        b.offer("ok", Level::Ok);
        assert_eq!(b.take(0), Some(vec!["ok"]), "the first goes out at once");
        b.offer("warn", Level::Warn);
        b.offer("warn again", Level::Warn);
        assert_eq!(b.take(300 * ms), None, "within the interval: waits");
        assert_eq!(b.next_due(), Some(1000 * ms));
        b.offer("lost", Level::Error);
        assert_eq!(
            b.take(400 * ms),
            Some(vec!["warn", "warn again", "lost"]),
            "an ERROR takes what waits with it"
        );
        b.offer("ok", Level::Ok);
        b.offer("lost again", Level::Error);
        assert_eq!(b.take(450 * ms), None, "a second ERROR within 0.1 s waits");
        assert_eq!(
            b.next_due(),
            Some(500 * ms),
            "... for the tenth, not the interval"
        );
        assert_eq!(
            b.take(500 * ms),
            Some(vec!["ok", "lost again"]),
            "... then goes"
        );
        b.offer("ok", Level::Ok);
        assert_eq!(b.next_due(), Some(1500 * ms));
        assert_eq!(b.take(1499 * ms), None);
        assert_eq!(b.take(1500 * ms), Some(vec!["ok"]));
        assert_eq!(b.take(1500 * ms), None, "nothing waits");
        assert_eq!(b.next_due(), None);
        b.offer("late", Level::Warn);
        assert_eq!(b.take_all(), vec!["late"]);
        // 10 s of a status every 10 ms, an ERROR (a component's gated rise) every 500 ms:
        // about 2 arrays a second, every status sent.
        let mut b = ArrayBatch::new(1000 * ms);
        let (mut arrays, mut sent) = (0, 0);
        for k in 0..1000 {
            let level = if k % 50 == 25 {
                Level::Error
            } else {
                Level::Ok
            };
            b.offer(k, level);
            if let Some(v) = b.take(k * 10 * ms) {
                arrays += 1;
                sent += v.len();
            }
        }
        sent += b.take_all().len();
        assert_eq!(sent, 1000);
        assert!((20..=21).contains(&arrays), "{arrays} arrays");
    }
}
