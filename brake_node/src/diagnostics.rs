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
}
