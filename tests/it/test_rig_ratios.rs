//! Fig. 5b: on the test rig with the conventional brake, F_S / M_Br stays nearly constant
//! while F_N / M_Br follows mu, which changes with speed and disc temperature.

use brake_analysis::experiments::rig;
use brake_system_tests::setup;

#[test]
fn supporting_force_tracks_brake_torque_normal_force_does_not() {
    let r = rig(&setup()).unwrap();
    assert!(
        r.mu_max - r.mu_min > 0.05,
        "mu hardly varied: {}..{}",
        r.mu_min,
        r.mu_max
    );
    // F_S / M_Br = alpha / r_f: only the small suspension shake moves it.
    assert!(
        r.fs_over_torque_cv_pct < 2.0,
        "F_S/M_Br varies {:.3} %",
        r.fs_over_torque_cv_pct
    );
    assert!(
        r.fn_over_torque_cv_pct > 5.0,
        "F_N/M_Br varies only {:.3} %",
        r.fn_over_torque_cv_pct
    );
    assert!(r.fn_over_torque_cv_pct > 4.0 * r.fs_over_torque_cv_pct);
    // "A technically useful span with approximately 10 % of the normal force".
    assert!(
        (7.0..=11.0).contains(&r.fs_over_fn_pct),
        "F_S/F_N = {:.2} %",
        r.fs_over_fn_pct
    );
}
