//! A recorded stepped-sine sweep (the shipped `sweep_50bar.yaml`) analysed by bag analysis
//! gives the Bode points, resonance and bandwidth that the reproduction's `bode_point`
//! stepped sine gives at the same frequencies: frequencies are identified from the data, the
//! segments found without being told where they are.

use brake_analysis::experiments::{bode_point, bode_summary, Setup};
use brake_analysis::recorded::analyze;
use brake_plant_sim::disturbance::Profile;

/// The sine frequencies in the file [Hz] (the positive-amplitude terms of the sum).
fn file_frequencies(demand: &Profile) -> Vec<f64> {
    let Profile::Sum(parts) = demand else {
        panic!("sweep demand is a sum")
    };
    parts
        .iter()
        .filter_map(|p| match p {
            Profile::Sinusoid {
                amplitude,
                frequency,
                ..
            } if *amplitude > 0.0 => Some(*frequency),
            _ => None,
        })
        .collect()
}

#[test]
fn sweep_matches_the_reproductions_stepped_sine() {
    let setup = Setup::default();
    let sc = crate::common::scenario("sweep_50bar.yaml");
    let freqs = file_frequencies(&sc.demand);
    assert!(freqs.len() >= 12);
    // Recorded every loop period, like a lockstep bag.
    let run = crate::common::model_run(&setup, &sc, setup.plant.integration.step);
    let a = analyze(&run, &setup).unwrap();
    assert_eq!(a.sweeps.len(), 1, "{:#?}", a.sweeps);
    let sw = &a.sweeps[0];
    assert!((sw.offset * setup.bar_per_newton() - 50.0).abs() < 1e-3);
    assert_eq!(sw.points.len(), freqs.len(), "{:#?}", sw.points);
    // The initial step to 50 bar and its steady period are found as well.
    assert_eq!(a.steps.len(), 1);
    let p_set = sw.offset * setup.bar_per_newton();
    let reference: Vec<_> = freqs
        .iter()
        .map(|&f| bode_point(&setup, p_set, 0.5, f).unwrap())
        .collect();
    let reference = bode_summary(p_set, 0.5, reference);
    for (p, r) in sw.points.iter().zip(&reference.points) {
        println!(
            "{:8.3} Hz {:3} periods: {:+.4} dB {:+8.3} deg | bode_point {:+.4} dB {:+8.3} deg",
            p.frequency_hz, p.periods, p.gain_db, p.phase_deg, r.nonlinear_db, r.nonlinear_deg
        );
        // Identified from the demand alone: the file's frequency to 1e-6.
        assert!(
            (p.frequency_hz / r.frequency_hz - 1.0).abs() < 1e-6,
            "{p:?}"
        );
        assert!((p.demand_amplitude - 0.5).abs() < 1e-6, "{p:?}");
        // Same loop, same discard and measurement rule; what differs is the history before
        // each segment (the previous sine instead of the settled operating point), which
        // the discard of >= 2 periods and 50 ms lets decay to a few 1e-5 of the sine
        // (measured: 2e-4 dB, 1e-3 deg at worst; bounds ten times that).
        // bode_point's measurement: at least 4 periods and 50 ms.
        let periods = (0.05f64.max(4.0 / r.frequency_hz) * r.frequency_hz - 1e-9).ceil();
        assert_eq!(p.periods as f64, periods, "{p:?}");
        assert!((p.gain_db - r.nonlinear_db).abs() < 2e-3, "{p:?} vs {r:?}");
        assert!(
            (p.phase_deg - r.nonlinear_deg).abs() < 0.02,
            "{p:?} vs {r:?}"
        );
    }
    println!(
        "peak {:.3} Hz {:.3} dB bw {:?} | reference {:.3} Hz {:.3} dB bw {:.3}",
        sw.peak_hz,
        sw.peak_db,
        sw.bandwidth_hz,
        reference.peak_hz,
        reference.peak_db,
        reference.bandwidth_hz
    );
    // peak_and_bandwidth on gains that agree to 2e-3 dB.
    assert!((sw.peak_hz / reference.peak_hz - 1.0).abs() < 1e-3);
    assert!((sw.peak_db - reference.peak_db).abs() < 2e-3);
    let bw = sw.bandwidth_hz.expect("the sweep reaches -3 dB");
    assert!((bw / reference.bandwidth_hz - 1.0).abs() < 1e-3);
    // And the paper's claim at 50 bar: resonance between 20 and 80 Hz.
    assert!((20.0..80.0).contains(&sw.peak_hz) && sw.peak_db > 0.0);
}

#[test]
fn sweep_recorded_at_the_files_rate_keeps_the_resonance() {
    // The file's record period, 0.5 ms (eight samples per period at 250 Hz): what a bag
    // recorded at 2 kHz holds. Demodulating both signals over the same samples keeps the
    // gain; the peak moves by less than 0.5 % and 0.05 dB against the every-period run.
    let setup = Setup::default();
    let sc = crate::common::scenario("sweep_50bar.yaml");
    let fine = analyze(
        &crate::common::model_run(&setup, &sc, setup.plant.integration.step),
        &setup,
    )
    .unwrap();
    let coarse = analyze(
        &crate::common::model_run(&setup, &sc, sc.record_period),
        &setup,
    )
    .unwrap();
    let (f, c) = (&fine.sweeps[0], &coarse.sweeps[0]);
    assert_eq!(f.points.len(), c.points.len());
    for (p, q) in f.points.iter().zip(&c.points) {
        assert!(
            (p.frequency_hz / q.frequency_hz - 1.0).abs() < 1e-5,
            "{p:?} {q:?}"
        );
        assert!((p.gain_db - q.gain_db).abs() < 0.05, "{p:?} {q:?}");
    }
    assert!((f.peak_hz / c.peak_hz - 1.0).abs() < 5e-3 && (f.peak_db - c.peak_db).abs() < 0.05);
}
