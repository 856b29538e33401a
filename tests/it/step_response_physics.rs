//! Fig. 9a step dynamics checked against bands derived from the model's own physics, not
//! against a recording of its output (the golden file only detects change).
//!
//! For every step of the fig. 9a schedule between loaded levels:
//!
//! * **Rise time, lower bound (flow limit).** F_S moves only as fast as the open metering
//!   edge can fill (or drain) the chamber. Between 10 % and 90 % of a step of size ΔF_S the
//!   chamber takes up the volume 0.8 C_H ΔF_S / k_b (C_H the capacity incl. pad compliance,
//!   k_b = dF_S/dp). The most the edge can pass is its flow with the spool on the end stop
//!   (the stroke, which the rigid stop keeps, plus the underlap) across
//!   the largest pressure drop the step sees (rise: p_s - p_from; fall: p_from - p_t, plus
//!   throttle and leakage). F_S carries the pad damping force d_pad x' as well, which can
//!   lead the elastic part by at most 2 mu alpha d_pad Q_max / A; that lead is taken off the
//!   80 % at both crossings. No valve can beat this bound.
//! * **Settling, upper bound (flow limit + linear tail).** After slewing at no less than
//!   the flow of the edge opened by the linear range's spool travel across the smallest drop
//!   of the step, the loop is linear: the error decays at least as fast as
//!   exp(-sigma t), sigma the slowest closed-loop pole of the full linearisation at the
//!   target. 2 % of the step is reached within slew + ln(50 / sqrt(1 - zeta^2)) / sigma
//!   (envelope of a pole pair of damping zeta, residue up to 1). Factor 2 on the slew for the
//!   deceleration as the spool leaves the stop.
//! * **Overshoot, upper bound.** Saturated slewing only takes energy out of the approach,
//!   so a large step overshoots no more than the linearised loop's own step response does:
//!   its dominant pole pair gives exp(-pi zeta / sqrt(1 - zeta^2)).
//! * **Steady-state error**: c_f y at the target, the spring force the spool needs to stay
//!   open, computed from the operating point, must match within 0.05 % of the demand.

use brake_analysis::experiments::{steps, STEP_SCHEDULE_BAR};
use brake_controller::closed_loop::LoopInputs;
use brake_controller::linear::{operating_point, FullLinearisation, ReducedModel};
use brake_controller::valve::ControlMode;
use brake_system_tests::setup;

#[test]
fn step_dynamics_stay_inside_physical_bands() {
    let s = setup();
    let result = steps(&s).unwrap();
    let mut lp = s.build(ControlMode::Hydromechanical).unwrap();
    let prm = lp.plant().params().clone();
    let spool = lp.law().params().spool.clone();
    let (h, e, k) = (&prm.hydraulics, &prm.metering_edges, &prm.caliper);
    let area = k.piston_area();
    let rho = h.oil_density;
    let orifice = |cd_area: f64, dp: f64| cd_area * (2.0 * dp.max(0.0) / rho).sqrt();
    let mut checked = 0;
    for (i, m) in result.steps.iter().enumerate() {
        let from = STEP_SCHEDULE_BAR[i].1;
        let to = STEP_SCHEDULE_BAR[i + 1].1;
        if from == 0.0 || to == 0.0 {
            // Steps from or to release include the clearance take-up and the release
            // bias; they are covered by steady_state_tracking and the golden file.
            continue;
        }
        let (d_from, d_to) = (s.demand_for_bar(from), s.demand_for_bar(to));
        let op_from = operating_point(&mut lp, &LoopInputs::constant(d_from, s.mu0)).unwrap();
        let op_to = operating_point(&mut lp, &LoopInputs::constant(d_to, s.mu0)).unwrap();
        let red = ReducedModel::at(&lp, &op_to);
        let (c_h, k_b) = (red.capacity, red.output_gain);
        let dfs = (op_to.supporting_force - op_from.supporting_force).abs();
        let volume = c_h * dfs / k_b;
        let rising = to > from;
        let (p_lo, p_hi) = (
            op_from.pressure.min(op_to.pressure),
            op_from.pressure.max(op_to.pressure),
        );
        let (q_max, q_min) = if rising {
            let cd_w = e.discharge_coefficient * e.supply_edge_width;
            (
                orifice(
                    cd_w * (spool.stroke + e.supply_edge_underlap),
                    h.supply_pressure - p_lo,
                ),
                orifice(
                    cd_w * (spool.stroke + e.supply_edge_underlap),
                    h.supply_pressure - p_hi,
                ),
            )
        } else {
            let cd_w = e.discharge_coefficient * e.tank_edge_width;
            let thr = h.throttle_discharge_coefficient * h.throttle_area();
            let out = |open: f64, p: f64| {
                orifice(cd_w * open, p - h.tank_pressure)
                    + orifice(thr, p - h.tank_pressure)
                    + h.leakage_coefficient * (p - h.tank_pressure)
            };
            (
                out(spool.stroke + e.tank_edge_underlap, p_hi),
                out(spool.stroke + e.tank_edge_underlap, p_lo),
            )
        };
        let lead = 2.0 * s.mu0 * op_to.pose.alpha * k.pad_damping * q_max / area / dfs;
        let rise_min_ms = (0.8 - 2.0 * lead) * volume / q_max * 1e3;
        let poles = FullLinearisation::at(&lp, &op_to).poles();
        let slowest = poles.iter().map(|p| -p.re).fold(f64::INFINITY, f64::min);
        let pair = poles
            .iter()
            .filter(|p| p.im > 0.0)
            .min_by(|a, b| (-a.re).total_cmp(&-b.re))
            .copied();
        let zeta = pair.map_or(1.0, |p| -p.re / p.norm());
        let overshoot_max = if zeta < 1.0 {
            100.0 * (-std::f64::consts::PI * zeta / (1.0 - zeta * zeta).sqrt()).exp()
        } else {
            0.0
        };
        let slew_max_ms = 2.0 * volume / q_min * 1e3;
        let tail_ms = (50.0 / (1.0 - zeta * zeta).max(1e-6).sqrt()).ln() / slowest * 1e3;
        let settle_max_ms = slew_max_ms + tail_ms;
        let ss_pred = (op_to.supporting_force - d_to) / d_to * 100.0;
        println!(
            "{from}->{to} bar: rise {:.2} ms (>= {rise_min_ms:.2}), settle {:.2} ms (<= {settle_max_ms:.2} = {slew_max_ms:.2} + {tail_ms:.2}), overshoot {:.2} % (<= {overshoot_max:.2}, zeta {zeta:.3}, sigma {slowest:.1}), ss {:.3} % (pred {ss_pred:.3}), lead {lead:.3}",
            m.rise_ms, m.settling_ms, m.overshoot_pct, m.ss_error_pct
        );
        let name = format!("{from} -> {to} bar");
        assert!(
            m.rise_ms >= rise_min_ms,
            "{name}: rise {} ms faster than the flow limit {rise_min_ms} ms",
            m.rise_ms
        );
        assert!(
            m.settling_ms <= settle_max_ms,
            "{name}: settling {} ms beyond {settle_max_ms} ms",
            m.settling_ms
        );
        assert!(
            m.settling_ms >= m.rise_ms,
            "{name}: settled before it rose: {m:?}"
        );
        assert!(
            (0.0..=overshoot_max).contains(&m.overshoot_pct),
            "{name}: overshoot {} % beyond the linear loop's {overshoot_max} %",
            m.overshoot_pct
        );
        assert!(
            (m.ss_error_pct - ss_pred).abs() < 0.05,
            "{name}: steady-state error {} % vs c_f y / F_S,set = {ss_pred} %",
            m.ss_error_pct
        );
        checked += 1;
    }
    assert_eq!(
        checked, 4,
        "the schedule has four steps between loaded levels"
    );
}
