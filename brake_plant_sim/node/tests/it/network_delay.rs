//! Lockstep over a delaying and a reordering network (NFQUEUE queue programs,
//! brake_test_kit::netfault), on network_faults.rs's loop and reference: every F_S sample
//! equal to the in-process split loop, none missing, none rejected. Each fault is checked
//! first with the UDP probe (delay quantiles, reordered share). Wall time is measured by
//! `scripts/measure_netfault_lockstep.sh`, not asserted.

use super::network_faults::{assert_clean, run_loop, tools_or_skip};
use brake_test_kit::netfault::{probe, Fault, Kind, ProbeResult};
use brake_test_kit::netns::rerun_test_in_netns;

/// The clean run of `duration` [s] first, for the wall-time ratio printed (not asserted:
/// a timed claim); returns its steps per second.
fn clean_rate(duration: f64) -> f64 {
    let clean = run_loop("netclean", duration, |_, _| {});
    println!("no fault:");
    assert_clean(&clean, duration, 0);
    clean.force.len() as f64 / clean.wall_s.max(1e-9)
}

/// Prints the wall time per step of `run` against the clean rate.
fn ratio(run: &super::network_faults::Run, clean: f64) {
    let rate = run.force.len() as f64 / run.wall_s.max(1e-9);
    println!("  wall time per step {:.2} x the clean run's", clean / rate);
}

/// Applies `kinds` and probes them (4 000 datagrams), printing what was measured.
pub fn probed(kinds: &[Kind]) -> (Fault, ProbeResult) {
    let f = Fault::apply(kinds).unwrap_or_else(|e| panic!("{e}"));
    let r = probe(4000).expect("UDP probe");
    println!("probe {kinds:?}: {}", r.summary());
    (f, r)
}

/// 2 ms +- 1 ms (uniform) on every UDP datagram, both directions (OUTPUT on loopback).
#[test]
fn lockstep_under_delay_matches_the_clean_run() {
    if !tools_or_skip() {
        return;
    }
    if !rerun_test_in_netns(module_path!(), "lockstep_under_delay_matches_the_clean_run") {
        return;
    }
    let duration = 0.02;
    let clean = clean_rate(duration);
    let (_f, r) = probed(&[Kind::Delay {
        mean: 0.002,
        jitter: 0.001,
    }]);
    r.delay_as_asked(0.002, 0.001).unwrap();
    // 0.5-0.55 ms between bursts of 20, jitter 2 ms: most datagrams are overtaken.
    assert!(r.reordering() > 0.3, "a 2 ms jitter reorders: {r:?}");
    let run = run_loop("netdelay", duration, |_, _| {});
    println!("delay 2 ms +- 1 ms:");
    assert_clean(&run, duration, 0);
    ratio(&run, clean);
}

/// 5 % of the datagrams duplicated (TEE) and 10 % held back 3 ms (NFQUEUE behind a
/// `statistic` match; the clones pass the queue rule too).
#[test]
fn lockstep_under_duplication_and_reordering_matches_the_clean_run() {
    if !tools_or_skip() {
        return;
    }
    if !rerun_test_in_netns(
        module_path!(),
        "lockstep_under_duplication_and_reordering_matches_the_clean_run",
    ) {
        return;
    }
    let clean = clean_rate(0.1);
    let (_f, r) = probed(&[
        Kind::Duplicate(0.05),
        Kind::Reorder {
            share: 0.1,
            hold: 0.003,
        },
    ]);
    // 4 000 datagrams: one standard deviation of a 10 % share is 0.47 points, of 5 % 0.34;
    // 2 points either way (4-6 sigma). A held datagram is overtaken by the next one sent
    // unless that one is held too (or is its own clone), so the reordered share is the
    // held share less a little.
    assert!((r.reordering() - 0.1).abs() <= 0.02, "reordering {r:?}");
    assert!((r.duplication() - 0.05).abs() <= 0.02, "duplication {r:?}");
    assert_eq!(r.distinct, r.sent, "nothing lost: {r:?}");
    assert!(r.delay_max >= 3e-3, "no datagram was held 3 ms: {r:?}");
    let run = run_loop("netreorder", 0.1, |_, _| {});
    println!("duplication 5 % and reordering 10 %:");
    // The last step may be missing at the test's reader, as under loss: once in CI the
    // reader lacked one step 20 s after the plant finished (docs/fail_safe.md, "A lost
    // last sample is at times never repaired"). A hole before the last step still fails.
    assert_clean(&run, 0.1, 1);
    ratio(&run, clean);
}
