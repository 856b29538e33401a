//! A real-time loop at 1 kHz over DDS (plant, controller, disturbance generator as
//! processes) with a test node beside it that records when each `supporting_force`,
//! `pressure` and `valve_command` sample arrives and every `/diagnostics` status: the rig
//! of the fault tests, which kill and restart its nodes.

use brake_msgs::standard::{DiagnosticArray, FluidPressure};
use brake_msgs::{SupportingForce, ValveCommand};
use brake_node::env::DiscoveryRange;
use brake_node::ros::{realtime_reader_qos, reliable_qos};
use brake_test_kit::dds::test_node;
use brake_test_kit::nodes::{spawn_node, Scratch};
use futures::StreamExt;
use ros2_client::{Context, MessageTypeName, Name, Node};
use std::process::Child;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Demand of the scenario: 50 bar of set pressure on A_valve [N].
pub const DEMAND: f64 = 1570.796;
/// `node.command_watchdog` of the plant in these tests [s] (the default).
pub const WATCHDOG: f64 = 0.05;

const SCENARIO: &str = "
name: realtime_faults
duration: 120.0
demand: {constant: {value: 1570.796}}
friction: {constant: {value: 0.38}}
";

/// What the test node saw, each with its arrival time.
#[derive(Default)]
pub struct Seen {
    /// (arrival, F_S [N]).
    pub force: Vec<(Instant, f64)>,
    /// (arrival, stamp [ns]) of each `supporting_force`: the plant's own period clock.
    pub force_stamps: Vec<(Instant, i64)>,
    /// (arrival, p [Pa]).
    pub pressure: Vec<(Instant, f64)>,
    /// Arrivals of `valve_command`.
    pub commands: Vec<Instant>,
    /// (arrival, `mode`) of each `valve_command`.
    pub command_modes: Vec<(Instant, u8)>,
    /// Arrivals of `friction`.
    pub friction: Vec<Instant>,
    /// (arrival, level, message, values as `key=value` joined by spaces, status name).
    pub diagnostics: Vec<(Instant, u8, String, String)>,
    /// (arrival, status name) of every status.
    pub status_names: Vec<(Instant, String)>,
}

impl Seen {
    /// Commands that arrived in [from, to], and how many of them had `mode`.
    pub fn mode_count(&self, from: Instant, to: Instant, mode: u8) -> (usize, usize) {
        let w: Vec<u8> = self
            .command_modes
            .iter()
            .filter(|(t, _)| *t >= from && *t <= to)
            .map(|(_, m)| *m)
            .collect();
        (w.len(), w.iter().filter(|m| **m == mode).count())
    }

    /// Whether the loop ran closed in the 0.5 s before `t`: at least 95 % of the commands
    /// in it were `MODE_HYDROMECHANICAL`. On a quiet host 987-1000 of 1000 are (a host
    /// pause now and then opens a window's p99 for a moment); on a loaded one the loop may
    /// sit in the fallback throughout (realtime_closed_share.rs), and then the timing of
    /// leaving and closing again cannot be checked. Returns (closed?, commands, closed).
    pub fn ran_closed_before(&self, t: Instant) -> (bool, usize, usize) {
        let (n, c) = self.mode_count(
            t - Duration::from_millis(500),
            t,
            ValveCommand::MODE_HYDROMECHANICAL,
        );
        (n > 0 && c * 20 >= n * 19, n, c)
    }

    /// Arrival of the first command at or after `from` with `mode`.
    pub fn first_mode(&self, from: Instant, mode: u8) -> Option<Instant> {
        self.command_modes
            .iter()
            .find(|(t, m)| *t >= from && *m == mode)
            .map(|(t, _)| *t)
    }

    /// Largest gap between consecutive `supporting_force` arrivals in [from, to].
    pub fn largest_force_gap(&self, from: Instant, to: Instant) -> Duration {
        largest_gap(self.force.iter().map(|(t, _)| *t), from, to)
    }

    /// Largest gap between the stamps of consecutive `supporting_force` samples that
    /// arrived in [from, to]: how long the plant itself published nothing, whatever the
    /// way to the test took [ns -> Duration].
    pub fn largest_force_stamp_gap(&self, from: Instant, to: Instant) -> Duration {
        let stamps: Vec<i64> = self
            .force_stamps
            .iter()
            .filter(|(t, _)| *t >= from && *t <= to)
            .map(|(_, s)| *s)
            .collect();
        let worst = stamps
            .windows(2)
            .map(|w| (w[1] - w[0]).max(0))
            .max()
            .unwrap_or(0);
        Duration::from_nanos(worst as u64)
    }

    /// Largest gap between consecutive `valve_command` arrivals in [from, to].
    pub fn largest_command_gap(&self, from: Instant, to: Instant) -> Duration {
        largest_gap(self.commands.iter().copied(), from, to)
    }

    /// Largest gap between consecutive `friction` arrivals in [from, to].
    pub fn largest_friction_gap(&self, from: Instant, to: Instant) -> Duration {
        largest_gap(self.friction.iter().copied(), from, to)
    }

    /// Largest gap between statuses from the node whose status name ends with `node`.
    pub fn largest_status_gap(&self, node: &str, from: Instant, to: Instant) -> Duration {
        largest_gap(
            self.status_names
                .iter()
                .filter(|(_, n)| n.ends_with(node))
                .map(|(t, _)| *t),
            from,
            to,
        )
    }

    /// Mean of F_S and p over the samples that arrived in [from, to].
    pub fn means(&self, from: Instant, to: Instant) -> (f64, f64) {
        (mean(&self.force, from, to), mean(&self.pressure, from, to))
    }

    /// The first status at or after `from` whose values contain `needle`.
    pub fn first_status(&self, from: Instant, needle: &str) -> Option<(Instant, u8, String)> {
        self.diagnostics
            .iter()
            .find(|(t, _, _, v)| *t >= from && v.contains(needle))
            .map(|(t, l, m, _)| (*t, *l, m.clone()))
    }
}

fn largest_gap(arrivals: impl Iterator<Item = Instant>, from: Instant, to: Instant) -> Duration {
    let mut last = from;
    let mut worst = Duration::ZERO;
    for t in arrivals.filter(|t| *t >= from && *t <= to) {
        worst = worst.max(t - last);
        last = t;
    }
    worst.max(to.saturating_duration_since(last))
}

fn mean(v: &[(Instant, f64)], from: Instant, to: Instant) -> f64 {
    let s: Vec<f64> = v
        .iter()
        .filter(|(t, _)| *t >= from && *t <= to)
        .map(|(_, x)| *x)
        .collect();
    if s.is_empty() {
        f64::NAN
    } else {
        s.iter().sum::<f64>() / s.len() as f64
    }
}

/// The test node and what it records (kept alive with the returned context).
pub struct Watcher {
    pub seen: Arc<Mutex<Seen>>,
    _ctx: Context,
    _node: Node,
}

fn topic(
    node: &mut Node,
    ns: &str,
    name: &str,
    pkg: &str,
    ty: &str,
) -> ros2_client::dds::rustdds::Topic {
    node.create_topic(
        &Name::new(ns, name).unwrap(),
        MessageTypeName::new(pkg, ty),
        &reliable_qos(),
    )
    .unwrap()
}

/// Subscribes `M` on `ns/name` (ROS type `pkg/msg/ty`) with `qos` (`None`: the topic's
/// reliable one) and calls `record` with `seen`, the arrival time and each sample.
fn record_into<M: serde::de::DeserializeOwned + brake_msgs::RosMessage + 'static>(
    node: &mut Node,
    (ns, name): (&str, &str),
    qos: Option<ros2_client::QosProfile>,
    seen: &Arc<Mutex<Seen>>,
    record: impl Fn(&mut Seen, Instant, M) + Send + 'static,
) {
    let t = topic(node, ns, name, M::PACKAGE, M::NAME);
    let sub = node.create_subscription::<M>(&t, qos).unwrap();
    let s = seen.clone();
    tokio::spawn(async move {
        let mut st = Box::pin(sub.async_stream());
        while let Some(r) = st.next().await {
            if let Ok((m, _)) = r {
                record(&mut s.lock().unwrap(), Instant::now(), m);
            }
        }
    });
}

/// Starts the test node's readers (best effort on the loop topics, so the test itself
/// cannot hold a writer back; reliable on `/diagnostics`). Call inside the runtime.
pub fn watch() -> Watcher {
    let (ctx, mut node) = test_node("fault_watch", DiscoveryRange::Subnet);
    let seen = Arc::new(Mutex::new(Seen::default()));
    let fast = || Some(realtime_reader_qos());
    record_into(
        &mut node,
        ("/brake", "supporting_force"),
        fast(),
        &seen,
        |s, now, m: SupportingForce| {
            s.force.push((now, m.force));
            s.force_stamps.push((now, m.header.stamp.as_nanos()));
        },
    );
    record_into(
        &mut node,
        ("/brake", "pressure"),
        fast(),
        &seen,
        |s, now, m: FluidPressure| s.pressure.push((now, m.fluid_pressure)),
    );
    record_into(
        &mut node,
        ("/brake", "valve_command"),
        fast(),
        &seen,
        |s, now, m: ValveCommand| {
            s.commands.push(now);
            s.command_modes.push((now, m.mode));
        },
    );
    record_into(
        &mut node,
        ("/brake", "friction"),
        fast(),
        &seen,
        |s, now, _m: brake_msgs::Friction| s.friction.push(now),
    );
    record_into(
        &mut node,
        ("/", "diagnostics"),
        None,
        &seen,
        |s, now, m: DiagnosticArray| {
            for status in m.status {
                s.status_names.push((now, status.name.clone()));
                let v = status
                    .values
                    .iter()
                    .map(|kv| format!("{}={}", kv.key, kv.value))
                    .collect::<Vec<_>>()
                    .join(" ");
                s.diagnostics.push((now, status.level, status.message, v));
            }
        },
    );
    Watcher {
        seen,
        _ctx: ctx,
        _node: node,
    }
}

/// Real time at 1 kHz: a 1 ms exchange period with 20 RK4 substeps (50 us, the model's
/// step), the same on plant and controller.
const RT: [&str; 6] = [
    "-p",
    "node.mode:=real_time",
    "-p",
    "integration.step:=0.001",
    "-p",
    "integration.substeps:=20",
];

/// Real time at 2 kHz: a 0.5 ms exchange period with 10 substeps (the same 50 us step).
const RT_2KHZ: [&str; 6] = [
    "-p",
    "node.mode:=real_time",
    "-p",
    "integration.step:=0.0005",
    "-p",
    "integration.substeps:=10",
];

/// Exchange rate of the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rate {
    Khz1,
    Khz2,
}

fn rt(rate: Rate) -> &'static [&'static str] {
    match rate {
        Rate::Khz1 => &RT,
        Rate::Khz2 => &RT_2KHZ,
    }
}

/// Starts the plant; its log goes to `dir/plant.log`.
pub fn plant(dir: &Scratch) -> Child {
    plant_at(dir, Rate::Khz1)
}

/// Starts the plant at `rate`.
pub fn plant_at(dir: &Scratch, rate: Rate) -> Child {
    let mut a = vec!["--ros-args"];
    a.extend_from_slice(rt(rate));
    spawn_node("brake_plant_sim", &a, &dir.join("plant.log"))
}

/// Starts a controller; its log goes to `dir/<log>`.
pub fn controller(dir: &Scratch, log: &str) -> Child {
    controller_at(dir, log, Rate::Khz1)
}

/// Starts a controller at `rate`.
pub fn controller_at(dir: &Scratch, log: &str, rate: Rate) -> Child {
    let mut a = vec!["--ros-args"];
    a.extend_from_slice(rt(rate));
    spawn_node("brake_controller", &a, &dir.join(log))
}

/// Stops (SIGSTOP) or continues (SIGCONT) `child`: a frozen process, its sockets open.
pub fn signal(child: &Child, sig: libc::c_int) {
    // SAFETY: kill(2) on the pid of a child this test started and has not reaped.
    let r = unsafe { libc::kill(child.id() as libc::pid_t, sig) };
    assert_eq!(r, 0, "kill({}, {sig})", child.id());
}

/// Starts the disturbance generator on the constant 50 bar scenario.
pub fn disturbance(dir: &Scratch) -> Child {
    let path = dir.join("scenario.yaml");
    std::fs::write(&path, SCENARIO).unwrap();
    let sc = format!("scenario:={}", path.display());
    spawn_node(
        "brake_disturbance",
        &[
            "--ros-args",
            "-p",
            "mode:=real_time",
            "-p",
            &sc,
            "-p",
            "publish_rate:=1000.0",
        ],
        &dir.join("disturbance.log"),
    )
}

/// Waits (at most `limit`) until F_S has stayed within 3 % of [`DEMAND`] for 0.5 s.
pub async fn settled(seen: &Arc<Mutex<Seen>>, limit: Duration) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < limit {
        tokio::time::sleep(Duration::from_millis(100)).await;
        let now = Instant::now();
        let s = seen.lock().unwrap();
        let recent: Vec<f64> = s
            .force
            .iter()
            .filter(|(t, _)| now.duration_since(*t) <= Duration::from_millis(500))
            .map(|(_, f)| *f)
            .collect();
        let old_enough = s
            .force
            .first()
            .is_some_and(|(t, _)| now.duration_since(*t) > Duration::from_millis(600));
        if old_enough
            && recent.len() > 100
            && recent.iter().all(|f| (f - DEMAND).abs() <= 0.03 * DEMAND)
        {
            return true;
        }
    }
    false
}

/// Waits (at most `limit`) until `valve_command` arrives at 100 Hz or more (over 0.3 s),
/// then until [`settled`]: the controller is commanding, not the plant's own fallback
/// (which holds F_S at the demand too).
pub async fn commanded(seen: &Arc<Mutex<Seen>>, limit: Duration) -> bool {
    let t0 = Instant::now();
    loop {
        tokio::time::sleep(Duration::from_millis(50)).await;
        let now = Instant::now();
        let recent = seen
            .lock()
            .unwrap()
            .commands
            .iter()
            .filter(|t| now.duration_since(**t) <= Duration::from_millis(300))
            .count();
        if recent >= 30 {
            break;
        }
        if t0.elapsed() > limit {
            return false;
        }
    }
    settled(seen, limit.saturating_sub(t0.elapsed())).await
}

/// The nodes' logs, for a failure message.
pub fn logs(dir: &Scratch) -> String {
    let mut out = String::new();
    for n in ["plant", "controller", "controller2", "disturbance"] {
        if let Ok(l) = std::fs::read_to_string(dir.join(format!("{n}.log"))) {
            let tail: Vec<&str> = l.lines().rev().take(15).collect();
            out.push_str(&format!("--- {n}.log (last lines) ---\n"));
            for line in tail.into_iter().rev() {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    out
}

/// SIGKILLs `child` and reaps it.
pub fn kill(child: &mut Child) {
    let _ = child.kill();
    let _ = child.wait();
}
