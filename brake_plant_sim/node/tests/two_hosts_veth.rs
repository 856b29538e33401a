//! Across machines: the plant on one host and the controller and disturbance generator on
//! another, each host a network namespace of this test's own, joined by a veth pair (no
//! other interface). Discovery and the lockstep loop work across the link.

use brake_node::netns::sibling_binary;
use std::process::{Command, Stdio};

const SCENARIO: &str = "
name: two_hosts
duration: 0.08
demand: {constant: {value: 1570.8}}
friction: {constant: {value: 0.38}}
";

fn ip(args: &[&str]) {
    let out = Command::new("ip")
        .args(args)
        .output()
        .expect("running ip (iproute2)");
    assert!(
        out.status.success(),
        "ip {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Two named namespaces `a` and `b` with a veth pair 10.231.<n>.1 <-> .2; removed on drop.
struct Hosts {
    a: String,
    b: String,
}

impl Hosts {
    fn new() -> Self {
        let id = std::process::id() % 200 + 20;
        let (a, b) = (format!("brake_host_a_{id}"), format!("brake_host_b_{id}"));
        let _ = Command::new("ip").args(["netns", "del", &a]).output();
        let _ = Command::new("ip").args(["netns", "del", &b]).output();
        ip(&["netns", "add", &a]);
        ip(&["netns", "add", &b]);
        let h = Hosts { a, b };
        let (va, vb) = (format!("bva{id}"), format!("bvb{id}"));
        ip(&[
            "link", "add", &va, "netns", &h.a, "type", "veth", "peer", "name", &vb, "netns", &h.b,
        ]);
        for (ns, dev, addr) in [
            (&h.a, &va, format!("10.231.{id}.1/24")),
            (&h.b, &vb, format!("10.231.{id}.2/24")),
        ] {
            ip(&["-n", ns, "addr", "add", &addr, "dev", dev]);
            ip(&["-n", ns, "link", "set", dev, "up", "multicast", "on"]);
            ip(&["-n", ns, "link", "set", "lo", "up"]);
            // DDS discovery multicast goes out over the veth link.
            ip(&["-n", ns, "route", "add", "224.0.0.0/4", "dev", dev]);
        }
        h
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        let _ = Command::new("ip").args(["netns", "del", &self.a]).output();
        let _ = Command::new("ip").args(["netns", "del", &self.b]).output();
    }
}

#[test]
fn plant_and_controller_on_two_hosts_close_the_loop_over_a_veth_link() {
    let hosts = Hosts::new();
    let dir = std::env::temp_dir().join(format!("brake_two_hosts_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = dir.join("scenario.yaml");
    std::fs::write(&scenario, SCENARIO).unwrap();
    let log = |n: &str| std::fs::File::create(dir.join(n)).unwrap();
    let spawn = |ns: &str, bin: &str, args: &[&str], logname: &str| {
        Command::new("ip")
            .args(["netns", "exec", ns])
            .arg(sibling_binary(bin))
            .args(args)
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
            .stdout(Stdio::null())
            .stderr(log(logname))
            .spawn()
            .unwrap()
    };
    let sc = format!("scenario:={}", scenario.display());
    let mut controller = spawn(
        &hosts.b,
        "brake_controller",
        &["--ros-args", "-p", "node.wait_for_demand:=true"],
        "controller.log",
    );
    let mut disturbance = spawn(
        &hosts.b,
        "brake_disturbance",
        &["--ros-args", "-p", &sc],
        "disturbance.log",
    );
    let mut plant = spawn(
        &hosts.a,
        "brake_plant_sim",
        &[
            "--ros-args",
            "-p",
            "node.wait_for_disturbance:=true",
            "-p",
            "node.duration:=0.08",
        ],
        "plant.log",
    );
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    let status = loop {
        if let Some(s) = plant.try_wait().unwrap() {
            break Some(s);
        }
        if std::time::Instant::now() > deadline {
            let _ = plant.kill();
            break None;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    for c in [&mut controller, &mut disturbance] {
        let _ = c.kill();
        let _ = c.wait();
    }
    let plant_log = std::fs::read_to_string(dir.join("plant.log")).unwrap_or_default();
    let tail: String = plant_log
        .lines()
        .rev()
        .take(20)
        .collect::<Vec<_>>()
        .join("\n");
    assert!(
        status.is_some_and(|s| s.success()),
        "plant did not finish across the link:\n{tail}"
    );
    let line = plant_log
        .lines()
        .rev()
        .find(|l| l.contains("plant finished"))
        .expect("plant summary");
    assert!(line.contains("steps=1600"), "{line}");
    // 80 ms after a step from released to 50 bar the brake holds F_S near the demand.
    let fs: f64 = line
        .split("supporting_force_n=")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| {
            s.trim_end_matches(|c: char| !c.is_ascii_digit())
                .parse()
                .ok()
        })
        .expect("F_S in summary");
    assert!(
        (fs - 1570.8).abs() < 0.02 * 1570.8,
        "F_S {fs} N after 80 ms\n{line}"
    );
    println!("two hosts: {line}");
    let _ = std::fs::remove_dir_all(&dir);
}
