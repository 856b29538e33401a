//! What SROS2 costs the loop, unsecured and secured side by side in one run, inside a
//! private network namespace (loopback only). Each round runs both variants, one after
//! the other, with a keystore made for the run (the suite's policy, one enclave per node):
//!
//! 1. lockstep: plant and controller processes for `BRAKE_BENCH_LOCKSTEP_STEPS` steps;
//!    discovery time (from starting the two processes to the first `/clock` at the
//!    bench's own reader: participants up, authenticated, endpoints matched, keys
//!    exchanged, first step out) and steps per second of the time master;
//! 2. round trip: the controller (lockstep, answering each stamp) driven like a rig at
//!    2 kHz by this process for `BRAKE_BENCH_SECONDS`: `supporting_force` out,
//!    `valve_command` of the same stamp back. Secured, the rig holds the plant's enclave
//!    and the demand comes from the demand source's.
//!
//! Prints per variant the median discovery time and steps per second over the rounds,
//! the round trip's p50/p99/max over all rounds' samples, and secured / unsecured ratios.
//!
//! `cargo bench -p brake_controller_node --bench security_cost`. Environment:
//! `BRAKE_BENCH_SECONDS` (default 10), `BRAKE_BENCH_LOCKSTEP_STEPS` (default 5000),
//! `BRAKE_BENCH_ROUNDS` (default 3).

#[path = "common/mod.rs"]
mod common;

use brake_msgs::ValveCommand;
use brake_node::ros::reliable_qos;
use brake_node::rt::{monotonic_ns, RealTimeSettings};
use common::{
    bench_node_in, env_f64, pct, reader_thread, rig, send_demand, spawn_secured, steps_per_second,
    topic, ClockArrivals,
};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Node parameters of both phases: the exchange step of the real-time default (0.5 ms,
/// RK4 substeps), reliable loop topics.
fn params() -> Vec<String> {
    vec![
        "integration.step:=0.0005".to_string(),
        "integration.substeps:=10".to_string(),
        "node.loop_qos:=reliable".to_string(),
    ]
}

/// The keystore of the run, or `None` unsecured.
#[derive(Clone, Copy)]
struct Variant<'a> {
    name: &'static str,
    keystore: Option<&'a Path>,
}

impl Variant<'_> {
    /// The node process's security: (keystore, enclave `/brake/<node>`).
    fn node(&self, node: &str) -> Option<(&Path, String)> {
        self.keystore.map(|k| (k, format!("/brake/{node}")))
    }

    /// The bench participant's enclave directory for `enclave` (e.g. `/brake_recorder`).
    fn enclave_dir(&self, enclave: &str) -> Option<PathBuf> {
        self.keystore
            .map(|k| brake_security::env::enclave_path(k, enclave))
    }
}

fn spawn_node(
    bin: &str,
    extra: &[String],
    log: &Path,
    v: Variant<'_>,
    node: &str,
) -> brake_test_kit::nodes::Procs {
    let sec = v.node(node);
    spawn_secured(
        bin,
        extra,
        &log.to_string_lossy(),
        sec.as_ref().map(|(k, e)| (*k, e.as_str())),
    )
}

/// Phase 1: (discovery time [s], steps per second).
fn lockstep(v: Variant<'_>, steps: u64, logs: &Path, round: usize) -> (f64, f64) {
    // The bench's /clock reader takes the disturbance generator's enclave (and name, so
    // that its node's parameter services are granted): it reads /clock like the
    // generator, which this phase does not run.
    let (_bctx, mut bnode) = bench_node_in(
        "brake_disturbance",
        v.enclave_dir("/brake/brake_disturbance").as_deref(),
    );
    let clock = ClockArrivals::start(&mut bnode, RealTimeSettings::default());
    let t0 = Instant::now();
    let _c = spawn_node(
        env!("CARGO_BIN_EXE_brake_controller"),
        &params(),
        &logs.join(format!("lockstep_controller_{}_{round}.log", v.name)),
        v,
        "brake_controller",
    );
    let mut plant_params = params();
    plant_params.push(format!("node.duration:={}", steps as f64 * 0.0005));
    let plant_bin = brake_test_kit::netns::sibling_binary("brake_plant_sim");
    let mut plant = spawn_node(
        &plant_bin.to_string_lossy(),
        &plant_params,
        &logs.join(format!("lockstep_plant_{}_{round}.log", v.name)),
        v,
        "brake_plant_sim",
    );
    let a = clock.after_exit_of(&mut plant, Duration::from_secs(180));
    match a.first() {
        Some(first) => ((*first - t0).as_secs_f64(), steps_per_second(&a)),
        None => (f64::NAN, f64::NAN),
    }
}

/// Phase 2: the round trips [ms] and (rig deadlines missed, samples sent).
fn round_trip(v: Variant<'_>, seconds: f64, logs: &Path, round: usize) -> (Vec<f64>, u64, u64) {
    let mut extra = params();
    extra.push("node.mode:=lockstep".into());
    let _c = spawn_node(
        env!("CARGO_BIN_EXE_brake_controller"),
        &extra,
        &logs.join(format!("roundtrip_controller_{}_{round}.log", v.name)),
        v,
        "brake_controller",
    );
    let (_dctx, mut dnode) = bench_node_in(
        "demand_source",
        v.enclave_dir("/brake/demand_source").as_deref(),
    );
    let _demand = send_demand(&mut dnode);
    let (rctx, mut rnode) = bench_node_in(
        "brake_plant_sim",
        v.enclave_dir("/brake/brake_plant_sim").as_deref(),
    );
    let vq = reliable_qos();
    let vt = topic(
        &mut rnode,
        "/brake",
        "valve_command",
        "brake_msgs",
        "ValveCommand",
        &vq,
    );
    let sub = rnode
        .create_subscription::<ValveCommand>(&vt, None)
        .unwrap();
    let sent_at: Arc<Mutex<HashMap<i64, i64>>> = Default::default();
    let rtts: Arc<Mutex<Vec<f64>>> = Default::default();
    let stop = Arc::new(AtomicBool::new(false));
    let (s2, r2) = (sent_at.clone(), rtts.clone());
    let th = reader_thread(
        sub,
        stop.clone(),
        RealTimeSettings::default(),
        move |m: ValveCommand| {
            let now = monotonic_ns();
            if let Some(t0) = s2.lock().unwrap().remove(&m.header.stamp.as_nanos()) {
                r2.lock().unwrap().push((now - t0) as f64 * 1e-6);
            }
        },
    );
    let s3 = sent_at.clone();
    let rig = rig(
        (rctx, rnode),
        &vq,
        seconds,
        RealTimeSettings::default(),
        false,
        move |s| {
            s3.lock().unwrap().insert(s, monotonic_ns());
        },
    );
    let (missed, sent) = rig.join().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    stop.store(true, Ordering::Relaxed);
    th.join().unwrap();
    let v = rtts.lock().unwrap().clone();
    (v, missed, sent)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    pct(&mut v, 0.5)
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        println!("security_cost: bench");
        return;
    }
    common::enter_private_netns();
    let seconds = env_f64("BRAKE_BENCH_SECONDS", 10.0);
    let steps = env_f64("BRAKE_BENCH_LOCKSTEP_STEPS", 5000.0) as u64;
    let rounds = env_f64("BRAKE_BENCH_ROUNDS", 3.0) as usize;
    let logs = Path::new(env!("CARGO_TARGET_TMPDIR")).join("security_cost");
    let _ = std::fs::remove_dir_all(&logs);
    std::fs::create_dir_all(&logs).unwrap();
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs() as i64;
    let ks_dir = logs.join("keystore");
    let ks = brake_security::Keystore::create(&ks_dir, 0, now).unwrap();
    let policy = brake_security::product::policy_xml(&["/brake"]);
    for e in brake_security::policy::parse(&policy).unwrap() {
        ks.create_enclave(&e.path, &e.grants, 0, now).unwrap();
    }
    println!(
        "security_cost: {rounds} rounds, lockstep {steps} steps, round trip {seconds} s at 2 kHz; logs in {}",
        logs.display()
    );
    let variants = [
        Variant {
            name: "unsecured",
            keystore: None,
        },
        Variant {
            name: "secured",
            keystore: Some(&ks_dir),
        },
    ];
    let mut discovery: [Vec<f64>; 2] = Default::default();
    let mut rate: [Vec<f64>; 2] = Default::default();
    let mut rtt: [Vec<f64>; 2] = Default::default();
    let mut answered: [(u64, u64); 2] = Default::default();
    for round in 0..rounds {
        for (i, v) in variants.iter().enumerate() {
            eprintln!("security_cost: round {round}, {}: lockstep", v.name);
            let (d, r) = lockstep(*v, steps, &logs, round);
            eprintln!("security_cost: round {round}, {}: round trip", v.name);
            let (samples, _missed, sent) = round_trip(*v, seconds, &logs, round);
            discovery[i].push(d);
            rate[i].push(r);
            answered[i].0 += samples.len() as u64;
            answered[i].1 += sent;
            rtt[i].extend(samples);
        }
    }
    println!(
        "| variant | discovery [s] | lockstep [steps/s] | round trip p50 [ms] | p99 [ms] | max [ms] | answered |"
    );
    println!("|---|---|---|---|---|---|---|");
    let mut figures = Vec::new();
    for (i, v) in variants.iter().enumerate() {
        let d = median(discovery[i].clone());
        let r = median(rate[i].clone());
        let mut all = rtt[i].clone();
        let (p50, p99, max) = if all.is_empty() {
            (f64::NAN, f64::NAN, f64::NAN)
        } else {
            (pct(&mut all, 0.5), pct(&mut all, 0.99), pct(&mut all, 1.0))
        };
        println!(
            "| {} | {d:.2} | {r:.0} | {p50:.3} | {p99:.3} | {max:.1} | {} of {} |",
            v.name, answered[i].0, answered[i].1
        );
        figures.push((d, r, p50, p99));
    }
    let (u, s) = (figures[0], figures[1]);
    println!(
        "secured / unsecured: discovery {:.2}x, lockstep rate {:.2}x, round trip p50 {:.2}x, p99 {:.2}x",
        s.0 / u.0,
        s.1 / u.1,
        s.2 / u.2,
        s.3 / u.3
    );
    println!(
        "per round: discovery unsecured {:?} secured {:?}; steps/s unsecured {:?} secured {:?}",
        discovery[0], discovery[1], rate[0], rate[1]
    );
}
