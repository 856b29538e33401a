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
        }
    }
}

/// Per-topic checker: value ranges, stamp order and age.
#[derive(Debug, Clone, Serialize)]
pub struct InputGuard {
    pub topic: String,
    /// Largest accepted age of a stamp [s]; `None` disables the check (sim time, rigs without sync).
    pub max_age: Option<f64>,
    /// A zero stamp means "no stamp" (`ros2 topic pub` without `--stamp`), not t = 0.
    pub zero_stamp_unset: bool,
    #[serde(skip)]
    last_stamp: Option<f64>,
    pub accepted: u64,
    pub rejected: BTreeMap<&'static str, u64>,
}

impl InputGuard {
    pub fn new(topic: impl Into<String>, max_age: Option<f64>) -> Self {
        Self {
            topic: topic.into(),
            max_age,
            zero_stamp_unset: false,
            last_stamp: None,
            accepted: 0,
            rejected: BTreeMap::new(),
        }
    }

    /// Treats zero stamps as unset: they skip the order and age checks.
    pub fn with_unset_zero_stamps(mut self) -> Self {
        self.zero_stamp_unset = true;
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

    /// Checks a stamp [s] against the last accepted one and against `now` [s]. A zero stamp
    /// (as `ros2 topic pub` sends without `--stamp`) skips both checks: it carries no time.
    pub fn stamp(&self, stamp: f64, now: f64) -> Result<(), Rejection> {
        if stamp == 0.0 && self.zero_stamp_unset {
            return Ok(());
        }
        if let Some(last) = self.last_stamp {
            if stamp < last {
                return Err(Rejection::OutOfOrder {
                    topic: self.topic.clone(),
                    stamp,
                    last,
                });
            }
        }
        if let Some(limit) = self.max_age {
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
        Ok(())
    }

    /// Records the outcome of a whole sample's checks.
    pub fn record<T>(&mut self, stamp: f64, r: Result<T, Rejection>) -> Result<T, Rejection> {
        match &r {
            Ok(_) => {
                self.accepted += 1;
                if !(stamp == 0.0 && self.zero_stamp_unset) {
                    self.last_stamp = Some(stamp);
                }
            }
            Err(e) => *self.rejected.entry(e.kind()).or_default() += 1,
        }
        r
    }

    pub fn rejected_total(&self) -> u64 {
        self.rejected.values().sum()
    }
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
