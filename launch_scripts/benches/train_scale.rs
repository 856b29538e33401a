//! Train scale: N composed brake units in one container process (`brake_unit` with
//! `container.*`: one DDS participant, one loop thread per core), against N split units
//! (a plant and a controller process per unit, each its own participant), in real time at
//! the default 2 kHz, inside a private network namespace (loopback only).
//!
//! Per N: CPU of the unit processes (percent of one core, over the measuring window) and
//! per unit, their resident memory, the discovery time (from the spawn until the probe has
//! a `brake_state` from every unit), the age of `brake_state` at the probe's subscriber
//! (receipt minus stamp, both wall clock: p50 and p99 over every sample of the window),
//! lost samples (gaps in each writer's sequence numbers) and the real-time deadlines the
//! loops missed (from their timing lines at the end of the run). Every unit gets a demand
//! of 50 bar of set pressure; there is no disturbance generator in either shape.
//!
//! A third shape, the train (`BRAKE_TRAIN_FULL`, default `64`): the container with the
//! disturbance generator's container mode (the scenario's demand, 50 bar, and per unit a
//! mu ramp from 0.34 to 0.42 over 20 s plus a random walk, steps of sigma 0.004 every
//! 50 ms within +-0.02, reseeded per unit, at `BRAKE_TRAIN_MU_RATE`, default 20 Hz, which the units ramp
//! between: `node.input_hold: first_order`) and the recorder on every unit's
//! `brake_state` and `force_demand`, as `brake_launch --train` runs them. It also counts
//! the units whose F_S left 2 % of the demand in the window, and the samples the recorder
//! dropped or missed.
//!
//! `cargo bench -p launch_scripts --bench train_scale`. Environment:
//! `BRAKE_TRAIN_SECONDS` (window, default 10), `BRAKE_TRAIN_COMPOSED` (default
//! `1,4,16,64,256`), `BRAKE_TRAIN_SPLIT` (default `1,4,16`), `BRAKE_TRAIN_FULL` (default
//! `64`), `BRAKE_TRAIN_PARAMS` (more
//! parameters for every unit process, space-separated `name:=value`, e.g.
//! `integration.step:=0.001 integration.substeps:=20` for a 1 kHz exchange),
//! `BRAKE_TRAIN_RCLPY=1` (an rclpy subscriber of every unit's `brake_state` beside the
//! window, as bogie software: its ages and stamp gaps, in a table of their own).

use brake_msgs::{BrakeState, ForceDemand, Header};
use brake_node::env::DiscoveryRange;
use brake_node::ros::{realtime_reader_qos, reliable_qos};
use brake_plant_sim_node::unit::ContainerSettings;
use brake_test_kit::dds::{runtime, test_node};
use brake_test_kit::nodes::{scratch, Procs};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name};
use std::process::{Child, Command};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// 50 bar of set pressure [N].
const DEMAND: f64 = 1570.8;

#[derive(Clone, Copy, PartialEq)]
enum Shape {
    Composed,
    Split,
    /// Composed, with the container's disturbance generator and the recorder.
    Full,
}

const FULL_SCENARIO: &str = "
name: train_mu_ramp
duration: 3600.0
demand: {constant: {value: 1570.8}}
friction:
  sum:
    - {ramp: {start_time: 0.0, duration: 20.0, from: 0.34, to: 0.42}}
    - {random_walk: {initial: 0.0, sigma: 0.004, sample_period: 0.05, min: -0.02, max: 0.02, seed: 11}}
";

/// One received `brake_state`: unit, receipt and stamp [ns, wall], sequence number, F_S
/// [N].
type Seen = (usize, i64, i64, i64, f64);

struct Row {
    shape: &'static str,
    units: usize,
    processes: usize,
    cpu_percent: f64,
    rss_mb: f64,
    discovery_s: f64,
    age_p50_ms: f64,
    age_p99_ms: f64,
    received: usize,
    lost: i64,
    missed: u64,
    periods: u64,
    /// Full shape: units whose F_S left 2 % of the demand in the window, and the samples
    /// the recorder dropped or missed (`None`: not measured).
    off_demand: Option<usize>,
    recorder_lost: Option<u64>,
    /// CPU of each process [% of one core]: the unit processes in start order, then the
    /// recorder.
    cpu_each: Vec<f64>,
    /// With `BRAKE_TRAIN_RCLPY=1`: what an rclpy subscriber of every unit's `brake_state`
    /// saw over the window (`tests/interop/rclpy_age.py`'s JSON line).
    rclpy: Option<serde_json::Value>,
}

/// Whether an rclpy reader of every unit's `brake_state` runs beside the window
/// (`BRAKE_TRAIN_RCLPY=1`): its own load shares the cores, so its rows are a run of their
/// own.
fn with_rclpy() -> bool {
    std::env::var("BRAKE_TRAIN_RCLPY").is_ok_and(|v| v == "1")
}

/// Starts the rclpy reader of `namespaces`: `warmup` s for its discovery, then `window` s
/// of ages.
fn spawn_rclpy(
    dir: &std::path::Path,
    namespaces: &[String],
    warmup: Duration,
    window: Duration,
) -> Child {
    let list = dir.join("namespaces.txt");
    std::fs::write(&list, namespaces.join("\n")).expect("namespace list");
    Command::new("sh")
        .arg("-c")
        .arg(format!(
            ". ./.ros2_env/env.sh && exec timeout 300 python tests/interop/rclpy_age.py {} {} {}",
            list.display(),
            warmup.as_secs_f64(),
            window.as_secs_f64()
        ))
        .current_dir(brake_test_kit::ros2_env::repo_root())
        .stdout(std::process::Stdio::piped())
        .stderr(std::fs::File::create(dir.join("rclpy.log")).expect("rclpy log"))
        .spawn()
        .expect("starting the rclpy reader")
}

/// `brake_launch --train`'s recorded topics (the launcher is a binary, not a library).
const TRAIN_RECORD_REGEX: &str = "/(brake_state|force_demand)$|^/diagnostics$";

/// The full shape's disturbance rate [Hz] (`BRAKE_TRAIN_MU_RATE`, default 20: what
/// `brake_launch --train` sends).
fn mu_rate() -> f64 {
    std::env::var("BRAKE_TRAIN_MU_RATE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20.0)
}

fn env_list(name: &str, default: &str) -> Vec<usize> {
    std::env::var(name)
        .unwrap_or_else(|_| default.to_string())
        .split(',')
        .filter_map(|s| s.trim().parse().ok())
        .collect()
}

fn wall_ns() -> i64 {
    brake_node::ros::wall_ns()
}

/// CPU time of `pid` [clock ticks] and resident set [kB].
fn usage(pid: u32) -> (u64, u64) {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
    // Fields after the command name, which may hold spaces: utime and stime are 14, 15.
    let after = stat.rsplit(')').next().unwrap_or("");
    let f: Vec<&str> = after.split_whitespace().collect();
    let ticks = f.get(11).and_then(|x| x.parse::<u64>().ok()).unwrap_or(0)
        + f.get(12).and_then(|x| x.parse::<u64>().ok()).unwrap_or(0);
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    let rss = status
        .lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    (ticks, rss)
}

fn clock_ticks_per_s() -> f64 {
    // SAFETY: sysconf reads a constant of the system.
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 {
        t as f64
    } else {
        100.0
    }
}

/// The container layout of `n` units: whole cars of 8 where it can, else one bogie.
fn layout(n: usize) -> ContainerSettings {
    let n = n as u32;
    if n >= 8 && n % 8 == 0 {
        ContainerSettings {
            cars: n / 8,
            ..Default::default()
        }
    } else {
        ContainerSettings {
            cars: 1,
            bogies_per_car: 1,
            discs_per_bogie: n,
            ..Default::default()
        }
    }
}

fn spawn(bin: &std::path::Path, node: &str, args: &[String], log: &std::path::Path) -> Child {
    let f = std::fs::File::create(log).expect("node log");
    Command::new(bin)
        .arg("node")
        .arg(node)
        .args(args)
        .env("RUST_LOG", "info")
        .stdout(std::process::Stdio::null())
        .stderr(f)
        .spawn()
        .unwrap_or_else(|e| panic!("starting {node}: {e}"))
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

/// The `steps=` and `missed_periods=` of every timing line in `log`.
fn missed_periods(log: &std::path::Path, line: &str) -> (u64, u64) {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let field = |l: &str, k: &str| {
        l.split_whitespace()
            .find_map(|kv| kv.strip_prefix(k))
            .and_then(|v| v.parse::<u64>().ok())
            .unwrap_or(0)
    };
    text.lines()
        .filter(|l| l.contains(line))
        .fold((0, 0), |(s, m), l| {
            (s + field(l, "steps="), m + field(l, "missed_periods="))
        })
}

fn measure(shape: Shape, n: usize, window: Duration) -> Row {
    let bin = brake_test_kit::netns::sibling_binary("brake_launch");
    let dir = scratch("train_scale");
    let warmup = Duration::from_secs(3);
    let layout = layout(n);
    let namespaces = match shape {
        Shape::Composed | Shape::Full => layout.namespaces(None).expect("a container layout"),
        Shape::Split => (1..=n).map(|i| format!("/split/unit{i}")).collect(),
    };
    let layout_args = [
        "-p".to_string(),
        format!("container.cars:={}", layout.cars),
        "-p".into(),
        format!("container.bogies_per_car:={}", layout.bogies_per_car),
        "-p".into(),
        format!("container.discs_per_bogie:={}", layout.discs_per_bogie),
    ];
    // Full: the recorder first, listening before any unit publishes.
    let mut recorder = (shape == Shape::Full).then(|| {
        let args = vec![
            "--ros-args".to_string(),
            "-p".into(),
            format!("output:={}", dir.join("bag").display()),
            "-p".into(),
            format!("namespaces:={}", namespaces.join(",")),
            // What `brake_launch --train` records: every unit's state and demand.
            "-p".into(),
            format!("include_regex:={TRAIN_RECORD_REGEX}"),
        ];
        let log = dir.join("recorder.log");
        let f = std::fs::File::create(&log).expect("recorder log");
        let out = std::fs::File::create(dir.join("recorder.out")).expect("recorder stdout");
        Command::new(&bin)
            .args(["node", "brake_recorder"])
            .args(&args)
            .env("RUST_LOG", "info")
            .stdout(out)
            .stderr(f)
            .spawn()
            .expect("starting the recorder")
    });
    let mut rt = vec!["-p".to_string(), "node.mode:=real_time".to_string()];
    for p in std::env::var("BRAKE_TRAIN_PARAMS")
        .unwrap_or_default()
        .split_whitespace()
    {
        rt.extend(["-p".to_string(), p.to_string()]);
    }
    runtime().block_on(async {
        let (_ctx, mut probe) = test_node("train_probe", DiscoveryRange::Subnet);
        let mut demands = Vec::new();
        let mut subs = Vec::new();
        for ns in &namespaces {
            let t = probe
                .create_topic(
                    &Name::new(ns, "force_demand").unwrap(),
                    MessageTypeName::new("brake_msgs", "ForceDemand"),
                    &reliable_qos(),
                )
                .unwrap();
            demands.push(probe.create_publisher::<ForceDemand>(&t, None).unwrap());
            let t = probe
                .create_topic(
                    &Name::new(ns, "brake_state").unwrap(),
                    MessageTypeName::new("brake_msgs", "BrakeState"),
                    &realtime_reader_qos(),
                )
                .unwrap();
            subs.push(probe.create_subscription::<BrakeState>(&t, None).unwrap());
        }
        let seen: Arc<Mutex<Vec<Seen>>> = Arc::default();
        let first: Arc<Mutex<Vec<Option<Instant>>>> = Arc::new(Mutex::new(vec![None; n]));
        let mut tasks = Vec::new();
        for (u, sub) in subs.into_iter().enumerate() {
            let (seen, first) = (seen.clone(), first.clone());
            tasks.push(tokio::spawn(async move {
                let mut s = Box::pin(sub.async_stream());
                while let Some(r) = s.next().await {
                    if let Ok((m, info)) = r {
                        let now = wall_ns();
                        first.lock().unwrap()[u].get_or_insert_with(Instant::now);
                        seen.lock().unwrap().push((
                            u,
                            now,
                            m.header.stamp.as_nanos(),
                            info.sequence_number(),
                            m.supporting_force,
                        ));
                    }
                }
            }));
        }
        let spawned = Instant::now();
        let run_for = format!(
            "node.duration:={}",
            (window + warmup + Duration::from_secs(120)).as_secs_f64()
        );
        let mut children = Vec::new();
        let mut logs = Vec::new();
        match shape {
            Shape::Composed | Shape::Full => {
                let mut args = vec!["--ros-args".to_string()];
                args.extend(rt.iter().cloned());
                args.extend(layout_args.iter().cloned());
                args.extend(["-p".into(), run_for.clone()]);
                if shape == Shape::Full {
                    // As the train runs: the units ramp between disturbance samples.
                    args.extend(["-p".into(), "node.input_hold:=first_order".into()]);
                }
                let log = dir.join("container.log");
                children.push(spawn(&bin, "brake_unit", &args, &log));
                logs.push((log, "container loop timing"));
                if shape == Shape::Full {
                    let scenario = dir.join("scenario.yaml");
                    std::fs::write(&scenario, FULL_SCENARIO).expect("scenario file");
                    let mut args = vec![
                        "--ros-args".to_string(),
                        "-p".into(),
                        format!("scenario:={}", scenario.display()),
                        "-p".into(),
                        "mode:=real_time".into(),
                        "-p".into(),
                        format!("publish_rate:={}", mu_rate()),
                    ];
                    args.extend(layout_args.iter().cloned());
                    let log = dir.join("disturbance.log");
                    children.push(spawn(&bin, "brake_disturbance", &args, &log));
                }
            }
            Shape::Split => {
                for (i, ns) in namespaces.iter().enumerate() {
                    let mut args =
                        vec!["--ros-args".to_string(), "-r".into(), format!("__ns:={ns}")];
                    args.extend(rt.iter().cloned());
                    let mut plant = args.clone();
                    plant.extend(["-p".into(), run_for.clone()]);
                    let log = dir.join(format!("plant{i}.log"));
                    children.push(spawn(&bin, "brake_plant_sim", &plant, &log));
                    logs.push((log, "real-time plant timing"));
                    let log = dir.join(format!("controller{i}.log"));
                    children.push(spawn(&bin, "brake_controller", &args, &log));
                }
            }
        }
        let mut pids: Vec<u32> = children.iter().map(Child::id).collect();
        pids.extend(recorder.as_ref().map(Child::id));
        let procs = Procs::from(children);
        let send_demands = || {
            // Full: the generator sends the scenario's demand.
            if shape == Shape::Full {
                return;
            }
            for d in &demands {
                let _ = d.publish(ForceDemand {
                    header: Header::default(),
                    force: DEMAND,
                });
            }
        };
        // Discovery: until every unit's brake_state has come.
        let discovered = loop {
            send_demands();
            tokio::time::sleep(Duration::from_millis(100)).await;
            let f = first.lock().unwrap().clone();
            if f.iter().all(Option::is_some) {
                break f.iter().flatten().max().map(|t| *t - spawned);
            }
            if spawned.elapsed() > Duration::from_secs(180) {
                break None;
            }
        };
        let rclpy = with_rclpy().then(|| spawn_rclpy(dir.path(), &namespaces, warmup, window));
        tokio::time::sleep(warmup).await;
        send_demands();
        let hz = clock_ticks_per_s();
        let cpu0_each: Vec<u64> = pids.iter().map(|p| usage(*p).0).collect();
        let cpu0: u64 = cpu0_each.iter().sum();
        let (t0, w0) = (Instant::now(), wall_ns());
        let mut next_demand = Instant::now() + Duration::from_secs(1);
        while t0.elapsed() < window {
            tokio::time::sleep(Duration::from_millis(100)).await;
            if Instant::now() >= next_demand {
                send_demands();
                next_demand += Duration::from_secs(1);
            }
        }
        let each: Vec<(u64, u64)> = pids.iter().map(|p| usage(*p)).collect();
        let (cpu1, rss): (u64, u64) = each.iter().fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        let (elapsed, w1) = (t0.elapsed().as_secs_f64(), wall_ns());
        let cpu_each: Vec<f64> = each
            .iter()
            .zip(&cpu0_each)
            .map(|(a, b)| (a.0 - b) as f64 / hz / elapsed * 100.0)
            .collect();
        // The rclpy reader ends its window about when ours ends.
        let rclpy = rclpy.map(|c| {
            let out = c.wait_with_output().expect("the rclpy reader");
            let text = String::from_utf8_lossy(&out.stdout).to_string();
            text.lines()
                .find_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
                .unwrap_or_else(|| {
                    panic!(
                        "the rclpy reader printed no result: {text}; its log is in {}",
                        dir.path().display()
                    )
                })
        });
        // The recorder first, while every writer is still there to repair what it lacks.
        let recorder_lost = recorder.as_mut().map(|r| {
            brake_test_kit::nodes::interrupt(r, Duration::from_secs(30));
            let out = std::fs::read_to_string(dir.join("recorder.out")).unwrap_or_default();
            let v: serde_json::Value = out
                .lines()
                .rev()
                .find_map(|l| serde_json::from_str(l).ok())
                .unwrap_or_default();
            let topics = v["topics"].as_object().cloned().unwrap_or_default();
            assert!(
                !topics.is_empty(),
                "the recorder printed no summary; its log is in {}",
                dir.path().display()
            );
            topics
                .values()
                .map(|c| c["dropped"].as_u64().unwrap_or(0) + c["missed"].as_u64().unwrap_or(0))
                .sum::<u64>()
        });
        // The loops' timing lines come when they end: stop them now.
        drop(procs);
        for t in tasks {
            t.abort();
        }
        let samples: Vec<Seen> = seen
            .lock()
            .unwrap()
            .iter()
            .copied()
            .filter(|s| s.1 >= w0 && s.1 <= w1)
            .collect();
        let mut ages: Vec<f64> = samples.iter().map(|s| (s.1 - s.2) as f64 * 1e-6).collect();
        let mut lost = 0i64;
        for u in 0..n {
            let seq: Vec<i64> = samples.iter().filter(|s| s.0 == u).map(|s| s.3).collect();
            if let (Some(a), Some(b)) = (seq.iter().min(), seq.iter().max()) {
                lost += (b - a + 1) - seq.len() as i64;
            } else {
                lost += (window.as_secs_f64() * 100.0) as i64;
            }
        }
        let off_demand = (shape == Shape::Full).then(|| {
            (0..n)
                .filter(|u| {
                    samples
                        .iter()
                        .filter(|s| s.0 == *u)
                        .any(|s| (s.4 - DEMAND).abs() > 0.02 * DEMAND)
                })
                .count()
        });
        let (periods, missed) = logs
            .iter()
            .map(|(l, line)| missed_periods(l, line))
            .fold((0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
        Row {
            shape: match shape {
                Shape::Composed => "composed (one container)",
                Shape::Split => "split (plant + controller per unit)",
                Shape::Full => "composed + generator + recorder",
            },
            units: n,
            processes: pids.len(),
            cpu_percent: (cpu1 - cpu0) as f64 / hz / elapsed * 100.0,
            rss_mb: rss as f64 / 1024.0,
            discovery_s: discovered.map_or(f64::NAN, |d| d.as_secs_f64()),
            age_p50_ms: percentile(&mut ages, 0.5),
            age_p99_ms: percentile(&mut ages, 0.99),
            received: samples.len(),
            lost,
            missed,
            periods,
            off_demand,
            recorder_lost,
            cpu_each,
            rclpy,
        }
    })
}

fn main() {
    brake_test_kit::netns::rerun_bench_in_netns(|| {});
    if with_rclpy() {
        brake_test_kit::ros2_env::ensure().unwrap_or_else(|e| panic!("{e}"));
    }
    let window = Duration::from_secs(
        std::env::var("BRAKE_TRAIN_SECONDS")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(10),
    );
    let mut rows = Vec::new();
    for (shape, list) in [
        (
            Shape::Composed,
            env_list("BRAKE_TRAIN_COMPOSED", "1,4,16,64,256"),
        ),
        (Shape::Split, env_list("BRAKE_TRAIN_SPLIT", "1,4,16")),
        (Shape::Full, env_list("BRAKE_TRAIN_FULL", "64")),
    ] {
        for n in list {
            let r = measure(shape, n, window);
            println!(
                "train_scale: {} x{}: cpu {:.1} % ({:.2} %/unit), rss {:.0} MB, discovery {:.2} s, age p50 {:.3} ms p99 {:.3} ms, {} received, {} lost, missed {} of {} periods, units off demand {:?}, recorder dropped+missed {:?}",
                r.shape,
                r.units,
                r.cpu_percent,
                r.cpu_percent / r.units as f64,
                r.rss_mb,
                r.discovery_s,
                r.age_p50_ms,
                r.age_p99_ms,
                r.received,
                r.lost,
                r.missed,
                r.periods,
                r.off_demand,
                r.recorder_lost
            );
            rows.push(r);
        }
    }
    println!("\n| shape | units | processes | CPU [% of one core] | CPU per unit [%] | RSS [MB] | RSS per unit [MB] | discovery [s] | brake_state age p50 / p99 [ms] | received | lost | deadlines missed |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    for r in rows.iter().filter(|r| r.off_demand.is_none()) {
        println!(
            "| {} | {} | {} | {:.1} | {:.2} | {:.0} | {:.2} | {:.2} | {:.3} / {:.3} | {} | {} | {} of {} ({:.2} %) |",
            r.shape,
            r.units,
            r.processes,
            r.cpu_percent,
            r.cpu_percent / r.units as f64,
            r.rss_mb,
            r.rss_mb / r.units as f64,
            r.discovery_s,
            r.age_p50_ms,
            r.age_p99_ms,
            r.received,
            r.lost,
            r.missed,
            r.periods,
            100.0 * r.missed as f64 / r.periods.max(1) as f64
        );
    }
    if with_rclpy() {
        println!("\n| shape | units | samples at rclpy | units heard | `brake_state` age at rclpy p50 / p99 [ms] | stamp gaps over 30 ms |");
        println!("|---|---|---|---|---|---|");
        for r in &rows {
            let Some(v) = &r.rclpy else { continue };
            let ms = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
            println!(
                "| {} | {} | {} | {} | {:.3} / {:.3} | {} |",
                r.shape,
                r.units,
                v["samples"],
                v["units_heard"],
                ms("age_p50_ms"),
                ms("age_p99_ms"),
                v["gaps_over_30ms"]
            );
        }
    }
    let full: Vec<&Row> = rows.iter().filter(|r| r.off_demand.is_some()).collect();
    if !full.is_empty() {
        println!("\n| units | processes | CPU [% of one core]: unit container + generator + recorder | RSS [MB] | `brake_state` age p50 / p99 [ms] | lost at the probe | units off their demand (2 %) | recorder dropped + missed | deadlines missed |");
        println!("|---|---|---|---|---|---|---|---|---|");
        for r in &full {
            println!(
                "| {} | {} | {:.1}: {} | {:.0} | {:.3} / {:.3} | {} | {} | {} | {} of {} ({:.2} %) |",
                r.units,
                r.processes,
                r.cpu_percent,
                {
                    // In the order of `pids`: container, generator, recorder.
                    let at = |i: usize| r.cpu_each.get(i).copied().unwrap_or(f64::NAN);
                    format!("{:.0} + {:.0} + {:.0}", at(0), at(1), at(2))
                },
                r.rss_mb,
                r.age_p50_ms,
                r.age_p99_ms,
                r.lost,
                r.off_demand.unwrap_or(0),
                r.recorder_lost.unwrap_or(0),
                r.missed,
                r.periods,
                100.0 * r.missed as f64 / r.periods.max(1) as f64
            );
        }
    }
}
