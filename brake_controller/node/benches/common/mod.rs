//! What the DDS benches share: the private network namespace they run in, node
//! processes that stop cleanly, a bench node with its spinner, and reader threads.

use brake_msgs::{ForceDemand, Header, SupportingForce, Time};
use brake_node::env::DiscoveryConfig;
use brake_node::ros::{make_context, reliable_qos};
use brake_node::rt::RealTimeSettings;
use brake_node::rt::Ticker;
use brake_test_kit::nodes::Procs;
use ros2_client::dds::rustdds::mio1;
use ros2_client::{MessageTypeName, Name, Node, NodeName, NodeOptions, Subscription};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Outside the bench's private namespace: builds the plant binary (another package) next
/// to this bench's profile, installs `ddsperf` (the peer `dds_loop` measures against) when
/// it is missing, and re-runs this bench inside `unshare -n` with loopback up, exiting with
/// its code. Inside: returns, and the bench goes on.
pub fn enter_private_netns() {
    brake_test_kit::netns::rerun_bench_in_netns(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let ok = std::env::var_os("BRAKE_BENCH_NO_BUILD").is_some()
            || Command::new(cargo)
                .args([
                    "build",
                    "--release",
                    "-p",
                    "brake_plant_sim_node",
                    "--bin",
                    "brake_plant_sim",
                ])
                .status()
                .is_ok_and(|s| s.success());
        assert!(
            ok,
            "building brake_plant_sim for the lockstep phases failed"
        );
        // Without it the peer phase reports why and the other phases still run.
        if let Err(e) = brake_test_kit::netns::install_debian_tool("ddsperf", "cyclonedds-tools") {
            eprintln!("bench: {e}");
        }
        if std::env::var_os("BRAKE_BENCH_TRACE").is_some() {
            if let Err(e) = brake_test_kit::netns::install_debian_tool("perf", "linux-perf") {
                eprintln!("bench: {e}");
            }
        }
    });
}

/// A scheduler trace of one second, `after` from now, on a thread of its own: `perf sched
/// record -a` into `dir/name.data`, then its `perf sched timehist -w` text into
/// `dir/name.txt`, whose path the thread returns (an error says what failed). The traced
/// second is slower than the others (every switch and wake-up is recorded), so a traced
/// run is for the budget, not for the figures.
#[allow(dead_code)] // only dds_loop traces
pub fn sched_trace_later(
    name: &str,
    after: Duration,
    dir: &std::path::Path,
) -> std::thread::JoinHandle<Result<std::path::PathBuf, String>> {
    let (data, text) = (
        dir.join(format!("{name}.data")),
        dir.join(format!("{name}.txt")),
    );
    std::thread::spawn(move || {
        std::thread::sleep(after);
        let rec = Command::new("perf")
            .args(["sched", "record", "-a", "-o"])
            .arg(&data)
            .args(["--", "sleep", "1"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .map_err(|e| format!("perf sched record: {e} (linux-perf)"))?;
        if !rec.success() {
            return Err(format!("perf sched record exited with {rec}"));
        }
        let out = Command::new("perf")
            .args(["sched", "timehist", "-w", "-i"])
            .arg(&data)
            .stderr(Stdio::null())
            .output()
            .map_err(|e| format!("perf sched timehist: {e}"))?;
        std::fs::write(&text, &out.stdout).map_err(|e| format!("{}: {e}", text.display()))?;
        let _ = std::fs::remove_file(&data);
        Ok(text)
    })
}

/// The round trip's budget from a trace of [`sched_trace_later`]: the table of
/// `scripts/round_trip_budget.py` (hop by hop, the thread the timer wakes as `start`, the
/// one that takes the answer as `end`), or why there is none.
#[allow(dead_code)] // only dds_loop traces
pub fn round_trip_budget(
    trace: std::thread::JoinHandle<Result<std::path::PathBuf, String>>,
    start: &str,
    end: &str,
    sides: &str,
    title: &str,
) -> String {
    let text = match trace.join() {
        Ok(Ok(t)) => t,
        Ok(Err(e)) => return format!("{title}: no trace: {e}"),
        Err(_) => return format!("{title}: the trace thread panicked"),
    };
    let script = brake_test_kit::ros2_env::repo_root().join("scripts/round_trip_budget.py");
    match Command::new("python3")
        .arg(script)
        .arg(&text)
        .args([
            "--start", start, "--end", end, "--sides", sides, "--title", title,
        ])
        .output()
    {
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout).into_owned(),
        Ok(o) => format!("{title}: {}", String::from_utf8_lossy(&o.stderr).trim()),
        Err(e) => format!("{title}: python3: {e}"),
    }
}

/// The `p` quantile by nearest rank, as the peer's windows are cut
/// ([`brake_test_kit::peer::quantile`]).
pub fn pct(v: &mut [f64], p: f64) -> f64 {
    brake_test_kit::peer::quantile(v, p)
}

pub fn env_f64(name: &str, default: f64) -> f64 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

pub fn node_args(extra: &[String]) -> Vec<String> {
    let mut a = vec!["--ros-args".to_string()];
    for e in extra {
        a.push("-p".into());
        a.push(e.clone());
    }
    a
}

/// Starts node `bin` with `-p` parameters `extra`; in a group so that it is stopped
/// (SIGINT, then SIGKILL) when the phase ends and logs its summary.
#[allow(dead_code)] // each bench compiles this module; rejection_flood uses spawn_in only
pub fn spawn(bin: &str, extra: &[String], log: &str) -> Procs {
    spawn_in(bin, None, None, extra, log)
}

/// [`spawn`] secured (`ROS_SECURITY_*`, strategy Enforce) in the enclave `enclave` of
/// `keystore`, or unsecured with `None`.
#[allow(dead_code)] // security_cost only
pub fn spawn_secured(
    bin: &str,
    extra: &[String],
    log: &str,
    secured: Option<(&std::path::Path, &str)>,
) -> Procs {
    let f = std::fs::File::create(log).unwrap();
    let mut cmd = Command::new(bin);
    cmd.args(node_args(extra));
    if let Some((keystore, enclave)) = secured {
        cmd.args(["--enclave", enclave])
            .env("ROS_SECURITY_ENABLE", "true")
            .env("ROS_SECURITY_STRATEGY", "Enforce")
            .env("ROS_SECURITY_KEYSTORE", keystore);
    }
    Procs::from(vec![cmd
        .stdout(Stdio::null())
        .stderr(f)
        .spawn()
        .unwrap_or_else(|e| panic!("starting {bin}: {e}"))])
}

/// [`spawn`] in namespace `ns` (`-r __ns:=ns`) and on the CPUs `cpus` (a `taskset -c`
/// list, e.g. `"0"`) when given.
pub fn spawn_in(
    bin: &str,
    ns: Option<&str>,
    cpus: Option<&str>,
    extra: &[String],
    log: &str,
) -> Procs {
    let f = std::fs::File::create(log).unwrap();
    let mut args = node_args(extra);
    if let Some(ns) = ns {
        args.extend(["-r".to_string(), format!("__ns:={ns}")]);
    }
    // taskset execs the node, so the pid stays the node's and stopping it works alike.
    let mut cmd = match cpus {
        Some(c) => {
            let mut t = Command::new("taskset");
            t.args(["-c", c, bin]);
            t
        }
        None => Command::new(bin),
    };
    Procs::from(vec![cmd
        .args(args)
        .stdout(Stdio::null())
        .stderr(f)
        .spawn()
        .unwrap_or_else(|e| panic!("starting {bin}: {e}"))])
}

/// Pins every thread of this process (and so the threads and children it starts later)
/// to the CPUs `cpus` (a `taskset -c` list).
#[allow(dead_code)] // used by rejection_flood only
pub fn pin_this_process(cpus: &str) {
    let ok = Command::new("taskset")
        .args(["-a", "-p", "-c", cpus, &std::process::id().to_string()])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    assert!(ok, "taskset -a -p -c {cpus} on the bench process failed");
}

#[allow(dead_code)] // security_cost uses bench_node_in only
pub fn bench_node(name: &str) -> (ros2_client::Context, Node) {
    bench_node_in(name, None)
}

/// [`bench_node`] on a participant secured with the enclave files in `enclave_dir`
/// (DDS Security, as a node under `ROS_SECURITY_ENABLE=true`), or unsecured with `None`.
pub fn bench_node_in(
    name: &str,
    enclave_dir: Option<&std::path::Path>,
) -> (ros2_client::Context, Node) {
    let (ctx, _) = make_context(&DiscoveryConfig {
        security: enclave_dir.map(std::path::Path::to_path_buf),
        ..DiscoveryConfig::localhost(0)
    })
    .unwrap();
    let mut node = ctx
        .new_node(
            NodeName::new("/brake", name).unwrap(),
            NodeOptions::new().enable_rosout(false),
        )
        .unwrap();
    // The spinner keeps the node's view of the graph (matched readers) up to date.
    let spinner = node.spinner().unwrap();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .unwrap();
        if let Err(e) = rt.block_on(spinner.spin()) {
            eprintln!("dds_loop: bench node spinner stopped: {e:?}");
        }
    });
    (ctx, node)
}

pub fn topic(
    node: &mut Node,
    ns: &str,
    n: &str,
    pkg: &str,
    ty: &str,
    q: &ros2_client::QosProfile,
) -> ros2_client::dds::rustdds::Topic {
    node.create_topic(&Name::new(ns, n).unwrap(), MessageTypeName::new(pkg, ty), q)
        .unwrap()
}

/// Calls `f` with every sample of `sub` on a thread woken by the reader, until `stop`.
pub fn reader_thread<M: serde::de::DeserializeOwned + Send + 'static>(
    mut sub: Subscription<M>,
    stop: Arc<AtomicBool>,
    rt: RealTimeSettings,
    mut f: impl FnMut(M) + Send + 'static,
) -> std::thread::JoinHandle<()> {
    // Named so that a scheduler trace finds the round trip's last hop
    // (scripts/round_trip_budget.py).
    std::thread::Builder::new()
        .name("bench reader".into())
        .spawn(move || {
            rt.apply_to_current_thread();
            let mut poll = mio1::Poll::new().unwrap();
            poll.registry()
                .register(&mut sub, mio1::Token(0), mio1::Interest::READABLE)
                .unwrap();
            let mut events = mio1::Events::with_capacity(4);
            while !stop.load(Ordering::Relaxed) {
                let _ = poll.poll(&mut events, Some(Duration::from_millis(50)));
                while let Ok(Some((m, _))) = sub.take() {
                    f(m);
                }
            }
        })
        .unwrap()
}

/// The rig's period: 2 kHz [ns].
pub const PERIOD_NS: i64 = 500_000;

/// A header stamp of `ns` [ns].
pub fn stamp(ns: i64) -> Time {
    Time::from_nanos(ns)
}

/// A rig on `node` (the plant's side of the loop): publishes `supporting_force` every
/// [`PERIOD_NS`] on absolute deadlines for `seconds` s after a 1 s warm-up, once the
/// controller's reader matched, calling `on_send` with each stamp it sends after the
/// warm-up; returns (deadlines missed, samples sent).
#[allow(dead_code)] // rejection_flood does not use it
pub fn rig(
    node: (ros2_client::Context, Node),
    qos: &ros2_client::QosProfile,
    seconds: f64,
    rt: RealTimeSettings,
    wall_stamps: bool,
    on_send: impl Fn(i64) + Send + 'static,
) -> std::thread::JoinHandle<(u64, u64)> {
    let (_c, mut n) = node;
    if rt.fifo_priority > 0 {
        brake_node::rt::set_fifo_on_threads_named("RustDDS", (rt.fifo_priority - 1).max(1) as i32);
    }
    let fs_t = topic(
        &mut n,
        "/brake",
        "supporting_force",
        "brake_msgs",
        "SupportingForce",
        qos,
    );
    let fs_pub = n.create_publisher::<SupportingForce>(&fs_t, None).unwrap();
    let start = Instant::now();
    while fs_pub.get_subscription_count(&n) == 0 && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(200));
    // Named: its timer wake-up starts a round trip in a scheduler trace.
    std::thread::Builder::new()
        .name("bench rig".into())
        .spawn(move || {
            let _keep = (_c, n);
            rt.apply_to_current_thread();
            let total = ((seconds + 1.0) * 1e9 / PERIOD_NS as f64) as u64;
            let warm = (1e9 / PERIOD_NS as f64) as u64;
            let mut ticker = Ticker::new(PERIOD_NS, brake_node::timing::nanos_of_secs(rt.spin));
            let mut sent = 0;
            let mut missed_at_warm = 0;
            let mut fs = 0.0;
            for k in 0..total {
                ticker.wait();
                if k == warm {
                    missed_at_warm = ticker.missed;
                }
                let s = if wall_stamps {
                    brake_node::ros::wall_ns()
                } else {
                    1_000_000_000 + k as i64 * PERIOD_NS
                };
                if k >= warm {
                    on_send(s);
                    sent += 1;
                }
                // A crude rig so the controller sees a closing loop: F_S follows the demand.
                fs += 0.0005 * 5.2e6 * 1e-3 * (1570.8 - fs) / 520.0;
                let _ = fs_pub.publish(SupportingForce {
                    header: Header {
                        stamp: stamp(s),
                        frame_id: String::new(),
                    },
                    force: fs,
                });
            }
            (ticker.missed - missed_at_warm, sent)
        })
        .unwrap()
}

/// Publishes a demand of 1570.8 N on `node` once the controller's reader matched; the
/// publisher is returned so that the caller keeps it (and its sample) alive.
#[allow(dead_code)] // rejection_flood does not use it
pub fn send_demand(node: &mut Node) -> ros2_client::Publisher<ForceDemand> {
    let t = topic(
        node,
        "/brake",
        "force_demand",
        "brake_msgs",
        "ForceDemand",
        &reliable_qos(),
    );
    let p = node.create_publisher::<ForceDemand>(&t, None).unwrap();
    let start = Instant::now();
    while p.get_subscription_count(node) == 0 && start.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(20));
    }
    std::thread::sleep(Duration::from_millis(100));
    p.publish(ForceDemand {
        header: Header::default(),
        force: 1570.8,
    })
    .unwrap();
    p
}

/// The arrival times of `/clock` at a bench node's reader: a lockstep plant's steps.
#[allow(dead_code)] // rejection_flood does not use it
pub struct ClockArrivals {
    arrivals: Arc<std::sync::Mutex<Vec<Instant>>>,
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<()>,
}

#[allow(dead_code)] // rejection_flood does not use it
impl ClockArrivals {
    /// Starts reading `/clock` on `node` (reliable), on a thread with `rt`.
    pub fn start(node: &mut Node, rt: RealTimeSettings) -> Self {
        let ct = topic(
            node,
            "/",
            "clock",
            "rosgraph_msgs",
            "Clock",
            &reliable_qos(),
        );
        let sub = node
            .create_subscription::<brake_msgs::standard::Clock>(&ct, None)
            .unwrap();
        let arrivals: Arc<std::sync::Mutex<Vec<Instant>>> = Default::default();
        let stop = Arc::new(AtomicBool::new(false));
        let a = arrivals.clone();
        let thread = reader_thread(
            sub,
            stop.clone(),
            rt,
            move |_m: brake_msgs::standard::Clock| {
                a.lock().unwrap().push(Instant::now());
            },
        );
        Self {
            arrivals,
            stop,
            thread,
        }
    }

    /// Waits (at most `limit`) until `plant` exited and 200 ms more for its last ticks,
    /// stops reading and returns the arrivals.
    pub fn after_exit_of(self, plant: &mut Procs, limit: Duration) -> Vec<Instant> {
        let t = Instant::now();
        while t.elapsed() < limit {
            if let Ok(Some(_)) = plant.0[0].try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        std::thread::sleep(Duration::from_millis(200));
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap();
        let a = self.arrivals.lock().unwrap().clone();
        a
    }
}

/// Steps per second of arrivals `a` (NaN for fewer than 100).
#[allow(dead_code)] // rejection_flood does not use it
pub fn steps_per_second(a: &[Instant]) -> f64 {
    if a.len() > 100 {
        (a.len() - 1) as f64 / (a[a.len() - 1] - a[0]).as_secs_f64()
    } else {
        f64::NAN
    }
}
