//! A composed unit (`brake_unit`) in real time with its defaults, in a private network
//! namespace with only loopback: a `force_demand` step from 10 to 50 bar of set pressure
//! (314 N -> 1 571 N) is followed to within 2 % held for 0.5 s, within 10 s of the step
//! (functional, not timed: the loop settles in 20-40 ms of its own time), and
//! `brake_state` comes at its default `unit.publish_rate` of 100 Hz, not at the 2 kHz the
//! loop runs at (between 50 and 150 a second over 2 s: a loaded host delays, never
//! multiplies, them).

use super::lockstep_rig::log_tails;
use brake_msgs::{BrakeState, ForceDemand, Header};
use brake_node::env::DiscoveryRange;
use brake_node::ros::{realtime_reader_qos, reliable_qos};
use brake_test_kit::dds::{runtime, test_node};
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, spawn_node, Procs};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name};
use std::time::{Duration, Instant};

const BAR: f64 = 1e5 * std::f64::consts::PI * 0.01 * 0.01;

#[test]
fn a_composed_unit_in_real_time_follows_a_demand_step_and_publishes_at_its_rate() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_composed_unit_in_real_time_follows_a_demand_step_and_publishes_at_its_rate",
    ) {
        return;
    }
    let dir = scratch("unit_realtime");
    let (low, high) = (10.0 * BAR, 50.0 * BAR);
    let outcome = runtime().block_on(async {
        let (_ctx, mut node) = test_node("unit_rt_probe", DiscoveryRange::Subnet);
        let demand_topic = node
            .create_topic(
                &Name::new("/brake", "force_demand").unwrap(),
                MessageTypeName::new("brake_msgs", "ForceDemand"),
                &reliable_qos(),
            )
            .unwrap();
        let demand = node
            .create_publisher::<ForceDemand>(&demand_topic, None)
            .unwrap();
        let state_topic = node
            .create_topic(
                &Name::new("/brake", "brake_state").unwrap(),
                MessageTypeName::new("brake_msgs", "BrakeState"),
                &realtime_reader_qos(),
            )
            .unwrap();
        let states = node
            .create_subscription::<BrakeState>(&state_topic, None)
            .unwrap();
        let _procs = Procs::from(vec![spawn_node(
            "brake_unit",
            &["--ros-args", "-p", "node.mode:=real_time"],
            &dir.join("unit.log"),
        )]);
        let mut stream = Box::pin(states.async_stream());
        let send = |f: f64| {
            // Stamp zero: applies at receipt (a demand source without a clock).
            let _ = demand.publish(ForceDemand {
                header: Header::default(),
                force: f,
            });
        };
        // Settle at the low demand first (resent: the reader may match late).
        let mut seen = Vec::new();
        let begin = Instant::now();
        let mut step_at = None;
        let mut last_send = Instant::now() - Duration::from_secs(1);
        while begin.elapsed() < Duration::from_secs(40) {
            let target = if step_at.is_some() { high } else { low };
            if last_send.elapsed() > Duration::from_millis(200) {
                send(target);
                last_send = Instant::now();
            }
            let Ok(Some(Ok((m, _)))) =
                tokio::time::timeout(Duration::from_millis(200), stream.next()).await
            else {
                continue;
            };
            let now = Instant::now();
            seen.push((now, m.supporting_force));
            if step_at.is_none()
                && seen.len() > 50
                && seen[seen.len() - 50..]
                    .iter()
                    .all(|(_, f)| (f - low).abs() <= 0.02 * low)
            {
                step_at = Some(now);
                send(high);
                last_send = now;
            }
            if let Some(s) = step_at {
                // Held within 2 % for the last 0.5 s, and stepped at least 0.5 s ago.
                let held = seen
                    .iter()
                    .filter(|(t, _)| *t + Duration::from_millis(500) >= now)
                    .all(|(_, f)| (f - high).abs() <= 0.02 * high);
                if now >= s + Duration::from_millis(500) && held {
                    // The rate over the next 2 s.
                    let from = Instant::now();
                    let mut n = 0u32;
                    while from.elapsed() < Duration::from_secs(2) {
                        if let Ok(Some(Ok(_))) =
                            tokio::time::timeout(Duration::from_millis(200), stream.next()).await
                        {
                            n += 1;
                        }
                    }
                    return Ok((now - s, n as f64 / 2.0));
                }
                if now > s + Duration::from_secs(10) {
                    return Err(format!(
                        "not within 2 % of {high} N 10 s after the step; last F_S {}",
                        m.supporting_force
                    ));
                }
            }
        }
        Err(format!(
            "never settled at {low} N ({} states, last {:?})",
            seen.len(),
            seen.last()
        ))
    });
    let logs = || log_tails(&dir, &["unit"], 20);
    let (settled, rate) = outcome.unwrap_or_else(|e| panic!("{e}\n{}", logs()));
    println!("composed unit in real time: held within 2 % {settled:?} after the step; brake_state at {rate} Hz");
    assert!(
        (50.0..=150.0).contains(&rate),
        "brake_state at {rate} Hz, default 100 Hz\n{}",
        logs()
    );
}
