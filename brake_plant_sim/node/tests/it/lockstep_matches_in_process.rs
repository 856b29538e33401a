//! A lockstep run of plant, controller and disturbance generator as three processes over DDS
//! reproduces the in-process split loop (`brake_controller::split_loop`) of the same
//! scenario: the same F_S at every step to 1e-9 relative. Runs inside a private network
//! namespace with only loopback.

use super::lockstep_rig;
use brake_msgs::SupportingForce;
use brake_node::env::DiscoveryRange;
use brake_node::ros::reliable_qos;
use brake_plant_sim::scenario::Scenario;
use brake_test_kit::dds::{runtime, test_node};
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, Procs};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

#[test]
fn lockstep_multi_process_run_reproduces_the_in_process_split_loop() {
    let scenario_text = crate::common::check_scenario("lockstep_check", 0.1);
    if !rerun_test_in_netns(
        module_path!(),
        "lockstep_multi_process_run_reproduces_the_in_process_split_loop",
    ) {
        return;
    }
    let dir = scratch("lockstep");
    let scenario_path = dir.join("scenario.yaml");
    std::fs::write(&scenario_path, &scenario_text).unwrap();
    let scenario = Scenario::from_yaml(&scenario_text, "inline").unwrap();
    let reference = brake_controller::split_loop::split_trace(
        Default::default(),
        Default::default(),
        &scenario,
    )
    .unwrap();
    assert_eq!(reference.len(), 2000);

    let got: BTreeMap<i64, f64> = runtime().block_on(async {
        let (_ctx, mut node) = test_node("lockstep_recorder", DiscoveryRange::Subnet);
        let topic = node
            .create_topic(
                &Name::new("/brake", "supporting_force").unwrap(),
                MessageTypeName::new("brake_msgs", "SupportingForce"),
                &reliable_qos(),
            )
            .unwrap();
        let sub = node
            .create_subscription::<SupportingForce>(&topic, None)
            .unwrap();
        let _procs = Procs::from(vec![
            lockstep_rig::controller(&dir, "controller.log", &[]),
            lockstep_rig::disturbance(&dir, &scenario_path),
            lockstep_rig::plant(&dir, "plant.log", 0.1, &[]),
        ]);
        let mut got = BTreeMap::new();
        let mut stream = Box::pin(sub.async_stream());
        let deadline = Instant::now() + Duration::from_secs(120);
        while got.len() < reference.len() && Instant::now() < deadline {
            match tokio::time::timeout(Duration::from_secs(10), stream.next()).await {
                Ok(Some(Ok((m, _)))) => {
                    got.insert(
                        m.header.stamp.sec as i64 * 1_000_000_000 + m.header.stamp.nanosec as i64,
                        m.force,
                    );
                }
                Ok(Some(Err(e))) => panic!("decoding supporting_force: {e:?}"),
                _ => break,
            }
        }
        got
    });
    let logs = || lockstep_rig::log_tails(&dir, &["plant", "controller", "disturbance"], 15);
    assert_eq!(
        got.len(),
        reference.len(),
        "received {} of {} steps\n{}",
        got.len(),
        reference.len(),
        logs()
    );
    let mut worst = 0.0f64;
    for (k, (stamp, force)) in got.iter().enumerate() {
        assert_eq!(*stamp, k as i64 * 50_000, "step {k} stamp");
        let r = reference.supporting_force[k];
        let rel = (force - r).abs() / r.abs().max(1.0);
        worst = worst.max(rel);
        assert!(
            rel <= 1e-9,
            "step {k}: DDS F_S {force} vs in-process {r}\n{}",
            logs()
        );
    }
    // The run went somewhere: the brake applied and F_S reached the ramped demand region.
    assert!(reference.supporting_force.last().unwrap() > &1000.0);
    println!(
        "lockstep: {} steps, worst relative difference {worst:e}",
        got.len()
    );
}
