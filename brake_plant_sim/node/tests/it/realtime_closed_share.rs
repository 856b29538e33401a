//! Real time over DDS in a loopback-only namespace, nothing wrong: the share of the
//! controller's commands that are closed-loop (`MODE_HYDROMECHANICAL`) over 5 s, at 1 kHz
//! and 2 kHz, at 50 bar (the smallest delay margin, 1.63 ms), next to the supervisor's own
//! delay figures from `/diagnostics`.
//!
//! Whether the loop may close depends on the host: on the shared 2-core machine these ran
//! on (load average 4-5 from other builds) the plant's F_S arrived 1-2 ms old (p50) and the
//! p99 of the effective delay was 2.5-23 ms, beyond the margin, so the supervisor rightly
//! held the feedforward spool nearly all the time (docs/fail_safe.md, "Measured"). The
//! closed share itself is asserted on the pure core (`latency.rs`
//! `quiet_transport_keeps_the_loop_closed_at_1_and_2_khz`). Here the test asserts that the
//! supervisor's decisions agree with its measured delays, both ways: when every status of
//! the run reports a p99 below the recovery share of the margin, at least half of the
//! commands are closed-loop; every fallback status reports a p99 at or above the recovery
//! share, or a last delay beyond the margin.

use super::realtime_rig::{commanded, controller_at, disturbance, logs, plant_at, watch, Rate};
use brake_msgs::ValveCommand;
use brake_test_kit::dds::runtime;
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, Procs};
use std::time::{Duration, Instant};

/// The controller's `node.latency_recover_fraction` (the default).
const RECOVER: f64 = 0.7;
/// A window fallback lasts at least one window (1 s) of the 5 s: more than half the
/// commands closed allows two separate excursions, and fails a supervisor that cannot
/// close the loop on quiet delays (as before the fix: 0 % at 1 and 2 kHz).
const MIN_SHARE: f64 = 0.5;

fn value(v: &str, key: &str) -> Option<f64> {
    v.split(' ')
        .find_map(|kv| kv.strip_prefix(key)?.strip_prefix('='))
        .and_then(|x| x.parse().ok())
}

fn run(rate: Rate) {
    let dir = scratch("rt_closed_share");
    runtime().block_on(async {
        let w = watch();
        let _p = Procs::from(vec![
            plant_at(&dir, rate),
            controller_at(&dir, "controller.log", rate),
            disturbance(&dir),
        ]);
        assert!(
            commanded(&w.seen, Duration::from_secs(60)).await,
            "the controller never commanded the loop to the demand\n{}",
            logs(&dir)
        );
        let from = Instant::now();
        tokio::time::sleep(Duration::from_secs(5)).await;
        let to = Instant::now();
        let s = w.seen.lock().unwrap();
        let (n, closed) = s.mode_count(from, to, ValveCommand::MODE_HYDROMECHANICAL);
        assert!(n > 1000, "{n} commands in 5 s at {rate:?}\n{}", logs(&dir));
        let share = closed as f64 / n as f64;
        // (level, message, p99 of the delay's share of the margin, last effective delay /
        // margin) of the statuses. The share is taken at each tick's margin, which follows
        // the friction estimate: the window's delay p99 over today's margin is not what
        // the supervisor decided on (it differed by 8 % in a CI run, 0.65 against 0.7).
        let statuses: Vec<(u8, String, f64, f64)> = s
            .diagnostics
            .iter()
            .filter(|(t, _, _, v)| *t >= from && *t <= to && v.contains("delay_margin_ms"))
            .filter_map(|(_, l, m, v)| {
                let margin = value(v, "delay_margin_ms")?;
                Some((
                    *l,
                    m.clone(),
                    value(v, "delay_p99_share_of_margin")?,
                    value(v, "feedback_delay_ms")? / margin,
                ))
            })
            .collect();
        let worst = statuses.iter().map(|s| s.2).fold(0.0, f64::max);
        let best = statuses.iter().map(|s| s.2).fold(f64::INFINITY, f64::min);
        println!(
            "{rate:?}: {closed} of {n} commands closed-loop in 5 s ({:.1} %); p99 share of the margin in the {} statuses {best:.2} .. {worst:.2}",
            100.0 * share,
            statuses.len(),
        );
        assert!(!statuses.is_empty(), "no supervision status in 5 s");
        for (_, m, p99, age) in statuses.iter().filter(|s| s.1.contains("holding the feedforward")) {
            assert!(
                *p99 >= RECOVER || *age > 1.0,
                "fallback with p99 {p99:.2} and delay {age:.2} of the margin: {m}"
            );
        }
        if worst < RECOVER {
            assert!(share >= MIN_SHARE, "quiet delays, closed only {:.1} %", 100.0 * share);
        } else {
            println!("{rate:?}: host too loaded for a closed loop (p99 up to {worst:.2} x the margin): share not asserted");
        }
    })
}

#[test]
fn closed_loop_share_agrees_with_the_delays_at_1_khz() {
    if !rerun_test_in_netns(
        module_path!(),
        "closed_loop_share_agrees_with_the_delays_at_1_khz",
    ) {
        return;
    }
    run(Rate::Khz1);
}

#[test]
fn closed_loop_share_agrees_with_the_delays_at_2_khz() {
    if !rerun_test_in_netns(
        module_path!(),
        "closed_loop_share_agrees_with_the_delays_at_2_khz",
    ) {
        return;
    }
    run(Rate::Khz2);
}
