//! Feedback-latency supervision for real-time mode. The networked loop tolerates only the
//! delay margin (phase margin / crossover, a few ms) of transport delay in the F_S path.
//! The controller measures the age of the F_S it acts on, adds the hold the exchange
//! puts in the loop, and compares a recent window of these delays with the delay margin
//! at the current operating point (demand and the friction coefficient estimated from the
//! measured pressure and F_S): it warns, and falls back before the loop can go unstable.
//!
//! **What the margin must cover.** The delay margin is PM / w_c of the *continuous* full
//! linearisation (`brake_controller::linear::margins` on the Jacobian's loop gain): it
//! contains no sampling and no hold, so the supervisor adds them. Per tick of period T:
//!
//! * the measured age a = tick time - F_S stamp is the feedback transport plus the wait of
//!   the sample for the tick (0..T when plant and controller are not in phase): measured,
//!   not assumed;
//! * the controller steps its spool over [t, t + T] with that sample held (on average
//!   T/2 older than at the tick) and publishes the position it reached at t + T, which the
//!   plant then holds for one period: that command leads its hold interval by T/2 on
//!   average, cancelling the feedback hold's T/2;
//! * the plant's zero-order hold of the command for one period lags it by T/2 on average
//!   (a ZOH of period T is, in phase, a delay of T/2).
//!
//! So the effective delay is [`effective_delay`] = a + T/2. The command's own transport
//! is not measured here; on one host it is about the feedback's and is what the fallback
//! fraction's distance from 1 covers. (The admission check keeps 1.5 T of margin for
//! lockstep, which counts both holds as a full period: conservative there, where no
//! supervisor watches; here it would put a 1 kHz loop into the fallback with no transport
//! delay at all, the fault this module had.)
//!
//! **Windows, not peaks since start.** The state is judged on the 99th percentile of the
//! effective delay, as a share of the margin at each tick, over the last `window` seconds
//! (a ring of samples): one late sample does not open the loop, 1 % of a window of late
//! samples does, and a removed fault leaves the window within one window length. The
//! fallback and recovery thresholds differ (hysteresis). The same window gives the
//! p50/p99/max reported on `/diagnostics`.
//!
//! **Safe fallback:** the spool is held at the model's feedforward position for the demand
//! (the steady-state spool position of the nominal plant at that demand and the estimated
//! mu). The pressure circuit with a fixed spool is stable on its own, so the brake keeps a
//! force close to the demand, like a conventional brake, whatever the latency.

use crate::margin::MarginCache;
pub use crate::margin::{estimate, OperatingEstimate};
use brake_controller::valve::ControllerParams;
use std::collections::VecDeque;

/// Supervision state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LatencyState {
    Normal,
    Warning,
    Fallback,
}

/// Thresholds as fractions of the delay margin, judged on the window's 99th percentile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatencyLimits {
    pub warn: f64,
    pub fallback: f64,
    /// Leave the fallback when the p99 is below this share (<= `warn` <= `fallback`).
    pub recover: f64,
    /// Length of the window of recent delays [s].
    pub window: f64,
}

/// The delay the loop sees for feedback of age `age` [s] at exchange period `period` [s]:
/// the age plus the half period of the command's zero-order hold (module docs).
pub fn effective_delay(age: f64, period: f64) -> f64 {
    age + 0.5 * period
}

/// One tick in the window.
#[derive(Debug, Clone, Copy)]
struct Sample {
    t_ns: i64,
    /// Feedback age [s].
    age: f64,
    /// Effective delay [s].
    delay: f64,
    /// Effective delay / delay margin at that tick [1].
    ratio: f64,
}

/// p50, p99 and max of a window's values.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct WindowStats {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl WindowStats {
    fn of(mut v: Vec<f64>) -> Self {
        if v.is_empty() {
            return Self::default();
        }
        v.sort_by(f64::total_cmp);
        let q = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
        Self {
            p50: q(0.5),
            p99: q(0.99),
            max: v[v.len() - 1],
        }
    }
}

/// Time constant of the low-pass on the friction estimate [s]: longer than the loop's
/// transients (20-40 ms settling, fig. 9a), where the quasi-static estimate is biased,
/// shorter than a mu change worth following (0.1 in 5 s in fig. 9b).
pub const FRICTION_FILTER_TAU: f64 = 0.05;

#[derive(Debug)]
pub struct LatencySupervisor {
    limits: LatencyLimits,
    mu0: f64,
    /// Margins by operating point; a miss is answered at once by a conservative stand-in
    /// and solved elsewhere (`margin`).
    pub cache: MarginCache,
    /// The estimate of the last tick that had a demand.
    pub estimate: Option<OperatingEstimate>,
    /// Whether [`Self::estimate`] was solved at its bucket (else the stand-in of a miss).
    pub estimate_solved: bool,
    /// Filtered friction estimate [1], `None` until one was made.
    friction: Option<f64>,
    ring: VecDeque<Sample>,
    above_warn: usize,
    above_fallback: usize,
    above_recover: usize,
    last_ns: Option<i64>,
    pub state: LatencyState,
    /// Effective delay of the last tick [s].
    pub last_delay: f64,
}

impl LatencySupervisor {
    /// A supervisor whose margins are solved synchronously, on demand (tests, lockstep).
    pub fn new(law: ControllerParams, limits: LatencyLimits, mu0: f64) -> Self {
        Self::with_cache(MarginCache::new(law), limits, mu0)
    }

    /// A supervisor on `cache` (its solver decides where solves run).
    pub fn with_cache(cache: MarginCache, limits: LatencyLimits, mu0: f64) -> Self {
        Self {
            limits,
            mu0,
            cache,
            estimate: None,
            estimate_solved: false,
            friction: None,
            ring: VecDeque::new(),
            above_warn: 0,
            above_fallback: 0,
            above_recover: 0,
            last_ns: None,
            state: LatencyState::Normal,
            last_delay: 0.0,
        }
    }

    /// The friction coefficient the margin is computed at: the filtered estimate, else the
    /// nominal one.
    pub fn friction(&self) -> f64 {
        self.friction.unwrap_or(self.mu0)
    }

    /// Whether [`Self::friction`] is an estimate (else the nominal value).
    pub fn friction_estimated(&self) -> bool {
        self.friction.is_some()
    }

    /// The operating estimate for `demand` at the current friction coefficient, at loop
    /// time `now_ns`; never waits for a solve.
    pub fn estimate_for(&mut self, demand: f64, now_ns: i64) -> Option<OperatingEstimate> {
        self.lookup(demand, now_ns).map(|l| l.estimate)
    }

    fn lookup(&mut self, demand: f64, now_ns: i64) -> Option<crate::margin::Lookup> {
        let mu = self.friction();
        self.cache.get(demand, mu, now_ns)
    }

    /// Sets [`Self::estimate`] for `demand` at `now_ns` (kept when there is none).
    pub fn update_estimate(&mut self, demand: f64, now_ns: i64) {
        if let Some(l) = self.lookup(demand, now_ns) {
            self.estimate = Some(l.estimate);
            self.estimate_solved = l.solved;
        }
    }

    /// Delay margin at the current operating point [s], once there was one.
    pub fn margin(&self) -> Option<f64> {
        self.estimate.map(|e| e.delay_margin)
    }

    /// Feeds one tick at `now_ns`: the feedback's age [s], the exchange period [s], the
    /// demand [N] and a raw friction estimate (`None`: none this tick). Returns the state.
    pub fn observe(
        &mut self,
        age: f64,
        period: f64,
        now_ns: i64,
        demand: f64,
        mu: Option<f64>,
    ) -> LatencyState {
        let dt = self
            .last_ns
            .map_or(0.0, |l| (now_ns.saturating_sub(l)).max(0) as f64 * 1e-9);
        self.last_ns = Some(now_ns);
        if let Some(m) = mu.filter(|m| m.is_finite()) {
            let k = 1.0 - (-dt / FRICTION_FILTER_TAU).exp();
            self.friction = Some(self.friction.map_or(m, |f| f + k * (m - f)));
        }
        self.update_estimate(demand, now_ns);
        let delay = effective_delay(age, period);
        self.last_delay = delay;
        let Some(margin) = self.margin() else {
            return self.state;
        };
        let s = Sample {
            t_ns: now_ns,
            age,
            delay,
            ratio: delay / margin,
        };
        self.count(&s, 1);
        self.ring.push_back(s);
        let window_ns = (self.limits.window * 1e9) as i64;
        while let Some(old) = self.ring.front().copied() {
            if now_ns.saturating_sub(old.t_ns) < window_ns {
                break;
            }
            self.ring.pop_front();
            self.count(&old, -1);
        }
        // p99 >= x exactly when more than 1 % of the window lies at or above x.
        let n = self.ring.len();
        let p99_above = |count: usize| count * 100 > n;
        self.state = match self.state {
            LatencyState::Fallback if p99_above(self.above_recover) => LatencyState::Fallback,
            _ if p99_above(self.above_fallback) => LatencyState::Fallback,
            _ if p99_above(self.above_warn) => LatencyState::Warning,
            _ => LatencyState::Normal,
        };
        self.state
    }

    fn count(&mut self, s: &Sample, by: isize) {
        let l = self.limits;
        for (frac, c) in [
            (l.warn, &mut self.above_warn),
            (l.fallback, &mut self.above_fallback),
            (l.recover, &mut self.above_recover),
        ] {
            if s.ratio >= frac {
                *c = c.saturating_add_signed(by);
            }
        }
    }

    /// p50/p99/max of the effective delay [s] over the window.
    pub fn delay_stats(&self) -> WindowStats {
        WindowStats::of(self.ring.iter().map(|s| s.delay).collect())
    }

    /// p50/p99/max of the effective delay as a share of the margin at each tick [1]: the
    /// quantity the state is judged on. It differs from `delay_stats().p99 / margin()` when
    /// the margin moved within the window (it follows the friction estimate).
    pub fn share_stats(&self) -> WindowStats {
        WindowStats::of(self.ring.iter().map(|s| s.ratio).collect())
    }

    /// p50/p99/max of the feedback age [s] over the window.
    pub fn age_stats(&self) -> WindowStats {
        WindowStats::of(self.ring.iter().map(|s| s.age).collect())
    }

    /// Ticks in the window.
    pub fn window_len(&self) -> usize {
        self.ring.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DEMAND: f64 = 1570.8; // 50 bar of set pressure: the smallest margin (1.63 ms)

    fn limits() -> LatencyLimits {
        let d = crate::ControllerNodeSettings::default();
        LatencyLimits {
            warn: d.latency_warn_fraction,
            fallback: d.latency_fallback_fraction,
            recover: d.latency_recover_fraction,
            window: d.latency_window,
        }
    }

    fn supervisor() -> LatencySupervisor {
        LatencySupervisor::new(ControllerParams::default(), limits(), 0.38)
    }

    /// Runs `ticks` ticks of `period` from `t0` with the age `age(k)` [s]; returns the
    /// state after each tick and the next tick's time.
    fn run(
        s: &mut LatencySupervisor,
        t0: i64,
        period: f64,
        ticks: usize,
        age: impl Fn(usize) -> f64,
    ) -> (Vec<LatencyState>, i64) {
        let p_ns = (period * 1e9).round() as i64;
        let states = (0..ticks)
            .map(|k| s.observe(age(k), period, t0 + k as i64 * p_ns, DEMAND, None))
            .collect();
        (states, t0 + ticks as i64 * p_ns)
    }

    /// The margin these tests judge against, from the model: 50 bar at mu0.
    #[test]
    fn the_margin_at_50_bar_is_the_documented_one() {
        let e = estimate(&ControllerParams::default(), DEMAND, 0.38).unwrap();
        assert!((e.delay_margin - 1.63e-3).abs() < 0.01e-3, "{e:?}");
    }

    /// On a quiet host the loop stays closed at 1 and 2 kHz: 0.1-0.2 ms of transport, also
    /// with the sample waiting up to a period for the tick at 2 kHz (plant and controller
    /// not in phase).
    #[test]
    fn quiet_transport_keeps_the_loop_closed_at_1_and_2_khz() {
        for period in [1e-3, 0.5e-3] {
            for transport in [0.1e-3, 0.2e-3] {
                let mut s = supervisor();
                let (states, _) = run(&mut s, 0, period, 3000, |k| {
                    transport + 0.1e-3 * ((k % 7) as f64 / 6.0)
                });
                assert!(
                    states.iter().all(|x| *x == LatencyState::Normal),
                    "{period} s, {transport} s: {:?} p99 {:?}",
                    states.iter().find(|x| **x != LatencyState::Normal),
                    s.delay_stats()
                );
            }
        }
        // 2 kHz, sample age sweeping transport .. transport + one period.
        let mut s = supervisor();
        let (states, _) = run(&mut s, 0, 0.5e-3, 4000, |k| {
            0.2e-3 + 0.5e-3 * ((k % 13) as f64 / 12.0)
        });
        assert!(
            states.iter().all(|x| *x == LatencyState::Normal),
            "{:?}",
            s.delay_stats()
        );
    }

    /// A delay fault beyond the margin falls back within 1 % of a window of ticks (plus
    /// one); removed, the loop closes when the fault has left the window (~1 s), not before
    /// the fault samples are under 1 % of it and not later than one window.
    #[test]
    fn a_delay_fault_falls_back_fast_and_recovers_within_a_window() {
        for period in [1e-3, 0.5e-3] {
            let per_window = (limits().window / period).round() as usize;
            let mut s = supervisor();
            let (_, t) = run(&mut s, 0, period, 2 * per_window, |_| 0.15e-3);
            assert_eq!(s.state, LatencyState::Normal);
            // 2 ms of transport: beyond the 1.63 ms margin.
            let (states, t) = run(&mut s, t, period, per_window, |_| 2e-3);
            let first = states
                .iter()
                .position(|x| *x == LatencyState::Fallback)
                .expect("no fallback");
            assert!(
                first <= per_window / 100 + 1,
                "{period}: after {first} ticks"
            );
            assert!(states[first..].iter().all(|x| *x == LatencyState::Fallback));
            let (states, _) = run(&mut s, t, period, 2 * per_window, |_| 0.15e-3);
            let closed = states
                .iter()
                .position(|x| *x != LatencyState::Fallback)
                .expect("never closed");
            let left = closed as f64 / per_window as f64;
            assert!(
                (0.98..=1.0).contains(&left),
                "{period}: closed after {left} windows"
            );
            assert!(states[closed..].iter().all(|x| *x == LatencyState::Normal));
            // The reported window forgot the fault too.
            assert!(s.delay_stats().max < 0.2e-3 + 0.5 * period + 1e-12);
        }
    }

    /// Hysteresis: a p99 between the recovery and the fallback share stays where it is.
    #[test]
    fn between_recovery_and_fallback_the_state_holds() {
        let l = limits();
        assert!(l.recover < l.warn && l.warn < l.fallback, "{l:?}");
        let margin = 1.63e-3;
        let period = 0.5e-3;
        let mid = 0.5 * (l.recover + l.fallback) * margin - 0.5 * period;
        let mut s = supervisor();
        let (states, t) = run(&mut s, 0, period, 4000, |_| mid);
        assert!(states.iter().all(|x| *x != LatencyState::Fallback));
        let (_, t) = run(&mut s, t, period, 200, |_| 3e-3);
        assert_eq!(s.state, LatencyState::Fallback);
        let (states, _) = run(&mut s, t, period, 6000, |_| mid);
        assert!(states.iter().all(|x| *x == LatencyState::Fallback));
    }

    /// The margin follows the estimated mu: at 100 bar it shrinks from 4.76 ms at 0.38 to
    /// 1.29 ms at 0.45, so a delay the nominal margin accepts falls back at mu 0.45.
    #[test]
    fn the_margin_follows_the_friction_estimate() {
        let law = ControllerParams::default();
        let demand = 100e5 * std::f64::consts::PI * 0.01 * 0.01;
        let at = |mu| estimate(&law, demand, mu).unwrap().delay_margin;
        let (m38, m45) = (at(0.38), at(0.45));
        println!("100 bar: margin {m38:e} s at mu 0.38, {m45:e} s at mu 0.45");
        assert!((m38 - 4.76e-3).abs() < 0.01e-3, "{m38}");
        assert!((m45 - 1.29e-3).abs() < 0.01e-3, "{m45}");
        let mut s = LatencySupervisor::new(law, limits(), 0.38);
        let period = 0.5e-3;
        // 1.5 ms of age: 32 % of the nominal margin, 1.2 x the margin at mu 0.45.
        for k in 0..400 {
            s.observe(1.5e-3, period, k * 500_000, demand, Some(0.38));
        }
        assert_eq!(s.state, LatencyState::Normal);
        // mu rises to 0.45: after 20 filter time constants the estimate sits on it.
        for k in 400..2400 {
            s.observe(1.5e-3, period, k * 500_000, demand, Some(0.45));
        }
        assert_eq!(s.state, LatencyState::Fallback, "{:?}", s.estimate);
        assert!((s.friction() - 0.45).abs() < 0.01);
        assert!(
            (s.margin().unwrap() - m45).abs() < 0.1e-3,
            "{:?}",
            s.estimate
        );
    }

    /// The reported share of the margin is what the state is judged on, also when the
    /// margin moved within the window: at 100 bar, a fault at mu 0.45 (margin 1.29 ms)
    /// falls back; mu back to 0.38 (margin 4.76 ms) while the fault samples are still in
    /// the window: the state holds on the old ticks' shares, which `share_stats` reports
    /// and the delay p99 over today's margin (the window's delays against 4.76 ms) hides.
    #[test]
    fn the_reported_share_is_the_one_the_state_is_judged_on() {
        let l = limits();
        let law = ControllerParams::default();
        let demand = 100e5 * std::f64::consts::PI * 0.01 * 0.01;
        let mut s = LatencySupervisor::new(law, l, 0.38);
        let period = 0.5e-3;
        let mut k = 0i64;
        let mut tick = |s: &mut LatencySupervisor, age: f64, mu: f64| {
            s.observe(age, period, k * 500_000, demand, Some(mu));
            k += 1;
        };
        for _ in 0..2000 {
            tick(&mut s, 0.2e-3, 0.45);
        }
        assert_eq!(s.state, LatencyState::Normal);
        // 1.5 ms of age for 0.1 s: 1.3 x the margin at mu 0.45.
        for _ in 0..200 {
            tick(&mut s, 1.5e-3, 0.45);
        }
        assert_eq!(s.state, LatencyState::Fallback);
        // mu back to 0.38 and quiet delays: 0.4 s later the fault (10 % of the window) is
        // still in it.
        for _ in 0..800 {
            tick(&mut s, 0.2e-3, 0.38);
        }
        assert_eq!(s.state, LatencyState::Fallback);
        let share = s.share_stats().p99;
        let over_today = s.delay_stats().p99 / s.margin().unwrap();
        assert!(share >= l.recover, "share {share}");
        assert!(over_today < l.recover, "delay p99 / margin {over_today}");
        // Once the fault left the window, both agree and the loop is closed.
        for _ in 0..2000 {
            tick(&mut s, 0.2e-3, 0.38);
        }
        assert_eq!(s.state, LatencyState::Normal);
        let share = s.share_stats().p99;
        let over_today = s.delay_stats().p99 / s.margin().unwrap();
        assert!(
            (share - over_today).abs() < 1e-9 && share < l.warn,
            "{share} {over_today}"
        );
    }

    /// A demand ramp over many buckets at 2 kHz with mu off the pre-solved 0.38, on a
    /// solver that takes 5 ms of loop time (10 periods) per solve, or never answers: every
    /// tick is judged at once (no tick waits), on the smallest known margin until its
    /// bucket's solve arrives, on the solved one after; a quiet delay keeps the loop
    /// closed throughout.
    #[test]
    fn a_demand_ramp_never_waits_for_a_solve() {
        use crate::margin::testing::DelayedSolver;
        let law = ControllerParams::default();
        let period = 0.5e-3;
        let p_ns = 500_000;
        let ticks = 4000; // 2 s: 10 -> 100 bar, 115 demand buckets
        let bar = std::f64::consts::PI * 1e-4 * 1e5;
        let demand = |k: i64| (10.0 + 90.0 * k as f64 / ticks as f64) * bar;
        for delay_ns in [5_000_000, i64::MAX] {
            let mut cache =
                MarginCache::with_solver(law.clone(), Box::new(DelayedSolver::new(delay_ns)));
            cache.presolve(0.38);
            cache.drop_backlog(); // only misses go to the solver
            let presolved: std::collections::HashSet<_> = (0..ticks)
                .flat_map(|k| (38..=42).map(move |m| MarginCache::key(demand(k), m as f64 * 0.01)))
                .filter(|key| cache.solved(*key))
                .collect();
            let mut s = LatencySupervisor::with_cache(cache, limits(), 0.38);
            let (mut stand_in, mut solved_after_delay) = (0, 0);
            let mut first_seen = std::collections::HashMap::new();
            for k in 0..ticks {
                let now = k * p_ns;
                // mu 0.42 from the first tick: the filter moves through 0.38 .. 0.42.
                let st = s.observe(0.3e-3, period, now, demand(k), Some(0.42));
                assert_eq!(st, LatencyState::Normal, "tick {k}: {:?}", s.estimate);
                let e = s.estimate.unwrap();
                let key = MarginCache::key(demand(k), s.friction());
                let t0 = *first_seen.entry(key).or_insert(now);
                if s.estimate_solved {
                    if !presolved.contains(&key) {
                        assert!(
                            now - t0 >= delay_ns,
                            "{key:?} solved before the solver answered"
                        );
                        solved_after_delay += 1;
                    }
                } else {
                    stand_in += 1;
                    assert!(!presolved.contains(&key), "{key:?}");
                    // Until then, the lower bound: never above the true margin (checked
                    // on a sample of buckets, a solve is a few ms).
                    if stand_in % 97 == 1 {
                        let exact = estimate(&law, demand(k), key.1 as f64 * 0.01).unwrap();
                        assert!(e.delay_margin <= exact.delay_margin, "{e:?} {exact:?}");
                    }
                    if delay_ns != i64::MAX {
                        assert!(now - t0 < delay_ns + p_ns, "{key:?} still missing");
                    }
                }
            }
            assert_eq!(s.window_len(), 2000);
            println!(
                "delay {delay_ns} ns: {stand_in} ticks on the stand-in, {solved_after_delay} on solved misses, {} solves asked",
                s.cache.requested
            );
            assert!(stand_in > 100, "{stand_in}");
            if delay_ns == i64::MAX {
                // Every bucket asked once, none answered.
                assert!(s.cache.requested > 100);
                assert_eq!(s.cache.pending() as u64, s.cache.requested);
            } else {
                assert!(solved_after_delay > 1000, "{solved_after_delay}");
            }
        }
    }
}
