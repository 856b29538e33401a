//! Invariants over the whole operating range (proptest): for any demand between 2 and 100
//! bar set pressure, mu in [0.25, 0.45] and the geometry ranges of fig. 4, the steady state
//! tracks the demand (within 2 % from 10 bar up), balances the flows, and is stable by
//! both linear tests.

use brake_controller::closed_loop::{BrakeLoop, LoopInputs};
use brake_controller::linear::{operating_point, FullLinearisation, ReducedModel};
use brake_controller::ControllerParams;
use brake_plant_sim::PlantParams;
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn steady_state_tracks_and_is_stable(
        p_set_bar in 2.0f64..100.0,
        mu in 0.25f64..0.45,
        dy in -0.012f64..0.020,
        dx in -0.010f64..0.010,
    ) {
        let mut lp = BrakeLoop::new(PlantParams::default(), ControllerParams::default()).unwrap();
        let demand = p_set_bar * 1e5 * lp.law().params().spool.set_area();
        let inputs = LoopInputs { suspension_travel: dy, arm_length_change: dx, ..LoopInputs::constant(demand, mu) };
        let op = operating_point(&mut lp, &inputs).unwrap();
        // The steady-state error is the spring force c_f y the spool needs to stay open
        // against leakage and throttle flow. At low demand |y| stays within about 22 um
        // (at most about 11.4 N); near supply saturation (high demand, low mu) the supply
        // edge needs more opening, but the error stays under 2 % from 10 bar up.
        let err = op.supporting_force - demand;
        if p_set_bar < 10.0 {
            prop_assert!(err.abs() < 12.0, "error {} N at {} bar mu {}", err, p_set_bar, mu);
        } else {
            prop_assert!(err.abs() / demand < 0.02, "error {:.3} % at {} bar mu {}", err / demand * 100.0, p_set_bar, mu);
        }
        // The pressure stays below supply, so the loop has authority left.
        prop_assert!(op.pressure < 100e5);
        let net = lp.plant().flows(op.spool_position, op.pressure).net();
        prop_assert!(net.abs() < 1e-12, "flow residual {} m^3/s", net);
        let reduced = ReducedModel::at(&lp, &op);
        prop_assert!(reduced.routh_hurwitz_stable());
        prop_assert!(FullLinearisation::at(&lp, &op).stable());
        // Small-signal static gain L0 / (1 + L0): the DC loop gain L0 stays above 10 (gain >
        // 0.9); it is lowest near supply saturation (high demand, low mu), where the supply
        // edge's flow gain V_Qy1 ~ sqrt(p_s - p) is small.
        let g = reduced.static_gain();
        prop_assert!(g > 0.9 && g < 1.0, "static gain {}", g);
    }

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
