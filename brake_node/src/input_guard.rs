//! Validation of samples arriving from the network. A bad sample is rejected with a reason
//! that names the field and the value, counted per reason, and leaves the node's state
//! untouched; the node keeps running.

use serde::Serialize;
use std::collections::BTreeMap;

/// Why a sample was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Rejection {
    #[error("{topic}: field `{field}` = {value} is not a finite number")]
    NotFinite {
        topic: String,
        field: &'static str,
        value: f64,
    },
    #[error("{topic}: field `{field}` = {value} outside [{lo}, {hi}]")]
    OutOfRange {
        topic: String,
        field: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
    },
    #[error("{topic}: stamp {stamp} s is {age} s old (limit {limit} s)")]
    Stale {
        topic: String,
        stamp: f64,
        age: f64,
        limit: f64,
    },
    #[error("{topic}: stamp {stamp} s is before the last accepted {last} s")]
    OutOfOrder {
        topic: String,
        stamp: f64,
        last: f64,
    },
    #[error("{topic}: stamp {stamp} s is {ahead} s ahead of the node's clock (limit {limit} s)")]
    Future {
        topic: String,
        stamp: f64,
        ahead: f64,
        limit: f64,
    },
    #[error("{topic}: sample from writer {writer}, but this topic takes one writer, {owner}")]
    ForeignWriter {
        topic: String,
        writer: WriterId,
        owner: WriterId,
    },
    #[error("{topic}: writer {writer} announces type `{announced}`, this node reads `{expected}`")]
    WrongType {
        topic: String,
        writer: WriterId,
        announced: String,
        expected: String,
    },
    #[error("{topic}: cannot decode sample: {message}")]
    Malformed { topic: String, message: String },
}

impl Rejection {
    /// Short reason key for counting and diagnostics.
    pub fn kind(&self) -> &'static str {
        match self {
            Rejection::NotFinite { .. } => "not_finite",
            Rejection::OutOfRange { .. } => "out_of_range",
            Rejection::Stale { .. } => "stale",
            Rejection::OutOfOrder { .. } => "out_of_order",
            Rejection::Malformed { .. } => "malformed",
            Rejection::Future { .. } => "future",
            Rejection::ForeignWriter { .. } => "foreign_writer",
            Rejection::WrongType { .. } => "wrong_type",
        }
    }

    /// The topic the rejected sample came on.
    pub fn topic(&self) -> &str {
        match self {
            Rejection::NotFinite { topic, .. }
            | Rejection::OutOfRange { topic, .. }
            | Rejection::Stale { topic, .. }
            | Rejection::OutOfOrder { topic, .. }
            | Rejection::Malformed { topic, .. }
            | Rejection::Future { topic, .. }
            | Rejection::ForeignWriter { topic, .. }
            | Rejection::WrongType { topic, .. } => topic,
        }
    }

    /// The writer a rejection names (a second writer, a wrong type).
    pub fn writer(&self) -> Option<WriterId> {
        match self {
            Rejection::ForeignWriter { writer, .. } | Rejection::WrongType { writer, .. } => {
                Some(*writer)
            }
            _ => None,
        }
    }

    /// A wrong writer or type is a fault of the set-up (ERROR), a bad value a fault of one
    /// sample (WARN).
    pub fn is_setup_fault(&self) -> bool {
        matches!(
            self,
            Rejection::ForeignWriter { .. } | Rejection::WrongType { .. }
        )
    }
}

/// The GUID of the DDS writer a sample came from (16 bytes: participant prefix + entity),
/// printed as 32 hex digits. All zero: unknown (samples made in-process, tests).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize)]
pub struct WriterId(pub [u8; 16]);

impl WriterId {
    pub const UNKNOWN: WriterId = WriterId([0; 16]);
}

impl std::fmt::Display for WriterId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for b in self.0 {
            write!(f, "{b:02x}")?;
        }
        Ok(())
    }
}

/// A stamp further than this from the node's wall clock [s] is not a wall stamp.
const WALL_STAMP_WINDOW: f64 = 86_400.0;

/// Writers remembered for the order check; beyond, the oldest-keyed entry is forgotten
/// (a flood of new GUIDs cannot grow memory).
const MAX_WRITERS: usize = 64;

/// The receiving node's clock when a sample is judged.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NodeClock {
    /// The node's time [s] (sim or wall); `None` before it has one (no `/clock` yet): then
    /// neither age nor future are judged.
    pub now: Option<f64>,
    /// With sim time, the wall-clock time [s], so wall stamps can be recognised; `None`
    /// when the node runs on the wall clock.
    pub wall_when_sim: Option<f64>,
}

impl NodeClock {
    /// A node on the wall clock at `now` [s].
    pub fn wall(now: f64) -> Self {
        Self {
            now: Some(now),
            wall_when_sim: None,
        }
    }

    /// A node at `now` [s] on a clock of its own, where wall stamps are not recognised
    /// (topics without unset stamps: they are judged as stamps).
    pub fn at(now: Option<f64>) -> Self {
        Self {
            now,
            wall_when_sim: None,
        }
    }

    /// A node on sim time `now` [s] (if known), with the wall clock at `wall` [s].
    pub fn sim(now: Option<f64>, wall: f64) -> Self {
        Self {
            now,
            wall_when_sim: Some(wall),
        }
    }
}

/// What a stamp that passed the checks means.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StampUse {
    /// The sample is at this time [s]; it moves its writer's watermark.
    Stamped(f64),
    /// The stamp carries no time of this node's clock (zero, or wall time while on sim
    /// time): the sample applies at receipt and moves no watermark.
    AtReceipt,
}

/// Per-topic checker: value ranges, stamp order per writer, age and future limit.
///
/// Time-base rules: a stamp is judged against the receiving node's own clock. One ahead
/// of it by more than `max_future` is rejected and moves no watermark, so one wall-stamped
/// sample cannot lock a sim-time node out. Order is per writer: one writer's stamps
/// cannot make another's look old. On topics with `zero_stamp_unset` (demands) a zero
/// stamp, or a wall stamp while the node runs on sim time, applies at receipt.
#[derive(Debug, Clone, Serialize)]
pub struct InputGuard {
    pub topic: String,
    /// Largest accepted age of a stamp [s]; `None` disables the check (sim time, rigs without sync).
    pub max_age: Option<f64>,
    /// Largest accepted lead of a stamp over the node's clock [s]; `None` disables it.
    pub max_future: Option<f64>,
    /// A zero stamp means "no stamp" (`ros2 topic pub` without `--stamp`), not t = 0; a
    /// wall stamp on a sim-time node likewise applies at receipt.
    pub zero_stamp_unset: bool,
    #[serde(skip)]
    last_stamp: BTreeMap<WriterId, f64>,
    pub accepted: u64,
    pub rejected: BTreeMap<&'static str, u64>,
}

impl InputGuard {
    pub fn new(topic: impl Into<String>, max_age: Option<f64>) -> Self {
        Self {
            topic: topic.into(),
            max_age,
            max_future: None,
            zero_stamp_unset: false,
            last_stamp: BTreeMap::new(),
            accepted: 0,
            rejected: BTreeMap::new(),
        }
    }

    /// Treats zero stamps (and wall stamps on sim time) as unset: they apply at receipt.
    pub fn with_unset_zero_stamps(mut self) -> Self {
        self.zero_stamp_unset = true;
        self
    }

    /// Rejects stamps more than `limit` [s] ahead of the node's clock.
    pub fn with_max_future(mut self, limit: f64) -> Self {
        self.max_future = Some(limit);
        self
    }

    /// Checks a value lies in [lo, hi] and is finite.
    pub fn value(
        &self,
        field: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
    ) -> Result<f64, Rejection> {
        if !value.is_finite() {
            return Err(Rejection::NotFinite {
                topic: self.topic.clone(),
                field,
                value,
            });
        }
        if value < lo || value > hi {
            return Err(Rejection::OutOfRange {
                topic: self.topic.clone(),
                field,
                value,
                lo,
                hi,
            });
        }
        Ok(value)
    }

    /// [`Self::judge`] for an unknown writer on a wall clock at `now` [s].
    pub fn stamp(&self, stamp: f64, now: f64) -> Result<(), Rejection> {
        self.judge(WriterId::UNKNOWN, stamp, NodeClock::wall(now))
            .map(|_| ())
    }

    /// Checks the stamp [s] of a sample from `writer` against that writer's last accepted
    /// stamp and the node's clock; says how the sample's time is to be taken.
    pub fn judge(
        &self,
        writer: WriterId,
        stamp: f64,
        clock: NodeClock,
    ) -> Result<StampUse, Rejection> {
        if self.zero_stamp_unset {
            if stamp == 0.0 {
                return Ok(StampUse::AtReceipt);
            }
            if let Some(wall) = clock.wall_when_sim {
                if (stamp - wall).abs() < WALL_STAMP_WINDOW {
                    return Ok(StampUse::AtReceipt);
                }
            }
        }
        if let (Some(now), Some(limit)) = (clock.now, self.max_future) {
            let ahead = stamp - now;
            if ahead > limit {
                return Err(Rejection::Future {
                    topic: self.topic.clone(),
                    stamp,
                    ahead,
                    limit,
                });
            }
        }
        if let Some(&last) = self.last_stamp.get(&writer) {
            if stamp < last {
                return Err(Rejection::OutOfOrder {
                    topic: self.topic.clone(),
                    stamp,
                    last,
                });
            }
        }
        if let (Some(now), Some(limit)) = (clock.now, self.max_age) {
            let age = now - stamp;
            if age > limit {
                return Err(Rejection::Stale {
                    topic: self.topic.clone(),
                    stamp,
                    age,
                    limit,
                });
            }
        }
        Ok(StampUse::Stamped(stamp))
    }

    /// Records the outcome of a whole sample's checks for an unknown writer.
    pub fn record<T>(&mut self, stamp: f64, r: Result<T, Rejection>) -> Result<T, Rejection> {
        let used = if stamp == 0.0 && self.zero_stamp_unset {
            StampUse::AtReceipt
        } else {
            StampUse::Stamped(stamp)
        };
        self.record_from(WriterId::UNKNOWN, used, r)
    }

    /// Records the outcome of a sample from `writer`: counts it, and on success moves that
    /// writer's watermark to a [`StampUse::Stamped`] time.
    pub fn record_from<T>(
        &mut self,
        writer: WriterId,
        used: StampUse,
        r: Result<T, Rejection>,
    ) -> Result<T, Rejection> {
        match &r {
            Ok(_) => {
                self.accepted += 1;
                if let StampUse::Stamped(s) = used {
                    if self.last_stamp.len() >= MAX_WRITERS
                        && !self.last_stamp.contains_key(&writer)
                    {
                        self.last_stamp.pop_first();
                    }
                    self.last_stamp.insert(writer, s);
                }
            }
            Err(e) => self.count(e),
        }
        r
    }

    /// Counts a rejection decided outside the guard (wrong writer, wrong type).
    pub fn count(&mut self, e: &Rejection) {
        *self.rejected.entry(e.kind()).or_default() += 1;
    }

    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }
}

/// The input settings every node core shares (`node.max_input_age`,
/// `node.max_future_stamp`, `node.report_interval`, all in seconds), checked one way.
pub fn check_input_settings(
    max_input_age: f64,
    max_future_stamp: f64,
    report_interval: f64,
) -> Result<(), brake_params::ParamError> {
    use brake_params::{check, Rule};
    check("node.max_input_age", max_input_age, Rule::Positive)?;
    check("node.max_future_stamp", max_future_stamp, Rule::Positive)?;
    check("node.report_interval", report_interval, Rule::NonNegative)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_and_counts_without_moving_the_last_stamp() {
        let mut g = InputGuard::new("/brake/force_demand", Some(0.5)).with_unset_zero_stamps();
        assert!(g
            .record(
                10.0,
                g.stamp(10.0, 10.1).and(g.value("force", 100.0, 0.0, 1e4))
            )
            .is_ok());
        let r = g.stamp(9.0, 10.2);
        assert!(matches!(
            g.record(9.0, r),
            Err(Rejection::OutOfOrder { .. })
        ));
        let r = g.stamp(10.5, 11.5);
        assert!(matches!(g.record(10.5, r), Err(Rejection::Stale { .. })));
        let r = g.value("force", f64::NAN, 0.0, 1e4);
        assert!(matches!(g.record(0.0, r), Err(Rejection::NotFinite { .. })));
        let r = g.value("force", -3.0, 0.0, 1e4);
        let e = g.record(0.0, r).unwrap_err();
        assert!(e.to_string().contains("`force` = -3"), "{e}");
        assert_eq!(g.accepted, 1);
        assert_eq!(g.rejected_total(), 4);
        // A later good sample is still accepted: the rejected ones left no trace.
        assert!(g.record(10.2, g.stamp(10.2, 10.3)).is_ok());
    }
}

#[cfg(test)]
mod time_base_tests {
    use super::*;

    const A: WriterId = WriterId([1; 16]);
    const B: WriterId = WriterId([2; 16]);

    fn ok(g: &mut InputGuard, w: WriterId, stamp: f64, c: NodeClock) -> StampUse {
        let u = g.judge(w, stamp, c).expect("accepted");
        g.record_from(w, u, Ok(())).unwrap();
        u
    }

    #[test]
    fn order_is_per_writer() {
        let mut g = InputGuard::new("valve_command", None);
        ok(&mut g, A, 5.0, NodeClock::wall(5.0));
        // B's earlier stamp is not out of order: A's stamps say nothing about B's.
        ok(&mut g, B, 1.0, NodeClock::wall(5.0));
        assert!(matches!(
            g.judge(A, 4.0, NodeClock::wall(5.0)),
            Err(Rejection::OutOfOrder { last, .. }) if last == 5.0
        ));
        assert!(matches!(
            g.judge(B, 0.5, NodeClock::wall(5.0)),
            Err(Rejection::OutOfOrder { last, .. }) if last == 1.0
        ));
    }

    #[test]
    fn a_future_stamp_is_rejected_and_moves_no_watermark() {
        let mut g = InputGuard::new("supporting_force", None).with_max_future(0.01);
        ok(&mut g, A, 1.0, NodeClock::sim(Some(1.0), 1.8e9));
        let wall = 1.8e9;
        let r = g.judge(A, wall, NodeClock::sim(Some(1.0), wall));
        let e = g.record_from::<()>(A, StampUse::Stamped(wall), r.map(|_| ()));
        assert!(matches!(e, Err(Rejection::Future { .. })), "{e:?}");
        // Within the limit is fine, and the next sample of the same writer still passes.
        ok(&mut g, A, 1.005, NodeClock::sim(Some(1.0), wall));
        ok(&mut g, A, 1.0051, NodeClock::sim(Some(1.0051), wall));
        assert_eq!(g.rejected.get("future"), Some(&1));
    }

    #[test]
    fn zero_and_wall_stamped_demands_apply_at_receipt_on_sim_time() {
        let mut g = InputGuard::new("force_demand", None)
            .with_unset_zero_stamps()
            .with_max_future(0.01);
        let sim = |t| NodeClock::sim(Some(t), 1.8e9);
        assert_eq!(ok(&mut g, A, 2.0, sim(2.0)), StampUse::Stamped(2.0));
        // Wall-stamped from another writer: at receipt, not future, not a watermark.
        assert_eq!(ok(&mut g, B, 1.8e9 - 0.3, sim(2.0)), StampUse::AtReceipt);
        assert_eq!(ok(&mut g, B, 0.0, sim(2.0)), StampUse::AtReceipt);
        // Same writer: its later sim stamps are still in order, nothing was locked out.
        assert_eq!(ok(&mut g, B, 2.0, sim(2.0)), StampUse::Stamped(2.0));
        assert_eq!(ok(&mut g, A, 2.00005, sim(2.0)), StampUse::Stamped(2.00005));
        // On the wall clock a wall stamp is an ordinary stamp, judged as such.
        assert!(matches!(
            g.judge(A, 1.8e9 + 1.0, NodeClock::wall(1.8e9)),
            Err(Rejection::Future { .. })
        ));
        assert_eq!(
            ok(&mut g, A, 0.0, NodeClock::wall(1.8e9)),
            StampUse::AtReceipt
        );
    }

    #[test]
    fn without_a_clock_neither_age_nor_future_is_judged() {
        let g = InputGuard::new("friction", Some(0.05)).with_max_future(0.01);
        assert!(g.judge(A, 123.0, NodeClock::sim(None, 1.8e9)).is_ok());
    }

    #[test]
    fn many_writers_do_not_grow_memory() {
        let mut g = InputGuard::new("force_demand", None);
        for i in 0..1000u16 {
            let mut id = [0u8; 16];
            id[..2].copy_from_slice(&i.to_le_bytes());
            ok(&mut g, WriterId(id), 1.0, NodeClock::wall(1.0));
        }
        assert!(g.last_stamp.len() <= MAX_WRITERS);
    }
}
