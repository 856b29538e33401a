//! A container (`brake_unit -p container.cars:=1 -p container.bogies_per_car:=2
//! -p container.discs_per_bogie:=2`): four composed units in one process on one DDS
//! participant, each in its own namespace with its own topics. Each unit is given a
//! demand of its own (20, 30, 40 and 50 bar of set pressure) and must hold its own within
//! 2 % for 0.5 s, within 20 s of start (functional, not timed: the loop settles in
//! 20-40 ms of its own time); the four units' `brake_state` writers are on one
//! participant.

use super::lockstep_rig::log_tails;
use brake_msgs::{ForceDemand, Header};
use brake_node::env::DiscoveryRange;
use brake_node::ros::reliable_qos;
use brake_test_kit::dds::{runtime, test_node};
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, spawn_node, Procs};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name};
use std::time::{Duration, Instant};

const BAR: f64 = 1e5 * std::f64::consts::PI * 0.01 * 0.01;

#[test]
fn a_container_steps_four_units_on_one_participant_each_to_its_own_demand() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_container_steps_four_units_on_one_participant_each_to_its_own_demand",
    ) {
        return;
    }
    let dir = scratch("unit_container");
    let units: Vec<(String, f64)> = (0..4)
        .map(|i| {
            let ns = format!("/car1/bogie{}/disc{}", i / 2 + 1, i % 2 + 1);
            (ns, (20.0 + 10.0 * i as f64) * BAR)
        })
        .collect();
    let outcome = runtime().block_on(async {
        let (ctx, mut node) = test_node("unit_container_probe", DiscoveryRange::Subnet);
        let mut demands = Vec::new();
        for (ns, _) in &units {
            let t = node
                .create_topic(
                    &Name::new(ns, "force_demand").unwrap(),
                    MessageTypeName::new("brake_msgs", "ForceDemand"),
                    &reliable_qos(),
                )
                .unwrap();
            demands.push(node.create_publisher::<ForceDemand>(&t, None).unwrap());
        }
        let namespaces: Vec<String> = units.iter().map(|u| u.0.clone()).collect();
        let subs = crate::common::brake_state_readers(&mut node, &namespaces);
        let mut streams: Vec<_> = subs.iter().map(|s| Box::pin(s.async_stream())).collect();
        let _procs = Procs::from(vec![spawn_node(
            "brake_unit",
            &[
                "--ros-args",
                "-p",
                "node.mode:=real_time",
                "-p",
                "container.cars:=1",
                "-p",
                "container.bogies_per_car:=2",
                "-p",
                "container.discs_per_bogie:=2",
            ],
            &dir.join("unit.log"),
        )]);
        let begin = Instant::now();
        let mut seen: Vec<Vec<(Instant, f64)>> = vec![Vec::new(); units.len()];
        let mut last_send = begin - Duration::from_secs(1);
        while begin.elapsed() < Duration::from_secs(20) {
            if last_send.elapsed() > Duration::from_millis(200) {
                for (w, (_, f)) in demands.iter().zip(&units) {
                    let _ = w.publish(ForceDemand {
                        header: Header::default(),
                        force: *f,
                    });
                }
                last_send = Instant::now();
            }
            for (i, s) in streams.iter_mut().enumerate() {
                while let Ok(Some(Ok((m, _)))) =
                    tokio::time::timeout(Duration::from_millis(1), s.next()).await
                {
                    seen[i].push((Instant::now(), m.supporting_force));
                }
            }
            let now = Instant::now();
            let held = |i: usize| {
                let want = units[i].1;
                let recent: Vec<_> = seen[i]
                    .iter()
                    .filter(|(t, _)| *t + Duration::from_millis(500) >= now)
                    .collect();
                recent.len() >= 20
                    && seen[i]
                        .first()
                        .is_some_and(|(t, _)| *t + Duration::from_millis(500) <= now)
                    && recent.iter().all(|(_, f)| (f - want).abs() <= 0.02 * want)
            };
            if (0..units.len()).all(held) {
                // The participants that write the units' brake_state.
                let prefixes: std::collections::BTreeSet<_> = ctx
                    .domain_participant()
                    .discovered_writers()
                    .iter()
                    .filter(|w| w.publication_topic_data.topic_name.ends_with("brake_state"))
                    .map(|w| w.writer_proxy.remote_writer_guid.prefix)
                    .collect();
                return Ok(prefixes.len());
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        Err(units
            .iter()
            .zip(&seen)
            .map(|((ns, f), s)| {
                format!(
                    "{ns}: demand {f:.1} N, {} states, last {:?}",
                    s.len(),
                    s.last().map(|x| x.1)
                )
            })
            .collect::<Vec<_>>()
            .join("; "))
    });
    let logs = || log_tails(&dir, &["unit"], 20);
    let participants =
        outcome.unwrap_or_else(|e| panic!("not every unit held its demand: {e}\n{}", logs()));
    assert_eq!(
        participants,
        1,
        "the units' brake_state writers are on {participants} participants, not one\n{}",
        logs()
    );
}
