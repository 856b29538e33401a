//! Across machines: the plant on one host, the controller and disturbance generator on
//! another, each host a network namespace of this test's own (`ip netns`, loopback plus
//! the test's veth links, nothing else).
//!
//! 1. One subnet, one veth link: multicast discovery finds the peers and the lockstep loop
//!    closes.
//! 2. Two subnets behind a router namespace that forwards unicast but not multicast (as
//!    between a rig network and an office network): automatic discovery cannot cross it,
//!    so without `ROS_STATIC_PEERS` the plant never finds the controller; with it, the
//!    loop closes.

use brake_test_kit::netns::{sibling_binary, TestHosts};
use brake_test_kit::nodes::{scratch, Procs, Scratch};
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

const SCENARIO: &str = "
name: two_hosts
duration: 0.08
demand: {constant: {value: 1570.8}}
friction: {constant: {value: 0.38}}
";

struct Run {
    dir: Scratch,
}

impl Run {
    fn new(tag: &str) -> Self {
        let dir = scratch(tag);
        std::fs::write(dir.join("scenario.yaml"), SCENARIO).unwrap();
        Run { dir }
    }

    fn spawn(
        &self,
        hosts: &TestHosts,
        host: usize,
        bin: &str,
        args: &[&str],
        env: &[(&str, &str)],
        log: &str,
    ) -> Child {
        let mut c = hosts.command(host, sibling_binary(bin));
        c.args(args)
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")
            .env_remove("ROS_STATIC_PEERS")
            .envs(env.iter().copied())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(self.dir.join(log)).unwrap());
        c.spawn().unwrap()
    }

    /// Starts controller and disturbance generator on `ctrl_host`, the plant on
    /// `plant_host`, each with its own environment, and waits up to `limit` for the plant
    /// to finish its 80 ms lockstep run. Returns the plant's summary line, or `None` if
    /// it had not finished (then all processes are killed).
    fn close_loop(
        &self,
        hosts: &TestHosts,
        (plant_host, plant_env): (usize, &[(&str, &str)]),
        (ctrl_host, ctrl_env): (usize, &[(&str, &str)]),
        limit: Duration,
    ) -> Option<String> {
        let sc = format!("scenario:={}", self.dir.join("scenario.yaml").display());
        let others = Procs::from(vec![
            self.spawn(
                hosts,
                ctrl_host,
                "brake_controller",
                &["--ros-args", "-p", "node.wait_for_demand:=true"],
                ctrl_env,
                "controller.log",
            ),
            self.spawn(
                hosts,
                ctrl_host,
                "brake_disturbance",
                &["--ros-args", "-p", &sc],
                ctrl_env,
                "disturbance.log",
            ),
        ]);
        let mut plant = self.spawn(
            hosts,
            plant_host,
            "brake_plant_sim",
            &[
                "--ros-args",
                "-p",
                "node.wait_for_disturbance:=true",
                "-p",
                "node.duration:=0.08",
            ],
            plant_env,
            "plant.log",
        );
        let deadline = Instant::now() + limit;
        let status = loop {
            if let Some(s) = plant.try_wait().unwrap() {
                break Some(s);
            }
            if Instant::now() > deadline {
                let _ = plant.kill();
                let _ = plant.wait();
                break None;
            }
            std::thread::sleep(Duration::from_millis(50));
        };
        drop(others);
        let log = read(&self.dir.join("plant.log"));
        let status = status?;
        assert!(status.success(), "plant failed:\n{}", tail(&log));
        Some(
            log.lines()
                .rev()
                .find(|l| l.contains("plant finished"))
                .unwrap_or_else(|| panic!("plant summary missing:\n{}", tail(&log)))
                .to_string(),
        )
    }
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_default()
}

fn tail(log: &str) -> String {
    let l: Vec<&str> = log.lines().collect();
    l[l.len().saturating_sub(20)..].join("\n")
}

/// 80 ms after a step from released to 50 bar the brake holds F_S near the demand.
fn assert_loop_closed(line: &str) {
    assert!(line.contains("steps=1600"), "{line}");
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
}

#[test]
fn plant_and_controller_on_two_hosts_close_the_loop_over_a_veth_link() {
    let mut hosts = TestHosts::new(&["host_a", "host_b"]);
    let t = hosts.tag();
    hosts.link(
        0,
        &format!("10.231.{t}.1/24"),
        1,
        &format!("10.231.{t}.2/24"),
    );
    for h in 0..2 {
        // DDS discovery multicast goes out over the veth link.
        hosts.ip(
            h,
            &[
                "route",
                "add",
                "224.0.0.0/4",
                "dev",
                &format!("v1{}{t}", ["a", "b"][h]),
            ],
        );
    }
    let run = Run::new("two_hosts");
    let line = run
        .close_loop(&hosts, (0, &[]), (1, &[]), Duration::from_secs(120))
        .expect("plant did not finish across the link");
    assert_loop_closed(&line);
    println!("two hosts: {line}");
}

#[test]
fn static_peers_close_the_loop_across_a_router_that_multicast_cannot_cross() {
    // rig (10.232.t.2) -- router (.1 | .1) -- office (10.233.t.2)
    let mut hosts = TestHosts::new(&["rig", "router", "office"]);
    let t = hosts.tag();
    let (rig, office) = (format!("10.232.{t}.2"), format!("10.233.{t}.2"));
    hosts.link(0, &format!("{rig}/24"), 1, &format!("10.232.{t}.1/24"));
    hosts.link(2, &format!("{office}/24"), 1, &format!("10.233.{t}.1/24"));
    hosts.ip(
        0,
        &["route", "add", "default", "via", &format!("10.232.{t}.1")],
    );
    hosts.ip(
        2,
        &["route", "add", "default", "via", &format!("10.233.{t}.1")],
    );
    // Multicast stays on each host's own link, as it would without a multicast router.
    hosts.ip(
        0,
        &["route", "add", "224.0.0.0/4", "dev", &format!("v1a{t}")],
    );
    hosts.ip(
        2,
        &["route", "add", "224.0.0.0/4", "dev", &format!("v2a{t}")],
    );
    // (/proc/sys is per network namespace; no sysctl binary needed.)
    let fwd = hosts
        .command(1, "sh")
        .args(["-c", "echo 1 > /proc/sys/net/ipv4/ip_forward"])
        .status()
        .expect("sh");
    assert!(fwd.success(), "enabling forwarding on the router");
    // (That unicast crosses the router is shown by the run with static peers below,
    // which would fail otherwise.)

    let run = Run::new("static_peers");
    // Without static peers nothing is discovered: the plant waits for its subscribers.
    let started = Instant::now();
    let without = run.close_loop(&hosts, (0, &[]), (2, &[]), Duration::from_secs(8));
    assert!(
        without.is_none(),
        "the plant found the controller across the router without static peers: {without:?}"
    );
    println!(
        "without ROS_STATIC_PEERS: no discovery in {:.1} s",
        started.elapsed().as_secs_f64()
    );

    // With each side naming the other, the loop closes. The controller's side names the
    // plant's host only, as a rig operator would set one variable per machine.
    let started = Instant::now();
    let line = run
        .close_loop(
            &hosts,
            (0, &[("ROS_STATIC_PEERS", office.as_str())]),
            (2, &[("ROS_STATIC_PEERS", rig.as_str())]),
            Duration::from_secs(120),
        )
        .unwrap_or_else(|| {
            panic!(
                "plant did not finish with static peers:\n{}",
                tail(&read(&run.dir.join("plant.log")))
            )
        });
    assert_loop_closed(&line);
    println!(
        "with ROS_STATIC_PEERS: {line} ({:.1} s)",
        started.elapsed().as_secs_f64()
    );

    // A rig machine that talks to its own host and to the named peer only.
    let started = Instant::now();
    let range = ("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST");
    let rig_env = [range, ("ROS_STATIC_PEERS", office.as_str())];
    let office_env = [range, ("ROS_STATIC_PEERS", rig.as_str())];
    let line = run
        .close_loop(
            &hosts,
            (0, &rig_env),
            (2, &office_env),
            Duration::from_secs(120),
        )
        .unwrap_or_else(|| {
            panic!(
                "plant did not finish with LOCALHOST and static peers:\n{}",
                tail(&read(&run.dir.join("plant.log")))
            )
        });
    assert_loop_closed(&line);
    println!(
        "with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and ROS_STATIC_PEERS: {line} ({:.1} s)",
        started.elapsed().as_secs_f64()
    );
}

/// The first test's two hosts with 5 % of the UDP datagrams lost on each host's input
/// (every datagram crosses one receiver: 5 % per datagram; the rule the loopback probe of
/// `network_faults` checks): the lockstep loop finishes with the clean run's final state,
/// to the last digit the summary prints.
#[test]
fn a_lossy_veth_link_gives_the_clean_runs_result() {
    if let Some(why) = brake_test_kit::netfault::unavailable() {
        eprintln!("SKIPPED: network-fault test without iptables: {why}");
        return;
    }
    let mut hosts = TestHosts::new(&["lossy_a", "lossy_b"]);
    let t = hosts.tag();
    hosts.link(
        0,
        &format!("10.234.{t}.1/24"),
        1,
        &format!("10.234.{t}.2/24"),
    );
    for h in 0..2 {
        hosts.ip(
            h,
            &[
                "route",
                "add",
                "224.0.0.0/4",
                "dev",
                &format!("v1{}{t}", ["a", "b"][h]),
            ],
        );
    }
    let clean = Run::new("two_hosts_clean")
        .close_loop(&hosts, (0, &[]), (1, &[]), Duration::from_secs(120))
        .expect("plant did not finish across the clean link");
    assert_loop_closed(&clean);
    let faults: Vec<_> = (0..2)
        .map(|h| {
            brake_test_kit::netfault::Fault::apply_on(
                hosts.ns(h),
                &[brake_test_kit::netfault::Kind::Loss(0.05)],
            )
            .unwrap_or_else(|e| panic!("{e}"))
        })
        .collect();
    let started = Instant::now();
    let lossy = Run::new("two_hosts_lossy")
        .close_loop(&hosts, (0, &[]), (1, &[]), Duration::from_secs(240))
        .expect("plant did not finish across the lossy link");
    drop(faults);
    assert_loop_closed(&lossy);
    let state = |l: &str| {
        l.split("plant finished")
            .nth(1)
            .and_then(|s| {
                // The counts differ (resends); the step count and the final state must not.
                let steps = s.split_whitespace().find(|w| w.starts_with("steps="))?;
                let fs = s
                    .split_whitespace()
                    .find(|w| w.starts_with("supporting_force_n="))?;
                let p = s
                    .split_whitespace()
                    .find(|w| w.starts_with("pressure_bar="))?;
                Some(format!("{steps} {fs} {p}"))
            })
            .unwrap_or_else(|| panic!("no final state in {l}"))
    };
    assert_eq!(state(&lossy), state(&clean), "lossy vs clean run");
    println!(
        "two hosts, 5 % loss on each host's input: {} in {:.1} s (start included)",
        state(&lossy),
        started.elapsed().as_secs_f64()
    );
}
