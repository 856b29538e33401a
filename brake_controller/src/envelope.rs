//! What the brake can deliver: the supply-limited envelope of the supporting force.
//!
//! The brake pressure can never reach the supply pressure p_s: in steady state the supply
//! edge has to pass the outflow (leakage K_lecp p, damping throttle, and the tank edge while
//! it is still open), and an orifice passes flow only with a pressure drop across it. As p
//! approaches p_s the drop Δp1 = p_s - p shrinks, so
//!
//! * the spool must open further (x1 ~ Q_out / sqrt(Δp1)), which costs a tracking error
//!   c_f y, and
//! * the supply edge's flow gain V_Qy1 = Cd w1 sqrt(2 Δp1 / rho) falls while its pressure
//!   gain V_Qp1 = Q1 / (2 Δp1) grows, so the DC loop gain
//!   `L0 = K_Q k_b / (c_f K_P)` of the corrected third-order model collapses and the
//!   small-signal static gain `L0 / (1 + L0)` falls away from 1.
//!
//! The envelope is the highest pressure at which the loop still has a static gain of at least
//! [`MIN_STATIC_GAIN`] (L0 >= 9): `F_S,max(mu, alpha) = 2 mu alpha A k_pad/(k_pad + k_ret)
//! (p_s - Δp1,min - F_clear / A)` with Δp1,min the supply-edge drop that the outflow needs at
//! that gain. Above it the brake still brakes (the pressure creeps towards p_s) but no
//! longer controls the force: the demand is beyond what the supply can deliver at that mu.
//! The demand the loop can be asked for is the smaller of this and the pilot's own limit
//! ([`crate::ControllerParams::max_demand`]); see docs/model.md, "Deliverable force".

use crate::closed_loop::{BrakeLoop, SimError};
use crate::linear::{static_piston_position, OperatingPoint, ReducedModel};
use crate::valve::Feedback;
use brake_plant_sim::linkage::LinkagePose;
use brake_plant_sim::plant::PlantVector;
use serde::{Deserialize, Serialize};

/// Lowest small-signal static gain F_S / F_S,set the loop must keep inside the envelope
/// (a DC loop gain L0 of 9: a slowly varying disturbance is cut to a tenth).
pub const MIN_STATIC_GAIN: f64 = 0.9;

/// The edge of the envelope at one friction coefficient and linkage pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SupplyLimit {
    /// Highest brake pressure the loop controls at [Pa].
    pub pressure: f64,
    /// Spool position that holds it [m].
    pub spool_position: f64,
    /// Supporting force there [N].
    pub supporting_force: f64,
    /// Demand F_S,set whose steady state sits at that pressure [N]: F_S plus the spool's
    /// spring force c_f y.
    pub demand: f64,
    /// Small-signal static gain there (equals [`MIN_STATIC_GAIN`] unless the whole pressure
    /// range is better, in which case the limit is the supply pressure itself).
    pub static_gain: f64,
}

/// The demand range at one friction coefficient and pose.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DemandLimit {
    /// The pilot stage's limit [N].
    pub pilot: f64,
    /// What the supply can deliver at this mu and alpha.
    pub supply: SupplyLimit,
}

impl DemandLimit {
    /// The largest demand the loop controls [N].
    pub fn max_demand(&self) -> f64 {
        self.pilot.min(self.supply.demand)
    }
}

/// Static state of the loop held at pressure `p` [Pa]: the spool opening that balances the
/// flows, and the demand that puts the spool there. `None` if even the fully open supply
/// edge cannot feed the outflow at `p`.
fn held_at(lp: &BrakeLoop, mu: f64, pose: &LinkagePose, p: f64) -> Option<SupplyLimit> {
    let prm = lp.plant().params();
    let pt = prm.hydraulics.tank_pressure;
    let omega = prm.disc.initial_angular_velocity;
    let temp = prm.disc.initial_temperature;
    let stroke = lp.law().params().spool.stroke;
    // Net flow rises with y (supply edge opens, tank edge closes): bisection over the stroke.
    let net = |y: f64| lp.plant().flows(y, p).net();
    if net(stroke) < 0.0 {
        return None;
    }
    let (mut lo, mut hi) = (-stroke, stroke);
    if net(lo) > 0.0 {
        return None;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if net(mid) > 0.0 {
            hi = mid;
        } else {
            lo = mid;
        }
        if hi - lo < 1e-15 {
            break;
        }
    }
    let y = 0.5 * (lo + hi);
    let x = static_piston_position(lp, p - pt);
    let state = PlantVector::new(x, 0.0, p, omega, temp);
    let fs = lp.plant().supporting_force(&state, mu, 0.0, pose);
    let ff = lp.law().feedback_force(&Feedback {
        supporting_force: fs,
        pressure: p - pt,
    });
    let spool = &lp.law().params().spool;
    // Spool balance: F_set - F_bias - F_fb = c_f y; the pilot adds the bias back.
    let set_force = ff + spool.release_bias_force + spool.spring_stiffness * y;
    let demand = lp.law().demand_for_set_force(set_force);
    let op = OperatingPoint {
        demand,
        friction_coefficient: mu,
        spool_position: y,
        pressure: p,
        piston_position: x,
        supporting_force: fs,
        normal_force: lp.plant().normal_force(x, 0.0),
        pose: *pose,
    };
    let static_gain = ReducedModel::at(lp, &op).static_gain();
    Some(SupplyLimit {
        pressure: p,
        spool_position: y,
        supporting_force: fs.abs(),
        demand,
        static_gain,
    })
}

/// The supply-limited edge of the envelope at friction coefficient `mu` and `pose`.
///
/// The static gain falls monotonically as p nears p_s (V_Qy1 ~ sqrt(Δp1) shrinks, V_Qp1 ~
/// 1/Δp1 grows), so the edge is found by walking down from p_s in 0.5 % steps to the first
/// pressure that meets [`MIN_STATIC_GAIN`], then bisecting the last step.
pub fn supply_limit(lp: &BrakeLoop, mu: f64, pose: &LinkagePose) -> SupplyLimit {
    let h = &lp.plant().params().hydraulics;
    let (pt, ps) = (h.tank_pressure, h.supply_pressure);
    let ok = |p: f64| held_at(lp, mu, pose, p).filter(|s| s.static_gain >= MIN_STATIC_GAIN);
    let step = 0.005 * (ps - pt);
    let mut hi = ps;
    let mut lo = ps - step;
    let mut found = None;
    while lo > pt {
        if let Some(s) = ok(lo) {
            found = Some(s);
            break;
        }
        hi = lo;
        lo -= step;
    }
    let Some(mut best) = found else {
        // Nowhere above tank pressure does the loop reach the gain: nothing is deliverable
        // under control.
        return SupplyLimit {
            pressure: pt,
            spool_position: 0.0,
            supporting_force: 0.0,
            demand: 0.0,
            static_gain: 0.0,
        };
    };
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        match ok(mid) {
            Some(s) => {
                best = s;
                lo = mid;
            }
            None => hi = mid,
        }
        if hi - lo < 1.0 {
            break;
        }
    }
    best
}

/// The demand range of `lp` at friction coefficient `mu`, suspension travel `dy` [m] and
/// arm-length change `dx` [m].
pub fn demand_limit(
    lp: &mut BrakeLoop,
    mu: f64,
    dy: f64,
    dx: f64,
) -> Result<DemandLimit, SimError> {
    let pose = lp.pose(dy, dx, 0.0)?;
    Ok(DemandLimit {
        pilot: lp.law().params().max_demand(),
        supply: supply_limit(lp, mu, &pose),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ControllerParams;
    use brake_plant_sim::PlantParams;

    fn default_loop() -> BrakeLoop {
        BrakeLoop::new(PlantParams::default(), ControllerParams::default()).unwrap()
    }

    /// The pilot limit follows the supply envelope at nominal friction and geometry: every
    /// demand the pilot can set at mu0 = 0.38 is deliverable, and the limit is not far
    /// inside (within 3 %), so the pilot does not throw away supply headroom either.
    #[test]
    fn pilot_limit_sits_just_inside_the_nominal_envelope() {
        let mut lp = default_loop();
        let l = demand_limit(&mut lp, 0.38, 0.0, 0.0).unwrap();
        assert!(l.pilot <= l.supply.demand, "{l:?}");
        assert!(l.pilot > 0.97 * l.supply.demand, "{l:?}");
        assert_eq!(l.max_demand(), l.pilot);
    }

    /// The edge scales with mu alpha: F_S,max = k_b (A (p_s - dp_min) - k_ret s0) with dp_min
    /// a few bar, so halving mu roughly halves it (not exactly: dp_min depends on k_b too).
    #[test]
    fn supply_limit_scales_with_friction_and_stays_below_supply() {
        let mut lp = default_loop();
        let lo = demand_limit(&mut lp, 0.25, 0.0, 0.0).unwrap().supply;
        let hi = demand_limit(&mut lp, 0.50, 0.0, 0.0).unwrap().supply;
        let ratio = hi.supporting_force / lo.supporting_force;
        assert!((1.9..2.1).contains(&ratio), "ratio {ratio}");
        let alpha = lp.pose(0.0, 0.0, 0.0).unwrap().alpha;
        let ps = lp.plant().params().hydraulics.supply_pressure;
        let k = lp.plant().params().caliper.clone();
        for (mu, s) in [(0.25, lo), (0.50, hi)] {
            // A few bar of drop across the supply edge (1-10 bar), gain exactly at the edge.
            assert!(s.pressure < ps - 1e5 && s.pressure > ps - 10e5, "{s:?}");
            assert!((s.static_gain - MIN_STATIC_GAIN).abs() < 1e-6, "{s:?}");
            // Closed form of the edge from the static piston balance.
            let cg = k.pad_stiffness / (k.pad_stiffness + k.return_spring_stiffness);
            let f = 2.0
                * mu
                * alpha
                * cg
                * (k.piston_area() * s.pressure
                    - k.return_spring_stiffness * k.running_clearance
                    - k.return_spring_preload);
            assert!((f - s.supporting_force).abs() < 1e-6 * f, "{f} vs {s:?}");
        }
    }
}
