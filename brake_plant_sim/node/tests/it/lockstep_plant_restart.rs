//! Lockstep over DDS: the plant SIGKILLed mid-run and started again. Its state is the
//! physics, which nothing outside it holds, so the designed behaviour is that the run
//! does not continue: the new plant starts at t = 0, the generator and controller refuse
//! its samples (a second writer of `/clock` and `supporting_force` while the killed one
//! is still in discovery, and a step behind the one they answered), and the new plant
//! reports the stall at t = 0 naming what it waits for. Nothing is stepped with a
//! mixed-up state; the run is to be started over (docs/fail_safe.md, "Restart in
//! lockstep"). Runs inside a private network namespace with only loopback.

use super::lockstep_rig;
use brake_msgs::standard::DiagnosticArray;
use brake_msgs::{SupportingForce, ValveCommand};
use brake_node::env::DiscoveryRange;
use brake_node::ros::reliable_qos;
use brake_test_kit::dds::{runtime, test_node};
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, Procs, Scratch};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name};
use std::process::Child;
use std::time::{Duration, Instant};

const SCENARIO: &str = "
name: lockstep_plant_restart
duration: 10.0
demand: {constant: {value: 1570.8}}
friction: {constant: {value: 0.38}}
";

fn plant(dir: &Scratch, log: &str) -> Child {
    lockstep_rig::plant(dir, log, 10.0, &["node.input_timeout:=1.0"])
}

fn logs(dir: &Scratch) -> String {
    lockstep_rig::log_tails(dir, &["plant", "plant2", "controller", "disturbance"], 12)
}

#[test]
fn a_restarted_lockstep_plant_reports_the_stall_at_t0_and_steps_nothing() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_restarted_lockstep_plant_reports_the_stall_at_t0_and_steps_nothing",
    ) {
        return;
    }
    let dir = scratch("lockstep_plant_restart");
    let scenario_path = dir.join("scenario.yaml");
    std::fs::write(&scenario_path, SCENARIO).unwrap();
    runtime().block_on(async {
        let (_ctx, mut node) = test_node("plant_restart_watch", DiscoveryRange::Subnet);
        let qos = reliable_qos();
        let topic = |ns: &str, name: &str, pkg: &str, ty: &str| {
            node.create_topic(&Name::new(ns, name).unwrap(), MessageTypeName::new(pkg, ty), &qos)
                .unwrap()
        };
        let t_force = topic("/brake", "supporting_force", "brake_msgs", "SupportingForce");
        let t_cmd = topic("/brake", "valve_command", "brake_msgs", "ValveCommand");
        let t_diag = topic("/", "diagnostics", "diagnostic_msgs", "DiagnosticArray");
        let force = node.create_subscription::<SupportingForce>(&t_force, None).unwrap();
        let cmd = node.create_subscription::<ValveCommand>(&t_cmd, None).unwrap();
        let diag = node.create_subscription::<DiagnosticArray>(&t_diag, None).unwrap();
        let mut first = plant(&dir, "plant.log");
        let mut procs = Procs::from(vec![
            lockstep_rig::controller(&dir, "controller.log", &[]),
            lockstep_rig::disturbance(&dir, &scenario_path),
        ]);
        let (mut fs, mut cs, mut ds) = (
            Box::pin(force.async_stream()),
            Box::pin(cmd.async_stream()),
            Box::pin(diag.async_stream()),
        );
        let stamp = |t: brake_msgs::Time| t.sec as i64 * 1_000_000_000 + t.nanosec as i64;
        // Run until the loop is well under way.
        let deadline = Instant::now() + Duration::from_secs(60);
        let mut last_force = 0;
        while last_force < 50_000_000 && Instant::now() < deadline {
            if let Ok(Some(Ok((m, _)))) = tokio::time::timeout(Duration::from_secs(5), fs.next()).await {
                last_force = stamp(m.header.stamp);
            }
        }
        assert!(last_force >= 50_000_000, "the loop did not run\n{}", logs(&dir));
        let _ = first.kill();
        let _ = first.wait();
        let t_restart = Instant::now();
        procs.push(plant(&dir, "plant2.log"));
        // (since the restart, message, values) of the first stall report.
        type Stall = (Duration, String, Vec<(String, String)>);
        let mut stall: Option<Stall> = None;
        let mut commands_before_kill_step = 0;
        let mut forces_at_zero = 0;
        let watch_until = t_restart + Duration::from_secs(8);
        while Instant::now() < watch_until {
            tokio::select! {
                Some(Ok((m, _))) = fs.next() => {
                    if stamp(m.header.stamp) == 0 { forces_at_zero += 1; }
                }
                Some(Ok((m, _))) = cs.next() => {
                    // A command for a step the new plant takes (it starts at t = 0; the
                    // reader's backlog holds only commands of about t = 50 ms): never.
                    if stamp(m.header.stamp) < 5_000_000 { commands_before_kill_step += 1; }
                }
                Some(Ok((m, _))) = ds.next() => {
                    for s in m.status {
                        if stall.is_none() && s.level == 2 && s.message.contains("lockstep stalled") {
                            let values = s.values.into_iter().map(|kv| (kv.key, kv.value)).collect();
                            stall = Some((t_restart.elapsed(), s.message, values));
                        }
                    }
                }
                _ = tokio::time::sleep(Duration::from_millis(100)) => {}
            }
        }
        let (after, message, values) =
            stall.unwrap_or_else(|| panic!("the new plant reported no stall\n{}", logs(&dir)));
        let at = values.iter().find(|(k, _)| k == "sim_time_s").map(|(_, v)| v.clone());
        println!(
            "plant restarted: stall ERROR {:.0} ms after the restart: {message}; F_S samples stamped 0 seen: {forces_at_zero}",
            after.as_secs_f64() * 1e3
        );
        assert_eq!(at.as_deref(), Some("0"), "{message}");
        // Within the new plant's start (a second or two on a loaded host) plus its 1 s
        // input_timeout and one 200 ms resend.
        assert!(after <= Duration::from_secs(6), "{after:?}");
        assert_eq!(commands_before_kill_step, 0, "the controller answered a restarted plant");
    });
}
