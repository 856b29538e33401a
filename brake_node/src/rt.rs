//! Real-time helpers for the nodes' fast loops: a periodic ticker on absolute
//! `CLOCK_MONOTONIC` deadlines (`clock_nanosleep(TIMER_ABSTIME)` plus an optional short
//! spin), optional `SCHED_FIFO` with a clean fallback, and a fixed-memory latency histogram.
//!
//! tokio's timer has 1 ms granularity, so a loop on `tokio::time::interval` cannot hold
//! 2 kHz; a dedicated thread sleeping to absolute deadlines can.

use serde::{Deserialize, Serialize};

/// Scheduling settings of a node's real-time thread (`node.realtime.*` parameters).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RealTimeSettings {
    /// `SCHED_FIFO` priority of the loop thread (1-99); 0 keeps the normal scheduler. If the
    /// process may not use it (no CAP_SYS_NICE, RLIMIT_RTPRIO), the node logs a warning and
    /// runs with the normal scheduler.
    pub fifo_priority: i64,
    /// Also give the DDS threads of the process (RustDDS event loop, discovery) `SCHED_FIFO`
    /// at `fifo_priority - 1`, so incoming samples are not queued behind other processes.
    pub fifo_dds_threads: bool,
    /// Wake this long before each deadline and spin the rest [s] (absorbs wake-up jitter
    /// of the normal scheduler; 0 = sleep only).
    pub spin: f64,
}

impl Default for RealTimeSettings {
    fn default() -> Self {
        Self {
            fifo_priority: 0,
            fifo_dds_threads: true,
            spin: 0.0,
        }
    }
}

impl RealTimeSettings {
    pub fn validate(&self, prefix: &str) -> Result<(), String> {
        if !(0..=99).contains(&self.fifo_priority) {
            return Err(format!(
                "{prefix}.fifo_priority = {} outside [0, 99]",
                self.fifo_priority
            ));
        }
        if !(0.0..=0.001).contains(&self.spin) {
            return Err(format!(
                "{prefix}.spin = {} s outside [0, 0.001] s",
                self.spin
            ));
        }
        Ok(())
    }

    /// Applies the scheduling settings to the calling thread (and, if asked, to the DDS
    /// threads). Returns a description of what took effect; failures are logged, not fatal.
    pub fn apply_to_current_thread(&self) -> String {
        set_timer_slack_ns(1);
        if self.fifo_priority <= 0 {
            return "normal scheduler".into();
        }
        match set_fifo(0, self.fifo_priority as i32) {
            Ok(()) => {
                let mut s = format!("SCHED_FIFO priority {}", self.fifo_priority);
                if self.fifo_dds_threads {
                    let n = set_fifo_on_threads_named(
                        "RustDDS",
                        (self.fifo_priority - 1).max(1) as i32,
                    );
                    s.push_str(&format!(
                        ", {n} DDS threads at {}",
                        (self.fifo_priority - 1).max(1)
                    ));
                }
                s
            }
            Err(e) => {
                tracing::warn!(
                    "SCHED_FIFO priority {} refused ({e}); the real-time loop runs with the normal scheduler",
                    self.fifo_priority
                );
                "normal scheduler (SCHED_FIFO refused)".into()
            }
        }
    }
}

/// `CLOCK_MONOTONIC` [ns].
pub fn monotonic_ns() -> i64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec * 1_000_000_000 + ts.tv_nsec
}

/// Sleeps until the absolute `CLOCK_MONOTONIC` time `t_ns` (restarts after signals).
pub fn sleep_until_ns(t_ns: i64) {
    let ts = libc::timespec {
        tv_sec: t_ns.div_euclid(1_000_000_000),
        tv_nsec: t_ns.rem_euclid(1_000_000_000),
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be null with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                std::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            return;
        }
    }
}

/// Sets the timer slack of the calling thread [ns] (default 50 us for normal threads).
pub fn set_timer_slack_ns(ns: u64) {
    // SAFETY: PR_SET_TIMERSLACK takes an unsigned long; no pointers involved.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, ns as libc::c_ulong, 0, 0, 0) };
}

/// Puts thread `tid` (0 = the caller) under `SCHED_FIFO` with `priority`.
pub fn set_fifo(tid: i32, priority: i32) -> Result<(), String> {
    let p = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: `p` is a valid sched_param; sched_setscheduler only reads it.
    let r = unsafe { libc::sched_setscheduler(tid, libc::SCHED_FIFO, &p) };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error().to_string())
    }
}

/// Gives every thread of this process whose name starts with `prefix` `SCHED_FIFO` at
/// `priority`; returns how many took it.
pub fn set_fifo_on_threads_named(prefix: &str, priority: i32) -> usize {
    let Ok(dir) = std::fs::read_dir("/proc/self/task") else {
        return 0;
    };
    let mut n = 0;
    for e in dir.flatten() {
        let Some(tid) = e.file_name().to_str().and_then(|s| s.parse::<i32>().ok()) else {
            continue;
        };
        let comm = std::fs::read_to_string(e.path().join("comm")).unwrap_or_default();
        // Thread names are cut to 15 bytes ("RustDDS Partic").
        if comm.trim_end().starts_with(&prefix[..prefix.len().min(15)])
            && set_fifo(tid, priority).is_ok()
        {
            n += 1;
        }
    }
    n
}

/// A periodic ticker on absolute deadlines. A deadline that is passed by a whole period or
/// more counts as missed; the ticker then skips to the next deadline still ahead, so it
/// never bursts to catch up.
#[derive(Debug, Clone)]
pub struct Ticker {
    pub period_ns: i64,
    next_ns: i64,
    spin_ns: i64,
    /// Deadlines passed without a tick.
    pub missed: u64,
    /// Ticks delivered.
    pub ticks: u64,
}

impl Ticker {
    /// First deadline one period from now.
    pub fn new(period_ns: i64, spin_ns: i64) -> Self {
        Self::starting_at(period_ns, spin_ns, monotonic_ns())
    }

    /// First deadline one period after `now_ns` (`CLOCK_MONOTONIC` [ns]).
    pub fn starting_at(period_ns: i64, spin_ns: i64, now_ns: i64) -> Self {
        let period_ns = period_ns.max(1);
        Self {
            period_ns,
            next_ns: now_ns + period_ns,
            spin_ns: spin_ns.max(0),
            missed: 0,
            ticks: 0,
        }
    }

    /// Waits for the next deadline and returns how late the wake-up was [ns].
    pub fn wait(&mut self) -> i64 {
        let deadline = self.next_ns;
        if self.spin_ns > 0 {
            sleep_until_ns(deadline - self.spin_ns);
            while monotonic_ns() < deadline {
                std::hint::spin_loop();
            }
        } else {
            sleep_until_ns(deadline);
        }
        self.woke_at(monotonic_ns())
    }

    /// The deadline bookkeeping of [`Ticker::wait`] for a wake-up at `now_ns`: counts the
    /// deadlines that passed unserved, moves to the next one still ahead and returns how
    /// late the wake-up was [ns] (0 if early).
    pub fn woke_at(&mut self, now_ns: i64) -> i64 {
        let deadline = self.next_ns;
        let late = (now_ns - deadline).max(0);
        let skipped = late / self.period_ns;
        self.missed += skipped as u64;
        self.next_ns = deadline + (skipped + 1) * self.period_ns;
        self.ticks += 1;
        late
    }

    /// The next deadline (`CLOCK_MONOTONIC` [ns]).
    pub fn next_deadline_ns(&self) -> i64 {
        self.next_ns
    }
}

/// Latency histogram in 1 us bins up to 100 ms (fixed memory; larger values only count
/// towards the maximum and the overflow bin).
#[derive(Debug, Clone)]
pub struct Histogram {
    bins: Vec<u32>,
    overflow: u64,
    count: u64,
    max_ns: i64,
}

const BIN_NS: i64 = 1_000;
const BINS: usize = 100_000;

impl Default for Histogram {
    fn default() -> Self {
        Self {
            bins: vec![0; BINS],
            overflow: 0,
            count: 0,
            max_ns: 0,
        }
    }
}

impl Histogram {
    pub fn record(&mut self, ns: i64) {
        let ns = ns.max(0);
        self.count += 1;
        self.max_ns = self.max_ns.max(ns);
        match usize::try_from(ns / BIN_NS) {
            Ok(i) if i < BINS => self.bins[i] = self.bins[i].saturating_add(1),
            _ => self.overflow += 1,
        }
    }

    pub fn count(&self) -> u64 {
        self.count
    }

    pub fn max_ns(&self) -> i64 {
        self.max_ns
    }

    /// The `q` quantile [ns] (upper edge of its bin; the maximum if it lies in the overflow).
    pub fn quantile_ns(&self, q: f64) -> i64 {
        if self.count == 0 {
            return 0;
        }
        let rank = ((self.count as f64 * q.clamp(0.0, 1.0)).ceil() as u64).max(1);
        let mut seen = 0u64;
        for (i, &b) in self.bins.iter().enumerate() {
            seen += b as u64;
            if seen >= rank {
                return ((i as i64 + 1) * BIN_NS).min(self.max_ns);
            }
        }
        self.max_ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_quantiles_are_within_one_bin() {
        let mut h = Histogram::default();
        for us in 1..=1000 {
            h.record(us * 1000 - 500);
        }
        h.record(500_000_000); // 0.5 s: overflow
        assert_eq!(h.count(), 1001);
        assert!((h.quantile_ns(0.5) - 500_000).abs() <= 1000);
        assert!((h.quantile_ns(0.99) - 991_000).abs() <= 1000);
        assert_eq!(h.quantile_ns(1.0), 500_000_000);
        assert_eq!(h.max_ns(), 500_000_000);
    }

    const MS: i64 = 1_000_000;

    #[test]
    fn ticker_keeps_absolute_deadlines_and_counts_missed_periods() {
        // Wake-up times are given, not measured: the bookkeeping is what is under test.
        let mut t = Ticker::starting_at(10 * MS, 0, 0);
        // On time, and a little late: the deadlines stay on the 10 ms grid.
        for (k, late) in [(1, 0), (2, MS / 10), (3, 2 * MS), (4, 0), (5, 9 * MS)] {
            assert_eq!(t.woke_at(k * 10 * MS + late), late);
            assert_eq!(t.next_deadline_ns(), (k + 1) * 10 * MS);
        }
        assert_eq!(t.missed, 0);
        // Held off 3.5 periods past the deadline at 60 ms: woken at 95 ms, that tick serves
        // the deadline at 90 ms; 60, 70 and 80 ms went unserved.
        assert_eq!(t.woke_at(95 * MS), 35 * MS);
        assert_eq!(t.missed, 3);
        assert_eq!(t.next_deadline_ns(), 100 * MS);
        // Exactly one period late: the deadline it was meant for is missed.
        assert_eq!(t.woke_at(110 * MS), 10 * MS);
        assert_eq!(t.missed, 4);
        assert_eq!(t.next_deadline_ns(), 120 * MS);
        // Early (a spurious wake-up) counts as on time.
        assert_eq!(t.woke_at(119 * MS), 0);
        assert_eq!((t.missed, t.ticks), (4, 8));
    }

    #[test]
    fn ticker_waits_at_least_to_its_deadline() {
        // The one property of the real clock a loaded machine cannot break.
        let mut t = Ticker::new(MS, 0);
        let deadline = t.next_deadline_ns();
        t.wait();
        assert!(monotonic_ns() >= deadline);
        assert_eq!(t.ticks, 1);
    }
}
