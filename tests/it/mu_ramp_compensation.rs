//! Fig. 9b: with mu falling 0.38 -> 0.28 over 5 s the closed loop raises the pressure and
//! holds F_S within 2 %, while the open-loop (conventional) brake loses F_S in proportion
//! to mu, more than 20 % (0.28 / 0.38 - 1 = -26 %).

use brake_analysis::experiments::mu_ramp;
use brake_controller::valve::ControlMode;
use brake_system_tests::setup;

#[test]
fn closed_loop_holds_supporting_force_open_loop_loses_it() {
    let s = setup();
    for bar in [10.0, 50.0, 100.0] {
        let closed = mu_ramp(&s, bar, ControlMode::Hydromechanical).unwrap();
        let open = mu_ramp(&s, bar, ControlMode::OpenLoop).unwrap();
        assert!(
            closed.max_dev_pct < 2.0,
            "{bar} bar closed loop deviates {:.3} %",
            closed.max_dev_pct
        );
        assert!(
            open.end_dev_pct < -20.0,
            "{bar} bar open loop only changed {:.3} %",
            open.end_dev_pct
        );
        // Open loop tracks mu exactly: F_S ratio equals the mu ratio within 1 %.
        assert!(
            (open.end_dev_pct / 100.0 - (0.28 / 0.38 - 1.0)).abs() < 0.01,
            "{:.3}",
            open.end_dev_pct
        );
        // The closed loop compensates with pressure: the part of p that makes the normal
        // force must rise by 0.38/0.28 - 1 = 36 %; the part that holds the return spring
        // at the clearance, (k_ret s0 + F_pre) / A, stays.
        let p0 = closed.trace.pressure[closed.trace.time.iter().position(|&t| t >= 0.5).unwrap()];
        let k = &s.plant.caliper;
        let p_spring = (k.return_spring_stiffness * k.running_clearance + k.return_spring_preload)
            / k.piston_area();
        let rise = closed.pressure_rise_bar * 1e5 / (p0 - p_spring);
        assert!(
            (rise - (0.38 / 0.28 - 1.0)).abs() < 0.03,
            "{bar} bar pressure rose {:.3} of its normal-force part",
            rise
        );
        assert!(
            open.pressure_rise_bar.abs() < 0.05,
            "open loop pressure moved {} bar",
            open.pressure_rise_bar
        );
    }
}
