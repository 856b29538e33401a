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

use brake_test_kit::netfault::{probe_link, Fault, Kind, ProbeResult};
use brake_test_kit::netns::{sibling_binary, TestHosts};
use brake_test_kit::nodes::{scratch, Procs, Scratch};
use std::path::Path;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

/// The scenario of `duration` [s]: a step from released to 50 bar at constant mu.
fn scenario(duration: f64) -> String {
    format!(
        "
name: two_hosts
duration: {duration}
demand: {{constant: {{value: 1570.8}}}}
friction: {{constant: {{value: 0.38}}}}
"
    )
}

/// The plant's integration step [s] (its default).
const STEP: f64 = 50e-6;

struct Run {
    dir: Scratch,
    /// Simulated time of the run [s].
    duration: f64,
}

impl Run {
    fn new(tag: &str) -> Self {
        Self::lasting(tag, 0.08)
    }

    fn lasting(tag: &str, duration: f64) -> Self {
        let dir = scratch(tag);
        std::fs::write(dir.join("scenario.yaml"), scenario(duration)).unwrap();
        Run { dir, duration }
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
    /// to finish its lockstep run. Returns the plant's summary line, or `None` if it had
    /// not finished (then all processes are killed).
    fn close_loop(
        &self,
        hosts: &TestHosts,
        plant: (usize, &[(&str, &str)]),
        ctrl: (usize, &[(&str, &str)]),
        limit: Duration,
    ) -> Option<String> {
        self.close_loop_watching(hosts, plant, ctrl, limit, |_| {})
    }

    /// [`Run::close_loop`], handing the plant's log so far to `watch` every 50 ms while
    /// the plant runs.
    fn close_loop_watching(
        &self,
        hosts: &TestHosts,
        (plant_host, plant_env): (usize, &[(&str, &str)]),
        (ctrl_host, ctrl_env): (usize, &[(&str, &str)]),
        limit: Duration,
        mut watch: impl FnMut(&str),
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
        let duration = format!("node.duration:={}", self.duration);
        let mut plant = self.spawn(
            hosts,
            plant_host,
            "brake_plant_sim",
            &[
                "--ros-args",
                "-p",
                "node.wait_for_disturbance:=true",
                "-p",
                &duration,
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
            watch(&read(&self.dir.join("plant.log")));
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
    assert_run_closed(line, 0.08);
}

/// A run of `duration` [s] took all its steps and holds F_S near the demand at its end.
fn assert_run_closed(line: &str, duration: f64) {
    let steps = (duration / STEP).round() as u64;
    assert!(line.contains(&format!("steps={steps} ")), "{line}");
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
    // DDS discovery multicast goes out over the veth link.
    let (hosts, _) = linked_pair(&["host_a", "host_b"], 231);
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

/// Two hosts of this test, `names`, joined by one veth link in `10.<net>.<tag>.0/24`
/// (multicast routed over it); returns them and their addresses on the link.
fn linked_pair(names: &[&str; 2], net: u8) -> (TestHosts, [String; 2]) {
    let mut hosts = TestHosts::new(names);
    let t = hosts.tag();
    let addrs = [format!("10.{net}.{t}.1"), format!("10.{net}.{t}.2")];
    hosts.link(
        0,
        &format!("{}/24", addrs[0]),
        1,
        &format!("{}/24", addrs[1]),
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
    (hosts, addrs)
}

/// The step count and the final state of a plant summary line: the counts of a faulty run
/// differ (resends), these must not.
fn final_state(l: &str) -> String {
    l.split("plant finished")
        .nth(1)
        .and_then(|s| {
            let field = |k: &str| s.split_whitespace().find(|w| w.starts_with(k));
            Some(format!(
                "{} {} {}",
                field("steps=")?,
                field("supporting_force_n=")?,
                field("pressure_bar=")?
            ))
        })
        .unwrap_or_else(|| panic!("no final state in {l}"))
}

/// `kinds` on the link of both hosts (each host's faults on what crosses its end of the
/// link, so both directions); in place until dropped.
fn on_link(hosts: &TestHosts, addrs: &[String; 2], kinds: &[Kind]) -> Vec<Fault> {
    (0..2)
        .map(|h| {
            Fault::apply_on_link(hosts.ns(h), &addrs[1 - h], kinds)
                .unwrap_or_else(|e| panic!("{e}"))
        })
        .collect()
}

/// Probes both directions of the link (4 000 datagrams each) and prints what was measured.
fn probe_both_ways(hosts: &TestHosts, addrs: &[String; 2], what: &str) -> [ProbeResult; 2] {
    [(0, 1), (1, 0)].map(|(from, to)| {
        let r = probe_link(hosts.ns(from), hosts.ns(to), &addrs[to], 4000).expect("UDP probe");
        println!("probe {what}, host {from} -> {to}: {}", r.summary());
        r
    })
}

/// The two linked hosts of a fault test (`linked_pair`) and the plant's summary line of a
/// clean 1 600-step run on them, or `None` (the test is skipped, and says why) where
/// iptables cannot be had.
fn hosts_with_a_clean_run(names: &[&str; 2], net: u8) -> Option<(TestHosts, [String; 2], String)> {
    if let Some(why) = brake_test_kit::netfault::unavailable() {
        eprintln!("SKIPPED: network-fault test without iptables: {why}");
        return None;
    }
    let (hosts, addrs) = linked_pair(names, net);
    let clean = Run::new(&format!("two_hosts_{}_clean", names[0]))
        .close_loop(&hosts, (0, &[]), (1, &[]), Duration::from_secs(120))
        .expect("plant did not finish across the clean link");
    assert_loop_closed(&clean);
    Some((hosts, addrs, clean))
}

/// The first test's two hosts with 5 % of the UDP datagrams lost on each host's input
/// (every datagram crosses one receiver: 5 % per datagram; the rule the loopback probe of
/// `network_faults` checks): the lockstep loop finishes with the clean run's final state,
/// to the last digit the summary prints.
#[test]
fn a_lossy_veth_link_gives_the_clean_runs_result() {
    let Some((hosts, _, clean)) = hosts_with_a_clean_run(&["lossy_a", "lossy_b"], 234) else {
        return;
    };
    let faults: Vec<_> = (0..2)
        .map(|h| {
            Fault::apply_on(hosts.ns(h), &[Kind::Loss(0.05)]).unwrap_or_else(|e| panic!("{e}"))
        })
        .collect();
    let started = Instant::now();
    let lossy = Run::new("two_hosts_lossy")
        .close_loop(&hosts, (0, &[]), (1, &[]), Duration::from_secs(240))
        .expect("plant did not finish across the lossy link");
    drop(faults);
    assert_loop_closed(&lossy);
    assert_eq!(
        final_state(&lossy),
        final_state(&clean),
        "lossy vs clean run"
    );
    println!(
        "two hosts, 5 % loss on each host's input: {} in {:.1} s (start included)",
        final_state(&lossy),
        started.elapsed().as_secs_f64()
    );
}

/// 2 ms +- 1 ms (uniform) on every datagram that crosses the link, each direction (on
/// each host's output to it; the jitter reorders them): the clean run's final state.
#[test]
fn a_delayed_veth_link_gives_the_clean_runs_result() {
    let Some((hosts, addrs, clean)) = hosts_with_a_clean_run(&["delay_a", "delay_b"], 235) else {
        return;
    };
    let faults = on_link(
        &hosts,
        &addrs,
        &[Kind::Delay {
            mean: 0.002,
            jitter: 0.001,
        }],
    );
    for (i, r) in probe_both_ways(&hosts, &addrs, "2 ms +- 1 ms")
        .iter()
        .enumerate()
    {
        r.delay_as_asked(0.002, 0.001)
            .unwrap_or_else(|e| panic!("direction {i}: {e}"));
        // Bursts of 20 within microseconds, jitter 2 ms: most datagrams are overtaken.
        assert!(r.reordering() > 0.3, "a 2 ms jitter reorders: {r:?}");
    }
    let started = Instant::now();
    let delayed = Run::new("two_hosts_delayed")
        .close_loop(&hosts, (0, &[]), (1, &[]), Duration::from_secs(300))
        .expect("plant did not finish across the delaying link");
    let wall = started.elapsed().as_secs_f64();
    let queued: Vec<_> = faults.into_iter().flat_map(Fault::heal).collect();
    assert_loop_closed(&delayed);
    assert_eq!(
        final_state(&delayed),
        final_state(&clean),
        "delayed vs clean run"
    );
    assert!(
        queued.iter().all(|q| q.queued > 0 && q.errors == 0),
        "each host's queue program held datagrams without an error: {queued:?}"
    );
    println!(
        "two hosts, 2 ms +- 1 ms each way: {} in {wall:.1} s (start included); queue programs {queued:?}",
        final_state(&delayed)
    );
}

/// 5 % of the datagrams that cross the link duplicated and 10 % held back 3 ms (so
/// overtaken), each direction: the clean run's final state.
#[test]
fn duplication_and_reordering_across_a_veth_link_give_the_clean_runs_result() {
    let Some((hosts, addrs, clean)) = hosts_with_a_clean_run(&["reorder_a", "reorder_b"], 236)
    else {
        return;
    };
    let kinds = [
        Kind::Duplicate(0.05),
        Kind::Reorder {
            share: 0.1,
            hold: 0.003,
        },
    ];
    let faults = on_link(&hosts, &addrs, &kinds);
    for (i, r) in probe_both_ways(&hosts, &addrs, "5 % duplicated, 10 % held 3 ms")
        .iter()
        .enumerate()
    {
        // As on loopback (network_delay): 2 points either way, 4-6 standard deviations of
        // 4 000 datagrams.
        assert!(
            (r.duplication() - 0.05).abs() <= 0.02,
            "direction {i}: {r:?}"
        );
        assert!((r.reordering() - 0.1).abs() <= 0.02, "direction {i}: {r:?}");
        assert_eq!(r.distinct, r.sent, "direction {i}: nothing lost: {r:?}");
        assert!(r.delay_max >= 3e-3, "direction {i}: none held 3 ms: {r:?}");
    }
    let started = Instant::now();
    let faulty = Run::new("two_hosts_reordered")
        .close_loop(&hosts, (0, &[]), (1, &[]), Duration::from_secs(240))
        .expect("plant did not finish across the duplicating, reordering link");
    let wall = started.elapsed().as_secs_f64();
    drop(faults);
    assert_loop_closed(&faulty);
    assert_eq!(
        final_state(&faulty),
        final_state(&clean),
        "faulty vs clean run"
    );
    println!(
        "two hosts, 5 % duplicated and 10 % reordered each way: {} in {wall:.1} s (start included)",
        final_state(&faulty)
    );
}

/// The link cut for 2.5 s (beyond the plant's 2 s `node.input_timeout`) in the middle of a
/// 0.5 s run, then healed: the plant reports the stall, resumes by itself, and ends in the
/// clean run's final state.
#[test]
fn a_veth_link_partition_that_heals_gives_the_clean_runs_result() {
    if let Some(why) = brake_test_kit::netfault::unavailable() {
        eprintln!("SKIPPED: network-fault test without iptables: {why}");
        return;
    }
    const DURATION: f64 = 0.5;
    const CUT: Duration = Duration::from_millis(2500);
    let (hosts, addrs) = linked_pair(&["part_a", "part_b"], 237);
    {
        let f = on_link(&hosts, &addrs, &[Kind::Partition]);
        for (i, r) in probe_both_ways(&hosts, &addrs, "partition")
            .iter()
            .enumerate()
        {
            assert_eq!(
                r.distinct, 0,
                "direction {i}: the partition lets datagrams through: {r:?}"
            );
        }
        drop(f);
        for (i, r) in probe_both_ways(&hosts, &addrs, "healed").iter().enumerate() {
            assert_eq!(
                r.distinct, r.sent,
                "direction {i}: healed link loses: {r:?}"
            );
        }
    }
    let clean = Run::lasting("two_hosts_part_clean", DURATION)
        .close_loop(&hosts, (0, &[]), (1, &[]), Duration::from_secs(120))
        .expect("plant did not finish across the clean link");
    assert_run_closed(&clean, DURATION);
    // 0.3 s after the plant's readers matched the run is under way (10 000 steps take
    // seconds across the link); the plant's own stall report proves the cut came mid-run.
    let mut matched: Option<Instant> = None;
    let mut healed: Option<Instant> = None;
    let mut resumed_after: Option<f64> = None;
    let cut = Run::lasting("two_hosts_partitioned", DURATION);
    let cut_run = cut
        .close_loop_watching(
            &hosts,
            (0, &[]),
            (1, &[]),
            Duration::from_secs(240),
            |log| match (matched, healed) {
                (None, _) if log.contains("readers matched") => matched = Some(Instant::now()),
                (Some(m), None) if m.elapsed() >= Duration::from_millis(300) => {
                    let f = on_link(&hosts, &addrs, &[Kind::Partition]);
                    std::thread::sleep(CUT);
                    drop(f);
                    healed = Some(Instant::now());
                }
                (_, Some(h)) if resumed_after.is_none() && log.contains("lockstep resumed") => {
                    resumed_after = Some(h.elapsed().as_secs_f64());
                }
                _ => {}
            },
        )
        .expect("plant did not finish after the partition healed");
    assert!(
        healed.is_some(),
        "the plant finished before the cut: {cut_run}"
    );
    assert_run_closed(&cut_run, DURATION);
    assert_eq!(
        final_state(&cut_run),
        final_state(&clean),
        "partitioned vs clean run"
    );
    let log = read(&cut.dir.join("plant.log"));
    assert!(
        log.contains("of this step"),
        "no stall report during the 2.5 s cut:\n{}",
        tail(&log)
    );
    println!(
        "two hosts, link cut 2.5 s mid-run: {}; resumed {} after the heal",
        final_state(&cut_run),
        resumed_after.map_or("(seen only in the summary)".to_string(), |s| format!(
            "<= {s:.2} s"
        ))
    );
}
