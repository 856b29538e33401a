//! Network faults for tests, with `iptables` inside the test's own network namespace (the
//! inner run of [`crate::netns::rerun_test_in_netns`], or a [`crate::netns::TestHosts`]
//! host): never on the machine's interfaces. This kernel has no `sch_netem`, so:
//!
//! * loss: `-m statistic --mode random --probability P -j DROP` in `INPUT` (dropped on
//!   receipt; in `OUTPUT` the sender's `sendto` fails with EPERM instead, which is not
//!   what a lossy link does);
//! * duplication: `-t mangle ... -j TEE --gateway 127.0.0.1` in `OUTPUT`;
//! * partition: every UDP datagram dropped in `INPUT` until [`Fault`] is dropped (healed).
//!
//! Delay and reordering need a queue program (`NFQUEUE`), which is not built yet.
//! Every fault is checked with [`probe`], plain UDP over loopback, before a test relies on it.

use std::net::UdpSocket;
use std::process::Command;
use std::time::Duration;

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

impl Kind {
    /// The rule (table and chain, then match and target) that makes this fault.
    fn rule(self) -> Result<Vec<String>, String> {
        let p = |p: f64| {
            if p > 0.0 && p < 1.0 {
                Ok(p)
            } else {
                Err(format!(
                    "probability {p} is not within (0, 1) for a statistic match"
                ))
            }
        };
        Ok(match self {
            Kind::Loss(q) => words(&format!(
                "INPUT -p udp -m statistic --mode random --probability {} -j DROP",
                p(q)?
            )),
            Kind::Duplicate(q) => words(&format!(
                "-t mangle OUTPUT -p udp -m statistic --mode random --probability {} -j TEE --gateway 127.0.0.1",
                p(q)?
            )),
            Kind::Partition => words("INPUT -p udp -j DROP"),
        })
    }
}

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
        Self::add(None, kinds)
    }

    /// [`Fault::apply`] on a host of the test's own ([`crate::netns::TestHosts::ns`]).
    pub fn apply_on(host_ns: &str, kinds: &[Kind]) -> Result<Fault, String> {
        Self::add(Some(host_ns.to_string()), kinds)
    }

    fn add(ns: Option<String>, kinds: &[Kind]) -> Result<Fault, String> {
        let mut f = Fault {
            ns,
            rules: Vec::new(),
        };
        for k in kinds {
            let r = k.rule()?;
            iptables(f.ns.as_deref(), "-A", &r)?;
            f.rules.push(r);
        }
        Ok(f)
    }
}

impl Drop for Fault {
    fn drop(&mut self) {
        for r in self.rules.drain(..).rev() {
            if let Err(e) = iptables(self.ns.as_deref(), "-D", &r) {
                eprintln!("netfault: healing failed: {e}");
            }
        }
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
    /// Received datagrams with a sequence number below the previous one.
    pub reordered: u32,
}

impl ProbeResult {
    /// Share of the datagrams sent that never arrived [1].
    pub fn loss(&self) -> f64 {
        1.0 - self.distinct as f64 / self.sent as f64
    }
    /// Duplicates per datagram sent [1].
    pub fn duplication(&self) -> f64 {
        self.duplicates as f64 / self.sent as f64
    }
}

/// Sends `n` numbered datagrams over 127.0.0.1, paced (bursts of 20, then 0.5 ms) so the
/// receiver's buffer never overflows, and counts what arrives until 0.3 s of silence.
pub fn probe(n: u32) -> std::io::Result<ProbeResult> {
    let rx = UdpSocket::bind("127.0.0.1:0")?;
    rx.set_read_timeout(Some(Duration::from_millis(300)))?;
    let to = rx.local_addr()?;
    let reader = std::thread::spawn(move || {
        let mut seen = vec![false; n as usize];
        let (mut received, mut duplicates, mut reordered, mut last) = (0u32, 0u32, 0u32, None);
        let mut buf = [0u8; 16];
        while let Ok(len) = rx.recv(&mut buf) {
            let Some(i) = (len == 4)
                .then(|| u32::from_le_bytes([buf[0], buf[1], buf[2], buf[3]]))
                .filter(|&i| i < n)
            else {
                continue;
            };
            received += 1;
            if std::mem::replace(&mut seen[i as usize], true) {
                duplicates += 1;
            }
            if last.is_some_and(|l| i < l) {
                reordered += 1;
            }
            last = Some(i);
        }
        let distinct = seen.iter().filter(|&&s| s).count() as u32;
        (received, distinct, duplicates, reordered)
    });
    let tx = UdpSocket::bind("127.0.0.1:0")?;
    for i in 0..n {
        tx.send_to(&i.to_le_bytes(), to)?;
        if i % 20 == 19 {
            std::thread::sleep(Duration::from_micros(500));
        }
    }
    let (received, distinct, duplicates, reordered) = reader
        .join()
        .map_err(|_| std::io::Error::other("probe reader panicked"))?;
    Ok(ProbeResult {
        sent: n,
        received,
        distinct,
        duplicates,
        reordered,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn probabilities_outside_the_open_interval_are_refused() {
        assert!(Kind::Loss(0.0).rule().is_err());
        assert!(Kind::Duplicate(1.0).rule().is_err());
        assert!(Kind::Loss(f64::NAN).rule().is_err());
        assert_eq!(Kind::Loss(0.05).rule().unwrap()[0], "INPUT");
        assert_eq!(
            Kind::Duplicate(0.05).rule().unwrap()[..3],
            ["-t", "mangle", "OUTPUT"]
        );
    }

    #[test]
    fn faults_are_refused_outside_a_private_namespace() {
        if crate::netns::inside() {
            return;
        }
        assert!(Fault::apply(&[Kind::Partition]).is_err());
    }

    #[test]
    fn a_clean_probe_loses_nothing() {
        // Loopback only, no DDS: safe outside a namespace.
        let r = probe(500).unwrap();
        assert_eq!((r.distinct, r.duplicates), (500, 0), "{r:?}");
    }
}
