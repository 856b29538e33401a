//! The recorder SIGKILLed in the middle of a lockstep run and started again (inside a
//! private network namespace): the loop goes on, the new
//! recorder writes a new bag that is complete from its first sample to the run's last step
//! (no hole, every step to the end), and the first bag, recovered, keeps what it had on
//! disk (at most the last flush period lost, as `sigkill_then_recover` checks).

use crate::common::*;
use brake_test_kit::netns::rerun_test_in_netns;
use std::time::Duration;

const FORCE: &str = "/brake/supporting_force";
/// Simulated duration [s]: 8 000 steps, 5-25 s of wall time here. Fewer than the 8 192
/// samples a writer's window holds for a reader that stopped acknowledging, so the dead
/// first recorder cannot fill it; a longer run stalls until the dead participant's lease
/// ends, which `dead_reader_in_lockstep` bounds (docs/fail_safe.md, "A dead reader in
/// lockstep").
const DURATION: f64 = 0.4;
/// The plant's exchange period [ns] (the default 50 us step).
const STEP_NS: u64 = 50_000;

/// `supporting_force` stamps of the bag at `dir`, sorted and without repeats.
fn force_stamps(dir: &std::path::Path) -> Vec<u64> {
    let reader = brake_bag::BagReader::open(dir).unwrap_or_else(|e| panic!("{e}"));
    let mut s: Vec<u64> = reader
        .messages()
        .map(|m| m.unwrap())
        .filter(|m| m.topic == FORCE)
        .map(|m| m.publish_time)
        .collect();
    s.sort_unstable();
    s.dedup();
    s
}

#[test]
fn a_restarted_recorder_writes_a_new_complete_bag() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_restarted_recorder_writes_a_new_complete_bag",
    ) {
        return;
    }
    let dir = scratch("rec_restart");
    let run = kill_recorder_mid_run(
        &dir,
        DURATION,
        Duration::from_secs(2),
        Duration::from_secs(120),
    );
    let (first, second, lp, rec2) = (run.first, run.second, run.lp, run.second_recorder);
    let (status, stdout) = stop_recorder(rec2);
    lp.stop();
    let log = read_log(&dir, "recorder.log");
    assert!(status.is_some_and(|s| s.success()), "{log}");
    let s = summary(&stdout, &log);
    // The new bag: every step from its first sample to the run's last, and nothing of it
    // received but dropped.
    let b = force_stamps(&second);
    assert!(b.len() > 1000, "{} samples in the new bag\n{s}", b.len());
    for w in b.windows(2) {
        assert_eq!(w[1] - w[0], STEP_NS, "a hole in the new bag at {} ns", w[0]);
    }
    let last_step = (DURATION * 1e9) as u64 / STEP_NS;
    assert!(
        *b.last().unwrap() / STEP_NS + 1 >= last_step,
        "the new bag ends at step {} of {last_step}",
        b.last().unwrap() / STEP_NS
    );
    assert_eq!(s["topics"][FORCE]["dropped"], 0, "{s}");
    // The first bag, recovered, keeps every step it had up to its last flushed chunk.
    let out = dir.join("recovered");
    let report = brake_bag::recover(&first, &out).unwrap_or_else(|e| panic!("recover: {e}"));
    let a = force_stamps(&out);
    assert!(a.len() > 100, "{report:?}");
    for w in a.windows(2) {
        assert_eq!(
            w[1] - w[0],
            STEP_NS,
            "a hole in the recovered bag at {} ns",
            w[0]
        );
    }
    println!(
        "first bag: steps {}..{} ({} kept); second bag: steps {}..{}; {:.2} s from the kill to the end",
        a[0] / STEP_NS,
        a[a.len() - 1] / STEP_NS,
        a.len(),
        b[0] / STEP_NS,
        b[b.len() - 1] / STEP_NS,
        run.kill_to_end_s
    );
}
