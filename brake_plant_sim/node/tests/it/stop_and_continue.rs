//! A node stopped and continued (SIGSTOP/SIGCONT: a debugger, `kill -STOP`, a paused
//! container or VM) keeps its DDS. Linux makes a blocked `epoll_wait` return EINTR after the
//! continue, even without a signal handler; RustDDS 0.15.1 took that as fatal and ended its
//! participant's event loop and its discovery thread, so about half of the stopped nodes
//! came back deaf and mute. The workspace's patched RustDDS (`patches/rustdds`,
//! PATCHES.md) polls again instead.
//!
//! Lockstep, so the loop waits for a stopped node and nothing is lost: each of the three
//! nodes is stopped twice for 0.2 s while the loop runs, and the run must still equal the
//! in-process split loop at every step, with no event loop or discovery thread ended.

use super::network_faults::{assert_clean, run_loop};
use brake_test_kit::netns::rerun_test_in_netns;
use std::time::Duration;

/// How long each stop lasts: long enough that every RustDDS thread of the stopped node is
/// parked in `epoll_wait` (its idle timeouts are 2 s and 5 s, its timers a few ms).
const STOP: Duration = Duration::from_millis(200);

#[test]
fn every_node_stopped_and_continued_keeps_its_dds() {
    if !rerun_test_in_netns(
        module_path!(),
        "every_node_stopped_and_continued_keeps_its_dds",
    ) {
        return;
    }
    let duration = 0.1;
    // Steps at which a node is stopped: controller, generator, plant, then again.
    let at = [150usize, 450, 750, 1050, 1350, 1650];
    let mut stopped = Vec::new();
    let run = run_loop("stopcont", duration, |n, pids| {
        if let Some(i) = at.iter().position(|&k| k == n) {
            let pid = pids[i % 3] as libc::pid_t;
            // SAFETY: kill(2) on the pid of a child the loop started and has not reaped.
            let stop = unsafe { libc::kill(pid, libc::SIGSTOP) };
            std::thread::sleep(STOP);
            let cont = unsafe { libc::kill(pid, libc::SIGCONT) };
            assert_eq!((stop, cont), (0, 0), "kill({pid})");
            stopped.push((n, ["controller", "disturbance", "plant"][i % 3]));
        }
    });
    println!("stopped and continued at steps {stopped:?}");
    assert_eq!(stopped.len(), at.len(), "the loop never reached every stop");
    assert_clean(&run, duration, 0);
    for dead in ["poll failed", "Failed in waiting of poll"] {
        assert!(
            !run.logs.contains(dead),
            "a RustDDS thread ended ('{dead}'):\n{}",
            run.logs
        );
    }
}
