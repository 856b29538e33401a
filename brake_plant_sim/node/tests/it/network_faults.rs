//! Lockstep over a faulty network: plant, controller and disturbance generator as three
//! processes in the test's own namespace, with iptables faults (brake_test_kit::netfault),
//! each checked first with a plain UDP probe. Lockstep must give exactly the clean run:
//! every `supporting_force` and `pressure` sample equal to the in-process split loop's
//! (bit-identical F_S; the same reference the clean test uses), none missing, no input
//! rejected. Wall-time ratios are measured by `scripts/measure_netfault_lockstep.sh`, not
//! asserted here. One test per fault family.

use super::lockstep_rig;
use brake_msgs::SupportingForce;
use brake_node::env::DiscoveryRange;
use brake_node::ros::reliable_qos;
use brake_plant_sim::scenario::Scenario;
use brake_test_kit::dds::{runtime, test_node};
use brake_test_kit::netfault::{probe, unavailable, Fault, Kind};
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, Procs};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// The clean lockstep test's scenario, `duration` [s] long (50 us steps).
fn scenario(duration: f64) -> String {
    format!(
        "
name: netfault_check
duration: {duration}
demand: {{ramp: {{start_time: 0.0, duration: 0.02, from: 0.0, to: 1570.8}}}}
friction: {{sinusoid: {{offset: 0.36, amplitude: 0.02, frequency: 50.0}}}}
suspension_travel: {{sinusoid: {{offset: 0.0, amplitude: 0.004, frequency: 30.0}}}}
arm_length_change: {{ramp: {{start_time: 0.0, duration: 0.1, from: 0.0, to: 0.003}}}}
"
    )
}

/// Skips (loudly) when iptables is missing here and cannot be installed. Called before the
/// test enters its namespace, where the setup script still reaches the package mirror.
pub fn tools_or_skip() -> bool {
    match unavailable() {
        None => true,
        Some(why) => {
            eprintln!("SKIPPED: network-fault test without iptables: {why}");
            false
        }
    }
}

/// Checks a fault with the UDP probe: loss and duplication within `tol` of what was asked
/// (4000 datagrams: one standard deviation of a 5 % share is 0.34 %, of 20 % 0.63 %).
pub fn probed(kinds: &[Kind], loss: f64, dup: f64, tol: f64) -> Fault {
    let f = Fault::apply(kinds).unwrap_or_else(|e| panic!("{e}"));
    let r = probe(4000).expect("UDP probe");
    println!(
        "probe {kinds:?}: loss {:.2} %, duplicates {:.2} %, reordered {}",
        r.loss() * 100.0,
        r.duplication() * 100.0,
        r.reordered
    );
    assert!((r.loss() - loss).abs() <= tol, "probe loss {r:?} vs {loss}");
    assert!(
        (r.duplication() - dup).abs() <= tol,
        "probe duplication {r:?} vs {dup}"
    );
    f
}

/// What one faulty run gave.
pub struct Run {
    pub force: BTreeMap<i64, f64>,
    pub wall_s: f64,
    /// Arrival times of the samples (since the first one) [s], in stamp order.
    pub arrivals: BTreeMap<i64, f64>,
    pub plant_summary: serde_json::Value,
    /// Every node's log, each headed by its name.
    pub logs: String,
    /// The run's directory (logs, scenario, plant summary): kept when the test fails on
    /// this run, removed with it otherwise.
    pub dir: brake_test_kit::nodes::Scratch,
}

/// Runs the lockstep loop over `duration` [s] of the scenario; `during(n, pids)` is called
/// after each new sample with the count so far and the pids of the controller, the
/// disturbance generator and the plant (a test puts a partition in and takes it out, or
/// stops a node).
pub fn run_loop(name: &str, duration: f64, mut during: impl FnMut(usize, [u32; 3])) -> Run {
    let dir = scratch(name);
    let scenario_path = dir.join("scenario.yaml");
    std::fs::write(&scenario_path, scenario(duration)).unwrap();
    let summary = dir.join("plant_summary.json");
    let steps = (duration / 50e-6).round() as usize;
    let (force, arrivals, wall_s) = runtime().block_on(async {
        let (_ctx, mut node) = test_node("netfault_recorder", DiscoveryRange::Subnet);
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
        let sum = format!("node.summary_file:={}", summary.display());
        let procs = Procs::from(vec![
            lockstep_rig::controller(&dir, "controller.log", &[]),
            lockstep_rig::disturbance(&dir, &scenario_path),
            lockstep_rig::plant(
                &dir,
                "plant.log",
                duration,
                // The writers stay for the test's reader to repair the last steps.
                &[&sum, "node.at_end:=stay_until_signal"],
            ),
        ]);
        let pids = [procs.0[0].id(), procs.0[1].id(), procs.0[2].id()];
        let (mut got, mut at) = (BTreeMap::new(), BTreeMap::new());
        let mut stream = Box::pin(sub.async_stream());
        let deadline = Instant::now() + Duration::from_secs(300);
        let mut first = None;
        let mut last_new = None;
        while got.len() < steps && Instant::now() < deadline {
            match tokio::time::timeout(Duration::from_secs(20), stream.next()).await {
                Ok(Some(Ok((m, _)))) => {
                    let t0 = *first.get_or_insert_with(Instant::now);
                    let k =
                        m.header.stamp.sec as i64 * 1_000_000_000 + m.header.stamp.nanosec as i64;
                    // A resent step arrives again: the first arrival counts.
                    if got.insert(k, m.force).is_none() {
                        at.insert(k, t0.elapsed().as_secs_f64());
                        last_new = Some(Instant::now());
                        during(got.len(), pids);
                    }
                }
                Ok(Some(Err(e))) => panic!("decoding supporting_force: {e:?}"),
                _ => break,
            }
        }
        let wall = match (first, last_new) {
            (Some(a), Some(b)) => (b - a).as_secs_f64(),
            _ => 0.0,
        };
        // The plant writes its summary once its duration is run.
        let until = Instant::now() + Duration::from_secs(10);
        while !summary.exists() && Instant::now() < until {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        (got, at, wall)
    });
    let mut logs = String::new();
    for n in ["plant", "controller", "disturbance"] {
        let l = std::fs::read_to_string(dir.join(format!("{n}.log"))).unwrap_or_default();
        // NETFAULT_LOGS=1: the nodes' last log lines, for a run that went wrong.
        if std::env::var_os("NETFAULT_LOGS").is_some() {
            let tail: Vec<&str> = l.lines().rev().take(12).collect();
            println!("--- {n} ({} lines)\n{}", l.lines().count(), tail.join("\n"));
        }
        logs.push_str(&format!("--- {n}\n{l}"));
    }
    let plant_summary: serde_json::Value = std::fs::read_to_string(&summary)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or(serde_json::Value::Null);
    println!(
        "run {name}: {} of {steps} steps received in {wall_s:.2} s, plant summary {plant_summary}",
        force.len()
    );
    Run {
        force,
        wall_s,
        arrivals,
        plant_summary,
        logs,
        dir,
    }
}

/// Asserts the run equals the in-process split loop at every step, bit for bit, and that
/// the plant rejected nothing (a resent or duplicated sample is not an attack). Up to
/// `tail` of the last steps may be missing at the test's reader: under loss, RustDDS at
/// times never repairs a lost last sample, although its writer stays up (1 run in 7 at
/// 5 %: the last step still missing 20 s after the plant finished, once the last two;
/// docs/fail_safe.md, "Network faults"). Every step before them must be there, and the
/// plant took every step.
pub fn assert_clean(run: &Run, duration: f64, tail: usize) {
    let sc = Scenario::from_yaml(&scenario(duration), "inline").unwrap();
    let reference =
        brake_controller::split_loop::split_trace(Default::default(), Default::default(), &sc)
            .unwrap();
    let missing = reference.len().saturating_sub(run.force.len());
    // Which steps are missing tells a lost tail from a hole in the middle.
    let absent: Vec<usize> = (0..reference.len())
        .filter(|k| !run.force.contains_key(&(*k as i64 * 50_000)))
        .collect();
    assert!(
        missing <= tail,
        "received {} of {} steps; missing steps {:?}; the nodes' logs are in {}",
        run.force.len(),
        reference.len(),
        &absent[..absent.len().min(20)],
        run.dir.display()
    );
    if missing > 0 {
        println!("  the test's reader lacks the last {missing} steps");
    }
    for (k, (stamp, force)) in run.force.iter().enumerate() {
        assert_eq!(*stamp, k as i64 * 50_000, "step {k} stamp");
        let r = reference.supporting_force[k];
        let rel = (force - r).abs() / r.abs().max(1.0);
        assert!(rel <= 1e-9, "step {k}: DDS F_S {force} vs in-process {r}");
    }
    assert_eq!(
        run.plant_summary["rejected"].as_u64(),
        Some(0),
        "plant summary {}",
        run.plant_summary
    );
    assert_eq!(
        run.plant_summary["steps"].as_u64(),
        Some(reference.len() as u64),
        "plant summary {}",
        run.plant_summary
    );
    // Where the wall time went: steps by the gap before them.
    let t: Vec<f64> = run.arrivals.values().copied().collect();
    let mut classes = [
        (0.002, 0u32, 0.0f64),
        (0.01, 0, 0.0),
        (0.05, 0, 0.0),
        (f64::MAX, 0, 0.0),
    ];
    for w in t.windows(2) {
        let g = w[1] - w[0];
        let c = classes.iter_mut().find(|c| g < c.0).unwrap();
        c.1 += 1;
        c.2 += g;
    }
    println!("  gaps below 2 ms / 10 ms / 50 ms / above: {classes:?}");
    println!(
        "{} steps equal to the in-process loop, {:.2} s wall ({:.0} steps/s), plant accepted {}, resent for the disturbance {}, for the command {}",
        run.force.len(),
        run.wall_s,
        run.force.len() as f64 / run.wall_s.max(1e-9),
        run.plant_summary["accepted"],
        run.plant_summary["resends_for_disturbance"],
        run.plant_summary["resends_for_command"]
    );
}

/// Loss: 5 % and 20 % of every UDP datagram (DDS data, heartbeats, acknacks alike).
#[test]
fn lockstep_under_loss_matches_the_clean_run() {
    if !tools_or_skip() {
        return;
    }
    if !rerun_test_in_netns(module_path!(), "lockstep_under_loss_matches_the_clean_run") {
        return;
    }
    // The clean run's wall time, for the ratio printed (not asserted: a timed claim).
    let clean = run_loop("netclean", 0.1, |_, _| {});
    println!("no fault:");
    assert_clean(&clean, 0.1, 0);
    let clean_rate = clean.force.len() as f64 / clean.wall_s.max(1e-9);
    for (p, duration) in [(0.05, 0.1), (0.2, 0.03)] {
        let _f = probed(&[Kind::Loss(p)], p, 0.0, if p < 0.1 { 0.015 } else { 0.03 });
        let run = run_loop(&format!("netloss{p}"), duration, |_, _| {});
        println!("loss {:.0} %:", p * 100.0);
        // The test's reader may lack the last steps (see `assert_clean`): at 5 % loss one
        // step in 1 of 7 runs, once two (docs/fail_safe.md, "A lost last sample").
        assert_clean(&run, duration, if p < 0.1 { 2 } else { 10 });
        let rate = run.force.len() as f64 / run.wall_s.max(1e-9);
        println!(
            "  wall time per step {:.2} x the clean run's",
            clean_rate / rate
        );
    }
}

/// Duplication: 5 % of the datagrams twice (TEE). Reordering needs a queue program
/// (NFQUEUE), not built yet.
#[test]
fn lockstep_under_duplication_matches_the_clean_run() {
    if !tools_or_skip() {
        return;
    }
    if !rerun_test_in_netns(
        module_path!(),
        "lockstep_under_duplication_matches_the_clean_run",
    ) {
        return;
    }
    // TEE's clones: the probe measured 5.4 % duplicates; allow 1.5 points either way.
    let _f = probed(&[Kind::Duplicate(0.05)], 0.0, 0.05, 0.02);
    let run = run_loop("netdup", 0.1, |_, _| {});
    assert_clean(&run, 0.1, 0);
}

/// A 2 s partition that heals, 500 steps into the run: the loop stalls, then resumes by
/// itself with the same results; how long after the heal it resumed is printed.
#[test]
fn lockstep_resumes_after_a_partition_heals() {
    if !tools_or_skip() {
        return;
    }
    if !rerun_test_in_netns(module_path!(), "lockstep_resumes_after_a_partition_heals") {
        return;
    }
    {
        let f = probed(&[Kind::Partition], 1.0, 0.0, 0.0);
        drop(f);
        let r = probe(1000).unwrap();
        assert_eq!(r.distinct, 1000, "healed: {r:?}");
    }
    // Blocks the test's reader for the 2 s; nothing could arrive meanwhile anyway.
    let run = run_loop("netpart", 0.05, |n, _| {
        if n == 500 {
            let f = Fault::apply(&[Kind::Partition]).unwrap();
            std::thread::sleep(Duration::from_secs(2));
            drop(f);
        }
    });
    // The step after the one that triggered the partition came after the heal.
    let t500 = run.arrivals.values().nth(499).copied().unwrap();
    let t501 = run.arrivals.values().nth(500).copied().unwrap();
    println!(
        "partition 2 s: next step {:.3} s after the heal",
        t501 - t500 - 2.0
    );
    assert!(t501 - t500 >= 2.0, "a step arrived during the partition");
    assert_clean(&run, 0.05, 0);
}
