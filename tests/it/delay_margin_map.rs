//! The delay margin over the operating envelope (`brake_analysis::experiments::
//! delay_margin_at`, the reproduction's `delay_margin_map`): the F_S feedback's loop gain
//! grows with the pads' mu, so at every set pressure the margin shrinks as mu rises, and
//! the envelope's smallest margin sits at the highest mu, not at the nominal one.

use brake_analysis::experiments::{delay_margin_at, Setup, MAP_MUS, MAP_PRESSURES_BAR};

#[test]
fn the_margin_falls_with_mu_at_every_set_pressure() {
    let setup = Setup::default();
    let mut smallest = (f64::INFINITY, 0.0, 0.0);
    for &p in &MAP_PRESSURES_BAR {
        let margins: Vec<f64> = MAP_MUS
            .iter()
            .map(|&mu| delay_margin_at(&setup, p, mu).unwrap().delay_margin_ms)
            .collect();
        // The loop is stable without delay everywhere in the envelope.
        assert!(margins.iter().all(|m| *m > 0.0), "{p} bar: {margins:?}");
        for w in margins.windows(2) {
            assert!(w[1] < w[0], "{p} bar: margin rises with mu: {margins:?}");
        }
        for (&mu, &m) in MAP_MUS.iter().zip(&margins) {
            if m < smallest.0 {
                smallest = (m, p, mu);
            }
        }
    }
    let nominal = delay_margin_at(&setup, smallest.1, setup.mu0)
        .unwrap()
        .delay_margin_ms;
    assert_eq!(smallest.2, *MAP_MUS.last().unwrap(), "{smallest:?}");
    assert!(
        smallest.0 < nominal,
        "smallest {smallest:?} against {nominal} ms at the nominal mu"
    );
}
