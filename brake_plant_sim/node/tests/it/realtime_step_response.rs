//! Real time with its defaults, over DDS: plant and controller started with
//! `node.mode:=real_time` and nothing else (the default exchange period, 2 kHz, with RK4
//! substeps at the model's 50 us step), a test node publishing `force_demand` as
//! `ros2 topic pub -r 50` would. The loop follows a step of the demand from 10 bar to 50
//! bar of set pressure to within 2 % of it, and the latency supervisor's figures are on
//! `/diagnostics`. Functional, not timed: the settling window is generous (10 s for a loop
//! that settles in about 20 ms; next to two CPU hogs on 2 cores it took 2.7-3.0 s, the
//! supervisor holding the feedforward spool most of the time), so a loaded host passes as
//! long as the loop works.
//!
//! 2 %: the steady state of the hydromechanical loop is exact up to the valve's leakage
//! and the supervisor's feedforward; at the nominal mu the plant starts with (0.38, the
//! one the feedforward is calibrated for) either holds F_S well inside 1 % (measured:
//! closed loop 0.1-0.3 %; mostly in the fallback next to two CPU hogs 1.5-1.6 %), so 2 %
//! fails a loop that does not follow, not a slow host.

use super::realtime_rig::{logs, watch, Seen};
use brake_msgs::{ForceDemand, Header};
use brake_node::env::DiscoveryRange;
use brake_node::ros::reliable_qos;
use brake_test_kit::dds::{runtime, test_node};
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, spawn_node, Procs};
use ros2_client::{MessageTypeName, Name};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// 10 bar and 50 bar of set pressure on A_valve = pi (10 mm)^2 [N].
const LOW: f64 = 314.159;
const HIGH: f64 = 1570.796;
/// F_S must stay this close to the demand for [`HOLD`].
const TOLERANCE: f64 = 0.02;
const HOLD: Duration = Duration::from_millis(500);
/// The loop must have settled this long after the step.
const SETTLE_LIMIT: Duration = Duration::from_secs(10);

/// The first time after `from` when every F_S that arrived in the [`HOLD`] before it was
/// within [`TOLERANCE`] of `demand` (and there were at least 100 of them).
fn settled_at(s: &Seen, from: Instant, demand: f64) -> Option<Instant> {
    let f: Vec<&(Instant, f64)> = s.force.iter().filter(|(t, _)| *t >= from).collect();
    let mut start = 0;
    for (i, (t, v)) in f.iter().enumerate() {
        if (v - demand).abs() > TOLERANCE * demand {
            start = i + 1;
            continue;
        }
        if i + 1 - start >= 100 && t.duration_since(f[start].0) >= HOLD {
            return Some(*t);
        }
    }
    None
}

fn value(v: &str, key: &str) -> Option<f64> {
    v.split(' ')
        .find_map(|kv| kv.strip_prefix(key)?.strip_prefix('='))
        .and_then(|x| x.parse().ok())
}

#[test]
fn real_time_with_its_defaults_follows_a_demand_step_within_two_percent() {
    if !rerun_test_in_netns(
        module_path!(),
        "real_time_with_its_defaults_follows_a_demand_step_within_two_percent",
    ) {
        return;
    }
    let dir = scratch("rt_step_response");
    runtime().block_on(async {
        let w = watch();
        let rt = ["--ros-args", "-p", "node.mode:=real_time"];
        let _p = Procs::from(vec![
            spawn_node("brake_plant_sim", &rt, &dir.join("plant.log")),
            spawn_node("brake_controller", &rt, &dir.join("controller.log")),
        ]);
        // The demand source, as `ros2 topic pub -r 50 /brake/force_demand ...`.
        let (_dctx, mut dnode) = test_node("step_demand", DiscoveryRange::Subnet);
        let t = dnode
            .create_topic(
                &Name::new("/brake", "force_demand").unwrap(),
                MessageTypeName::new("brake_msgs", "ForceDemand"),
                &reliable_qos(),
            )
            .unwrap();
        let publisher = dnode.create_publisher::<ForceDemand>(&t, None).unwrap();
        let demand = Arc::new(AtomicU64::new(LOW.to_bits()));
        let d = demand.clone();
        let sender = tokio::spawn(async move {
            loop {
                let _ = publisher.publish(ForceDemand {
                    header: Header::default(),
                    force: f64::from_bits(d.load(Ordering::Relaxed)),
                });
                tokio::time::sleep(Duration::from_millis(20)).await;
            }
        });
        let seen: &Arc<Mutex<Seen>> = &w.seen;
        let wait_settled = |from: Instant, target: f64, limit: Duration| async move {
            let end = from + limit;
            loop {
                tokio::time::sleep(Duration::from_millis(100)).await;
                if let Some(t) = settled_at(&seen.lock().unwrap(), from, target) {
                    return Some(t);
                }
                if Instant::now() > end {
                    return None;
                }
            }
        };
        let t0 = Instant::now();
        assert!(
            wait_settled(t0, LOW, Duration::from_secs(60)).await.is_some(),
            "F_S never held {LOW} N within 2 % for 0.5 s\n{}",
            logs(&dir)
        );
        let step = Instant::now();
        demand.store(HIGH.to_bits(), Ordering::Relaxed);
        let done = wait_settled(step, HIGH, SETTLE_LIMIT + HOLD).await;
        // The supervisor reports at least once a second: wait for its first status after
        // the step (the loop may settle before one comes).
        let reported = Instant::now();
        let supervisor_status = || {
            seen.lock()
                .unwrap()
                .diagnostics
                .iter()
                .rev()
                .find(|(t, _, _, v)| *t >= step && v.contains("delay_margin_ms"))
                .map(|(_, _, m, v)| (m.clone(), v.clone()))
        };
        while supervisor_status().is_none() && reported.elapsed() < Duration::from_secs(3) {
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
        sender.abort();
        // Copied out, so that a failed assertion does not poison the lock the test
        // node's reader tasks still take.
        let (after, means, status, loop_status) = {
            let s = seen.lock().unwrap();
            let after: Vec<f64> = s
                .force
                .iter()
                .filter(|(t, _)| *t >= step)
                .map(|(_, f)| *f)
                .collect();
            let means = done.map(|t| s.means(t - HOLD, t));
            let loop_status: Vec<(Instant, f64, f64)> = s
                .diagnostics
                .iter()
                .filter(|(_, _, _, v)| v.contains("missed_periods"))
                .filter_map(|(t, _, _, v)| {
                    Some((*t, value(v, "ticks")?, value(v, "missed_periods")?))
                })
                .collect();
            drop(s);
            (after, means, supervisor_status(), loop_status)
        };
        let (Some(settled), Some((mean_fs, mean_p))) = (done, means) else {
            panic!(
                "after the step to {HIGH} N, F_S did not hold within 2 % for 0.5 s in \
                 {SETTLE_LIMIT:?} ({} samples, last {:?})\n{}",
                after.len(),
                after.last(),
                logs(&dir)
            );
        };
        let Some((message, values)) = status else {
            panic!(
                "no latency supervisor status on /diagnostics within 3 s of settling\n{}",
                logs(&dir)
            );
        };
        for key in [
            "feedback_age_ms",
            "delay_p50_ms",
            "delay_p99_ms",
            "delay_max_ms",
            "feedback_age_p99_ms",
            "delay_margin_ms",
            "delay_p99_share_of_margin",
        ] {
            let v = value(&values, key);
            assert!(
                v.is_some_and(|x| x.is_finite() && x >= 0.0),
                "{key} missing or not a duration in the supervisor's status: {values}"
            );
        }
        // The loop's own figures (ticks and missed periods), shown, not asserted: their
        // arrival times are the test's, not the controller's.
        let rate = match (loop_status.first(), loop_status.last()) {
            (Some(a), Some(b)) if b.0 > a.0 => {
                let span = b.0.duration_since(a.0).as_secs_f64();
                format!(
                    "about {:.0} periods/s ({} ticks, {} missed in {span:.1} s)",
                    (b.1 + b.2 - a.1 - a.2) / span,
                    b.1 - a.1,
                    b.2 - a.2
                )
            }
            _ => "no two loop statuses".to_string(),
        };
        println!(
            "step {LOW} -> {HIGH} N: within 2 % for 0.5 s {:.2} s after the step, mean F_S {mean_fs:.1} N, \
             p {:.2} bar; exchange {rate}; supervisor: {message}: {values}",
            settled.duration_since(step).as_secs_f64() - HOLD.as_secs_f64(),
            mean_p / 1e5,
        );
        assert!(
            (mean_fs - HIGH).abs() <= TOLERANCE * HIGH,
            "mean F_S {mean_fs} N for {HIGH} N"
        );
        // Both nodes ran at the real-time default exchange period (0.5 ms, 10 substeps),
        // as each logs when it applies it.
        for log in ["plant.log", "controller.log"] {
            let text = std::fs::read_to_string(dir.join(log)).unwrap_or_default();
            assert!(
                text.contains("exchanging at the real-time default period")
                    && text.contains("0.0005"),
                "{log} does not say it runs at the real-time default period\n{}",
                logs(&dir)
            );
        }
    })
}
