//! Delay margins at operating points, solved off the loop. A solve of the model takes a
//! few ms (more than a period at 1-2 kHz), so the real-time loop never waits for one: the
//! [`MarginCache`] answers every lookup at once, from the solved bucket or, on a miss, with
//! a conservative stand-in, and hands the miss to a [`MarginSolver`]. Lockstep and tests
//! use [`SyncSolver`] (solves inside `submit`: reproducible, the old behaviour), the
//! real-time shell a [`ThreadSolver`] (a worker thread behind a bounded channel).
//!
//! **The stand-in on a miss** is a lower bound of the margin, with the feedforward spool
//! of the nearest solved bucket. The smaller margin is the safe side: judged against it a
//! delay falls back earlier, never later; the fallback it may cause is the documented safe
//! state (the feedforward spool), and it lasts only until the solve arrives (a few ms,
//! under 1 % of the supervisor's window at 1-2 kHz, so on its own it does not open the
//! loop unless the delay is really near that bound). The nearest bucket's margin would be
//! optimistic when mu rises (at 100 bar 4.76 ms at mu 0.38, 1.29 ms at 0.45). The bound
//! uses that the margin falls as mu rises at every demand: the smallest known margin at
//! the miss's mu or above, near its demand ([`MarginCache::get`]); the start pre-solves
//! the largest plausible mu (0.6) on a coarse demand grid, so there always is one. The
//! spool has to fit the demand, so it comes from the nearest solved bucket (the miss
//! itself is solved first, ahead of the nominal mu's range that the start queues).

use brake_controller::closed_loop::{BrakeLoop, LoopInputs};
use brake_controller::friction_estimate::PLAUSIBLE_FRICTION;
use brake_controller::linear::analyse;
use brake_controller::valve::ControllerParams;
use brake_plant_sim::PlantParams;
use std::collections::{HashMap, VecDeque};
use std::sync::mpsc;
use std::sync::Arc;

/// Delay margin and feedforward spool position of the nominal plant at one demand and
/// friction coefficient.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatingEstimate {
    /// [N]
    pub demand: f64,
    /// [1]
    pub friction_coefficient: f64,
    /// [s]
    pub delay_margin: f64,
    /// [m]
    pub feedforward_spool: f64,
}

/// Solves the nominal plant (default parameters, friction coefficient `mu`) at `demand`
/// for its delay margin and the steady-state spool position.
/// Solves the nominal plant (default parameters, friction coefficient `mu`) at `demand`
/// for its delay margin and the steady-state spool position (about 4 ms optimised).
pub fn estimate(law: &ControllerParams, demand: f64, mu: f64) -> Option<OperatingEstimate> {
    let mut lp = BrakeLoop::new(PlantParams::default(), law.clone()).ok()?;
    let r = analyse(&mut lp, &LoopInputs::constant(demand, mu)).ok()?;
    let dm = r.full_margins.delay_margin;
    dm.is_finite().then_some(OperatingEstimate {
        demand,
        friction_coefficient: mu,
        delay_margin: dm,
        feedforward_spool: r.operating_point.spool_position,
    })
}

/// Relative width of a demand bucket of the cache: estimates within it are shared.
const DEMAND_BUCKET: f64 = 0.02;
/// Width of a friction bucket [1].
const FRICTION_BUCKET: f64 = 0.01;
/// Entries kept before the unpinned ones are dropped (a sweep over all demands and
/// plausible mu is about 250 x 40 entries).
const CACHE_CAP: usize = 16_384;
/// Smallest demand pre-solved [N] (0.3 bar of set pressure: below, the pads are barely on).
const PRESOLVE_MIN_DEMAND: f64 = 10.0;
/// Demand buckets between two solved at start (4 x 2 % = 8 % of demand).
const PRESOLVE_STRIDE: usize = 4;

/// A bucket: (demand index on a log scale of 2 % steps, mu in 0.01 steps).
pub type BucketKey = (i64, i64);

/// One solve asked of a [`MarginSolver`].
#[derive(Debug, Clone)]
pub struct SolveRequest {
    /// Which law the result belongs to; a result of an older one is dropped.
    pub generation: u64,
    pub law: Arc<ControllerParams>,
    pub key: BucketKey,
    /// [N]
    pub demand: f64,
    /// [1]
    pub mu: f64,
}

/// A finished solve; `estimate` is `None` when the model has no margin there.
#[derive(Debug, Clone)]
pub struct SolveResult {
    pub generation: u64,
    pub key: BucketKey,
    pub estimate: Option<OperatingEstimate>,
}

/// Where margin solves run. Neither call may block: `submit` returns `false` when the
/// solver cannot take the request now (it is asked again later), `poll` returns a finished
/// solve or `None`. `now_ns` is the loop's clock, for solvers that model time (tests).
pub trait MarginSolver: Send + std::fmt::Debug {
    fn submit(&mut self, req: SolveRequest, now_ns: i64) -> bool;
    fn poll(&mut self, now_ns: i64) -> Option<SolveResult>;
}

/// Solves inside `submit`: the result is there at the next `poll`, so a lookup is answered
/// exactly and reproducibly (lockstep, where no supervisor runs, and tests).
#[derive(Debug, Default)]
pub struct SyncSolver {
    done: VecDeque<SolveResult>,
}

impl MarginSolver for SyncSolver {
    fn submit(&mut self, req: SolveRequest, _now_ns: i64) -> bool {
        self.done.push_back(solve(&req));
        true
    }
    fn poll(&mut self, _now_ns: i64) -> Option<SolveResult> {
        self.done.pop_front()
    }
}

fn solve(req: &SolveRequest) -> SolveResult {
    SolveResult {
        generation: req.generation,
        key: req.key,
        estimate: estimate(&req.law, req.demand, req.mu),
    }
}

/// Requests the worker queue holds before `submit` says "later": short, so that a miss,
/// which goes before the background backlog in the cache, waits for at most this many
/// solves (4 ms each) ahead of it.
const WORKER_QUEUE: usize = 2;

/// Solves on a worker thread of its own, fed through a bounded channel; results come back
/// through a channel polled without waiting. The thread ends when the solver is dropped.
/// Create it before the loop thread takes a real-time priority: the worker inherits the
/// creating thread's scheduling and must not compete with the loop; it runs at nice 19.
#[derive(Debug)]
pub struct ThreadSolver {
    requests: mpsc::SyncSender<SolveRequest>,
    results: mpsc::Receiver<SolveResult>,
}

impl ThreadSolver {
    pub fn spawn() -> std::io::Result<Self> {
        let (requests, rx) = mpsc::sync_channel::<SolveRequest>(WORKER_QUEUE);
        let (tx, results) = mpsc::channel();
        std::thread::Builder::new()
            .name("margin-solver".into())
            .spawn(move || {
                // Nice 19: the solves (4 ms each, ~1.3 s of backlog after a start) must not
                // take CPU from the loop threads of a loaded host; a slow answer only keeps
                // the safe stand-in longer.
                // SAFETY: setpriority(2) on the calling thread (who = 0; per thread on Linux).
                unsafe {
                    libc::setpriority(libc::PRIO_PROCESS, 0, 19);
                }
                for req in rx {
                    if tx.send(solve(&req)).is_err() {
                        break;
                    }
                }
            })?;
        Ok(Self { requests, results })
    }
}

impl MarginSolver for ThreadSolver {
    fn submit(&mut self, req: SolveRequest, _now_ns: i64) -> bool {
        self.requests.try_send(req).is_ok()
    }
    fn poll(&mut self, _now_ns: i64) -> Option<SolveResult> {
        self.results.try_recv().ok()
    }
}

/// What a lookup answered.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lookup {
    pub estimate: OperatingEstimate,
    /// `true`: solved at this bucket; `false`: the conservative stand-in of a miss.
    pub solved: bool,
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    estimate: Option<OperatingEstimate>,
    /// Pre-solved: kept when the cache is trimmed.
    pinned: bool,
}

/// Estimates cached by quantised operating point (2 % of demand, 0.01 of mu), each bucket
/// solved once by the solver, at the bucket's mu; a lookup never waits for a solve.
#[derive(Debug)]
pub struct MarginCache {
    law: Arc<ControllerParams>,
    generation: u64,
    solver: Box<dyn MarginSolver>,
    map: HashMap<BucketKey, Entry>,
    /// Asked of the solver, not back yet, and whether to pin the result.
    pending: HashMap<BucketKey, bool>,
    /// Wanted, not yet taken by the solver: (key, demand, pinned); misses go first.
    backlog: VecDeque<(BucketKey, f64, bool)>,
    /// Smallest margin solved [s].
    min_margin: Option<f64>,
    /// Lookups answered by the stand-in, solves requested.
    pub misses: u64,
    pub requested: u64,
}

impl MarginCache {
    /// A cache solving synchronously (lockstep, tests).
    pub fn new(law: ControllerParams) -> Self {
        Self::with_solver(law, Box::<SyncSolver>::default())
    }

    pub fn with_solver(law: ControllerParams, solver: Box<dyn MarginSolver>) -> Self {
        Self {
            law: Arc::new(law),
            generation: 0,
            solver,
            map: HashMap::new(),
            pending: HashMap::new(),
            backlog: VecDeque::new(),
            min_margin: None,
            misses: 0,
            requested: 0,
        }
    }

    /// Starts again for a new law, keeping the solver (results of the old law that are
    /// still under way are dropped when they arrive); `false` (cache kept) for the same law.
    pub fn relaw(&mut self, law: ControllerParams) -> bool {
        if *self.law == law {
            return false;
        }
        self.law = Arc::new(law);
        self.generation += 1;
        self.map.clear();
        self.pending.clear();
        self.backlog.clear();
        self.min_margin = None;
        true
    }

    pub fn key(demand: f64, mu: f64) -> BucketKey {
        let d = (demand.max(1.0).ln() / DEMAND_BUCKET.ln_1p()).round() as i64;
        (d, (mu / FRICTION_BUCKET).round() as i64)
    }

    /// The demand buckets from [`PRESOLVE_MIN_DEMAND`] to the law's largest demand [N].
    fn demand_range(&self) -> Vec<f64> {
        let max = self.law.max_demand().max(PRESOLVE_MIN_DEMAND);
        let (lo, _) = Self::key(PRESOLVE_MIN_DEMAND, 0.0);
        let (hi, _) = Self::key(max, 0.0);
        (lo..=hi)
            .map(|d| (d as f64 * DEMAND_BUCKET.ln_1p()).exp().min(max))
            .collect()
    }

    /// At start, before the loop runs: solves here every [`PRESOLVE_STRIDE`]th demand
    /// bucket of the range at the largest plausible mu (the bound every stand-in rests on,
    /// see [`Self::get`]), and queues for the solver the same grid at the nominal `mu0`,
    /// then the rest of `mu0`'s buckets. All of `mu0`'s 312 buckets here took 1.2 s (4 ms
    /// a solve): too long for a start (a restarted controller should be back within 1 s);
    /// the bound's 79 took 0.72 s in a node on a loaded host. Returns the number solved
    /// here.
    pub fn presolve(&mut self, mu0: f64) -> usize {
        let demands = self.demand_range();
        let coarse = |i: usize| i % PRESOLVE_STRIDE == 0 || i + 1 == demands.len();
        let mut n = 0;
        for (_, &demand) in demands.iter().enumerate().filter(|(i, _)| coarse(*i)) {
            let key = Self::key(demand, PLAUSIBLE_FRICTION.1);
            let e = estimate(&self.law, demand, key.1 as f64 * FRICTION_BUCKET);
            self.insert(key, e, true);
            n += 1;
        }
        let (first, rest): (Vec<_>, Vec<_>) =
            demands.iter().enumerate().partition(|(i, _)| coarse(*i));
        for (_, &demand) in first.into_iter().chain(rest) {
            self.backlog
                .push_back((Self::key(demand, mu0), demand, true));
        }
        n
    }

    /// After a reconfigure: solves the bucket of (`demand`, `mu`) and the worst-case
    /// mu's coarse grid here (that stand-in must exist at once), and queues the rest of
    /// `mu`'s range for the solver.
    pub fn presolve_in_background(&mut self, demand: f64, mu: f64) {
        if demand > 0.0 && demand.is_finite() && mu.is_finite() {
            let key = Self::key(demand, mu);
            let e = estimate(&self.law, demand, key.1 as f64 * FRICTION_BUCKET);
            self.insert(key, e, true);
        }
        let demands = self.demand_range();
        for (i, &d) in demands.iter().enumerate() {
            if i % PRESOLVE_STRIDE == 0 || i + 1 == demands.len() {
                let key = Self::key(d, PLAUSIBLE_FRICTION.1);
                let e = estimate(&self.law, d, key.1 as f64 * FRICTION_BUCKET);
                self.insert(key, e, true);
            }
            let key = Self::key(d, mu);
            if !self.map.contains_key(&key) {
                self.backlog.push_back((key, d, true));
            }
        }
    }

    /// The stand-in margin for `key` [s]: the smallest known at this mu bucket or above,
    /// within one pre-solve stride of demand buckets either side. The margin falls as mu
    /// rises at every demand (0.2-0.6, `margin_landscape`, and a test over the grid), so
    /// a known margin at a higher mu bounds it from below; the demand neighbourhood covers
    /// its variation between the pre-solved demands. Else the smallest known at all.
    fn bound(&self, key: BucketKey) -> Option<f64> {
        let top = (PLAUSIBLE_FRICTION.1 / FRICTION_BUCKET).round() as i64;
        let stride = PRESOLVE_STRIDE as i64;
        let mut best: Option<f64> = None;
        for d in key.0 - stride..=key.0 + stride {
            for m in key.1..=top.max(key.1) {
                if let Some(e) = self.map.get(&(d, m)).and_then(|e| e.estimate) {
                    best = Some(best.map_or(e.delay_margin, |b| b.min(e.delay_margin)));
                }
            }
        }
        best.or(self.min_margin)
    }

    fn insert(&mut self, key: BucketKey, estimate: Option<OperatingEstimate>, pinned: bool) {
        if self.map.len() >= CACHE_CAP {
            self.map.retain(|_, e| e.pinned);
            self.min_margin = None;
            for e in self.map.values().filter_map(|e| e.estimate) {
                self.min_margin = Some(
                    self.min_margin
                        .map_or(e.delay_margin, |m: f64| m.min(e.delay_margin)),
                );
            }
        }
        if let Some(e) = estimate {
            self.min_margin = Some(
                self.min_margin
                    .map_or(e.delay_margin, |m| m.min(e.delay_margin)),
            );
        }
        self.map.insert(key, Entry { estimate, pinned });
    }

    /// Takes the solver's finished solves and feeds it the backlog, without waiting.
    pub fn pump(&mut self, now_ns: i64) {
        self.take_results(now_ns);
        if self.feed(now_ns) {
            // A synchronous solver has answered already: in the same lookup.
            self.take_results(now_ns);
        }
    }

    fn take_results(&mut self, now_ns: i64) {
        while let Some(r) = self.solver.poll(now_ns) {
            if r.generation != self.generation {
                continue;
            }
            let pinned = self.pending.remove(&r.key).unwrap_or(false);
            self.insert(r.key, r.estimate, pinned);
        }
    }

    /// Hands the backlog to the solver while it takes requests; `true` if it took any.
    fn feed(&mut self, now_ns: i64) -> bool {
        let mut fed = false;
        while let Some(&(key, demand, pinned)) = self.backlog.front() {
            if self.map.contains_key(&key) || self.pending.contains_key(&key) {
                self.backlog.pop_front();
                continue;
            }
            let req = SolveRequest {
                generation: self.generation,
                law: self.law.clone(),
                key,
                demand,
                mu: key.1 as f64 * FRICTION_BUCKET,
            };
            if !self.solver.submit(req, now_ns) {
                break;
            }
            self.backlog.pop_front();
            self.requested += 1;
            self.pending.insert(key, pinned);
            fed = true;
        }
        fed
    }

    /// The estimate at (`demand` [N], `mu`) at loop time `now_ns`; `None` for no demand,
    /// no solution, or nothing solved yet. Never waits for a solve.
    pub fn get(&mut self, demand: f64, mu: f64, now_ns: i64) -> Option<Lookup> {
        if !(demand > 0.0 && demand.is_finite() && mu.is_finite()) {
            return None;
        }
        let key = Self::key(demand, mu);
        self.pump(now_ns);
        if !self.map.contains_key(&key) && !self.pending.contains_key(&key) {
            // A miss goes before the backlog of a reconfigure.
            self.backlog.retain(|b| b.0 != key);
            self.backlog.push_front((key, demand, false));
            self.pump(now_ns);
        }
        if let Some(e) = self.map.get(&key) {
            return e.estimate.map(|estimate| Lookup {
                estimate,
                solved: true,
            });
        }
        self.misses += 1;
        let near = self.nearest(key)?;
        Some(Lookup {
            estimate: OperatingEstimate {
                demand,
                friction_coefficient: mu,
                delay_margin: self.bound(key)?,
                feedforward_spool: near.feedforward_spool,
            },
            solved: false,
        })
    }

    /// The solved estimate nearest to `key`: the same demand at the nearest mu first
    /// (the spool depends mostly on the demand), else the nearest by bucket distance.
    fn nearest(&self, key: BucketKey) -> Option<OperatingEstimate> {
        let at = |k: BucketKey| self.map.get(&k).and_then(|e| e.estimate);
        for j in 0..=60 {
            if let Some(e) = at((key.0, key.1 - j)).or_else(|| at((key.0, key.1 + j))) {
                return Some(e);
            }
        }
        self.map
            .iter()
            .filter_map(|(k, e)| e.estimate.map(|e| (k, e)))
            .min_by_key(|(k, _)| (k.0 - key.0).abs() * 1000 + (k.1 - key.1).abs())
            .map(|(_, e)| e)
    }

    /// Drops what is queued for the solver (tests: only misses go to it).
    #[cfg(test)]
    pub(crate) fn drop_backlog(&mut self) {
        self.backlog.clear();
    }

    /// Whether the bucket `key` is solved (with or without a margin).
    pub fn solved(&self, key: BucketKey) -> bool {
        self.map.contains_key(&key)
    }

    /// Solves requested but not back yet.
    pub fn pending(&self) -> usize {
        self.pending.len() + self.backlog.len()
    }
}

/// Test solvers: one that answers after a delay on the loop's clock, one that never does.
#[cfg(test)]
pub(crate) mod testing {
    use super::*;

    /// Solves at `submit` but hands the result out only `delay_ns` of loop time later: a
    /// slow solver, in time as a parameter. `delay_ns = i64::MAX`: never.
    #[derive(Debug)]
    pub struct DelayedSolver {
        pub delay_ns: i64,
        queue: VecDeque<(i64, SolveResult)>,
        pub submitted: Vec<BucketKey>,
    }

    impl DelayedSolver {
        pub fn new(delay_ns: i64) -> Self {
            Self {
                delay_ns,
                queue: VecDeque::new(),
                submitted: Vec::new(),
            }
        }
    }

    impl MarginSolver for DelayedSolver {
        fn submit(&mut self, req: SolveRequest, now_ns: i64) -> bool {
            self.submitted.push(req.key);
            if self.delay_ns != i64::MAX {
                self.queue
                    .push_back((now_ns.saturating_add(self.delay_ns), solve(&req)));
            }
            true
        }
        fn poll(&mut self, now_ns: i64) -> Option<SolveResult> {
            if self.queue.front().is_some_and(|(t, _)| *t <= now_ns) {
                self.queue.pop_front().map(|(_, r)| r)
            } else {
                None
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testing::DelayedSolver;
    use super::*;

    const MU0: f64 = 0.38;

    /// The pre-solve at start solves a coarse grid here and leaves the rest of the
    /// nominal mu's range to the solver; its time decides whether a start may wait for it
    /// (brief: under about 1 s).
    #[test]
    fn presolve_covers_the_demand_range_at_nominal_mu() {
        let law = ControllerParams::default();
        let mut c = MarginCache::new(law.clone());
        let t = std::time::Instant::now();
        let n = c.presolve(MU0);
        let here = t.elapsed().as_secs_f64();
        let backlog = c.pending();
        let t = std::time::Instant::now();
        c.pump(0);
        println!(
            "presolve: {n} solves here in {here:.3} s, then {backlog} by the solver in {:.3} s; smallest {:?} s",
            t.elapsed().as_secs_f64(),
            c.min_margin
        );
        assert!(n > 70 && backlog > 300, "{n} {backlog}");
        assert_eq!(c.pending(), 0);
        // Every demand of the range is then answered solved.
        for bar in [1.0, 10.0, 50.0, 100.0, 0.999 * law.max_demand() / 31.4159] {
            let l = c.get(bar * 31.4159, MU0, 0).unwrap();
            assert!(l.solved, "{bar} bar: {l:?}");
        }
        assert_eq!(c.misses, 0);
    }

    /// What the stand-in rests on: at every demand the margin falls as mu rises.
    #[test]
    fn the_margin_falls_as_mu_rises() {
        let law = ControllerParams::default();
        for bar in [
            5.0, 10.0, 30.0, 50.0, 70.0, 90.0, 100.0, 110.0, 130.0, 149.0,
        ] {
            let mut last = f64::INFINITY;
            for mu in [0.2, 0.25, 0.3, 0.34, 0.38, 0.42, 0.45, 0.5, 0.55, 0.6] {
                let m = estimate(&law, bar * 31.4159, mu).map_or(f64::INFINITY, |e| e.delay_margin);
                assert!(m <= last, "{bar} bar, mu {mu}: {m} after {last}");
                last = m;
            }
        }
    }

    /// A miss answers at once with a lower bound of the margin and the nearest bucket's
    /// spool, asks the solver once, and the solved value replaces the stand-in when it
    /// arrives.
    #[test]
    fn a_miss_is_answered_conservatively_until_the_solve_arrives() {
        let law = ControllerParams::default();
        let mut c = MarginCache::with_solver(law.clone(), Box::new(DelayedSolver::new(5_000_000)));
        c.presolve(MU0);
        c.drop_backlog(); // only the misses below go to the solver
        for (bar, mu) in [
            (100.0, 0.45),
            (50.0, 0.42),
            (12.0, 0.55),
            (130.0, 0.3),
            (70.0, 0.6),
        ] {
            let demand = bar * 31.4159;
            let exact = estimate(
                &law,
                demand,
                (mu / FRICTION_BUCKET).round() * FRICTION_BUCKET,
            );
            let asked = c.requested;
            let miss = c.get(demand, mu, 0).unwrap();
            assert!(!miss.solved, "{bar} {mu}");
            if let Some(exact) = exact {
                assert!(
                    miss.estimate.delay_margin <= exact.delay_margin,
                    "{miss:?} {exact:?}"
                );
            }
            // Asked once, however often it is looked up meanwhile.
            for t in 1..10 {
                assert!(!c.get(demand, mu, t * 500_000).unwrap().solved);
            }
            assert_eq!(c.requested, asked + 1);
            let solved = c.get(demand, mu, 5_000_000);
            assert_eq!(solved.map(|l| l.estimate), exact);
            c.relaw(law.clone()); // same law: kept
            c.map.retain(|_, e| e.pinned);
        }
    }

    /// The worker thread solves what it is given and the loop side only polls.
    #[test]
    fn the_thread_solver_delivers() {
        let law = ControllerParams::default();
        let mut c = MarginCache::with_solver(law.clone(), Box::new(ThreadSolver::spawn().unwrap()));
        assert!(
            c.get(1570.8, MU0, 0).is_none(),
            "nothing known yet: no stand-in"
        );
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
        let got = loop {
            if let Some(l) = c.get(1570.8, MU0, 0).filter(|l| l.solved) {
                break l;
            }
            assert!(std::time::Instant::now() < deadline, "no result in 30 s");
            std::thread::sleep(std::time::Duration::from_millis(1));
        };
        assert_eq!(Some(got.estimate), estimate(&law, 1570.8, MU0));
        assert_eq!(c.requested, 1);
        // A new law drops what the old one solved and results still under way.
        let mut other = law.clone();
        other.spool.max_set_pressure *= 0.99;
        assert!(c.relaw(other));
        assert!(!c.relaw(c.law.as_ref().clone()));
        assert_eq!(c.pending(), 0);
    }

    #[test]
    #[ignore = "prints the margin over demand and mu (a few s)"]
    fn margin_landscape() {
        let law = ControllerParams::default();
        for mu in [0.2, 0.3, 0.38, 0.42, 0.45, 0.5, 0.6] {
            let row: Vec<String> = [5.0, 10.0, 20.0, 30.0, 50.0, 70.0, 100.0, 120.0, 149.0]
                .iter()
                .map(|bar| {
                    estimate(&law, bar * 31.4159, mu)
                        .map_or("-".into(), |e| format!("{:.2}", e.delay_margin * 1e3))
                })
                .collect();
            println!("mu {mu}: {}", row.join(" "));
        }
    }
}
