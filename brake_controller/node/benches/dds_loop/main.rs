//! The loop over DDS against its physical floor, measured in one run inside a private
//! network namespace (loopback only):
//!
//! 1. raw UDP ping-pong on 127.0.0.1 between two threads: the round-trip floor;
//! 2. lockstep: plant and controller processes, steps per second of the time master;
//! 3. round trip: the controller (lockstep, answering each stamp) driven like a rig at
//!    2 kHz: this process publishes `supporting_force` every 0.5 ms on absolute deadlines
//!    and times the `valve_command` that answers the same stamp;
//! 4. real time: the controller in real-time mode at 2 kHz against the same rig; its own
//!    figures (feedback age p50/p99/max, missed periods, ticks) come from `/diagnostics`;
//! 5. the peer (run right after phase 3, before 4): Cyclone DDS's `ddsperf ping 2kHz` /
//!    `pong` (32 B, reliable), with phase 3's round trips cut into the same per-second
//!    windows and printed as ratios to it; and each process's CPU share (controller,
//!    ddsperf ping and pong).
//!
//! `ddsperf` comes from the Debian package `cyclonedds-tools`, which the bench installs
//! (outside its namespace) when it is missing; without it the peer phase says why.
//!
//! `cargo bench -p brake_controller_node --bench dds_loop`. Environment:
//! `BRAKE_BENCH_SECONDS` (default 10; the figure is for 60) for phases 3 and 4,
//! `BRAKE_BENCH_FIFO` (SCHED_FIFO priority of the loop threads, default 0 = off),
//! `BRAKE_BENCH_QOS` (`reliable`, default, or `best_effort` for the loop topics),
//! `BRAKE_BENCH_SPIN` (spin before each deadline [s], default 0),
//! `BRAKE_BENCH_LOCKSTEP_STEPS` (default 5000).

#[path = "../common/mod.rs"]
mod common;

use brake_msgs::standard::DiagnosticArray;
use brake_msgs::ValveCommand;
use brake_node::ros::{reliable_qos, LoopQos};
use brake_node::rt::{monotonic_ns, RealTimeSettings, Ticker};
use brake_test_kit::peer::{self, cpu_share_during, Windows};
use common::{
    bench_node, env_f64, pct, reader_thread, rig, send_demand, spawn, steps_per_second, topic,
    ClockArrivals, PERIOD_NS,
};
use std::collections::HashMap;
use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn udp_floor(n: usize, rt: &RealTimeSettings) -> Vec<f64> {
    let server = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = server.local_addr().unwrap();
    let srt = rt.clone();
    std::thread::spawn(move || {
        srt.apply_to_current_thread();
        let mut buf = [0u8; 64];
        while let Ok((len, from)) = server.recv_from(&mut buf) {
            if server.send_to(&buf[..len], from).is_err() {
                break;
            }
        }
    });
    let client = UdpSocket::bind("127.0.0.1:0").unwrap();
    client.connect(addr).unwrap();
    let mut buf = [0u8; 64];
    let mut rtt = Vec::with_capacity(n);
    let h = {
        let rt = rt.clone();
        std::thread::spawn(move || {
            rt.apply_to_current_thread();
            for i in 0..n {
                let t = Instant::now();
                client.send(&(i as u64).to_le_bytes()).unwrap();
                client.recv(&mut buf).unwrap();
                rtt.push(t.elapsed().as_secs_f64() * 1e3);
            }
            rtt
        })
    };
    h.join().unwrap()
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        println!("dds_loop: bench");
        return;
    }
    common::enter_private_netns();
    let seconds = env_f64("BRAKE_BENCH_SECONDS", 10.0);
    let fifo = env_f64("BRAKE_BENCH_FIFO", 0.0) as i64;
    let spin = env_f64("BRAKE_BENCH_SPIN", 0.0);
    // A scheduler trace of one second of the round trip and of ddsperf, for the budget.
    let trace = std::env::var_os("BRAKE_BENCH_TRACE").is_some() && seconds >= 5.0;
    let lockstep_steps = env_f64("BRAKE_BENCH_LOCKSTEP_STEPS", 5000.0) as u64;
    let loop_qos = match std::env::var("BRAKE_BENCH_QOS").as_deref() {
        Ok("best_effort") => LoopQos::BestEffort,
        _ => LoopQos::Reliable,
    };
    let qos_name = match loop_qos {
        LoopQos::Reliable => "reliable",
        LoopQos::BestEffort => "best_effort",
    };
    let rt = RealTimeSettings {
        fifo_priority: fifo,
        fifo_dds_threads: std::env::var("BRAKE_BENCH_FIFO_DDS").as_deref() != Ok("0"),
        spin,
    };
    let logs = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("dds_loop");
    std::fs::create_dir_all(&logs).unwrap();
    let log = |n: &str| logs.join(n).to_string_lossy().into_owned();
    println!(
        "dds_loop: {seconds} s per real-time phase, SCHED_FIFO {fifo}, loop QoS {qos_name}, spin {spin} s; node logs in {}",
        logs.display()
    );
    // The bench's own DDS threads (event loop, discovery) get the same treatment as the
    // nodes'; every phase has its own bench node.
    let bench_node = |name: &str| {
        let n = bench_node(name);
        if fifo > 0 {
            brake_node::rt::set_fifo_on_threads_named("RustDDS", (fifo - 1).max(1) as i32);
        }
        n
    };

    // 0. The timer floor: a bare thread on 2 kHz absolute deadlines, no DDS, no sockets.
    eprintln!("dds_loop: phase 0. timer floor");
    let (timer_late, timer_missed) = {
        let rt = rt.clone();
        std::thread::spawn(move || {
            rt.apply_to_current_thread();
            let mut t = Ticker::new(PERIOD_NS, brake_node::timing::nanos_of_secs(rt.spin));
            let mut h = brake_node::rt::Histogram::default();
            for _ in 0..(seconds * 1e9 / PERIOD_NS as f64) as u64 {
                h.record(t.wait());
            }
            (h, t.missed)
        })
        .join()
        .unwrap()
    };
    // 0b. Host pauses: a thread that only reads CLOCK_MONOTONIC in a loop never sleeps, so
    // any gap between two reads is time this thread was off the CPU (preempted, or its
    // vCPU not run by the host). Each gap of k periods costs any 2 kHz loop k periods.
    eprintln!("dds_loop: phase 0b. host pauses");
    let pauses = {
        let rt = rt.clone();
        std::thread::spawn(move || {
            rt.apply_to_current_thread();
            let end = monotonic_ns() + (seconds * 1e9) as i64;
            let (mut prev, mut over_100us, mut over_period) = (monotonic_ns(), 0u64, 0u64);
            let (mut lost_periods, mut in_gaps, mut max_gap) = (0i64, 0i64, 0i64);
            while prev < end {
                let now = monotonic_ns();
                let gap = now - prev;
                if gap > 100_000 {
                    over_100us += 1;
                    in_gaps += gap;
                }
                if gap > PERIOD_NS {
                    over_period += 1;
                    lost_periods += gap / PERIOD_NS;
                }
                max_gap = max_gap.max(gap);
                prev = now;
            }
            (over_100us, over_period, lost_periods, in_gaps, max_gap)
        })
        .join()
        .unwrap()
    };
    eprintln!("dds_loop: phase 1. The floor.");
    // 1. The floor.
    let mut udp = udp_floor(20_000, &rt);
    let (u50, u99, umax) = (pct(&mut udp, 0.5), pct(&mut udp, 0.99), pct(&mut udp, 1.0));

    let common = |mode: &str| {
        vec![
            format!("node.mode:={mode}"),
            "integration.step:=0.0005".to_string(),
            "integration.substeps:=10".to_string(),
            format!("node.loop_qos:={qos_name}"),
            format!("node.realtime.fifo_priority:={fifo}"),
            format!("node.realtime.spin:={spin}"),
            format!("node.realtime.fifo_dds_threads:={}", rt.fifo_dds_threads),
        ]
    };

    eprintln!("dds_loop: phase 2. Lockstep steps");
    // 2. Lockstep steps per second: the plant is the time master; count its /clock.
    let lockstep_rate = {
        let (_bctx, mut bnode) = bench_node("bench_lockstep");
        let clock = ClockArrivals::start(&mut bnode, rt.clone());
        let _c = spawn(
            env!("CARGO_BIN_EXE_brake_controller"),
            &[
                "integration.step:=0.0005".to_string(),
                "integration.substeps:=10".to_string(),
                format!("node.loop_qos:={qos_name}"),
            ],
            &log("lockstep_controller.log"),
        );
        let plant_bin = brake_test_kit::netns::sibling_binary("brake_plant_sim");
        let mut plant = spawn(
            &plant_bin.to_string_lossy(),
            &[
                "integration.step:=0.0005".to_string(),
                "integration.substeps:=10".to_string(),
                format!("node.duration:={}", lockstep_steps as f64 * 0.0005),
                format!("node.loop_qos:={qos_name}"),
            ],
            &log("lockstep_plant.log"),
        );
        steps_per_second(&clock.after_exit_of(&mut plant, Duration::from_secs(120)))
    };

    eprintln!("dds_loop: phase 3. Round trip:");
    // 3. Round trip: the controller answers each stamp (lockstep), the rig runs at 2 kHz.
    let (samples, rt_missed, rt_sent, rt_cpu, traced_ours) = {
        let (_bctx, mut bnode) = bench_node("bench_roundtrip");
        let _c = spawn(
            env!("CARGO_BIN_EXE_brake_controller"),
            &common("lockstep"),
            &log("roundtrip_controller.log"),
        );
        let _demand = send_demand(&mut bnode);
        let vq = loop_qos.profile();
        let vt = topic(
            &mut bnode,
            "/brake",
            "valve_command",
            "brake_msgs",
            "ValveCommand",
            &vq,
        );
        let sub = bnode
            .create_subscription::<ValveCommand>(&vt, None)
            .unwrap();
        let sent_at: Arc<Mutex<HashMap<i64, i64>>> = Default::default();
        let rtts: Arc<Mutex<Vec<(i64, f64)>>> = Default::default();
        let stop = Arc::new(AtomicBool::new(false));
        let (s2, r2) = (sent_at.clone(), rtts.clone());
        let th = reader_thread(sub, stop.clone(), rt.clone(), move |m: ValveCommand| {
            let now = monotonic_ns();
            let k = m.header.stamp.as_nanos();
            if let Some(t0) = s2.lock().unwrap().remove(&k) {
                r2.lock().unwrap().push((t0, (now - t0) as f64 * 1e-6));
            }
        });
        let s3 = sent_at.clone();
        let rig = rig(
            bench_node("bench_rig"),
            &vq,
            seconds,
            rt.clone(),
            false,
            move |s| {
                s3.lock().unwrap().insert(s, monotonic_ns());
            },
        );
        // The rig starts sending after its 1 s warm-up and the 0.2 s after matching.
        let traced =
            trace.then(|| common::sched_trace_later("roundtrip", Duration::from_secs(3), &logs));
        let ((missed, sent), cpu) = cpu_share_during(_c.0[0].id(), || rig.join().unwrap());
        std::thread::sleep(Duration::from_millis(300));
        stop.store(true, Ordering::Relaxed);
        th.join().unwrap();
        let v = rtts.lock().unwrap().clone();
        (v, missed, sent, cpu, traced)
    };
    let mut rtt: Vec<f64> = samples.iter().map(|s| s.1).collect();
    let ours = Windows::of_samples(&samples);
    let answered = rtt.len();

    eprintln!("dds_loop: phase 5 (before 4). The peer: ddsperf ping/pong");
    // ddsperf matches for 1 s before its measured windows.
    let traced_peer =
        trace.then(|| common::sched_trace_later("ddsperf", Duration::from_secs(3), &logs));
    let peer = peer::run(seconds, fifo, &logs);
    let (d50, d99, dmax) = (pct(&mut rtt, 0.5), pct(&mut rtt, 0.99), pct(&mut rtt, 1.0));

    eprintln!("dds_loop: phase 4. Real time:");
    // 4. Real time: the controller ticks at 2 kHz on its own; its figures from /diagnostics.
    let (diag, rig_missed, realtime_cpu) = {
        let (_bctx, mut bnode) = bench_node("bench_realtime");
        let _c = spawn(
            env!("CARGO_BIN_EXE_brake_controller"),
            &common("real_time"),
            &log("realtime_controller.log"),
        );
        let dt = topic(
            &mut bnode,
            "/",
            "diagnostics",
            "diagnostic_msgs",
            "DiagnosticArray",
            &reliable_qos(),
        );
        let sub = bnode
            .create_subscription::<DiagnosticArray>(&dt, None)
            .unwrap();
        let last: Arc<Mutex<HashMap<String, String>>> = Default::default();
        let stop = Arc::new(AtomicBool::new(false));
        let l2 = last.clone();
        let th = reader_thread(
            sub,
            stop.clone(),
            RealTimeSettings::default(),
            move |m: DiagnosticArray| {
                for s in m.status {
                    if s.name.ends_with("brake_controller")
                        && s.values.iter().any(|k| k.key == "ticks")
                    {
                        *l2.lock().unwrap() =
                            s.values.into_iter().map(|k| (k.key, k.value)).collect();
                    }
                }
            },
        );
        let _demand = send_demand(&mut bnode);
        // The controller reports its cumulative figures once a second: the rig keeps
        // publishing 1.5 s past the measured window so that the last report received
        // covers the window with fresh feedback (after the rig stops, the age would grow).
        let rig = rig(
            bench_node("bench_rig"),
            &loop_qos.profile(),
            seconds + 1.5,
            rt.clone(),
            true,
            |_| {},
        );
        let ((missed, _), cpu) = cpu_share_during(_c.0[0].id(), || rig.join().unwrap());
        stop.store(true, Ordering::Relaxed);
        th.join().unwrap();
        let d = last.lock().unwrap().clone();
        (d, missed, cpu)
    };
    let g = |k: &str| diag.get(k).cloned().unwrap_or_else(|| "-".into());
    let margin = 1.63;
    println!("\n| measurement | p50 [ms] | p99 [ms] | max [ms] |");
    println!("|---|---|---|---|");
    println!(
        "| timer floor: wake-up lateness of a bare 2 kHz thread ({seconds} s, {timer_missed} periods missed) | {:.4} | {:.4} | {:.4} |",
        timer_late.quantile_ns(0.5) as f64 * 1e-6,
        timer_late.quantile_ns(0.99) as f64 * 1e-6,
        timer_late.max_ns() as f64 * 1e-6
    );
    println!("| raw UDP ping-pong, loopback (20000) | {u50:.4} | {u99:.4} | {umax:.4} |");
    println!(
        "\nhost pauses ({seconds} s, a spinning thread): {} gaps > 0.1 ms, {} gaps > one 0.5 ms period ({} periods' worth), {:.3} s off the CPU ({:.2} %), longest {:.1} ms",
        pauses.0,
        pauses.1,
        pauses.2,
        pauses.3 as f64 * 1e-9,
        100.0 * pauses.3 as f64 * 1e-9 / seconds,
        pauses.4 as f64 * 1e-6
    );
    println!("| round trip supporting_force -> valve_command ({answered}/{rt_sent} answered, {seconds} s at 2 kHz) | {d50:.4} | {d99:.4} | {dmax:.4} |");
    println!(
        "| real time, controller's feedback age ({} ticks, {seconds} s at 2 kHz) | {} | {} | {} |",
        g("ticks"),
        g("feedback_age_p50_ms"),
        g("feedback_age_p99_ms"),
        g("feedback_age_max_ms")
    );
    println!(
        "\nper-second windows (median of the windows' p50 / median of their p99 / largest max [ms]):"
    );
    println!("\n| 2 kHz round trip, reliable | windows | p50 [ms] | p99 [ms] | max [ms] |");
    println!("|---|---|---|---|---|");
    println!(
        "| this project: supporting_force -> valve_command | {} | {:.4} | {:.4} | {:.4} |",
        ours.p50.len(),
        ours.median_p50(),
        ours.median_p99(),
        ours.worst_max()
    );
    match &peer {
        Ok(p) => {
            let w = &p.windows;
            println!(
                "| Cyclone DDS ddsperf ping 2kHz size 32 / pong ({} round trips) | {} | {:.4} | {:.4} | {:.4} |",
                w.count(),
                w.p50.len(),
                w.median_p50(),
                w.median_p99(),
                w.worst_max()
            );
            println!(
                "\nratio to ddsperf: p50 {:.2} x, p99 {:.2} x (target <= 2 for both), max {:.1} x",
                ours.median_p50() / w.median_p50(),
                ours.median_p99() / w.median_p99(),
                ours.worst_max() / w.worst_max()
            );
            println!(
                "CPU at 2 kHz [% of one core]: controller {rt_cpu:.1} (round trip) / {realtime_cpu:.1} (real time); ddsperf pong {:.1}, ping {:.1}",
                p.pong_cpu, p.ping_cpu
            );
        }
        Err(e) => {
            println!("| Cyclone DDS ddsperf | - | no figure: {e} |");
            println!(
                "CPU at 2 kHz [% of one core]: controller {rt_cpu:.1} (round trip) / {realtime_cpu:.1} (real time)"
            );
        }
    }
    if let Some(t) = traced_ours {
        println!(
            "{}",
            common::round_trip_budget(
                t,
                "bench rig",
                "bench reader",
                "bench,brake_controller",
                "this project, traced"
            )
        );
    }
    if let Some(t) = traced_peer {
        println!(
            "{}",
            common::round_trip_budget(
                t,
                "ddsperf",
                "recvUC",
                "ddsperf ping,ddsperf pong",
                "ddsperf, traced"
            )
        );
    }
    println!("\nlockstep (plant + controller, {lockstep_steps} steps): {lockstep_rate:.0} steps/s");
    println!(
        "round trip p99 / UDP p99: {:.1} (target <= 3); round trip p99 / smallest delay margin {margin} ms: {:.1} % (target < 10 %)",
        d99 / u99,
        100.0 * d99 / margin
    );
    println!(
        "missed 2 kHz periods: bare timer thread {timer_missed}, controller (real time) {}, rig (real-time phase) {rig_missed}, rig (round-trip phase) {rt_missed}; controller wake-up lateness p99 {} ms, max {} ms",
        g("missed_periods"),
        g("wake_late_p99_ms"),
        g("wake_late_max_ms")
    );
}
