//! Invariants over the whole deliverable operating range (proptest): for any demand between
//! 2 bar set pressure and the edge of the envelope (the supply limit at that mu and alpha,
//! or the pilot's 150 bar where that is lower; less a 1 % margin), mu in [0.25, 0.45] and the geometry ranges of fig. 4, the steady state
//! tracks the demand (within 2 % from 10 bar up), balances the flows, and is stable by both
//! linear tests.
//!
//! The envelope (`brake_controller::envelope`, docs/model.md "Deliverable force") is where
//! the loop keeps a small-signal static gain of at least 0.9. Above it the demand asks for
//! more force than the supply pressure can give at that mu: the pressure ends just under
//! supply, where the supply edge has almost no flow gain left. The case that showed this
//! (p_set 95.12 bar at mu 0.25, dx 9.7 mm) is kept as a named regression test below.
//!
//! The runs are reproducible: a fixed case count and a fixed ChaCha seed, set in code, so
//! every run (and CI) draws the same cases; `operating_point_invariants.proptest-regressions`
//! is replayed first.

use brake_controller::closed_loop::{BrakeLoop, LoopInputs};
use brake_controller::envelope::{demand_limit, MIN_STATIC_GAIN};
use brake_controller::linear::{operating_point, FullLinearisation, OperatingPoint, ReducedModel};
use brake_controller::ControllerParams;
use brake_plant_sim::PlantParams;
use proptest::prelude::*;
use proptest::test_runner::{RngAlgorithm, RngSeed};

/// Margin below the envelope edge: the static gain falls by about 0.01 per 1 % of demand
/// just below the edge (measured: see `the_envelope_edge_is_where_the_gain_reaches_0_9`), so
/// 1 % keeps the strict `g > 0.9` assertion clear of the bisection tolerances.
const ENVELOPE_MARGIN: f64 = 0.01;

fn config(cases: u32, seed: u64) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_algorithm: RngAlgorithm::ChaCha,
        rng_seed: RngSeed::Fixed(seed),
        ..ProptestConfig::default()
    }
}

fn new_loop() -> BrakeLoop {
    BrakeLoop::new(PlantParams::default(), ControllerParams::default()).unwrap()
}

/// Asserts the operating-point invariants at `demand`; returns the operating point and the
/// small-signal static gain so callers can report them.
fn check_invariants(
    lp: &mut BrakeLoop,
    demand: f64,
    mu: f64,
    dy: f64,
    dx: f64,
) -> Result<(OperatingPoint, f64), TestCaseError> {
    let p_set_bar = demand / lp.law().params().spool.set_area() / 1e5;
    let inputs = LoopInputs {
        suspension_travel: dy,
        arm_length_change: dx,
        ..LoopInputs::constant(demand, mu)
    };
    let op = operating_point(lp, &inputs).unwrap();
    // The steady-state error is the spring force c_f y the spool needs to stay open
    // against leakage and throttle flow. At low demand |y| stays within about 22 um
    // (at most about 11.4 N); near the envelope edge the supply edge needs more opening,
    // but the error stays under 2 % from 10 bar up.
    let err = op.supporting_force - demand;
    if p_set_bar < 10.0 {
        prop_assert!(
            err.abs() < 12.0,
            "error {} N at {} bar mu {}",
            err,
            p_set_bar,
            mu
        );
    } else {
        prop_assert!(
            err.abs() / demand < 0.02,
            "error {:.3} % at {} bar mu {}",
            err / demand * 100.0,
            p_set_bar,
            mu
        );
    }
    // The pressure stays below supply, so the loop has authority left.
    prop_assert!(op.pressure < lp.plant().params().hydraulics.supply_pressure);
    let net = lp.plant().flows(op.spool_position, op.pressure).net();
    prop_assert!(net.abs() < 1e-12, "flow residual {} m^3/s", net);
    let reduced = ReducedModel::at(lp, &op);
    prop_assert!(reduced.routh_hurwitz_stable());
    prop_assert!(FullLinearisation::at(lp, &op).stable());
    // Small-signal static gain L0 / (1 + L0): inside the envelope the DC loop gain L0 stays
    // at or above 9 (gain >= 0.9); that is what defines the envelope's edge.
    let g = reduced.static_gain();
    prop_assert!(
        g > MIN_STATIC_GAIN && g < 1.0,
        "static gain {} at {:.2} bar mu {} dy {} dx {}",
        g,
        p_set_bar,
        mu,
        dy,
        dx
    );
    Ok((op, g))
}

proptest! {
    #![proptest_config(config(200, 0x0b5e_55ed_b4a4_e001))]

    #[test]
    fn steady_state_tracks_and_is_stable(
        // Half the cases in the top 5 % of the range, where the envelope's edge is.
        load in prop_oneof![0.0f64..=1.0, 0.95f64..=1.0],
        mu in 0.25f64..0.45,
        dy in -0.012f64..0.020,
        dx in -0.010f64..0.010,
    ) {
        let mut lp = new_loop();
        let bar = 1e5 * lp.law().params().spool.set_area();
        let limit = demand_limit(&mut lp, mu, dy, dx).unwrap().max_demand();
        // Domain: 2 bar up to the envelope, less the margin.
        let (lo, hi) = (2.0 * bar, limit * (1.0 - ENVELOPE_MARGIN));
        prop_assert!(hi > lo, "envelope {} N below 2 bar at mu {}", limit, mu);
        check_invariants(&mut lp, lo + load * (hi - lo), mu, dy, dx)?;
    }
}

proptest! {
    #![proptest_config(config(200, 0x0a1f_a000_0000_0002))]

    #[test]
    fn alpha_stays_in_band_and_is_continuous(dy in -0.012f64..0.020, dx in -0.010f64..0.010) {
        let plant = brake_plant_sim::Plant::new(PlantParams::default()).unwrap();
        let a = plant.pose(dy, dx).unwrap().alpha;
        // Each range alone moves alpha by 5-7.5 %; both extremes together add up (7.2 % +
        // 5.8 % at dy = +20 mm, dx = -10 mm), so the band is +-15 % around alpha0.
        prop_assert!((0.1316 * 0.85..0.1316 * 1.15).contains(&a), "alpha {}", a);
        let b = plant.pose(dy + 1e-6, dx + 1e-6).unwrap().alpha;
        prop_assert!((a - b).abs() < 1e-5, "jump {} -> {}", a, b);
    }
}

/// The case proptest found on a fresh clone (minimal failing input p_set_bar = 95.12,
/// mu = 0.25, dy = 0, dx = 0.0097, static gain 0.8466): it lies outside the envelope, and
/// the gain there is below 0.9 as the envelope says; scaled into the envelope the same
/// mu and pose pass every invariant.
#[test]
fn regression_supply_limited_corner_is_outside_the_envelope() {
    let mut lp = new_loop();
    let (mu, dy, dx) = (0.25, 0.0, 0.0097);
    let demand = 95.12e5 * lp.law().params().spool.set_area();
    let limit = demand_limit(&mut lp, mu, dy, dx).unwrap();
    assert!(
        demand > limit.max_demand(),
        "{demand} N should exceed the envelope {limit:?}"
    );
    assert!(
        limit.supply.demand < limit.pilot,
        "at mu 0.25 the supply, not the pilot, limits"
    );
    let inputs = LoopInputs {
        suspension_travel: dy,
        arm_length_change: dx,
        ..LoopInputs::constant(demand, mu)
    };
    let op = operating_point(&mut lp, &inputs).unwrap();
    let g = ReducedModel::at(&lp, &op).static_gain();
    assert!(g < MIN_STATIC_GAIN, "static gain {g} outside the envelope");
    let inside = limit.max_demand() * (1.0 - ENVELOPE_MARGIN);
    check_invariants(&mut lp, inside, mu, dy, dx).unwrap();
}

/// The envelope's edge is where it says it is: 1 % below it the invariants hold, 1 %
/// above it the static gain has fallen below 0.9, over the corners of the mu and pose box
/// wherever the supply (not the pilot's 150 bar) is the limit.
#[test]
fn the_envelope_edge_is_where_the_gain_reaches_0_9() {
    let mut lp = new_loop();
    let mut checked = 0;
    for mu in [0.25, 0.30, 0.38, 0.45] {
        for (dy, dx) in [
            (-0.012, -0.010),
            (-0.012, 0.010),
            (0.020, -0.010),
            (0.020, 0.010),
        ] {
            let limit = demand_limit(&mut lp, mu, dy, dx).unwrap();
            let edge = limit.supply;
            if edge.demand * 1.01 > limit.pilot {
                // Pilot-limited: the set pressure is clipped before the supply runs out.
                continue;
            }
            checked += 1;
            assert!(
                (edge.static_gain - MIN_STATIC_GAIN).abs() < 1e-6,
                "edge gain {edge:?}"
            );
            let (_, g_in) = check_invariants(&mut lp, edge.demand * 0.99, mu, dy, dx).unwrap();
            let inputs = LoopInputs {
                suspension_travel: dy,
                arm_length_change: dx,
                ..LoopInputs::constant(edge.demand * 1.01, mu)
            };
            let op = operating_point(&mut lp, &inputs).unwrap();
            let g_out = ReducedModel::at(&lp, &op).static_gain();
            assert!(
                g_in > MIN_STATIC_GAIN && g_out < MIN_STATIC_GAIN,
                "mu {mu} dy {dy} dx {dx}: gain {g_in} at -1 %, {g_out} at +1 %"
            );
        }
    }
    // mu 0.25 and 0.30 are supply-limited at every corner, 0.38 at the low-alpha ones.
    assert!(checked >= 9, "only {checked} supply-limited corners");
}
