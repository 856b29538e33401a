//! Two sensitivities the delay margin at nominal values hides: a spool that carries part of
//! the caliper (the paper's fig. 12 design moves it with the support arm) loses stability,
//! and the pads' mu scales the loop gain, so the margin is smallest at high mu.

use brake_analysis::experiments::{linear_row, spool_mass_sensitivity, Setup, SPOOL_MASSES_KG};

#[test]
fn a_heavier_spool_erodes_the_loop_until_it_is_unstable() {
    let rows = spool_mass_sensitivity(&Setup::default(), 50.0).unwrap();
    assert_eq!(rows.len(), SPOOL_MASSES_KG.len());
    let first = &rows[0];
    assert!(first.full_stable && first.routh_ratio > 5.0, "{first:?}");
    for w in rows.windows(2) {
        assert!(
            w[1].routh_ratio < w[0].routh_ratio,
            "Routh ratio rises from {:?} to {:?}",
            w[0],
            w[1]
        );
        if w[1].full_stable {
            assert!(w[1].delay_margin_ms < w[0].delay_margin_ms, "{w:?}");
        }
    }
    let last = rows.last().unwrap();
    assert!(
        !last.full_stable,
        "still stable at {} kg: {last:?}",
        last.moving_mass_kg
    );
    // The reduced model's verdict agrees with the full one away from the border; near it
    // (2.5 kg: ratio 0.96, full model stable with 0.23 ms of margin) the pad damping and
    // piston mass that the reduced model leaves out decide.
    for r in rows.iter().filter(|r| (r.routh_ratio - 1.0).abs() > 0.1) {
        assert_eq!(r.routh_ratio > 1.0, r.full_stable, "{r:?}");
    }
}

#[test]
fn the_delay_margin_is_smallest_at_high_mu() {
    let s = Setup::default();
    for bar in [10.0, 50.0, 100.0] {
        let r = linear_row(&s, bar).unwrap();
        assert!(
            r.delay_margin_ms_high_mu < r.delay_margin_ms
                && r.delay_margin_ms < r.delay_margin_ms_low_mu,
            "{bar} bar: {} / {} / {} ms at mu 0.28 / 0.38 / 0.45",
            r.delay_margin_ms_low_mu,
            r.delay_margin_ms,
            r.delay_margin_ms_high_mu
        );
        // The damped pole frequency is not the natural one.
        assert!(r.dominant_pole_natural_hz > r.dominant_pole_damped_hz);
    }
}
