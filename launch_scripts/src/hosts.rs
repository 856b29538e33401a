//! `--two-hosts`: the run's own simulated hosts. Each is a named network namespace (`ip
//! netns`) with loopback and one end of a veth link between the two (like the networks of
//! two cars joined by the train's bus), made before the first process starts and removed
//! when the launcher ends. Processes enter their host between fork and exec
//! (`setns`), so their process ids are the launcher's children as usual.

use anyhow::Context;
use std::process::Command;

/// The link's subnet; host `i` (0-based) is `.<i + 1>`. Private to the namespaces: nothing
/// of the machine's own networks can see it.
const SUBNET: &str = "10.235.0";

/// The hosts of a run, removed on drop.
pub struct Hosts {
    names: Vec<String>,
}

fn ip(args: &[&str]) -> anyhow::Result<()> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .context("running ip (iproute2) for --two-hosts")?;
    anyhow::ensure!(
        out.status.success(),
        "`ip {}` failed: {} (making network namespaces needs root: CAP_SYS_ADMIN and \
         CAP_NET_ADMIN)",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr).trim()
    );
    Ok(())
}

impl Hosts {
    /// Makes the hosts `names` (none: nothing to do) and, for two, the veth link between
    /// them with multicast routed over it (discovery's SPDP announcements).
    pub fn create(names: &[String]) -> anyhow::Result<Self> {
        let hosts = Hosts { names: Vec::new() };
        if names.is_empty() {
            return Ok(hosts);
        }
        anyhow::ensure!(
            names.len() == 2,
            "{} hosts: only two are supported",
            names.len()
        );
        let mut hosts = hosts;
        for n in names {
            // A leftover of a launcher killed with this process id.
            let _ = Command::new("ip").args(["netns", "del", n]).output();
            ip(&["netns", "add", n])?;
            hosts.names.push(n.clone());
            ip(&["-n", n, "link", "set", "lo", "up"])?;
        }
        let (a, b) = (&names[0], &names[1]);
        ip(&[
            "link", "add", "train1", "netns", a, "type", "veth", "peer", "name", "train2", "netns",
            b,
        ])?;
        for (i, (ns, dev)) in [(a, "train1"), (b, "train2")].into_iter().enumerate() {
            ip(&[
                "-n",
                ns,
                "addr",
                "add",
                &format!("{SUBNET}.{}/24", i + 1),
                "dev",
                dev,
            ])?;
            ip(&["-n", ns, "link", "set", dev, "up", "multicast", "on"])?;
            ip(&["-n", ns, "route", "add", "224.0.0.0/4", "dev", dev])?;
        }
        Ok(hosts)
    }

    /// One line for the launcher's start-up output, if there are hosts.
    pub fn describe(&self) -> Option<String> {
        (!self.names.is_empty()).then(|| {
            let each: Vec<String> = self
                .names
                .iter()
                .enumerate()
                .map(|(i, n)| format!("{n} ({SUBNET}.{})", i + 1))
                .collect();
            format!("two hosts joined by a veth link: {}", each.join(" and "))
        })
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for n in &self.names {
            let _ = Command::new("ip").args(["netns", "del", n]).output();
        }
    }
}

/// The path of host `name`'s network namespace, which a process enters with `setns`.
pub fn netns_path(name: &str) -> std::path::PathBuf {
    std::path::Path::new("/run/netns").join(name)
}
