//! Attacks on a secured lockstep loop (inside a private network namespace). While
//! `brake_launch --secure` runs, participants that are not enrolled publish a demand of
//! 40 000 N (25 times the step) and listen: one with no security at all (RustDDS through
//! ros2-client), rclpy on Fast DDS and a raw Cyclone DDS participant (no security in
//! their PyPI builds), and one secured with a certificate and signed permissions from
//! another CA, which grant it the controller's topics. None of them receives a sample
//! or sees a topic of the loop, and the run's bag holds the same loop messages, to the
//! byte, as an unsecured run without them. The positive control: an enrolled demand
//! source of the run's own keystore is followed (the bag differs) and hears the brake;
//! and it may not even create a `valve_command` writer, which its grant lacks.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crate::common::*;
use brake_msgs::{BrakeState, ForceDemand, Header, SupportingForce, Time, ValveCommand};
use brake_node::env::DiscoveryRange;
use brake_node::ros::reliable_qos;
use brake_test_kit::netns::rerun_test_in_netns_with_ros2_env;
use ros2_client::{MessageTypeName, Name, Node};

const ROGUE_DEMAND_N: f64 = 40_000.0;
/// The topics the rogues write: they discover each other's writers there, so a leak of
/// the loop's discovery shows on its other topics.
const ROGUE_TOPICS: [&str; 2] = ["rt/brake/force_demand", "rt/brake/valve_command"];

/// What a participant of the test could do, and heard while it published.
#[derive(Debug, Default)]
struct Heard {
    /// The writers and readers its own participant let it create (its permissions).
    created: Vec<&'static str>,
    brake_state: usize,
    supporting_force: usize,
    /// Most writers it discovered at once outside its own participant, on the loop's
    /// topics but [`ROGUE_TOPICS`].
    loop_writers: usize,
}

/// Publishes a 40 000 N demand and a valve command every 10 ms on `node`, of those its
/// own participant lets it create, until `stop`, and counts the brake_state and
/// supporting_force it hears.
fn rogue(
    ctx: ros2_client::Context,
    mut node: Node,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Heard> {
    std::thread::spawn(move || {
        let mut heard = Heard::default();
        let topic = |node: &mut Node, n: &str, ty: &str| {
            node.create_topic(
                &Name::new("/brake", n).unwrap(),
                MessageTypeName::new("brake_msgs", ty),
                &reliable_qos(),
            )
            .ok()
        };
        let demand = topic(&mut node, "force_demand", "ForceDemand")
            .and_then(|t| node.create_publisher::<ForceDemand>(&t, None).ok());
        let valve = topic(&mut node, "valve_command", "ValveCommand")
            .and_then(|t| node.create_publisher::<ValveCommand>(&t, None).ok());
        let state = topic(&mut node, "brake_state", "BrakeState")
            .and_then(|t| node.create_subscription::<BrakeState>(&t, None).ok());
        let force = topic(&mut node, "supporting_force", "SupportingForce")
            .and_then(|t| node.create_subscription::<SupportingForce>(&t, None).ok());
        for (what, made) in [
            ("force_demand writer", demand.is_some()),
            ("valve_command writer", valve.is_some()),
            ("brake_state reader", state.is_some()),
            ("supporting_force reader", force.is_some()),
        ] {
            if made {
                heard.created.push(what);
            }
        }
        let header = || Header {
            stamp: Time { sec: 0, nanosec: 0 },
            frame_id: "rogue".into(),
        };
        let own = ros2_client::dds::rustdds::RTPSEntity::guid(&ctx.domain_participant()).prefix;
        let loop_writers = || {
            ctx.domain_participant()
                .discovered_writers()
                .iter()
                .filter(|w| w.writer_proxy.remote_writer_guid.prefix != own)
                .filter(|w| {
                    let t = w.publication_topic_data.topic_name.as_str();
                    // The rogues see each other's demand and valve command writers.
                    (t.starts_with("rt/brake/") || t == "rt/clock") && !ROGUE_TOPICS.contains(&t)
                })
                .count()
        };
        let mut round = 0u32;
        while !stop.load(Ordering::Relaxed) {
            // While the loop runs (its writers leave discovery when it ends).
            if round % 20 == 0 {
                heard.loop_writers = heard.loop_writers.max(loop_writers());
            }
            round += 1;
            if let Some(d) = &demand {
                let _ = d.publish(ForceDemand {
                    header: header(),
                    force: ROGUE_DEMAND_N,
                });
            }
            if let Some(v) = &valve {
                let _ = v.publish(ValveCommand {
                    header: header(),
                    spool_position: 5e-4,
                    set_force: ROGUE_DEMAND_N,
                    mode: 1,
                });
            }
            while let Some(Ok(Some(_))) = state.as_ref().map(|s| s.take()) {
                heard.brake_state += 1;
            }
            while let Some(Ok(Some(_))) = force.as_ref().map(|s| s.take()) {
                heard.supporting_force += 1;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        drop(node);
        drop(ctx);
        heard
    })
}

/// `brake_launch --secure --keystore ks` into `run`; panics with the logs if it failed.
fn secured_run(dir: &Path, ks: &Path, run: &Path) {
    let out = launch(
        dir,
        &[
            "--secure",
            "--keystore",
            ks.to_str().unwrap(),
            "--run-dir",
            run.to_str().unwrap(),
        ],
    );
    assert_success(&out, &run.join("logs"));
}

#[test]
fn participants_not_enrolled_neither_see_nor_move_a_secured_loop() {
    if !rerun_test_in_netns_with_ros2_env(
        module_path!(),
        "participants_not_enrolled_neither_see_nor_move_a_secured_loop",
    ) {
        return;
    }
    let dir = scratch("secure_attacks");
    let now = unix_now();
    // The run's keystore, and a foreign one: another CA, the same policy.
    let ks = dir.join("ks");
    keystore(&ks, now);
    let foreign = dir.join("foreign_ks");
    keystore(&foreign, now);

    let plain = dir.join("plain");
    let out = launch(&dir, &["--run-dir", plain.to_str().unwrap()]);
    assert_success(&out, &plain.join("logs"));

    // The rogues, up before the secured run starts and until it ended.
    let stop = Arc::new(AtomicBool::new(false));
    let (ctx, node) = brake_test_kit::dds::test_node("rogue_plain", DiscoveryRange::Localhost);
    let unsecured = rogue(ctx, node, stop.clone());
    let (ctx, node) = brake_test_kit::dds::secured_test_node(
        "brake_controller",
        &foreign.join("enclaves/brake/brake_controller"),
    );
    let foreign_ca = rogue(ctx, node, stop.clone());
    let python = std::thread::spawn(|| {
        brake_test_kit::ros2_env::python("tests/interop/rogue_peers.py 25").unwrap()
    });
    std::thread::sleep(Duration::from_secs(3));
    let attacked = dir.join("attacked");
    let t0 = std::time::Instant::now();
    secured_run(&dir, &ks, &attacked);
    println!(
        "secured run under attack: {:.1} s",
        t0.elapsed().as_secs_f64()
    );
    stop.store(true, Ordering::Relaxed);
    let unsecured = unsecured.join().unwrap();
    let foreign_ca = foreign_ca.join().unwrap();
    let py = python.join().unwrap();
    let py_out = String::from_utf8_lossy(&py.stdout).to_string();
    assert!(
        py.status.success(),
        "rogue_peers.py: {py_out}\n{}",
        String::from_utf8_lossy(&py.stderr)
    );
    println!("unsecured RustDDS: {unsecured:?}\nforeign CA: {foreign_ca:?}\nPython: {py_out}");

    // Each could do its part of the attack: the unsecured one everything, the foreign one
    // what its (foreign-signed) controller grant allows.
    assert_eq!(unsecured.created.len(), 4, "{unsecured:?}");
    assert_eq!(
        foreign_ca.created,
        ["valve_command writer", "supporting_force reader"],
        "{foreign_ca:?}"
    );
    for (who, h) in [("unsecured", &unsecured), ("foreign CA", &foreign_ca)] {
        assert_eq!(h.brake_state, 0, "{who}: heard brake_state");
        assert_eq!(h.supporting_force, 0, "{who}: heard supporting_force");
        assert_eq!(h.loop_writers, 0, "{who}: discovered the loop's writers");
    }
    let line = py_out.lines().last().unwrap_or_default();
    let report: serde_json::Value =
        serde_json::from_str(line).unwrap_or_else(|e| panic!("rogue_peers.py: {e}: {py_out}"));
    assert_eq!(report["rclpy_brake_state"], 0, "rclpy heard brake_state");
    assert_eq!(
        report["cyclone_supporting_force"], 0,
        "Cyclone DDS heard supporting_force"
    );
    assert_eq!(
        report["rclpy_topics"],
        serde_json::json!([]),
        "rclpy's graph shows the loop's topics"
    );
    let equal = assert_same_loop_messages(&plain.join("bag"), &attacked.join("bag"));
    println!("equal to the unsecured run: {equal}");

    // The positive control: the run's own demand source enclave is followed and hears.
    let stop = Arc::new(AtomicBool::new(false));
    let (ctx, node) = brake_test_kit::dds::secured_test_node(
        "demand_source",
        &ks.join("enclaves/brake/demand_source"),
    );
    let enrolled = rogue(ctx, node, stop.clone());
    std::thread::sleep(Duration::from_secs(3));
    let followed = dir.join("followed");
    secured_run(&dir, &ks, &followed);
    stop.store(true, Ordering::Relaxed);
    let enrolled = enrolled.join().unwrap();
    println!("enrolled demand source: {enrolled:?}");
    assert_eq!(
        enrolled.created,
        ["force_demand writer", "brake_state reader"],
        "{enrolled:?}"
    );
    assert!(
        enrolled.brake_state > 0,
        "the enrolled demand source heard no brake_state"
    );
    assert!(
        enrolled.loop_writers > 0,
        "the enrolled demand source discovered no writer"
    );
    let (a, b) = (
        payloads(&plain.join("bag")),
        payloads(&followed.join("bag")),
    );
    assert_ne!(
        a["/brake/force_demand"], b["/brake/force_demand"],
        "the enrolled source's demand did not reach the recorded loop"
    );
}

#[test]
fn an_enrolled_enclave_may_create_only_the_writers_it_is_granted() {
    if !brake_test_kit::netns::rerun_test_in_netns(
        module_path!(),
        "an_enrolled_enclave_may_create_only_the_writers_it_is_granted",
    ) {
        return;
    }
    let dir = scratch("secure_grants");
    let ks = dir.join("ks");
    keystore(&ks, unix_now());
    // RustDDS's access control refuses already the topic, before any writer.
    let writer = |node: &mut Node, n: &str, ty: &str| {
        let t = node
            .create_topic(
                &Name::new("/brake", n).unwrap(),
                MessageTypeName::new("brake_msgs", ty),
                &reliable_qos(),
            )
            .map_err(|e| format!("{e:?}"))?;
        node.create_publisher::<ValveCommand>(&t, None)
            .map(|_| ())
            .map_err(|e| format!("{e:?}"))
    };
    // The takeover of the integrity issue: a rogue valve_command doubled the pressure.
    // Only the controller's grant has it.
    for (enclave, may) in [
        ("demand_source", false),
        ("brake_disturbance", false),
        ("brake_plant_sim", false),
        ("brake_controller", true),
    ] {
        let (_ctx, mut node) = brake_test_kit::dds::secured_test_node(
            enclave,
            &ks.join("enclaves/brake").join(enclave),
        );
        let r = writer(&mut node, "valve_command", "ValveCommand");
        assert_eq!(
            r.is_ok(),
            may,
            "{enclave}: creating a valve_command writer: {r:?}"
        );
        if let Err(e) = r {
            assert!(
                e.contains("not allowed by security"),
                "{enclave}: not refused by security: {e}"
            );
        }
    }
    // The demand source may publish a demand.
    let (_ctx, mut node) = brake_test_kit::dds::secured_test_node(
        "demand_source",
        &ks.join("enclaves/brake/demand_source"),
    );
    let t = node
        .create_topic(
            &Name::new("/brake", "force_demand").unwrap(),
            MessageTypeName::new("brake_msgs", "ForceDemand"),
            &reliable_qos(),
        )
        .unwrap();
    assert!(node.create_publisher::<ForceDemand>(&t, None).is_ok());
}
