//! Network faults for tests, with `iptables` inside the test's own network namespace (the
//! inner run of [`crate::netns::rerun_test_in_netns`], or a [`crate::netns::TestHosts`]
//! host): never on the machine's interfaces. This kernel has no `sch_netem`, so:
//!
//! * loss: `-m statistic --mode random --probability P -j DROP` in `INPUT` (dropped on
//!   receipt; in `OUTPUT` the sender's `sendto` fails with EPERM instead, which is not
//!   what a lossy link does);
//! * duplication: `-t mangle ... -j TEE --gateway 127.0.0.1` in `OUTPUT`;
//! * partition: every UDP datagram dropped in `INPUT` until [`Fault`] is dropped (healed);
//! * delay and reordering: `OUTPUT -o lo -p udp -j NFQUEUE --queue-bypass` (for reordering
//!   behind a `statistic` match) and a queue program, a thread of this process (it lives in
//!   the namespace), that holds each datagram until its release time and then accepts it:
//!   NFQUEUE reinjects at verdict time, so a jitter larger than the gap between datagrams
//!   reorders them. `OUTPUT` on loopback delays every datagram once, both directions.
//!
//! On a [`crate::netns::TestHosts`] host, [`Fault::apply_on_link`] puts the same faults on
//! the host's links only (what arrives over them for loss and partition, what it sends over
//! them for duplication, delay and reordering; its loopback untouched), duplicates teed to
//! the host at the link's other end, and the queue program's thread enters the host's
//! namespace (`setns`) before it binds its queue.
//!
//! Every fault is checked with [`probe`] (plain UDP over loopback) or [`probe_link`] (from
//! one host to another) before a test relies on it.

use std::net::UdpSocket;
use std::process::Command;
use std::sync::atomic::{AtomicBool, AtomicU16, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The script that installs `iptables` where it is missing.
pub const SETUP_SCRIPT: &str = "scripts/setup_netfault_tools.sh";

/// Why faults cannot be made here, naming [`SETUP_SCRIPT`]; `None` when `iptables` runs.
/// Call it inside the namespace: `iptables -S` there lists the private, empty tables.
/// Where `iptables` is missing it first runs [`SETUP_SCRIPT`] once per test process (the
/// tests install what they need, as the Python environment is installed), so a fresh
/// machine with apt-get runs the fault tests instead of skipping them.
pub fn unavailable() -> Option<String> {
    static SETUP: std::sync::Once = std::sync::Once::new();
    let check = || match Command::new("iptables").arg("-S").output() {
        Ok(o) if o.status.success() => None,
        Ok(o) => Some(format!(
            "iptables -S failed ({}): {}; run {SETUP_SCRIPT} (needs root)",
            o.status,
            String::from_utf8_lossy(&o.stderr).trim()
        )),
        Err(e) => Some(format!(
            "iptables not found ({e}): run {SETUP_SCRIPT} to install it"
        )),
    };
    // `None` is the answer once iptables runs; only a reason to refuse goes on to the setup.
    check()?;
    SETUP.call_once(|| {
        let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("..")
            .join(SETUP_SCRIPT);
        match Command::new("sh").arg(&script).output() {
            Ok(o) if o.status.success() => {}
            Ok(o) => eprintln!(
                "{} failed ({}): {}",
                script.display(),
                o.status,
                String::from_utf8_lossy(&o.stderr).trim()
            ),
            Err(e) => eprintln!("cannot run {}: {e}", script.display()),
        }
    });
    check()
}

/// A fault for UDP in the current network namespace, in place from [`Fault::apply`] until
/// dropped (its rules are deleted then).
pub struct Fault {
    /// The named namespace (`ip netns`) the rules are in; `None`: the current one.
    ns: Option<String>,
    rules: Vec<Vec<String>>,
    /// The queue programs of the NFQUEUE rules, stopped after the rules are deleted.
    queues: Vec<QueueProgram>,
}

/// What to break.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kind {
    /// Each datagram lost with this probability [1].
    Loss(f64),
    /// Each datagram sent twice with this probability [1].
    Duplicate(f64),
    /// No datagram arrives.
    Partition,
    /// Every UDP datagram on loopback held `mean` +- `jitter` [s] (uniform) by a queue
    /// program; a jitter above the gap between datagrams reorders them.
    Delay { mean: f64, jitter: f64 },
    /// This `share` [1] of the UDP datagrams on loopback held back by `hold` [s], the
    /// others not queued at all: each held one arrives after those sent in the next `hold`.
    Reorder { share: f64, hold: f64 },
}

fn iptables(ns: Option<&str>, op: &str, rule: &[String]) -> Result<(), String> {
    // `-t table` goes before the operation; the rest after it.
    let (table, rest) = match rule {
        [t, name, rest @ ..] if t == "-t" => (vec!["-t".to_string(), name.clone()], rest),
        _ => (vec![], rule),
    };
    let mut cmd = match ns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns, "iptables"]);
            c
        }
        None => Command::new("iptables"),
    };
    let out = cmd
        .args(&table)
        .arg(op)
        .args(rest)
        .output()
        .map_err(|e| format!("running iptables ({e}): run {SETUP_SCRIPT}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "iptables {} {} {}: {}",
            table.join(" "),
            op,
            rest.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

fn words(s: &str) -> Vec<String> {
    s.split_whitespace().map(str::to_string).collect()
}

/// The hold longest allowed for a delay or reordering [s]: beyond it a datagram is as good
/// as lost, which [`Kind::Loss`] models.
pub const MAX_HOLD: f64 = 1.0;

impl Kind {
    /// How long the queue program holds each queued datagram: (base, jitter) [s]; `None`
    /// for the faults that need no queue program.
    fn hold(self) -> Result<Option<(f64, f64)>, String> {
        let s = |what: &str, x: f64| {
            if x.is_finite() && (0.0..=MAX_HOLD).contains(&x) {
                Ok(x)
            } else {
                Err(format!("{what} {x} s is not within [0, {MAX_HOLD}] s"))
            }
        };
        Ok(match self {
            Kind::Delay { mean, jitter } => {
                let (m, j) = (s("delay", mean)?, s("jitter", jitter)?);
                if j > m {
                    return Err(format!("jitter {j} s above the delay {m} s"));
                }
                Some((m, j))
            }
            Kind::Reorder { hold, .. } if hold > 0.0 => Some((s("hold", hold)?, 0.0)),
            Kind::Reorder { hold, .. } => return Err(format!("hold {hold} s is not above 0")),
            _ => None,
        })
    }

    /// The rule (table and chain, then match and target) that makes this fault; `queue`:
    /// the NFQUEUE number of a delay or reordering.
    fn rule(self, queue: u16, target: Target<'_>) -> Result<Vec<String>, String> {
        let p = |p: f64| {
            if p > 0.0 && p < 1.0 {
                Ok(p)
            } else {
                Err(format!(
                    "probability {p} is not within (0, 1) for a statistic match"
                ))
            }
        };
        // Which datagrams: on loopback all UDP (`-o lo` where a queue program takes them,
        // so nothing else is queued); on a link what crosses it, never the host's loopback.
        let (input, output, tee_to) = match target {
            Target::Loopback => ("INPUT", "OUTPUT -o lo", "127.0.0.1"),
            Target::Link { peer } => ("INPUT ! -i lo", "OUTPUT ! -o lo", peer),
        };
        let dup_output = match target {
            Target::Loopback => "OUTPUT",
            Target::Link { .. } => "OUTPUT ! -o lo",
        };
        Ok(match self {
            Kind::Loss(q) => words(&format!(
                "{input} -p udp -m statistic --mode random --probability {} -j DROP",
                p(q)?
            )),
            Kind::Duplicate(q) => words(&format!(
                "-t mangle {dup_output} -p udp -m statistic --mode random --probability {} -j TEE --gateway {tee_to}",
                p(q)?
            )),
            Kind::Partition => words(&format!("{input} -p udp -j DROP")),
            // `--queue-bypass`: while no program listens the datagrams pass (without it they
            // are dropped), so a queue program that died cannot partition the test.
            Kind::Delay { .. } => words(&format!(
                "{output} -p udp -j NFQUEUE --queue-num {queue} --queue-bypass"
            )),
            Kind::Reorder { share, .. } => words(&format!(
                "{output} -p udp -m statistic --mode random --probability {} -j NFQUEUE --queue-num {queue} --queue-bypass",
                p(share)?
            )),
        })
    }
}

/// Where a fault's rules apply.
#[derive(Debug, Clone, Copy)]
enum Target<'a> {
    /// Every UDP datagram of the namespace (its loopback).
    Loopback,
    /// What crosses the host's links; duplicates go to `peer`, the address at the other end.
    Link { peer: &'a str },
}

/// Moves the calling thread into the named network namespace (`ip netns`'s
/// `/run/netns/<ns>`); the sockets it opens afterwards, and the threads it starts, live
/// there. The rest of the process stays where it was.
pub fn enter_netns(ns: &str) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    let f = std::fs::File::open(format!("/run/netns/{ns}"))
        .map_err(|e| std::io::Error::new(e.kind(), format!("/run/netns/{ns}: {e}")))?;
    // SAFETY: setns with a valid descriptor of a network namespace changes only this
    // thread's namespace; the descriptor is closed when `f` drops.
    if unsafe { libc::setns(f.as_raw_fd(), libc::CLONE_NEWNET) } != 0 {
        let e = std::io::Error::last_os_error();
        return Err(std::io::Error::new(
            e.kind(),
            format!("entering network namespace {ns}: {e}"),
        ));
    }
    Ok(())
}

/// A queue program: the thread holding and releasing one NFQUEUE's datagrams.
struct QueueProgram {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<QueueStats>>,
}

/// What a queue program did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct QueueStats {
    /// Datagrams received from the kernel.
    pub queued: u64,
    /// Verdicts issued (each an accept).
    pub released: u64,
    /// Most datagrams held at once.
    pub most_held: usize,
    /// Failed receives or verdicts (a failed verdict's datagram is dropped by the kernel).
    pub errors: u64,
    /// Whether the program ran at `SCHED_FIFO` priority (else at the normal policy).
    pub real_time: bool,
}

/// How long the program sleeps at most while it holds nothing due, so a new datagram waits
/// about this long before it is picked up [s]. 50 us: small against the 1 ms steps of
/// the delays asked, and fewer than 20 000 wake-ups a second on a shared host. (The nfq
/// crate's `Queue` exposes no descriptor to block on with a timeout.)
const PICKUP: Duration = Duration::from_micros(50);

impl QueueProgram {
    /// Binds queue `num` (in namespace `ns`, else in this one) and starts holding its
    /// datagrams `base` +- `jitter` [s]. Returns once the queue is bound (before the rule
    /// sending to it is added).
    fn start(num: u16, base: f64, jitter: f64, ns: Option<String>) -> Result<QueueProgram, String> {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = mpsc::channel();
        let st = stop.clone();
        let thread = std::thread::Builder::new()
            .name(format!("nfqueue{num}"))
            .spawn(move || {
                let rt = real_time_thread();
                let q = (|| {
                    if let Some(ns) = &ns {
                        enter_netns(ns)?;
                    }
                    let mut q = nfq::Queue::open()?;
                    q.bind(num)?;
                    // Metadata only: a verdict needs the id, not the payload.
                    q.set_copy_range(num, 0)?;
                    // A full queue accepts (the fault is then smaller), never drops.
                    q.set_fail_open(num, true)?;
                    q.set_queue_max_len(num, 16384)?;
                    q.set_nonblocking(true);
                    Ok::<_, std::io::Error>(q)
                })();
                match q {
                    Ok(q) => {
                        let _ = ready_tx.send(Ok(()));
                        let mut stats = hold_and_release(q, num, base, jitter, &st);
                        stats.real_time = rt;
                        stats
                    }
                    Err(e) => {
                        let _ = ready_tx.send(Err(format!("NFQUEUE {num}: {e}")));
                        QueueStats::default()
                    }
                }
            })
            .map_err(|e| format!("starting the queue program: {e}"))?;
        let mut p = QueueProgram {
            stop,
            thread: Some(thread),
        };
        match ready_rx.recv_timeout(Duration::from_secs(5)) {
            Ok(Ok(())) => Ok(p),
            Ok(Err(e)) => {
                p.finish();
                Err(e)
            }
            Err(_) => {
                p.finish();
                Err(format!(
                    "NFQUEUE {num}: the queue program did not bind within 5 s"
                ))
            }
        }
    }

    /// Stops the program; it accepts what it still holds first.
    fn finish(&mut self) -> QueueStats {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }
}

/// Makes the calling thread one that a loaded host does not keep waiting: a link is not
/// descheduled, and a normal thread on 2 busy cores waits for the CPU for several ms at
/// times, which would add to the delay asked (or to the probe's measurement of it).
/// `SCHED_FIFO` where allowed (the namespaced tests run as root), else left as is; returns
/// whether it took. Also a 1 us timer slack (the default 50 us doubles short sleeps).
fn real_time_thread() -> bool {
    // SAFETY: prctl with an integer argument changes only this thread's slack.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1000 as libc::c_ulong) };
    let prio = libc::sched_param { sched_priority: 10 };
    // SAFETY: sets this thread's policy (pid 0: the caller) from a valid parameter.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &prio) == 0 }
}

/// A small, seedable uniform source (splitmix64): the jitter needs no crate.
struct Uniform(u64);

impl Uniform {
    /// In [0, 1).
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The queue program's loop: every datagram received is due `base` +- `jitter` after its
/// pickup; due ones are accepted in due order (not arrival order), until `stop`.
fn hold_and_release(
    mut q: nfq::Queue,
    num: u16,
    base: f64,
    jitter: f64,
    stop: &AtomicBool,
) -> QueueStats {
    let seed = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
        ^ u64::from(num);
    let mut rng = Uniform(seed);
    let mut stats = QueueStats::default();
    // Sorted by release time; ties keep arrival order.
    let mut held: std::collections::VecDeque<(Instant, nfq::Message)> = Default::default();
    let release = |q: &mut nfq::Queue, mut m: nfq::Message, stats: &mut QueueStats| {
        m.set_verdict(nfq::Verdict::Accept);
        match q.verdict(m) {
            Ok(()) => stats.released += 1,
            Err(e) => {
                stats.errors += 1;
                eprintln!("netfault: NFQUEUE {num} verdict: {e}");
            }
        }
    };
    while !stop.load(Ordering::Relaxed) {
        loop {
            match q.recv() {
                Ok(m) => {
                    stats.queued += 1;
                    let d = base + jitter * (2.0 * rng.next() - 1.0);
                    let due = Instant::now() + Duration::from_secs_f64(d.max(0.0));
                    let at = held.partition_point(|(t, _)| *t <= due);
                    held.insert(at, (due, m));
                    stats.most_held = stats.most_held.max(held.len());
                }
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => {
                    stats.errors += 1;
                    eprintln!("netfault: NFQUEUE {num} receive: {e}");
                    break;
                }
            }
        }
        let now = Instant::now();
        while held.front().is_some_and(|(t, _)| *t <= now) {
            if let Some((_, m)) = held.pop_front() {
                release(&mut q, m, &mut stats);
            }
        }
        let wait = held.front().map_or(PICKUP, |(t, _)| {
            t.saturating_duration_since(now).min(PICKUP)
        });
        std::thread::sleep(wait);
    }
    // Healed: what is still held goes now (closing the queue would drop it).
    while let Some((_, m)) = held.pop_front() {
        release(&mut q, m, &mut stats);
    }
    let _ = q.unbind(num);
    stats
}

/// NFQUEUE numbers of this process's queue programs (each namespace has its own queues; the
/// counter only keeps two faults of one test apart).
static NEXT_QUEUE: AtomicU16 = AtomicU16::new(100);

impl Fault {
    /// Puts the rules of `kinds` in place in the current namespace. Refuses to run outside
    /// a private one (the inner run of a namespaced test, or `ip netns exec`), so a
    /// mistaken call cannot break the machine's own network.
    pub fn apply(kinds: &[Kind]) -> Result<Fault, String> {
        if !crate::netns::inside() {
            return Err(
                "refusing to add iptables rules outside the test's own network namespace".into(),
            );
        }
        Self::add(None, Target::Loopback, kinds)
    }

    /// [`Fault::apply`] on a host of the test's own ([`crate::netns::TestHosts::ns`]), on
    /// all its input (loopback too). Delay and reordering are refused here: use
    /// [`Fault::apply_on_link`].
    pub fn apply_on(host_ns: &str, kinds: &[Kind]) -> Result<Fault, String> {
        for k in kinds {
            if k.hold()?.is_some() {
                return Err(format!(
                    "{k:?} on a host: only Fault::apply_on_link places its queue program there"
                ));
            }
        }
        Self::add(Some(host_ns.to_string()), Target::Loopback, kinds)
    }

    /// Faults on the links of a host of the test's own, its loopback untouched: loss and
    /// partition on what arrives over them, duplication, delay and reordering on what the
    /// host sends over them (apply it on both hosts for both directions). `peer`: the IPv4
    /// address at the link's other end, where duplicates go.
    pub fn apply_on_link(host_ns: &str, peer: &str, kinds: &[Kind]) -> Result<Fault, String> {
        peer.parse::<std::net::Ipv4Addr>()
            .map_err(|e| format!("peer address {peer:?}: {e}"))?;
        Self::add(Some(host_ns.to_string()), Target::Link { peer }, kinds)
    }

    fn add(ns: Option<String>, target: Target<'_>, kinds: &[Kind]) -> Result<Fault, String> {
        let mut f = Fault {
            ns,
            rules: Vec::new(),
            queues: Vec::new(),
        };
        for k in kinds {
            let num = NEXT_QUEUE.fetch_add(1, Ordering::Relaxed);
            // Checked before anything is started.
            let r = k.rule(num, target)?;
            if let Some((base, jitter)) = k.hold()? {
                // Bound before the rule, so no datagram bypasses the queue meanwhile.
                f.queues
                    .push(QueueProgram::start(num, base, jitter, f.ns.clone())?);
            }
            iptables(f.ns.as_deref(), "-A", &r)?;
            f.rules.push(r);
        }
        Ok(f)
    }

    /// Heals the fault now and returns what its queue programs did (one per delay or
    /// reordering, in the order given); dropping the fault heals it too.
    pub fn heal(mut self) -> Vec<QueueStats> {
        self.remove()
    }

    fn remove(&mut self) -> Vec<QueueStats> {
        for r in self.rules.drain(..).rev() {
            if let Err(e) = iptables(self.ns.as_deref(), "-D", &r) {
                eprintln!("netfault: healing failed: {e}");
            }
        }
        // The rules are gone, so nothing new is queued; the held datagrams go out.
        self.queues.drain(..).map(|mut q| q.finish()).collect()
    }
}

impl Drop for Fault {
    fn drop(&mut self) {
        self.remove();
    }
}

/// What a UDP probe over loopback saw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ProbeResult {
    pub sent: u32,
    /// Datagrams received, duplicates included.
    pub received: u32,
    /// Distinct sequence numbers received.
    pub distinct: u32,
    /// Received datagrams whose sequence number was already received.
    pub duplicates: u32,
    /// First arrivals whose sequence number is below one received before them (RFC 4737's
    /// "reordered": a datagram that was overtaken).
    pub reordered: u32,
    /// One-way delay of the first arrivals, send to receive (both in this process, one
    /// clock) [s]: 1st percentile, median, 99th percentile, largest.
    pub delay_p01: f64,
    pub delay_p50: f64,
    pub delay_p99: f64,
    pub delay_max: f64,
}

impl ProbeResult {
    /// One line for a test's output: loss, duplicates, reordered [%], one-way delay p1,
    /// p50, p99, max [ms].
    pub fn summary(&self) -> String {
        format!(
            "loss {:.2} %, duplicates {:.2} %, reordered {:.2} %, one-way delay p1 {:.3} / p50 {:.3} / p99 {:.3} / max {:.3} ms",
            self.loss() * 100.0,
            self.duplication() * 100.0,
            self.reordering() * 100.0,
            self.delay_p01 * 1e3,
            self.delay_p50 * 1e3,
            self.delay_p99 * 1e3,
            self.delay_max * 1e3
        )
    }

    /// Share of the datagrams sent that never arrived [1].
    pub fn loss(&self) -> f64 {
        1.0 - self.distinct as f64 / self.sent as f64
    }
    /// Duplicates per datagram sent [1].
    pub fn duplication(&self) -> f64 {
        self.duplicates as f64 / self.sent as f64
    }
    /// Share of the datagrams that arrived that were overtaken [1].
    pub fn reordering(&self) -> f64 {
        self.reordered as f64 / (self.distinct as f64).max(1.0)
    }

    /// Whether this probe saw a delay of `mean` +- `jitter` (uniform) [s], nothing lost or
    /// duplicated; the error says which figure is off. Never faster than asked: the fastest
    /// 1 % waited the floor `mean - jitter` (10 us allowed for the clock reads). A loaded
    /// host only adds to a delay (its scheduler wakes the queue and the probe late): the
    /// median stays within 0.4 ms below and 1 ms above `mean`, but the tail is the host's
    /// (p99 3.1 ms quiet for 2 +- 1 ms, 5.8 and 9.1 ms on 2 busy cores), so the p99 bound
    /// (4 `mean + jitter`, at least 20 ms) only catches a queue holding far too long.
    pub fn delay_as_asked(&self, mean: f64, jitter: f64) -> Result<(), String> {
        let floor = mean - jitter - 10e-6;
        let tail = (4.0 * (mean + jitter)).max(20e-3);
        if (self.distinct, self.duplicates) != (self.sent, 0) {
            Err(format!("lost or duplicated: {self:?}"))
        } else if self.delay_p01 < floor {
            Err(format!("p1 below the {floor} s floor: {self:?}"))
        } else if !(mean - 0.4e-3..=mean + 1e-3).contains(&self.delay_p50) {
            Err(format!("median not near {mean} s: {self:?}"))
        } else if self.delay_p99 > tail {
            Err(format!("p99 above {tail} s: {self:?}"))
        } else {
            Ok(())
        }
    }
}

/// The `q` quantile of sorted `v` (nearest rank); NaN for none.
fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

/// Sends `n` numbered datagrams over 127.0.0.1, each with its send time, paced (bursts of
/// 20, then 0.5 ms) so the receiver's buffer never overflows, and counts what arrives until
/// 0.3 s of silence.
pub fn probe(n: u32) -> std::io::Result<ProbeResult> {
    probe_between(None, None, std::net::Ipv4Addr::LOCALHOST, n)
}

/// [`probe`] from host `from_ns` to the address `to_addr` of host `to_ns` (namespaces of
/// [`crate::netns::TestHosts`]): what one direction of their link does to a datagram.
pub fn probe_link(
    from_ns: &str,
    to_ns: &str,
    to_addr: &str,
    n: u32,
) -> std::io::Result<ProbeResult> {
    let addr = to_addr.parse().map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            format!("address {to_addr:?}: {e}"),
        )
    })?;
    probe_between(Some(from_ns), Some(to_ns), addr, n)
}

fn probe_between(
    from_ns: Option<&str>,
    to_ns: Option<&str>,
    to_addr: std::net::Ipv4Addr,
    n: u32,
) -> std::io::Result<ProbeResult> {
    let t0 = Instant::now();
    let (bound_tx, bound_rx) = mpsc::channel();
    let to_ns = to_ns.map(str::to_string);
    // Each end in a thread of its own: it may enter another namespace, and its scheduling
    // policy is not the caller's (preempted between the time read and the send, a sender
    // would add to the delay measured).
    let reader = std::thread::spawn(move || {
        real_time_thread();
        let rx = (|| {
            if let Some(ns) = &to_ns {
                enter_netns(ns)?;
            }
            let rx = UdpSocket::bind((to_addr, 0))?;
            rx.set_read_timeout(Some(Duration::from_millis(300)))?;
            Ok::<_, std::io::Error>(rx)
        })();
        let rx = match rx.and_then(|rx| rx.local_addr().map(|a| (rx, a))) {
            Ok((rx, a)) => {
                let _ = bound_tx.send(Ok(a));
                rx
            }
            Err(e) => {
                let _ = bound_tx.send(Err(e));
                return Default::default();
            }
        };
        let mut seen = vec![false; n as usize];
        let (mut received, mut duplicates, mut reordered) = (0u32, 0u32, 0u32);
        let mut highest: Option<u32> = None;
        let mut delays = Vec::with_capacity(n as usize);
        let mut buf = [0u8; 16];
        while let Ok(len) = rx.recv(&mut buf) {
            let at = t0.elapsed().as_nanos() as u64;
            if len != 12 {
                continue;
            }
            let (i, sent) = (
                u32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]),
                u64::from_le_bytes([
                    buf[4], buf[5], buf[6], buf[7], buf[8], buf[9], buf[10], buf[11],
                ]),
            );
            if i >= n {
                continue;
            }
            received += 1;
            if std::mem::replace(&mut seen[i as usize], true) {
                duplicates += 1;
                continue;
            }
            delays.push(at.saturating_sub(sent) as f64 * 1e-9);
            if highest.is_some_and(|h| i < h) {
                reordered += 1;
            }
            highest = highest.max(Some(i));
        }
        let distinct = seen.iter().filter(|&&s| s).count() as u32;
        delays.sort_by(f64::total_cmp);
        (received, distinct, duplicates, reordered, delays)
    });
    let to = match bound_rx.recv() {
        Ok(r) => r?,
        Err(_) => return Err(std::io::Error::other("probe reader ended before binding")),
    };
    let from_ns = from_ns.map(str::to_string);
    let sender = std::thread::spawn(move || {
        real_time_thread();
        if let Some(ns) = &from_ns {
            enter_netns(ns)?;
        }
        let tx = UdpSocket::bind((std::net::Ipv4Addr::UNSPECIFIED, 0))?;
        for i in 0..n {
            let mut m = [0u8; 12];
            m[..4].copy_from_slice(&i.to_le_bytes());
            m[4..].copy_from_slice(&(t0.elapsed().as_nanos() as u64).to_le_bytes());
            tx.send_to(&m, to)?;
            if i % 20 == 19 {
                std::thread::sleep(Duration::from_micros(500));
            }
        }
        Ok::<_, std::io::Error>(())
    });
    sender
        .join()
        .map_err(|_| std::io::Error::other("probe sender panicked"))??;
    let (received, distinct, duplicates, reordered, d) = reader
        .join()
        .map_err(|_| std::io::Error::other("probe reader panicked"))?;
    Ok(ProbeResult {
        sent: n,
        received,
        distinct,
        duplicates,
        reordered,
        delay_p01: quantile(&d, 0.01),
        delay_p50: quantile(&d, 0.5),
        delay_p99: quantile(&d, 0.99),
        delay_max: d.last().copied().unwrap_or(f64::NAN),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probabilities_outside_the_open_interval_are_refused() {
        assert!(Kind::Loss(0.0).rule(1, Target::Loopback).is_err());
        assert!(Kind::Duplicate(1.0).rule(1, Target::Loopback).is_err());
        assert!(Kind::Loss(f64::NAN).rule(1, Target::Loopback).is_err());
        assert!(Kind::Reorder {
            share: 1.5,
            hold: 0.003
        }
        .rule(1, Target::Loopback)
        .is_err());
        assert_eq!(
            Kind::Loss(0.05).rule(1, Target::Loopback).unwrap()[0],
            "INPUT"
        );
        assert_eq!(
            Kind::Duplicate(0.05).rule(1, Target::Loopback).unwrap()[..3],
            ["-t", "mangle", "OUTPUT"]
        );
    }

    #[test]
    fn link_faults_leave_the_hosts_loopback_alone() {
        let link = Target::Link { peer: "10.9.9.2" };
        let loss = Kind::Loss(0.05).rule(1, link).unwrap();
        assert_eq!(loss[..3], ["INPUT", "!", "-i"], "{loss:?}");
        let dup = Kind::Duplicate(0.05).rule(1, link).unwrap();
        assert_eq!(
            dup[..6],
            ["-t", "mangle", "OUTPUT", "!", "-o", "lo"],
            "{dup:?}"
        );
        assert!(
            dup.ends_with(&["--gateway".into(), "10.9.9.2".into()]),
            "{dup:?}"
        );
        let delay = Kind::Delay {
            mean: 0.002,
            jitter: 0.001,
        }
        .rule(3, link)
        .unwrap();
        assert_eq!(delay[..4], ["OUTPUT", "!", "-o", "lo"], "{delay:?}");
        assert!(
            Fault::apply_on_link("brake_nohost", "not an address", &[Kind::Partition]).is_err()
        );
    }

    #[test]
    fn holds_outside_their_range_are_refused() {
        let d = |mean, jitter| Kind::Delay { mean, jitter }.hold();
        assert_eq!(d(0.002, 0.001), Ok(Some((0.002, 0.001))));
        assert!(d(0.001, 0.002).is_err(), "jitter above the delay");
        assert!(d(-0.001, 0.0).is_err());
        assert!(d(f64::NAN, 0.0).is_err());
        assert!(d(2.0 * MAX_HOLD, 0.0).is_err());
        let r = |hold| Kind::Reorder { share: 0.1, hold }.hold();
        assert!(r(0.0).is_err());
        assert!(r(f64::INFINITY).is_err());
        assert_eq!(Kind::Partition.hold(), Ok(None));
        // The queue rule never drops while no program listens.
        let rule = Kind::Delay {
            mean: 0.002,
            jitter: 0.0,
        }
        .rule(7, Target::Loopback)
        .unwrap();
        assert!(
            rule.ends_with(&["7".into(), "--queue-bypass".into()]),
            "{rule:?}"
        );
    }

    #[test]
    fn quantiles_are_nearest_rank() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.01), 1.0);
        assert_eq!(quantile(&v, 0.5), 50.0);
        assert_eq!(quantile(&v, 0.99), 99.0);
        assert_eq!(quantile(&v, 1.0), 100.0);
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn faults_are_refused_outside_a_private_namespace() {
        if crate::netns::inside() {
            return;
        }
        assert!(Fault::apply(&[Kind::Partition]).is_err());
    }

    /// The queue programs on their own (no DDS): delay quantiles and reordered share as
    /// asked, nothing lost, and a heal that leaves plain loopback.
    #[test]
    fn delay_and_reordering_probe_as_asked() {
        if unavailable().is_some() {
            eprintln!("SKIPPED: no iptables");
            return;
        }
        if !crate::netns::rerun_test_in_netns(module_path!(), "delay_and_reordering_probe_as_asked")
        {
            return;
        }
        let f = Fault::apply(&[Kind::Delay {
            mean: 0.002,
            jitter: 0.001,
        }])
        .unwrap();
        let r = probe(4000).unwrap();
        let stats = f.heal();
        println!("delay 2 +- 1 ms: {r:?} {stats:?}");
        assert_eq!(r.sent, 4000);
        r.delay_as_asked(0.002, 0.001).unwrap();
        assert_eq!(stats[0].errors, 0);
        assert!(stats[0].queued >= 4000, "{stats:?}");
        let f = Fault::apply(&[Kind::Reorder {
            share: 0.1,
            hold: 0.003,
        }])
        .unwrap();
        let r = probe(4000).unwrap();
        drop(f);
        println!("reorder 10 % by 3 ms: {r:?}");
        assert_eq!(r.distinct, 4000, "{r:?}");
        assert!((r.reordering() - 0.1).abs() <= 0.02, "{r:?}");
        let r = probe(1000).unwrap();
        // Healed: nothing reordered and the fastest 1 % not held at all (a delay left in
        // place would keep it at 1 ms or more, whatever the load).
        assert!(r.reordered == 0 && r.delay_p01 < 0.5e-3, "healed: {r:?}");
    }

    #[test]
    fn a_clean_probe_loses_nothing() {
        // Loopback only, no DDS: safe outside a namespace.
        let r = probe(500).unwrap();
        assert_eq!(
            (r.distinct, r.duplicates, r.reordered),
            (500, 0, 0),
            "{r:?}"
        );
        assert!(r.delay_p01 >= 0.0 && r.delay_p01 <= r.delay_max, "{r:?}");
    }
}
