//! What a flood of rejected samples costs the loop, measured side by side in one run
//! inside a private network namespace (loopback only).
//!
//! Each round runs the loop (plant and controller processes, default parameters, a
//! constant 1570.8 N demand) in both timing modes, each four times: undisturbed; with a
//! second writer publishing `ForceDemand { force: NaN }` on absolute 0.1 ms deadlines
//! (10 kHz) from the loop's first step to its last (the controller quarantines that
//! writer: its DDS participant discards its samples on arrival, `docs/inputs.md`); the
//! same with the quarantine off (`node.quarantine.rejections:=0`), so every flood sample
//! reaches the controller; and with the flood aimed at a bystander, a second controller
//! process in namespace `/bystander` that is not in the loop. The flood's writer has a DDS participant of its own (as a second program on the
//! network would), so the bench's measuring readers do not share its event loop. Every
//! flood sample is rejected by the controller it reaches. The bystander runs in all
//! four runs (idle but for the flood), so the runs differ only in where the flood goes.
//! Per run: the loop's rate (the controller's `valve_command` arrivals per second at a
//! best-effort reader, which cannot slow the writer; one command per step in both
//! modes), the controller's log lines about rejected samples, its `/diagnostics` arrays
//! and, in real time, its missed periods. The table gives the medians over the rounds
//! and the ratios of the rates per mode.
//!
//! - **lockstep**: the plant waits for each answer, so the rate is the loop's throughput;
//!   it is bounded by the CPU the loop's processes get next to the flood's sender and
//!   receiver on the same cores. The bystander run puts that load on the machine without
//!   touching the loop's processes, so flooded / bystander is what the loop's own
//!   handling of the rejected samples costs it.
//! - **real time** (2 kHz, 0.5 ms exchange period): the nodes tick on wall-clock
//!   deadlines; the rate is how many of them the controller keeps under the flood.
//!
//! `cargo bench -p brake_controller_node --bench rejection_flood`. Environment:
//! `BRAKE_BENCH_ROUNDS` (default 3), `BRAKE_BENCH_FLOOD_STEPS` (lockstep steps per run,
//! default 30 000, about 10-40 s of wall time), `BRAKE_BENCH_FLOOD_SECONDS` (real-time
//! seconds per run, default 10), `BRAKE_BENCH_FLOOD_HZ` (default 10 000),
//! `BRAKE_BENCH_FLOOD_MODES` (`lockstep,real_time`), `BRAKE_BENCH_FLOOD_CPUS` (`shared`,
//! the default: every process on both cores; `split`: the loop's plant and controller on
//! CPU 0, this process (flood writer, measuring readers) and the bystander on CPU 1, as
//! if the flood came from another computer, so flooded / undisturbed is then what the
//! flood costs the loop's own processes).

mod common;

use brake_msgs::standard::DiagnosticArray;
use brake_msgs::{ForceDemand, Header, ValveCommand};
use brake_node::ros::{latest_qos, reliable_qos};
use brake_node::rt::{RealTimeSettings, Ticker};
use common::{bench_node, env_f64, pct, reader_thread, spawn_in, topic};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const DEMAND_N: f64 = 1570.8;
/// Real-time exchange period [s] (2 kHz, as in the `dds_loop` bench).
const RT_STEP_S: f64 = 0.0005;

/// Where the flood goes.
#[derive(Clone, Copy, PartialEq)]
enum FloodAt {
    /// No flood.
    Nobody,
    /// The loop's controller (`/brake/force_demand`), which quarantines the flood's
    /// writer (the default).
    Loop,
    /// The loop's controller with the quarantine off (`node.quarantine.rejections:=0`):
    /// every flood sample reaches it.
    LoopUnquarantined,
    /// The bystander controller (`/bystander/force_demand`).
    Bystander,
}

impl FloodAt {
    fn namespace(self) -> &'static str {
        match self {
            FloodAt::Bystander => "/bystander",
            _ => "/brake",
        }
    }
}

/// Which CPUs the processes run on (`taskset -c` lists; `None`: any).
#[derive(Clone, Copy)]
struct Cpus {
    /// The loop's plant and controller.
    the_loop: Option<&'static str>,
    /// Everything else: the bystander controller (this process is pinned in `main`).
    rest: Option<&'static str>,
}

impl Cpus {
    /// `BRAKE_BENCH_FLOOD_CPUS=split`: the loop on CPU 0, the rest on CPU 1, as if the
    /// flood came from another computer; `shared` (the default): all share both. Any
    /// other value ends the bench with a message naming it, so a typo cannot pass for a
    /// measured placement.
    fn from_env() -> Self {
        let shared = Cpus {
            the_loop: None,
            rest: None,
        };
        match std::env::var("BRAKE_BENCH_FLOOD_CPUS").as_deref() {
            Ok("split") => Cpus {
                the_loop: Some("0"),
                rest: Some("1"),
            },
            Ok("shared") | Err(_) => shared,
            Ok(other) => {
                eprintln!("rejection_flood: BRAKE_BENCH_FLOOD_CPUS={other:?} is neither `shared` nor `split`");
                std::process::exit(2);
            }
        }
    }

    fn name(self) -> &'static str {
        match self.the_loop {
            Some(_) => {
                "split (the loop on CPU 0; flood writer, measuring readers and bystander on CPU 1)"
            }
            None => "shared (every process on both CPUs)",
        }
    }
}

#[derive(Clone, Copy, PartialEq)]
enum Mode {
    Lockstep,
    RealTime,
}

impl Mode {
    fn name(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::RealTime => "real_time",
        }
    }

    /// Parameters of both loop nodes in this mode.
    fn args(self) -> Vec<String> {
        match self {
            Mode::Lockstep => vec![],
            Mode::RealTime => vec![
                "node.mode:=real_time".into(),
                format!("integration.step:={RT_STEP_S}"),
                "integration.substeps:=10".into(),
            ],
        }
    }
}

/// One run's figures.
struct Run {
    steps_per_s: f64,
    flood_sent: u64,
    flood_seconds: f64,
    log_lines: usize,
    diagnostics_arrays: u64,
    /// Real time: the controller's missed periods in its last report (cumulative).
    missed_periods: f64,
}

/// One run of `mode` for `length` (lockstep steps, or real-time seconds), flooded at
/// `flood_hz` at `at`.
fn run(
    tag: &str,
    mode: Mode,
    length: f64,
    (at, flood_hz): (FloodAt, f64),
    cpus: Cpus,
    logs: &std::path::Path,
) -> Run {
    let tag = format!("{}_{tag}", mode.name());
    let (_ctx, mut node) = bench_node(&format!("bench_flood_{tag}"));
    let stop = Arc::new(AtomicBool::new(false));
    let arrivals: Arc<Mutex<Vec<Instant>>> = Default::default();
    let vt = topic(
        &mut node,
        "/brake",
        "valve_command",
        "brake_msgs",
        "ValveCommand",
        &latest_qos(),
    );
    let a = arrivals.clone();
    let command_reader = reader_thread(
        node.create_subscription::<ValveCommand>(&vt, None).unwrap(),
        stop.clone(),
        RealTimeSettings::default(),
        move |_m: ValveCommand| a.lock().unwrap().push(Instant::now()),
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
    let missed = Arc::new(Mutex::new(f64::NAN));
    let (n, m2) = (arrays.clone(), missed.clone());
    // Arrays of the controller the flood reaches; missed periods of the loop's.
    let flooded_name = format!("{}/brake_controller", at.namespace());
    let diag_reader = reader_thread(
        node.create_subscription::<DiagnosticArray>(&dt, None)
            .unwrap(),
        stop.clone(),
        RealTimeSettings::default(),
        move |m: DiagnosticArray| {
            if m.status.iter().any(|s| s.name == flooded_name) {
                n.fetch_add(1, Ordering::Relaxed);
            }
            for s in m
                .status
                .iter()
                .filter(|s| s.name == "/brake/brake_controller")
            {
                if let Some(v) = s.values.iter().find(|k| k.key == "missed_periods") {
                    *m2.lock().unwrap() = v.value.parse().unwrap_or(f64::NAN);
                }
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
    // The flood comes from a participant of its own, like a second program.
    let (_flood_ctx, mut flood_node) = bench_node(&format!("bench_flood_sender_{tag}"));
    let flood_topic = topic(
        &mut flood_node,
        at.namespace(),
        "force_demand",
        "brake_msgs",
        "ForceDemand",
        &reliable_qos(),
    );
    let flood = flood_node
        .create_publisher::<ForceDemand>(&flood_topic, None)
        .unwrap();
    let controller_log = logs.join(format!("{tag}_controller.log"));
    let mut controller_args = mode.args();
    if at == FloodAt::LoopUnquarantined {
        controller_args.push("node.quarantine.rejections:=0".into());
    }
    let _controller = spawn_in(
        env!("CARGO_BIN_EXE_brake_controller"),
        None,
        cpus.the_loop,
        &controller_args,
        &controller_log.to_string_lossy(),
    );
    let _bystander = spawn_in(
        env!("CARGO_BIN_EXE_brake_controller"),
        Some("/bystander"),
        cpus.rest,
        &mode.args(),
        &logs.join(format!("{tag}_bystander.log")).to_string_lossy(),
    );
    let t = Instant::now();
    while (demand.get_subscription_count(&node) == 0
        || flood.get_subscription_count(&flood_node) == 0)
        && t.elapsed() < Duration::from_secs(20)
    {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    let _ = demand.publish(ForceDemand {
        header: Header::default(),
        force: DEMAND_N,
    });
    let duration_s = match mode {
        Mode::Lockstep => length * 50e-6,
        Mode::RealTime => length,
    };
    let mut plant_args = mode.args();
    plant_args.push(format!("node.duration:={duration_s}"));
    let plant_bin = brake_test_kit::netns::sibling_binary("brake_plant_sim");
    let mut plant = spawn_in(
        &plant_bin.to_string_lossy(),
        None,
        cpus.the_loop,
        &plant_args,
        &logs.join(format!("{tag}_plant.log")).to_string_lossy(),
    );
    // The flood starts with the loop's first command and ends with the plant.
    let t = Instant::now();
    while arrivals.lock().unwrap().is_empty() && t.elapsed() < Duration::from_secs(30) {
        std::thread::sleep(Duration::from_millis(1));
    }
    let flood_stop = Arc::new(AtomicBool::new(false));
    let sender = (at != FloodAt::Nobody && flood_hz > 0.0).then(|| {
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
    // In real time the controller goes on commanding after the plant has left: only the
    // commands up to the plant's end count.
    let end = Instant::now();
    flood_stop.store(true, Ordering::Relaxed);
    let (flood_sent, flood_seconds) = sender.map_or((0, 0.0), |h| h.join().unwrap());
    // The last aggregated report comes one report interval (1 s) after the flood.
    std::thread::sleep(Duration::from_millis(1500));
    stop.store(true, Ordering::Relaxed);
    command_reader.join().unwrap();
    diag_reader.join().unwrap();
    drop(_controller);
    let a: Vec<Instant> = arrivals
        .lock()
        .unwrap()
        .iter()
        .copied()
        .filter(|&t| t <= end)
        .collect();
    let steps_per_s = if a.len() > 100 {
        (a.len() - 1) as f64 / (a[a.len() - 1] - a[0]).as_secs_f64()
    } else {
        f64::NAN
    };
    // The log of the controller the flood reached.
    let flooded_log = match at {
        FloodAt::Bystander => logs.join(format!("{tag}_bystander.log")),
        _ => controller_log,
    };
    let log_lines = std::fs::read_to_string(&flooded_log)
        .unwrap_or_default()
        .lines()
        .filter(|l| l.contains("rejected sample"))
        .count();
    let missed_periods = *missed.lock().unwrap();
    Run {
        steps_per_s,
        flood_sent,
        flood_seconds,
        log_lines,
        diagnostics_arrays: arrays.load(Ordering::Relaxed),
        missed_periods,
    }
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        println!("rejection_flood: bench");
        return;
    }
    common::enter_private_netns();
    let cpus = Cpus::from_env();
    if let Some(c) = cpus.rest {
        common::pin_this_process(c);
    }
    let rounds = env_f64("BRAKE_BENCH_ROUNDS", 3.0).max(1.0) as usize;
    let steps = env_f64("BRAKE_BENCH_FLOOD_STEPS", 30_000.0);
    let seconds = env_f64("BRAKE_BENCH_FLOOD_SECONDS", 10.0);
    let hz = env_f64("BRAKE_BENCH_FLOOD_HZ", 10_000.0);
    let modes: Vec<Mode> = std::env::var("BRAKE_BENCH_FLOOD_MODES")
        .unwrap_or_else(|_| "lockstep,real_time".into())
        .split(',')
        .map(|m| match m.trim() {
            "lockstep" => Mode::Lockstep,
            "real_time" => Mode::RealTime,
            other => {
                // A typo used to drop the mode silently (and a run of nothing).
                eprintln!(
                    "rejection_flood: BRAKE_BENCH_FLOOD_MODES names {other:?}, neither `lockstep` nor `real_time`"
                );
                std::process::exit(2);
            }
        })
        .collect();
    let logs = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("rejection_flood");
    std::fs::create_dir_all(&logs).unwrap();
    println!(
        "rejection_flood: {rounds} rounds of {steps} lockstep steps / {seconds} s of real time, undisturbed then under a {hz} Hz NaN-demand flood; CPUs {}; node logs in {}",
        cpus.name(),
        logs.display()
    );
    // Per mode: the undisturbed, flooded (with and without the quarantine) and
    // bystander-flooded runs of every round.
    let mut results: Vec<(Mode, [Vec<Run>; 4])> =
        modes.iter().map(|&m| (m, Default::default())).collect();
    for r in 0..rounds {
        for (mode, [calm, flooded, unquarantined, beside]) in results.iter_mut() {
            let length = match mode {
                Mode::Lockstep => steps,
                Mode::RealTime => seconds,
            };
            calm.push(run(
                &format!("calm{r}"),
                *mode,
                length,
                (FloodAt::Nobody, 0.0),
                cpus,
                &logs,
            ));
            flooded.push(run(
                &format!("flood{r}"),
                *mode,
                length,
                (FloodAt::Loop, hz),
                cpus,
                &logs,
            ));
            unquarantined.push(run(
                &format!("open{r}"),
                *mode,
                length,
                (FloodAt::LoopUnquarantined, hz),
                cpus,
                &logs,
            ));
            beside.push(run(
                &format!("beside{r}"),
                *mode,
                length,
                (FloodAt::Bystander, hz),
                cpus,
                &logs,
            ));
            let (c, f, u, b) = (
                calm.last().unwrap(),
                flooded.last().unwrap(),
                unquarantined.last().unwrap(),
                beside.last().unwrap(),
            );
            println!(
                "round {r} {}: {:.0} -> {:.0} steps/s (quarantine off: {:.0}; flood at the bystander: {:.0}); flood {} samples in {:.1} s ({:.0} Hz), {} log lines, {} diagnostics arrays, missed periods {} (undisturbed: {} lines, {} arrays, missed {})",
                mode.name(),
                c.steps_per_s,
                f.steps_per_s,
                u.steps_per_s,
                b.steps_per_s,
                f.flood_sent,
                f.flood_seconds,
                f.flood_sent as f64 / f.flood_seconds.max(1e-9),
                f.log_lines,
                f.diagnostics_arrays,
                f.missed_periods,
                c.log_lines,
                c.diagnostics_arrays,
                c.missed_periods,
            );
        }
    }
    let med = |v: &[Run], f: fn(&Run) -> f64| pct(&mut v.iter().map(f).collect::<Vec<_>>(), 0.5);
    println!("\n| mode | run | steps/s (median) | flood rate [Hz] | flood length [s] | controller log lines | controller /diagnostics arrays | missed periods |");
    println!("|---|---|---|---|---|---|---|---|");
    for (mode, runs) in &results {
        for (name, v) in [
            "undisturbed",
            "flooded",
            "flooded, quarantine off",
            "flood at the bystander",
        ]
        .iter()
        .zip(runs)
        {
            println!(
                "| {} | {name} | {:.0} | {:.0} | {:.1} | {:.0} | {:.0} | {:.0} |",
                mode.name(),
                med(v, |r| r.steps_per_s),
                med(v, |r| r.flood_sent as f64 / r.flood_seconds.max(1e-9)),
                med(v, |r| r.flood_seconds),
                med(v, |r| r.log_lines as f64),
                med(v, |r| r.diagnostics_arrays as f64),
                med(v, |r| r.missed_periods),
            );
        }
    }
    println!();
    for (mode, [calm, flooded, unquarantined, beside]) in &results {
        let rate = |v: &[Run]| med(v, |r| r.steps_per_s);
        let (c, f, u, b) = (rate(calm), rate(flooded), rate(unquarantined), rate(beside));
        println!(
            "{}: flooded / undisturbed loop rate: {:.3} (drop {:.1} %; quarantine off {:.3}, drop {:.1} %); flooded / flood at the bystander: {:.3} (drop {:.1} %, what the loop's own rejections cost)",
            mode.name(),
            f / c,
            100.0 * (1.0 - f / c),
            u / c,
            100.0 * (1.0 - u / c),
            f / b,
            100.0 * (1.0 - f / b),
        );
    }
}
