//! Fig. 4: alpha = F_S / F_R varies almost linearly, by 5-7.5 % over dy in [-12, 20] mm and
//! dx in [-10, 10] mm; F_S is about 10 % of F_N at the nominal point.

use brake_analysis::experiments::alpha_map;
use brake_system_tests::setup;

#[test]
fn alpha_varies_linearly_by_five_to_seven_and_a_half_percent() {
    let m = alpha_map(&setup()).unwrap();
    let over_dy = m.pct_dy_minus_12mm.abs().max(m.pct_dy_plus_20mm.abs());
    let over_dx = m.pct_dx_minus_10mm.abs().max(m.pct_dx_plus_10mm.abs());
    assert!(
        (5.0..=7.5).contains(&over_dy),
        "dy range changes alpha by {over_dy:.3} %"
    );
    assert!(
        (5.0..=7.5).contains(&over_dx),
        "dx range changes alpha by {over_dx:.3} %"
    );
    // Opposite ends move alpha in opposite directions (monotone, like the paper's lines).
    assert!(m.pct_dy_minus_12mm * m.pct_dy_plus_20mm < 0.0);
    assert!(m.pct_dx_minus_10mm * m.pct_dx_plus_10mm < 0.0);
    // "Linear": the residual from a straight line is under a tenth of the 5 % span.
    assert!(
        m.nonlinearity_dy_pct < 0.5,
        "dy nonlinearity {:.3} %",
        m.nonlinearity_dy_pct
    );
    assert!(
        m.nonlinearity_dx_pct < 0.5,
        "dx nonlinearity {:.3} %",
        m.nonlinearity_dx_pct
    );
    // F_S / F_N = 2 mu alpha = 10 % at mu0 = 0.38 (docs/model.md, "Default parameter set": alpha0 = 0.1316).
    let ratio = 2.0 * 0.38 * m.alpha0;
    assert!((ratio - 0.10).abs() < 0.001, "F_S/F_N = {ratio}");
}
