//! A train run read back from its bag: per unit, how closely F_S held its demand once the
//! demand had settled, and how far the unit's mu moved meanwhile: the paper's claim (brake
//! torque independent of mu) checked on every caliper of the train.

use brake_analysis::recorded::{RecordedError, RecordedRun};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// F_S may be off its demand by at most this fraction once settled.
pub const TOLERANCE: f64 = 0.02;

/// A sample counts as settled when its demand has been the same for this long [s]: a
/// 0 -> 50 bar step from released settles within about 0.1 s (fig. 9a), mu changes in
/// 20-40 ms.
pub const SETTLE: f64 = 0.3;

/// How one unit tracked its demand.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct UnitTracking {
    pub namespace: String,
    /// `brake_state` samples in the bag.
    pub samples: usize,
    /// Samples with a positive demand unchanged for [`SETTLE`].
    pub settled_samples: usize,
    /// Largest |F_S - F_S,set| / F_S,set over the settled samples [1].
    pub max_off_demand: f64,
    /// Smallest and largest mu over the run [1].
    pub friction_coefficient: (f64, f64),
    /// Why the unit could not be read from the bag (then nothing else is measured).
    pub error: Option<String>,
}

impl UnitTracking {
    /// Whether the unit held F_S within [`TOLERANCE`] on settled samples it has.
    pub fn held(&self) -> bool {
        self.error.is_none() && self.settled_samples > 0 && self.max_off_demand <= TOLERANCE
    }

    pub fn line(&self) -> String {
        match &self.error {
            Some(e) => format!("{}: {e}", self.namespace),
            None => format!(
                "{}: F_S off demand by at most {:.2} % over {} settled of {} states, mu {:.3}..{:.3}",
                self.namespace,
                100.0 * self.max_off_demand,
                self.settled_samples,
                self.samples,
                self.friction_coefficient.0,
                self.friction_coefficient.1
            ),
        }
    }
}

/// Every unit of a train run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrainReport {
    pub bag: PathBuf,
    pub tolerance: f64,
    pub settle_s: f64,
    pub units: Vec<UnitTracking>,
}

impl TrainReport {
    /// Reads each of `namespaces` from the bag at `bag`.
    pub fn from_bag(bag: &Path, namespaces: &[String]) -> anyhow::Result<Self> {
        let mut units = Vec::with_capacity(namespaces.len());
        for ns in namespaces {
            units.push(match RecordedRun::from_bag(bag, Some(ns)) {
                Ok(run) => tracking(ns, &run),
                Err(e @ (RecordedError::Bag(_) | RecordedError::NoBrakeState { .. })) => {
                    return Err(anyhow::Error::new(e).context("reading the train's bag"))
                }
                Err(e) => UnitTracking {
                    namespace: ns.clone(),
                    samples: 0,
                    settled_samples: 0,
                    max_off_demand: f64::NAN,
                    friction_coefficient: (f64::NAN, f64::NAN),
                    error: Some(e.to_string()),
                },
            });
        }
        Ok(Self {
            bag: bag.to_path_buf(),
            tolerance: TOLERANCE,
            settle_s: SETTLE,
            units,
        })
    }

    /// One line for the whole train.
    pub fn headline(&self) -> String {
        let held = self.units.iter().filter(|u| u.held()).count();
        let worst = self.worst(1).next();
        let (lo, hi) = self.units.iter().filter(|u| u.error.is_none()).fold(
            (f64::INFINITY, f64::NEG_INFINITY),
            |(lo, hi), u| {
                (
                    lo.min(u.friction_coefficient.0),
                    hi.max(u.friction_coefficient.1),
                )
            },
        );
        format!(
            "train: {held} of {} units held F_S within {:.0} % of their demand once settled \
             (worst: {}); mu over the train {lo:.3}..{hi:.3}",
            self.units.len(),
            100.0 * self.tolerance,
            worst.map_or("none".to_string(), |u| match u.error {
                Some(_) => format!("{} not in the bag", u.namespace),
                None => format!("{:.2} % at {}", 100.0 * u.max_off_demand, u.namespace),
            })
        )
    }

    /// The `n` units furthest from their demand (unreadable ones first).
    pub fn worst(&self, n: usize) -> impl Iterator<Item = &UnitTracking> {
        let mut v: Vec<&UnitTracking> = self.units.iter().collect();
        let key = |u: &UnitTracking| match u.error {
            Some(_) => f64::INFINITY,
            None if u.settled_samples == 0 => f64::MAX,
            None => u.max_off_demand,
        };
        v.sort_by(|a, b| key(b).total_cmp(&key(a)));
        v.into_iter().take(n)
    }
}

/// [`UnitTracking`] of one recorded unit.
pub fn tracking(namespace: &str, run: &RecordedRun) -> UnitTracking {
    let mut settled = 0;
    let mut max_off: f64 = 0.0;
    // Start of the current stretch of unchanged demand [s].
    let mut since = run.t.first().copied().unwrap_or(0.0);
    for i in 0..run.len() {
        let d = run.demand[i];
        if i > 0 && (d - run.demand[i - 1]).abs() > 1e-9 * d.abs().max(1.0) {
            since = run.t[i];
        }
        if d > 0.0 && run.t[i] - since >= SETTLE {
            settled += 1;
            max_off = max_off.max((run.supporting_force[i] - d).abs() / d);
        }
    }
    let mu = run
        .friction_coefficient
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &m| {
            (lo.min(m), hi.max(m))
        });
    UnitTracking {
        namespace: namespace.to_string(),
        samples: run.len(),
        settled_samples: settled,
        max_off_demand: max_off,
        friction_coefficient: mu,
        error: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use brake_analysis::recorded::DemandSource;

    /// A run at 100 Hz: demand 0 until 0.5 s, then 1000 N; F_S follows `fs(t)`.
    fn run(fs: impl Fn(f64) -> f64) -> RecordedRun {
        let t: Vec<f64> = (0..200).map(|i| i as f64 * 0.01).collect();
        let demand: Vec<f64> = t
            .iter()
            .map(|&t| if t < 0.5 { 0.0 } else { 1000.0 })
            .collect();
        let n = t.len();
        RecordedRun {
            label: "test".into(),
            namespace: "/car1/bogie1/disc1".into(),
            start_stamp_ns: 0,
            demand_source: DemandSource::ForceDemand,
            supporting_force: t.iter().map(|&t| fs(t)).collect(),
            pressure: vec![0.0; n],
            friction_coefficient: t.iter().map(|&t| 0.38 - 0.05 * t).collect(),
            brake_torque: vec![0.0; n],
            spool_position: vec![0.0; n],
            demand,
            t,
        }
    }

    #[test]
    fn only_settled_samples_of_a_positive_demand_count() {
        // Far off during the step's first 0.3 s, 1 % off after.
        let u = tracking("/u", &run(|t| if t < 0.8 { 0.0 } else { 1010.0 }));
        // Settled from 0.8 s to 1.99 s: 120 samples (float steps put 0.8 on either side).
        assert!((119..=121).contains(&u.settled_samples), "{u:?}");
        assert!((u.max_off_demand - 0.01).abs() < 1e-12, "{u:?}");
        assert!(u.held());
        assert!((u.friction_coefficient.0 - (0.38 - 0.05 * 1.99)).abs() < 1e-12);
        // 3 % off once, late: not held.
        let u = tracking(
            "/u",
            &run(|t| {
                if (1.5..1.51).contains(&t) {
                    1030.0
                } else {
                    1000.0
                }
            }),
        );
        assert!(
            (u.max_off_demand - 0.03).abs() < 1e-12 && !u.held(),
            "{u:?}"
        );
    }

    #[test]
    fn the_headline_names_the_worst_unit_and_an_unreadable_one_first() {
        let good = tracking("/a", &run(|_| 1000.0));
        let off = tracking("/b", &run(|_| 1015.0));
        let r = TrainReport {
            bag: "bag".into(),
            tolerance: TOLERANCE,
            settle_s: SETTLE,
            units: vec![good.clone(), off.clone()],
        };
        let h = r.headline();
        assert!(
            h.contains("2 of 2 units") && h.contains("1.50 % at /b"),
            "{h}"
        );
        let missing = UnitTracking {
            error: Some("not in the bag".into()),
            namespace: "/c".into(),
            ..good
        };
        let r = TrainReport {
            units: vec![off, missing],
            ..r
        };
        assert!(r.headline().contains("1 of 2") && r.headline().contains("/c not in the bag"));
        assert_eq!(r.worst(1).next().unwrap().namespace, "/c");
    }
}
