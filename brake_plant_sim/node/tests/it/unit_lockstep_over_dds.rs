//! A composed unit (`brake_unit`) in lockstep with the disturbance generator over DDS, in
//! a private network namespace with only loopback: the `supporting_force` it publishes
//! equals the in-process coupled model (`brake_controller::closed_loop::run_scenario`) of
//! the same scenario at every step to 1e-9 relative, and no `valve_command` crosses the
//! network (the valve is in-process).

use super::lockstep_rig::log_tails;
use brake_msgs::SupportingForce;
use brake_node::env::DiscoveryRange;
use brake_node::ros::reliable_qos;
use brake_plant_sim::scenario::Scenario;
use brake_plant_sim_node::unit::UnitNodeConfig;
use brake_test_kit::dds::{runtime, test_node};
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, spawn_node, Procs};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

#[test]
fn a_composed_unit_over_dds_in_lockstep_is_the_in_process_coupled_model() {
    let scenario_text = crate::common::check_scenario("unit_lockstep_check", 0.05);
    if !rerun_test_in_netns(
        module_path!(),
        "a_composed_unit_over_dds_in_lockstep_is_the_in_process_coupled_model",
    ) {
        return;
    }
    let dir = scratch("unit_lockstep");
    let scenario_path = dir.join("scenario.yaml");
    std::fs::write(&scenario_path, &scenario_text).unwrap();
    let scenario = Scenario::from_yaml(&scenario_text, "inline").unwrap();
    let unit = UnitNodeConfig::default();
    let mut lp = brake_controller::closed_loop::BrakeLoop::new(
        unit.plant_config().plant_params(),
        unit.law_params(),
    )
    .unwrap();
    let start = lp.initial_state();
    let (reference, _) =
        brake_controller::closed_loop::run_scenario(&mut lp, &scenario, start).unwrap();
    let steps = reference.len() - 1;
    assert_eq!(steps, 1000);

    let (got, valve_writers) = runtime().block_on(async {
        let (ctx, mut node) = test_node("unit_lockstep_probe", DiscoveryRange::Subnet);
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
        let sc = format!("scenario:={}", scenario_path.display());
        let duration = format!("node.duration:={}", scenario.duration);
        let mut unit_args = vec!["--ros-args"];
        for p in [
            "node.wait_for_disturbance:=true",
            "unit.wait_for_demand:=true",
            "unit.publish_rate:=0.0",
            // The probe's reader: the bag of this test starts at step 0.
            "node.wait_for_subscribers:=1",
            duration.as_str(),
        ] {
            unit_args.extend(["-p", p]);
        }
        let _procs = Procs::from(vec![
            spawn_node(
                "brake_disturbance",
                &["--ros-args", "-p", sc.as_str()],
                &dir.join("disturbance.log"),
            ),
            spawn_node("brake_unit", &unit_args, &dir.join("unit.log")),
        ]);
        let mut got = BTreeMap::new();
        let mut stream = Box::pin(sub.async_stream());
        let deadline = Instant::now() + Duration::from_secs(120);
        while got.len() < steps && Instant::now() < deadline {
            match tokio::time::timeout(Duration::from_secs(10), stream.next()).await {
                Ok(Some(Ok((m, _)))) => {
                    got.insert(m.header.stamp.as_nanos(), m.force);
                }
                Ok(Some(Err(e))) => panic!("decoding supporting_force: {e:?}"),
                _ => break,
            }
        }
        // Whoever writes valve_command in this domain: nobody should.
        let valve_writers = ctx
            .domain_participant()
            .discovered_writers()
            .iter()
            .filter(|w| {
                w.publication_topic_data
                    .topic_name
                    .contains("valve_command")
            })
            .count();
        (got, valve_writers)
    });
    let logs = || log_tails(&dir, &["unit", "disturbance"], 15);
    assert_eq!(
        got.len(),
        steps,
        "received {} of {steps} steps\n{}",
        got.len(),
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
    assert!(reference.supporting_force[steps - 1] > 1000.0);
    assert_eq!(
        valve_writers, 0,
        "a valve_command writer in a composed unit's domain"
    );
    println!("composed unit over DDS: {steps} steps, worst relative difference {worst:e}");
}
