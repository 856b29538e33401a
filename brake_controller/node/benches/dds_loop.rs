//! The loop over DDS against its physical floor, measured in one run inside a private
//! network namespace (loopback only):
//!
//! 1. raw UDP ping-pong on 127.0.0.1 between two threads: the round-trip floor;
//! 2. the Rust controller as a separate process, driven like a rig at 2 kHz: this process
//!    publishes `supporting_force` every 0.5 ms and times the `valve_command` answer with
//!    the same stamp (the networked loop's feedback round trip), counting missed periods.
//!
//! `cargo bench -p brake_controller_node --bench dds_loop` (BRAKE_BENCH_SECONDS, default 10;
//! the figure is for 60).

use brake_msgs::{ForceDemand, Header, SupportingForce, Time, ValveCommand};
use brake_node::env::{DiscoveryConfig, DiscoveryRange};
use brake_node::ros::{make_context, reliable_qos};
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name, NodeName, NodeOptions};
use std::collections::HashMap;
use std::net::UdpSocket;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn udp_floor(n: usize) -> Vec<f64> {
    let server = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = server.local_addr().unwrap();
    std::thread::spawn(move || {
        let mut buf = [0u8; 64];
        while let Ok((len, from)) = server.recv_from(&mut buf) {
            if server.send_to(&buf[..len], from).is_err() {
                break;
            }
        }
    });
    let client = UdpSocket::bind("127.0.0.1:0").unwrap();
    client.connect(addr).unwrap();
    let mut buf = [0u8; 64];
    let mut rtt = Vec::with_capacity(n);
    for i in 0..n {
        let t = Instant::now();
        client.send(&(i as u64).to_le_bytes()).unwrap();
        client.recv(&mut buf).unwrap();
        rtt.push(t.elapsed().as_secs_f64() * 1e3);
    }
    rtt
}

fn main() {
    if std::env::args().any(|a| a == "--list") {
        println!("dds_loop: bench");
        return;
    }
    if !brake_node::netns::inside() {
        let exe = std::env::current_exe().unwrap();
        let st = Command::new("unshare")
            .args([
                "-n",
                "sh",
                "-c",
                &format!("ip link set lo up && exec \"{}\" --bench", exe.display()),
            ])
            .env(brake_node::netns::IN_NETNS, "1")
            .status()
            .expect("unshare -n");
        std::process::exit(st.code().unwrap_or(1));
    }
    let seconds: f64 = std::env::var("BRAKE_BENCH_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    let mut udp = udp_floor(20_000);
    let (u50, u99, umax) = (pct(&mut udp, 0.5), pct(&mut udp, 0.99), pct(&mut udp, 1.0));

    let controller = Command::new(env!("CARGO_BIN_EXE_brake_controller"))
        .args([
            "--ros-args",
            "-p",
            "integration.step:=0.0005",
            "-p",
            "integration.substeps:=10",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("starting brake_controller");
    struct Kill(std::process::Child);
    impl Drop for Kill {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let _controller = Kill(controller);

    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap();
    let (mut rtt, missed, sent, answered) = rt.block_on(async {
        let ctx = make_context(&DiscoveryConfig {
            domain_id: 0,
            range: DiscoveryRange::Subnet,
            static_peers: vec![],
        })
        .unwrap();
        let mut node = ctx
            .new_node(
                NodeName::new("/brake", "bench_rig").unwrap(),
                NodeOptions::new().enable_rosout(false),
            )
            .unwrap();
        let q = reliable_qos();
        let t = |node: &mut ros2_client::Node, n: &str, ty: &str| {
            node.create_topic(
                &Name::new("/brake", n).unwrap(),
                MessageTypeName::new("brake_msgs", ty),
                &q,
            )
            .unwrap()
        };
        let fs_t = t(&mut node, "supporting_force", "SupportingForce");
        let fd_t = t(&mut node, "force_demand", "ForceDemand");
        let vc_t = t(&mut node, "valve_command", "ValveCommand");
        let fs_pub = node
            .create_publisher::<SupportingForce>(&fs_t, None)
            .unwrap();
        let fd_pub = node.create_publisher::<ForceDemand>(&fd_t, None).unwrap();
        let vc_sub = node
            .create_subscription::<ValveCommand>(&vc_t, None)
            .unwrap();
        // Wait for the controller to match both directions.
        let start = Instant::now();
        while fs_pub.get_subscription_count(&node) == 0 && start.elapsed() < Duration::from_secs(20)
        {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        fd_pub
            .async_publish(ForceDemand {
                header: Header::default(),
                force: 1570.8,
            })
            .await
            .unwrap();
        let sent_at: std::sync::Arc<std::sync::Mutex<HashMap<i64, Instant>>> = Default::default();
        let rtts: std::sync::Arc<std::sync::Mutex<Vec<f64>>> = Default::default();
        let (s2, r2) = (sent_at.clone(), rtts.clone());
        tokio::spawn(async move {
            let mut s = Box::pin(vc_sub.async_stream());
            while let Some(Ok((m, _))) = s.next().await {
                let k = m.header.stamp.sec as i64 * 1_000_000_000 + m.header.stamp.nanosec as i64;
                if let Some(t0) = s2.lock().unwrap().remove(&k) {
                    r2.lock().unwrap().push(t0.elapsed().as_secs_f64() * 1e3);
                }
            }
        });
        // Warm-up second, then the measured run. The rig runs on its own thread with
        // absolute deadlines (tokio's timer has 1 ms granularity, too coarse for 2 kHz).
        let total = ((seconds + 1.0) / 0.0005) as u64;
        let warm = (1.0 / 0.0005) as u64;
        let sent_at_rig = sent_at.clone();
        let rig = std::thread::spawn(move || {
            let period = Duration::from_micros(500);
            let (mut missed, mut sent) = (0u64, 0u64);
            let mut fs = 0.0;
            let t0 = Instant::now();
            for k in 0..total {
                let deadline = t0 + period * k as u32;
                let now = Instant::now();
                if now < deadline {
                    // Sleep, do not spin: on two cores a spinning rig starves the controller.
                    std::thread::sleep(deadline - now);
                } else if k > warm && now - deadline > period {
                    missed += 1;
                }
                let stamp = 1_000_000_000 + k as i64 * 500_000;
                let now = Instant::now();
                if k >= warm {
                    sent_at_rig.lock().unwrap().insert(stamp, now);
                    sent += 1;
                }
                // A crude rig so the controller sees a closing loop: F_S follows the demand.
                fs += 0.0005 * 5.2e6 * 1e-3 * (1570.8 - fs) / 520.0;
                let msg = SupportingForce {
                    header: Header {
                        stamp: Time {
                            sec: (stamp / 1_000_000_000) as i32,
                            nanosec: (stamp % 1_000_000_000) as u32,
                        },
                        frame_id: String::new(),
                    },
                    force: fs,
                };
                let _ = fs_pub.publish(msg);
            }
            (missed, sent)
        });
        let (missed, sent) = tokio::task::spawn_blocking(move || rig.join().unwrap())
            .await
            .unwrap();
        tokio::time::sleep(Duration::from_millis(200)).await;
        let answered = rtts.lock().unwrap().len() as u64;
        let v = rtts.lock().unwrap().clone();
        (v, missed, sent, answered)
    });
    let (d50, d99, dmax) = (pct(&mut rtt, 0.5), pct(&mut rtt, 0.99), pct(&mut rtt, 1.0));
    println!("\n| measurement ({seconds} s at 2 kHz) | p50 [ms] | p99 [ms] | max [ms] |");
    println!("|---|---|---|---|");
    println!("| raw UDP ping-pong, loopback (20000) | {u50:.4} | {u99:.4} | {umax:.4} |");
    println!("| supporting_force -> valve_command over DDS ({answered}/{sent} answered) | {d50:.4} | {d99:.4} | {dmax:.4} |");
    println!(
        "\nratio p99 DDS / p99 UDP: {:.1}; missed 2 kHz periods of the rig: {missed}",
        d99 / u99
    );
}
