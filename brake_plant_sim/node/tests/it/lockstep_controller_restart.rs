//! Lockstep over DDS: the controller SIGKILLed mid-run and started again continues where
//! the killed one stopped. The plant stalls (ERROR on `/diagnostics` after
//! `node.input_timeout`), sends back the controller state it holds
//! (`controller_state_held`), the new controller restores its spool from it, the plant
//! resumes (OK), and every F_S and p sample of the run equals the unbroken run's, bit for
//! bit. Runs inside a private network namespace with only loopback. Figures printed here
//! are the "Restart in lockstep" rows of docs/fail_safe.md.

use super::lockstep_rig;
use brake_msgs::standard::{DiagnosticArray, FluidPressure};
use brake_msgs::SupportingForce;
use brake_node::env::DiscoveryRange;
use brake_node::ros::reliable_qos;
use brake_test_kit::dds::{runtime, test_node};
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, Procs, Scratch};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name};
use std::collections::BTreeMap;
use std::process::Child;
use std::time::{Duration, Instant};

/// 0.3 s at the default 50 us step: 6000 steps; the demand steps up after the kill
/// point, so a controller that restarted from the released spool would differ there.
const SCENARIO: &str = "
name: lockstep_restart
duration: 0.3
demand: {ramp: {start_time: 0.0, duration: 0.02, from: 0.0, to: 1570.8}}
friction: {sinusoid: {offset: 0.36, amplitude: 0.02, frequency: 50.0}}
suspension_travel: {sinusoid: {offset: 0.0, amplitude: 0.004, frequency: 30.0}}
arm_length_change: {ramp: {start_time: 0.0, duration: 0.3, from: 0.0, to: 0.003}}
";
const STEPS: usize = 6000;
/// The controller is killed once the test has seen F_S of this sim time [ns].
const KILL_AT_NS: i64 = 100_000_000;
/// Wall time from the kill to the restart: past the plant's 2 s `node.input_timeout`,
/// so the stall is reported and the old writer is released.
const RESTART_AFTER: Duration = Duration::from_secs(3);

/// One `/diagnostics` status: arrival, level, node name, message, values.
type Status = (Instant, u8, String, String, Vec<(String, String)>);

#[derive(Default)]
struct Run {
    force: BTreeMap<i64, f64>,
    pressure: BTreeMap<i64, f64>,
    /// (arrival, level, node name, message, values) of every status.
    statuses: Vec<Status>,
    kill: Option<Instant>,
    restart: Option<Instant>,
}

fn controller(dir: &Scratch, log: &str) -> Child {
    lockstep_rig::controller(dir, log, &["node.restore_wait:=2.0"])
}

fn logs(dir: &Scratch) -> String {
    lockstep_rig::log_tails(
        dir,
        &["plant", "controller", "controller2", "disturbance"],
        15,
    )
}

/// One lockstep run of [`SCENARIO`]; with `kill`, the controller is SIGKILLed at
/// [`KILL_AT_NS`] and restarted [`RESTART_AFTER`] later.
fn run(dir: &Scratch, kill: bool) -> Run {
    let scenario_path = dir.join("scenario.yaml");
    std::fs::write(&scenario_path, SCENARIO).unwrap();
    runtime().block_on(async {
        let (_ctx, mut node) = test_node("lockstep_restart_watch", DiscoveryRange::Subnet);
        // A deep history: no sample is overwritten before the test takes it.
        let qos = reliable_qos().history(ros2_client::qos::History::KeepLast { depth: 4096 });
        let topic = |node: &mut ros2_client::Node, ns: &str, name: &str, pkg: &str, ty: &str| {
            node.create_topic(
                &Name::new(ns, name).unwrap(),
                MessageTypeName::new(pkg, ty),
                &qos,
            )
            .unwrap()
        };
        let t_force = topic(
            &mut node,
            "/brake",
            "supporting_force",
            "brake_msgs",
            "SupportingForce",
        );
        let t_p = topic(
            &mut node,
            "/brake",
            "pressure",
            "sensor_msgs",
            "FluidPressure",
        );
        let t_diag = topic(
            &mut node,
            "/",
            "diagnostics",
            "diagnostic_msgs",
            "DiagnosticArray",
        );
        let force = node
            .create_subscription::<SupportingForce>(&t_force, None)
            .unwrap();
        let pressure = node
            .create_subscription::<FluidPressure>(&t_p, None)
            .unwrap();
        let diag = node
            .create_subscription::<DiagnosticArray>(&t_diag, None)
            .unwrap();
        let mut first = Some(controller(dir, "controller.log"));
        let mut procs = Procs::from(vec![
            lockstep_rig::disturbance(dir, &scenario_path),
            lockstep_rig::plant(dir, "plant.log", 0.3, &[]),
        ]);
        let mut r = Run::default();
        let mut fs = Box::pin(force.async_stream());
        let mut ps = Box::pin(pressure.async_stream());
        let mut ds = Box::pin(diag.async_stream());
        let deadline = Instant::now() + Duration::from_secs(180);
        let stamp = |t: brake_msgs::Time| t.sec as i64 * 1_000_000_000 + t.nanosec as i64;
        while (r.force.len() < STEPS || r.pressure.len() < STEPS) && Instant::now() < deadline {
            if let Some(t) = r.kill {
                if r.restart.is_none() && t.elapsed() >= RESTART_AFTER {
                    procs.push(controller(dir, "controller2.log"));
                    r.restart = Some(Instant::now());
                }
            }
            tokio::select! {
                Some(m) = fs.next() => {
                    let (m, _) = m.expect("decoding supporting_force");
                    let k = stamp(m.header.stamp);
                    // A resend of a stalled step repeats the same sample.
                    if let Some(old) = r.force.insert(k, m.force) {
                        assert_eq!(old.to_bits(), m.force.to_bits(), "resent F_S at {k} ns");
                    }
                    if kill && k >= KILL_AT_NS && r.kill.is_none() {
                        if let Some(mut c) = first.take() {
                            let _ = c.kill();
                            let _ = c.wait();
                        }
                        r.kill = Some(Instant::now());
                    }
                }
                Some(m) = ps.next() => {
                    let (m, _) = m.expect("decoding pressure");
                    r.pressure.insert(stamp(m.header.stamp), m.fluid_pressure);
                }
                Some(m) = ds.next() => {
                    let (m, _) = m.expect("decoding /diagnostics");
                    for s in m.status {
                        let values = s.values.into_iter().map(|kv| (kv.key, kv.value)).collect();
                        r.statuses.push((Instant::now(), s.level, s.name, s.message, values));
                    }
                }
                _ = tokio::time::sleep(Duration::from_millis(100)) => {}
            }
        }
        // Dropped with the group: SIGINT, then SIGKILL after the grace.
        if let Some(c) = first.take() {
            procs.push(c);
        }
        r
    })
}

fn value<'a>(values: &'a [(String, String)], key: &str) -> Option<&'a str> {
    values
        .iter()
        .find(|(k, _)| k == key)
        .map(|(_, v)| v.as_str())
}

#[test]
fn a_restarted_lockstep_controller_continues_the_unbroken_run() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_restarted_lockstep_controller_continues_the_unbroken_run",
    ) {
        return;
    }
    let dir_a = scratch("lockstep_unbroken");
    let unbroken = run(&dir_a, false);
    assert_eq!(
        unbroken.force.len(),
        STEPS,
        "unbroken run\n{}",
        logs(&dir_a)
    );
    assert_eq!(
        unbroken.pressure.len(),
        STEPS,
        "unbroken run\n{}",
        logs(&dir_a)
    );

    let dir = scratch("lockstep_restart");
    let broken = run(&dir, true);
    let (t_kill, t_restart) = (broken.kill.unwrap(), broken.restart.unwrap());
    assert_eq!(broken.force.len(), STEPS, "restarted run\n{}", logs(&dir));
    assert_eq!(
        broken.pressure.len(),
        STEPS,
        "restarted run\n{}",
        logs(&dir)
    );

    // 1. Every sample equals the unbroken run's, bit for bit (the lockstep loop is
    // deterministic and the restored spool state is the killed controller's).
    let mut differ = 0;
    let mut worst = 0.0f64;
    // The first differing stamp [ns]: before the kill, the runs already parted without a
    // restart (stderr keeps only its tail, so it is printed on stdout below).
    let mut first: Option<i64> = None;
    for (series, a, b) in [
        ("F_S", &unbroken.force, &broken.force),
        ("p", &unbroken.pressure, &broken.pressure),
    ] {
        for ((ka, va), (kb, vb)) in a.iter().zip(b.iter()) {
            assert_eq!(ka, kb, "{series} stamps");
            if va.to_bits() != vb.to_bits() {
                differ += 1;
                first = Some(first.map_or(*ka, |f| f.min(*ka)));
                worst = worst.max((va - vb).abs());
                eprintln!("{series} at {ka} ns: unbroken {va}, restarted {vb}");
            }
        }
    }
    println!(
        "compared {} F_S and {} p samples: {differ} differ (largest difference {worst:e}, first at {})",
        STEPS,
        STEPS,
        first.map_or("none".into(), |f| format!("t = {} s", f as f64 * 1e-9)),
    );
    assert_eq!(differ, 0, "{}", logs(&dir));
    // The run went through the restart into the demand's region, not only before it.
    assert!(broken.force[&((STEPS as i64 - 1) * 50_000)] > 1000.0);

    // 2. The plant reported the stall (ERROR, naming valve_command) and its recovery (OK).
    let plant =
        |s: &&(Instant, u8, String, String, Vec<(String, String)>)| s.2.contains("brake_plant_sim");
    let stall = broken
        .statuses
        .iter()
        .filter(plant)
        .find(|s| s.1 == 2 && s.3.contains("lockstep stalled"))
        .unwrap_or_else(|| panic!("no stall report\n{}", logs(&dir)));
    assert!(stall.3.contains("valve_command"), "{}", stall.3);
    let stalled_at: f64 = value(&stall.4, "sim_time_s").unwrap().parse().unwrap();
    let resumed = broken
        .statuses
        .iter()
        .filter(plant)
        .find(|s| s.1 == 0 && s.3.contains("lockstep resumed"))
        .unwrap_or_else(|| panic!("no resume report\n{}", logs(&dir)));
    assert!(
        resumed.0 > t_restart,
        "resumed before the restart: {}",
        resumed.3
    );
    // 3. The new controller said where it continued from: the step before the one the
    // plant waited on, or that step itself (its state went out, its command did not).
    let restored = broken
        .statuses
        .iter()
        .find(|s| s.3.contains("restored from the controller state"))
        .unwrap_or_else(|| panic!("no restore status\n{}", logs(&dir)));
    assert_eq!(restored.1, 0, "{}", restored.3);
    let from: f64 = value(&restored.4, "restored_step_s")
        .unwrap()
        .parse()
        .unwrap();
    let steps_back = ((stalled_at - from) / 50e-6).round();
    assert!(
        (0.0..=1.0).contains(&steps_back),
        "restored from {from} s, plant waited at {stalled_at} s"
    );
    let ms = |d: Duration| d.as_secs_f64() * 1e3;
    // How much of the plant's held-state history the new controller was given before it
    // restored (RustDDS replays every sample the dead reader left unacknowledged).
    println!(
        "held states received before the restore: {} (oldest of step t = {} s)",
        value(&restored.4, "held_received").unwrap_or("?"),
        value(&restored.4, "held_oldest_step_s").unwrap_or("?"),
    );
    println!(
        "controller killed: the plant stalled at sim time {:.4} s (the test saw {:.4} s); stall ERROR {:.0} ms after the kill; restored from step {from} s ({steps_back} step back); resumed {:.0} ms after the restart",
        stalled_at,
        KILL_AT_NS as f64 * 1e-9,
        ms(stall.0 - t_kill),
        ms(resumed.0 - t_restart),
    );
}
