//! Fig. 10: small-signal stepped-sine sweeps of the nonlinear model at 10, 50, 100 bar
//! peak between 20 and 80 Hz; the resonance moves with p_set, lowest at 100 bar and lower
//! at 10 bar than at 50 bar (the flow gain V_Qy depends on the pressure differences).

use brake_analysis::experiments::{bode_point, peak_and_bandwidth};
use brake_system_tests::setup;

#[test]
fn resonance_lies_in_the_20_to_80_hz_band_and_moves_with_set_pressure() {
    let s = setup();
    let freqs: Vec<f64> = (0..24)
        .map(|i| 10.0 * (150.0f64 / 10.0).powf(i as f64 / 23.0))
        .collect();
    let mut peaks = Vec::new();
    for bar in [10.0, 50.0, 100.0] {
        let s = &s;
        let db: Vec<f64> = std::thread::scope(|sc| {
            let handles: Vec<_> = freqs
                .iter()
                .map(|&f| sc.spawn(move || bode_point(s, bar, 0.5, f).unwrap().nonlinear_db))
                .collect();
            handles.into_iter().map(|h| h.join().unwrap()).collect()
        });
        let (peak_hz, peak_db, _) = peak_and_bandwidth(&freqs, &db);
        assert!(
            (20.0..=80.0).contains(&peak_hz),
            "{bar} bar peak at {peak_hz} Hz"
        );
        assert!(
            peak_db > 0.0,
            "{bar} bar: no resonance overshoot ({peak_db} dB)"
        );
        // Well below the resonance F_S follows the demand one to one (static gain ~ 1).
        assert!(db[0].abs() < 0.2, "{bar} bar gain at 10 Hz {} dB", db[0]);
        peaks.push(peak_hz);
    }
    assert!(
        peaks[2] < peaks[0] && peaks[0] < peaks[1],
        "peaks 10/50/100 bar: {peaks:?}"
    );
    assert!(
        peaks[1] - peaks[2] > 10.0,
        "resonance hardly moves: {peaks:?}"
    );
}
