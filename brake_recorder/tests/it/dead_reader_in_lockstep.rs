//! A reader that dies without a goodbye next to a **lockstep** loop (the recorder,
//! SIGKILLed), inside a private network namespace: its participant stays matched until
//! its lease ends, and the loop's reliable writers, whose send window (8 192 samples)
//! the dead reader never acknowledges, stall once the window is full. The stall must end
//! with the lease the nodes announce (`BRAKE_PARTICIPANT_LEASE`, 5 s by default;
//! RustDDS's own 50 s held the loop about 32 s), and the loop then finishes every step.
//!
//! Measured by a second recorder started right after the kill: the longest wall-clock gap
//! between consecutive `supporting_force` samples it received (its `log_time`, the receive
//! time) is the longest stall of the loop after the kill.

use crate::common::*;
use brake_test_kit::netns::rerun_test_in_netns;
use std::time::Duration;

const FORCE: &str = "/brake/supporting_force";
/// Simulated duration [s]: 30 000 steps of 50 us, far more than the 8 192-sample window
/// after the kill, so the dead reader's window fills and the stall happens.
const DURATION: f64 = 1.5;
const STEP_NS: u64 = 50_000;
/// The lease the nodes announce by default [s] (`brake_node::env`).
const LEASE_S: f64 = brake_node::env::DEFAULT_PARTICIPANT_LEASE_S;
/// What a stall may last beyond the lease [s]: peers check leases every fifth of their
/// own (1 s), plus 2 s for a loaded host to resend and step on.
const SLACK_S: f64 = 3.0;

#[test]
fn a_dead_reader_holds_the_lockstep_loop_back_at_most_its_lease() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_dead_reader_holds_the_lockstep_loop_back_at_most_its_lease",
    ) {
        return;
    }
    let dir = scratch("dead_reader");
    let run = kill_recorder_mid_run(
        &dir,
        DURATION,
        Duration::from_secs(1),
        Duration::from_secs(150),
    );
    let (second, lp, rec2) = (run.second, run.lp, run.second_recorder);
    let kill_to_end = run.kill_to_end_s;
    let (status, _) = stop_recorder(rec2);
    lp.stop();
    assert!(
        status.is_some_and(|s| s.success()),
        "{}",
        read_log(&dir, "recorder.log")
    );
    // One sample per step (a resend repeats a step: keep its first receipt).
    let reader = brake_bag::BagReader::open(&second).unwrap_or_else(|e| panic!("{e}"));
    let mut samples: Vec<(u64, u64)> = reader
        .messages()
        .map(|m| m.unwrap())
        .filter(|m| m.topic == FORCE)
        .map(|m| (m.publish_time, m.log_time))
        .collect();
    samples.sort_unstable();
    samples.dedup_by_key(|s| s.0);
    assert!(
        samples.len() > 8192,
        "{} samples in the new bag",
        samples.len()
    );
    let last_step = (DURATION * 1e9) as u64 / STEP_NS;
    assert!(
        samples.last().unwrap().0 / STEP_NS + 1 >= last_step,
        "the new bag ends at step {} of {last_step}",
        samples.last().unwrap().0 / STEP_NS
    );
    let (gap_ns, at) = samples
        .windows(2)
        .map(|w| (w[1].1.saturating_sub(w[0].1), w[0].0))
        .max()
        .unwrap();
    let gap = gap_ns as f64 * 1e-9;
    println!(
        "longest stall {gap:.2} s after step {} (lease {LEASE_S} s); {} steps in the new bag; {kill_to_end:.2} s from the kill to the end",
        at / STEP_NS,
        samples.len()
    );
    assert!(
        gap < LEASE_S + SLACK_S,
        "the loop stood still {gap:.2} s at step {} (lease {LEASE_S} s):\n{}",
        at / STEP_NS,
        read_log(&dir, "plant.log")
    );
}
