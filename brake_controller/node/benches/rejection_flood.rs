//! What a flood of rejected samples costs the loop, measured side by side in one run
//! inside a private network namespace (loopback only).
//!
//! Each round runs the lockstep loop (plant and controller processes, default
//! parameters, a constant 1570.8 N demand) twice: undisturbed, then with a second writer
//! in this process publishing `ForceDemand { force: NaN }` on absolute 0.1 ms deadlines
//! (10 kHz) from the loop's first step to its last. Every flood sample is rejected by the
//! controller. Per run: the loop's steps per second (the plant's `/clock` arrivals), the
//! controller's log lines about rejected samples, and its `/diagnostics` arrays. The table
//! gives the medians over the rounds and the flood/undisturbed ratio of the rates.
//!
//! `cargo bench -p brake_controller_node --bench rejection_flood`. Environment:
//! `BRAKE_BENCH_ROUNDS` (default 3), `BRAKE_BENCH_FLOOD_STEPS` (loop steps per run,
//! default 30 000, about 10 s of wall time), `BRAKE_BENCH_FLOOD_HZ` (default 10 000).
//! The flood's own sender shares the machine's cores with the loop, so the figure is an
//! upper bound on what the rejections themselves cost.

mod common;

use brake_msgs::standard::{Clock, DiagnosticArray};
use brake_msgs::{ForceDemand, Header};
use brake_node::ros::reliable_qos;
use brake_node::rt::{RealTimeSettings, Ticker};
use common::{bench_node, env_f64, pct, reader_thread, spawn, topic};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const DEMAND_N: f64 = 1570.8;

/// One run's figures.
struct Run {
    steps_per_s: f64,
    flood_sent: u64,
    flood_seconds: f64,
    log_lines: usize,
    diagnostics_arrays: u64,
}

fn run(tag: &str, steps: u64, flood_hz: f64, logs: &std::path::Path) -> Run {
    let (_ctx, mut node) = bench_node(&format!("bench_flood_{tag}"));
    let stop = Arc::new(AtomicBool::new(false));
    let arrivals: Arc<Mutex<Vec<Instant>>> = Default::default();
    let ct = topic(
        &mut node,
        "/",
        "clock",
        "rosgraph_msgs",
        "Clock",
        &reliable_qos(),
    );
    let a = arrivals.clone();
    let clock_reader = reader_thread(
        node.create_subscription::<Clock>(&ct, None).unwrap(),
        stop.clone(),
        RealTimeSettings::default(),
        move |_m: Clock| a.lock().unwrap().push(Instant::now()),
    );
    let dt = topic(
        &mut node,
        "/",
        "diagnostics",
        "diagnostic_msgs",
        "DiagnosticArray",
        &reliable_qos(),
    );
    let arrays = Arc::new(AtomicU64::new(0));
    let n = arrays.clone();
    let diag_reader = reader_thread(
        node.create_subscription::<DiagnosticArray>(&dt, None)
            .unwrap(),
        stop.clone(),
        RealTimeSettings::default(),
        move |m: DiagnosticArray| {
            if m.status
                .iter()
                .any(|s| s.name.ends_with("/brake_controller"))
            {
                n.fetch_add(1, Ordering::Relaxed);
            }
        },
    );
    let demand_topic = topic(
        &mut node,
        "/brake",
        "force_demand",
        "brake_msgs",
        "ForceDemand",
        &reliable_qos(),
    );
    let demand = node
        .create_publisher::<ForceDemand>(&demand_topic, None)
        .unwrap();
    let flood = node
        .create_publisher::<ForceDemand>(&demand_topic, None)
        .unwrap();
    let controller_log = logs.join(format!("{tag}_controller.log"));
    let _controller = spawn(
        env!("CARGO_BIN_EXE_brake_controller"),
        &[],
        &controller_log.to_string_lossy(),
    );
    let t = Instant::now();
    while demand.get_subscription_count(&node) == 0 && t.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    let _ = demand.publish(ForceDemand {
        header: Header::default(),
        force: DEMAND_N,
    });
    let plant_bin = brake_test_kit::netns::sibling_binary("brake_plant_sim");
    let mut plant = spawn(
        &plant_bin.to_string_lossy(),
        &[format!("node.duration:={}", steps as f64 * 50e-6)],
        &logs.join(format!("{tag}_plant.log")).to_string_lossy(),
    );
    // The flood starts with the loop's first step and ends with the plant.
    let t = Instant::now();
    while arrivals.lock().unwrap().is_empty() && t.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(1));
    }
    let flood_stop = Arc::new(AtomicBool::new(false));
    let sender = (flood_hz > 0.0).then(|| {
        let flood_stop = flood_stop.clone();
        std::thread::spawn(move || {
            let mut ticker = Ticker::new((1e9 / flood_hz) as i64, 0);
            let (t0, mut sent) = (Instant::now(), 0u64);
            while !flood_stop.load(Ordering::Relaxed) {
                ticker.wait();
                let ok = flood.publish(ForceDemand {
                    header: Header::default(),
                    force: f64::NAN,
                });
                sent += u64::from(ok.is_ok());
            }
            (sent, t0.elapsed().as_secs_f64())
        })
    });
    let t = Instant::now();
    while t.elapsed() < Duration::from_secs(300) {
        if let Ok(Some(_)) = plant.0[0].try_wait() {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    flood_stop.store(true, Ordering::Relaxed);
    let (flood_sent, flood_seconds) = sender.map_or((0, 0.0), |h| h.join().unwrap());
    // The last aggregated report comes one report interval (1 s) after the flood.
    std::thread::sleep(Duration::from_millis(1500));
    stop.store(true, Ordering::Relaxed);
    clock_reader.join().unwrap();
    diag_reader.join().unwrap();
    drop(_controller);
    let a = arrivals.lock().unwrap();
    let steps_per_s = if a.len() > 100 {
        (a.len() - 1) as f64 / (a[a.len() - 1] - a[0]).as_secs_f64()
    } else {
        f64::NAN
    };
    let log_lines = std::fs::read_to_string(&controller_log)
        .unwrap_or_default()
        .lines()
        .filter(|l| l.contains("rejected sample"))
        .count();
    Run {
        steps_per_s,
        flood_sent,
        flood_seconds,
        log_lines,
        diagnostics_arrays: arrays.load(Ordering::Relaxed),
    }
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        println!("rejection_flood: bench");
        return;
    }
    common::enter_private_netns();
    let rounds = env_f64("BRAKE_BENCH_ROUNDS", 3.0).max(1.0) as usize;
    let steps = env_f64("BRAKE_BENCH_FLOOD_STEPS", 30_000.0) as u64;
    let hz = env_f64("BRAKE_BENCH_FLOOD_HZ", 10_000.0);
    let logs = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("rejection_flood");
    std::fs::create_dir_all(&logs).unwrap();
    println!(
        "rejection_flood: {rounds} rounds of {steps} lockstep steps, undisturbed then under a {hz} Hz NaN-demand flood; node logs in {}",
        logs.display()
    );
    let (mut calm, mut flooded) = (Vec::new(), Vec::new());
    for r in 0..rounds {
        calm.push(run(&format!("calm{r}"), steps, 0.0, &logs));
        flooded.push(run(&format!("flood{r}"), steps, hz, &logs));
        let (c, f) = (calm.last().unwrap(), flooded.last().unwrap());
        println!(
            "round {r}: {:.0} -> {:.0} steps/s; flood {} samples in {:.1} s ({:.0} Hz), {} log lines, {} diagnostics arrays (undisturbed: {} lines, {} arrays)",
            c.steps_per_s,
            f.steps_per_s,
            f.flood_sent,
            f.flood_seconds,
            f.flood_sent as f64 / f.flood_seconds.max(1e-9),
            f.log_lines,
            f.diagnostics_arrays,
            c.log_lines,
            c.diagnostics_arrays,
        );
    }
    let med = |v: &[Run], f: fn(&Run) -> f64| pct(&mut v.iter().map(f).collect::<Vec<_>>(), 0.5);
    let (c, f) = (
        med(&calm, |r| r.steps_per_s),
        med(&flooded, |r| r.steps_per_s),
    );
    println!("\n| run | steps/s (median) | flood rate [Hz] | flood length [s] | controller log lines | controller /diagnostics arrays |");
    println!("|---|---|---|---|---|---|");
    for (name, v) in [("undisturbed", &calm), ("flooded", &flooded)] {
        println!(
            "| {name} | {:.0} | {:.0} | {:.1} | {:.0} | {:.0} |",
            med(v, |r| r.steps_per_s),
            med(v, |r| r.flood_sent as f64 / r.flood_seconds.max(1e-9)),
            med(v, |r| r.flood_seconds),
            med(v, |r| r.log_lines as f64),
            med(v, |r| r.diagnostics_arrays as f64),
        );
    }
    println!(
        "\nflooded / undisturbed loop rate: {:.3} (drop {:.1} %)",
        f / c,
        100.0 * (1.0 - f / c)
    );
}
