//! Feedback-latency supervision for real-time mode. The networked loop tolerates only the
//! delay margin (phase margin / crossover, a few ms) of transport delay in the F_S path.
//! The controller measures the age of the F_S it acts on, adds the hold of one exchange
//! period, compares the peak with the delay margin at the current operating point, warns,
//! and falls back before the loop can go unstable.
//!
//! **Safe fallback:** the spool is held at the model's feedforward position for the demand
//! (the steady-state spool position of the nominal plant at that demand). The pressure
//! circuit with a fixed spool is stable on its own, so the brake keeps a force close to
//! the demand at nominal mu, like a conventional brake, whatever the latency. The loop
//! closes again when the peak delay stays under the recovery fraction for one second.

use brake_controller::closed_loop::{BrakeLoop, LoopInputs};
use brake_controller::linear::analyse;
use brake_controller::valve::ControllerParams;
use brake_plant_sim::PlantParams;

/// Supervision state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LatencyState {
    Normal,
    Warning,
    Fallback,
}

/// Thresholds as fractions of the delay margin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatencyLimits {
    pub warn: f64,
    pub fallback: f64,
    pub recover: f64,
}

/// Delay margin and feedforward spool position of the nominal plant at one demand.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatingEstimate {
    pub demand: f64,
    /// [s]
    pub delay_margin: f64,
    /// [m]
    pub feedforward_spool: f64,
}

/// Solves the nominal plant (default parameters, mu0) at `demand` for its delay margin
/// and the steady-state spool position.
pub fn estimate(law: &ControllerParams, demand: f64, mu0: f64) -> Option<OperatingEstimate> {
    let mut lp = BrakeLoop::new(PlantParams::default(), law.clone()).ok()?;
    let r = analyse(&mut lp, &LoopInputs::constant(demand, mu0)).ok()?;
    let dm = r.full_margins.delay_margin;
    dm.is_finite().then_some(OperatingEstimate {
        demand,
        delay_margin: dm,
        feedforward_spool: r.operating_point.spool_position,
    })
}

#[derive(Debug, Clone)]
pub struct LatencySupervisor {
    limits: LatencyLimits,
    law: ControllerParams,
    mu0: f64,
    pub estimate: Option<OperatingEstimate>,
    /// Peak tracker of the effective delay [s], decaying with a 0.2 s time constant.
    peak: f64,
    last_ns: Option<i64>,
    calm_since_ns: Option<i64>,
    pub state: LatencyState,
    pub last_delay: f64,
}

impl LatencySupervisor {
    pub fn new(law: ControllerParams, limits: LatencyLimits, mu0: f64) -> Self {
        Self {
            limits,
            law,
            mu0,
            estimate: None,
            peak: 0.0,
            last_ns: None,
            calm_since_ns: None,
            state: LatencyState::Normal,
            last_delay: 0.0,
        }
    }

    /// The operating estimate for `demand`, recomputed when the demand moved by over 5 %.
    pub fn estimate_for(&mut self, demand: f64) -> Option<OperatingEstimate> {
        let stale = match self.estimate {
            None => true,
            Some(e) => (demand - e.demand).abs() > 0.05 * e.demand.max(10.0),
        };
        if stale && demand > 0.0 {
            if let Some(e) = estimate(&self.law, demand, self.mu0) {
                self.estimate = Some(e);
            }
        }
        self.estimate
    }

    /// Feeds one step's effective delay [s] at time `now_ns`; returns the new state.
    pub fn observe(&mut self, delay: f64, now_ns: i64, demand: f64) -> LatencyState {
        self.last_delay = delay;
        let dt = self.last_ns.map_or(0.0, |l| (now_ns - l) as f64 * 1e-9);
        self.last_ns = Some(now_ns);
        self.peak = delay.max(self.peak * (-dt / 0.2).exp());
        let Some(e) = self.estimate_for(demand) else {
            return self.state;
        };
        let ratio = self.peak / e.delay_margin;
        self.state = if ratio >= self.limits.fallback
            || (self.state == LatencyState::Fallback && !self.calm(ratio, now_ns))
        {
            LatencyState::Fallback
        } else if ratio >= self.limits.warn {
            LatencyState::Warning
        } else {
            LatencyState::Normal
        };
        if ratio >= self.limits.recover {
            self.calm_since_ns = None;
        }
        self.state
    }

    fn calm(&mut self, ratio: f64, now_ns: i64) -> bool {
        if ratio >= self.limits.recover {
            return false;
        }
        let since = *self.calm_since_ns.get_or_insert(now_ns);
        now_ns - since >= 1_000_000_000
    }

    pub fn peak(&self) -> f64 {
        self.peak
    }
}
