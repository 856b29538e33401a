//! The controller process over real DDS (inside a private network namespace, loopback
//! only):
//!
//! - wrong-size payloads on `supporting_force`, written by a raw writer of another type on
//!   the same topic: a truncated one (no `force`) and a too-long one (8 trailing bytes) are
//!   both rejected with a `/diagnostics` warning, a log line and the rejection counter,
//!   and the controller keeps answering good samples;
//! - `use_sim_time`: in real-time mode the controller steps on `/clock` and stamps its
//!   commands with it.

use brake_msgs::standard::{Clock, DiagnosticArray};
use brake_msgs::{Header, SupportingForce, Time, ValveCommand};
use brake_node::env::DiscoveryRange;
use brake_node::ros::reliable_qos;
use brake_test_kit::dds::{runtime, spin};
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, Procs};
use futures::StreamExt;
use ros2_client::{Context, MessageTypeName, Name, Node};
use serde::Serialize;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn controller(args: &[&str], log: &std::path::Path) -> Procs {
    let f = std::fs::File::create(log).unwrap();
    // Every rejection reported on its own: the tests count them.
    let mut a = vec!["--ros-args", "-p", "node.report_interval:=0.0"];
    for x in args {
        a.push("-p");
        a.push(x);
    }
    Procs::from(vec![Command::new(env!("CARGO_BIN_EXE_brake_controller"))
        .args(&a)
        .env("RUST_LOG", "info,rustdds=error")
        .stdout(Stdio::null())
        .stderr(f)
        .spawn()
        .expect("starting brake_controller")])
}

/// The test's node, spun (the tests wait for matched readers).
fn test_node(name: &str) -> (Context, Node) {
    let (ctx, mut node) = brake_test_kit::dds::test_node(name, DiscoveryRange::Localhost);
    spin(&mut node);
    (ctx, node)
}

fn topic(
    node: &mut Node,
    ns: &str,
    n: &str,
    pkg: &str,
    ty: &str,
) -> ros2_client::dds::rustdds::Topic {
    node.create_topic(
        &Name::new(ns, n).unwrap(),
        MessageTypeName::new(pkg, ty),
        &reliable_qos(),
    )
    .unwrap()
}

fn stamp(ns: i64) -> Time {
    Time {
        sec: (ns / 1_000_000_000) as i32,
        nanosec: (ns % 1_000_000_000) as u32,
    }
}

/// `brake_msgs/SupportingForce` without its `force`: a truncated payload.
#[derive(Debug, Serialize)]
struct Short {
    header: Header,
}

/// `brake_msgs/SupportingForce` with 8 bytes more than the type has.
#[derive(Debug, Serialize)]
struct Long {
    header: Header,
    force: f64,
    extra: f64,
}

/// Publishes a good F_S stamped `k` [ns] and returns the spool position of the
/// `valve_command` that answers that stamp.
async fn answer_to<S, I, E>(
    good: &ros2_client::Publisher<SupportingForce>,
    answers: &mut S,
    k: i64,
) -> f64
where
    S: futures::Stream<Item = Result<(ValveCommand, I), E>> + Unpin,
{
    let msg = || SupportingForce {
        header: Header {
            stamp: stamp(k),
            frame_id: String::new(),
        },
        force: 10.0,
    };
    good.async_publish(msg()).await.unwrap();
    let end = Instant::now() + Duration::from_secs(5);
    while Instant::now() < end {
        match tokio::time::timeout(Duration::from_millis(200), answers.next()).await {
            Ok(Some(Ok((m, _)))) if m.header.stamp == stamp(k) => return m.spool_position,
            Ok(_) => {}
            // Ask again: a volatile sample sent just before matching can be lost.
            Err(_) => {
                let _ = good.async_publish(msg()).await;
            }
        }
    }
    panic!("no valve_command answered stamp {k}");
}

#[test]
fn wrong_size_payloads_are_rejected_and_the_controller_keeps_running() {
    if !rerun_test_in_netns(
        module_path!(),
        "wrong_size_payloads_are_rejected_and_the_controller_keeps_running",
    ) {
        return;
    }
    let rt = runtime();
    let dir = scratch("wire");
    let log = dir.join("controller.log");
    let _c = controller(&[], &log);
    rt.block_on(async {
        let (_ctx, mut node) = test_node("wire_test");
        let fs_t = topic(
            &mut node,
            "/brake",
            "supporting_force",
            "brake_msgs",
            "SupportingForce",
        );
        let good = node
            .create_publisher::<SupportingForce>(&fs_t, None)
            .unwrap();
        let short = node.create_publisher::<Short>(&fs_t, None).unwrap();
        let long = node.create_publisher::<Long>(&fs_t, None).unwrap();
        let vc_t = topic(
            &mut node,
            "/brake",
            "valve_command",
            "brake_msgs",
            "ValveCommand",
        );
        let vc = node
            .create_subscription::<ValveCommand>(&vc_t, None)
            .unwrap();
        let d_t = topic(
            &mut node,
            "/",
            "diagnostics",
            "diagnostic_msgs",
            "DiagnosticArray",
        );
        let diag = node
            .create_subscription::<DiagnosticArray>(&d_t, None)
            .unwrap();
        let seen: Arc<Mutex<Vec<(String, String)>>> = Default::default();
        let s2 = seen.clone();
        tokio::spawn(async move {
            let mut s = Box::pin(diag.async_stream());
            while let Some(Ok((m, _))) = s.next().await {
                for st in m.status {
                    if st.name.ends_with("brake_controller") {
                        let rej = st
                            .values
                            .iter()
                            .find(|k| k.key == "rejected")
                            .map(|k| k.value.clone())
                            .unwrap_or_default();
                        s2.lock().unwrap().push((st.message, rej));
                    }
                }
            }
        });
        let t = Instant::now();
        while (good.get_subscription_count(&node) == 0
            || short.get_subscription_count(&node) == 0
            || long.get_subscription_count(&node) == 0)
            && t.elapsed() < Duration::from_secs(20)
        {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "controller did not match"
        );
        tokio::time::sleep(Duration::from_millis(500)).await;
        let mut answers = Box::pin(vc.async_stream());
        let y1 = answer_to(&good, &mut answers, 1_000_000).await;
        assert!(y1.is_finite());

        short
            .async_publish(Short {
                header: Header {
                    stamp: stamp(2_000_000),
                    frame_id: "x".into(),
                },
            })
            .await
            .unwrap();
        long.async_publish(Long {
            header: Header {
                stamp: stamp(3_000_000),
                frame_id: String::new(),
            },
            force: 20.0,
            extra: 1.0,
        })
        .await
        .unwrap();
        // Still running, and neither bad sample moved the state: the next good sample is
        // answered (its stamp is after both bad ones, so they were not taken as accepted).
        let y2 = answer_to(&good, &mut answers, 4_000_000).await;
        assert!(y2.is_finite());
        let t = Instant::now();
        while seen.lock().unwrap().len() < 2 && t.elapsed() < Duration::from_secs(5) {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        let seen = seen.lock().unwrap().clone();
        let bad: Vec<_> = seen
            .iter()
            .filter(|(m, _)| m.contains("cannot decode"))
            .collect();
        assert_eq!(bad.len(), 2, "two rejections on /diagnostics: {seen:?}");
        assert!(
            bad.iter()
                .any(|(m, _)| m.contains("payload longer than the message type")),
            "too-long payload not named: {bad:?}"
        );
        assert_eq!(
            bad.iter().map(|(_, r)| r.as_str()).collect::<Vec<_>>(),
            vec!["1", "2"],
            "rejection counter"
        );
    });
    drop(_c);
    let text = std::fs::read_to_string(&log).unwrap();
    let lines: Vec<_> = text
        .lines()
        .filter(|l| l.contains("rejected sample") && l.contains("cannot decode"))
        .collect();
    assert_eq!(lines.len(), 2, "two log lines:\n{text}");
    println!("rejections logged:\n{}", lines.join("\n"));
}

#[test]
fn real_time_controller_with_use_sim_time_steps_on_clock() {
    if !rerun_test_in_netns(
        module_path!(),
        "real_time_controller_with_use_sim_time_steps_on_clock",
    ) {
        return;
    }
    let rt = runtime();
    let dir = scratch("simtime");
    let log = dir.join("controller.log");
    let _c = controller(
        &[
            "node.mode:=real_time",
            "use_sim_time:=true",
            "integration.step:=0.001",
            "integration.substeps:=20",
        ],
        &log,
    );
    rt.block_on(async {
        let (_ctx, mut node) = test_node("clock_test");
        let ct = topic(&mut node, "/", "clock", "rosgraph_msgs", "Clock");
        let clock = node.create_publisher::<Clock>(&ct, None).unwrap();
        let vc_t = topic(
            &mut node,
            "/brake",
            "valve_command",
            "brake_msgs",
            "ValveCommand",
        );
        let vc = node
            .create_subscription::<ValveCommand>(&vc_t, None)
            .unwrap();
        let stamps: Arc<Mutex<Vec<i64>>> = Default::default();
        let s2 = stamps.clone();
        tokio::spawn(async move {
            let mut s = Box::pin(vc.async_stream());
            while let Some(Ok((m, _))) = s.next().await {
                let k = m.header.stamp.sec as i64 * 1_000_000_000 + m.header.stamp.nanosec as i64;
                s2.lock().unwrap().push(k);
            }
        });
        let t = Instant::now();
        while clock.get_subscription_count(&node) == 0 && t.elapsed() < Duration::from_secs(20) {
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
        tokio::time::sleep(Duration::from_millis(1000)).await;
        assert!(
            stamps.lock().unwrap().is_empty(),
            "commands before any /clock: {:?}",
            stamps.lock().unwrap()
        );
        // Sim time runs at a tenth of the wall clock: 1 ms of sim time every 10 ms.
        let base = 100_000_000_000i64;
        let n = 60;
        for k in 0..n {
            clock
                .async_publish(Clock {
                    clock: stamp(base + k * 1_000_000),
                })
                .await
                .unwrap();
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        tokio::time::sleep(Duration::from_millis(300)).await;
        let got = stamps.lock().unwrap().clone();
        // The clock stops: so does the controller.
        tokio::time::sleep(Duration::from_millis(500)).await;
        assert_eq!(
            stamps.lock().unwrap().len(),
            got.len(),
            "stepped without /clock"
        );
        assert!(
            got.len() >= n as usize * 3 / 4,
            "{} of {n} periods stepped",
            got.len()
        );
        for s in &got {
            assert!(
                (s - base) % 1_000_000 == 0 && (0..n * 1_000_000).contains(&(s - base)),
                "command stamp {s} is not one of the /clock times"
            );
        }
        assert!(got.windows(2).all(|w| w[0] < w[1]), "stamps not increasing");
        println!(
            "{} commands on {n} /clock ticks, first {} last {}",
            got.len(),
            got[0],
            got[got.len() - 1]
        );
    });
}
