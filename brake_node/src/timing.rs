//! How a node's time advances, shared by every node so no node crate depends on another.

use serde::{Deserialize, Serialize};

/// The two timing modes of the loop (`node.mode` parameter).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimingMode {
    /// Sim time: the plant is the time master and advances one step per controller command,
    /// so results are identical run to run.
    Lockstep,
    /// Wall clock (or `/clock` with `use_sim_time`): one exchange period per timer tick.
    RealTime,
}

/// Integer nanoseconds [ns] of a duration or time given in seconds [s], rounded to the
/// nearest nanosecond (saturating outside i64): lockstep matches stamps exactly on these.
pub fn nanos_of_secs(t: f64) -> i64 {
    (t * 1e9).round() as i64
}

/// The periods of a real-time node that follows `/clock` (`use_sim_time`): when the next
/// one falls due, how many passed since the last, and a fresh start when the clock jumps
/// back (a restarted simulation or bag). One type, so the plant, the controller and the
/// disturbance generator count sim-time periods alike.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SimPeriods {
    period_ns: i64,
    now: Option<i64>,
    next: i64,
    first: i64,
}

/// A period that fell due on the clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Due {
    /// The clock that made it due [ns].
    pub now_ns: i64,
    /// Whole periods since the previous due one (1 when none was skipped).
    pub periods: i64,
}

impl SimPeriods {
    /// Periods of `period_ns` [ns] (at least 1 ns).
    pub fn new(period_ns: i64) -> Self {
        Self {
            period_ns: period_ns.max(1),
            now: None,
            next: 0,
            first: 0,
        }
    }

    /// Takes one clock reading [ns]. The first one, or one before the latest, starts the
    /// periods afresh from it.
    pub fn observe(&mut self, stamp_ns: i64) {
        if self.now.is_none_or(|n| stamp_ns < n) {
            self.first = stamp_ns;
            self.next = stamp_ns;
        }
        self.now = Some(stamp_ns);
    }

    /// The latest clock [ns], `None` before the first.
    pub fn now(&self) -> Option<i64> {
        self.now
    }

    /// The clock the periods started from [ns] (the first, or the last jump back).
    pub fn first(&self) -> i64 {
        self.first
    }

    /// Whether the latest clock reached the next period; if so the period is taken and
    /// the next one lies after the clock, on the same grid.
    pub fn due(&mut self) -> Option<Due> {
        let now = self.now?;
        if now < self.next {
            return None;
        }
        let periods = (now - self.next) / self.period_ns + 1;
        self.next += periods * self.period_ns;
        Some(Due {
            now_ns: now,
            periods,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_round_to_the_nearest_nanosecond() {
        assert_eq!(nanos_of_secs(50e-6), 50_000);
        // 12345 steps of 50 us is not exactly representable; rounding makes it exact.
        assert_eq!(nanos_of_secs(12345.0 * 50e-6), 617_250_000);
        assert_eq!(nanos_of_secs(-1.5e-9), -2);
        assert_eq!(nanos_of_secs(f64::INFINITY), i64::MAX);
    }

    #[test]
    fn mode_names_are_the_parameter_values() {
        let m: TimingMode = serde_yaml_ng::from_str("real_time").unwrap();
        assert_eq!(m, TimingMode::RealTime);
        assert_eq!(
            serde_yaml_ng::to_string(&TimingMode::Lockstep)
                .unwrap()
                .trim(),
            "lockstep"
        );
    }

    #[test]
    fn sim_periods_fall_due_on_the_grid_and_restart_when_the_clock_jumps_back() {
        let mut p = SimPeriods::new(50);
        assert_eq!(p.due(), None, "no clock yet");
        p.observe(1000);
        assert_eq!(
            p.due(),
            Some(Due {
                now_ns: 1000,
                periods: 1
            })
        );
        p.observe(1020);
        assert_eq!(p.due(), None, "within the period");
        p.observe(1050);
        assert_eq!(
            p.due(),
            Some(Due {
                now_ns: 1050,
                periods: 1
            })
        );
        // A late clock: two periods passed, one was skipped; the grid stays at 1000 + 50 k.
        p.observe(1199);
        assert_eq!(
            p.due(),
            Some(Due {
                now_ns: 1199,
                periods: 2
            })
        );
        p.observe(1200);
        assert_eq!(
            p.due(),
            Some(Due {
                now_ns: 1200,
                periods: 1
            })
        );
        assert_eq!(p.first(), 1000);
        // The clock goes back (a replay restarted): the periods start again from there.
        p.observe(10);
        assert_eq!(p.first(), 10);
        assert_eq!(
            p.due(),
            Some(Due {
                now_ns: 10,
                periods: 1
            })
        );
        assert_eq!(p.now(), Some(10));
    }
}
