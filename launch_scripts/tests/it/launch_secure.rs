//! Security at the command line (inside a private network namespace): a node whose enclave
//! is broken refuses to start under `ROS_SECURITY_STRATEGY=Enforce`, naming the file and
//! the fault, and runs unsecured with a warning under Permissive. `brake_launch --secure`
//! runs every node in its own enclave of a keystore made for the run; its lockstep bag
//! holds the same messages, to the byte, as an unsecured run's, the third-party bag
//! readers read it alike, and no topic name, type name or demand crosses the wire in
//! plain bytes.

use std::path::Path;

use crate::common::*;
use brake_test_kit::capture::Capture;
use brake_test_kit::netns::rerun_test_in_netns;

/// Bytes kept per capture: a short run sends a few MB (loopback shows each datagram twice).
const CAPTURE_LIMIT: usize = 256 << 20;

/// Authentication handshake frames (their tokens' property `c.perm`): DDS Security sends
/// the signed permissions document in the clear there (9.3.2.5), and it names every
/// topic the participant is granted. What a grant allows is thus visible; what is
/// published, by whom and with which data is not.
const HANDSHAKE: &[&[u8]] = &[b"c.perm"];

/// What must not cross the wire in plain bytes when the loop is secured: the loop's DDS
/// topic and type names (SEDP), and the step demand of the scenario (1570.796 N, as the
/// little-endian float64 of a ForceDemand's CDR). The enclave names are not among them:
/// every participant's certificate, subject `CN=<enclave>`, crosses in the clear in the
/// authentication handshake, as DDS Security specifies.
fn wire_needles() -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = [
        "rt/brake/force_demand",
        "rt/brake/valve_command",
        "rt/brake/supporting_force",
        "rt/brake/brake_state",
        "rt/clock",
        "brake_msgs::msg::dds_::ForceDemand_",
        "brake_msgs::msg::dds_::ValveCommand_",
    ]
    .iter()
    .map(|s| (format!("`{s}`"), s.as_bytes().to_vec()))
    .collect();
    v.push((
        "the demand 1570.796 N".into(),
        1570.796f64.to_le_bytes().to_vec(),
    ));
    v
}

// The acceptance test of a secured loop: four secured processes, each in its own
// enclave, record the same loop messages, to the byte, as the unsecured run.
#[test]
fn a_secured_run_records_the_same_messages_as_an_unsecured_one() {
    if !brake_test_kit::netns::rerun_test_in_netns_with_ros2_env(
        module_path!(),
        "a_secured_run_records_the_same_messages_as_an_unsecured_one",
    ) {
        return;
    }
    let dir = scratch("secure");
    let plain = dir.join("plain");
    let capture = Capture::start("lo", CAPTURE_LIMIT).expect("capturing on lo");
    let out = launch(&dir, &["--run-dir", plain.to_str().unwrap()]);
    let plain_wire = capture.stop();
    assert_success(&out, &plain.join("logs"));
    let secured = dir.join("secured");
    let t0 = std::time::Instant::now();
    let capture = Capture::start("lo", CAPTURE_LIMIT).expect("capturing on lo");
    let out = launch(&dir, &["--secure", "--run-dir", secured.to_str().unwrap()]);
    let secured_wire = capture.stop();
    assert_success(&out, &secured.join("logs"));
    println!("secured run: {:.1} s", t0.elapsed().as_secs_f64());
    // On the wire: the unsecured run shows the topic and type names and the demand in
    // plain bytes (so the search can find them); the secured run shows none of them, from
    // its first datagram to its last (discovery, data, shutdown).
    let needles = wire_needles();
    for (what, needle) in &needles {
        let n = plain_wire.count(needle);
        assert!(
            n > 0,
            "unsecured run: {what} not found on the wire (the search is broken)"
        );
    }
    let seen: Vec<String> = needles
        .iter()
        .map(|(what, needle)| (what, secured_wire.count_except(needle, HANDSHAKE)))
        .filter(|(_, n)| *n > 0)
        .map(|(what, n)| format!("{what} in {n} frames"))
        .collect();
    // The handshake frames carry the permissions document, topic names and all (the
    // assertion above allows them and nothing else).
    let in_handshakes = secured_wire.count(b"rt/brake/force_demand");
    assert!(
        in_handshakes > 0,
        "secured run: no handshake with permissions seen"
    );
    assert!(
        seen.is_empty(),
        "secured run: plaintext on the wire ({} frames, {} bytes captured): {seen:?}",
        secured_wire.0.len(),
        secured_wire.bytes()
    );
    println!(
        "wire: {} needles in {} unsecured frames, none in {} secured frames ({} bytes) but \
         the {in_handshakes} handshake frames with permissions",
        needles.len(),
        plain_wire.0.len(),
        secured_wire.0.len(),
        secured_wire.bytes()
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let keystore = secured.join("keystore");
    assert!(
        stdout.contains(&format!("secured, keystore {}", keystore.display())),
        "{stdout}"
    );
    for (log, enclave) in [
        ("brake_recorder.log", "/brake_recorder"),
        ("brake_brake_controller.log", "/brake/brake_controller"),
        ("brake_brake_disturbance.log", "/brake/brake_disturbance"),
        ("brake_brake_plant_sim.log", "/brake/brake_plant_sim"),
    ] {
        let text = std::fs::read_to_string(secured.join("logs").join(log)).unwrap();
        let line = text
            .lines()
            .find(|l| l.contains(" secured"))
            .unwrap_or_else(|| panic!("{log}: no `secured` line:\n{text}"));
        assert!(
            line.contains(&format!("enclave=\"{enclave}\"")),
            "{log}: {line}"
        );
        assert!(line.contains(&format!("CN={enclave}")), "{log}: {line}");
    }
    assert_unit_complete(&stamps(&secured.join("bag")), "/brake");
    let equal = assert_same_loop_messages(&plain.join("bag"), &secured.join("bag"));
    println!("equal: {equal}");
    // The third-party readers (rosbags, mcap-ros2) read both bags alike.
    let counts = |bag: &Path| {
        let out = brake_test_kit::ros2_env::python(&format!(
            "tests/interop/read_bag.py '{}'",
            bag.display()
        ))
        .unwrap();
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(
            out.status.success(),
            "read_bag.py {}: {text}\n{}",
            bag.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_str(text.lines().last().unwrap_or_default())
            .unwrap_or_else(|e| panic!("read_bag.py: {e}: {text}"));
        (v["rosbags"].clone(), v["mcap_ros2"].clone())
    };
    // Every message of every loop topic, as many as our own reader finds (the raw
    // counts, re-announced steps included, differ from run to run).
    for bag in [plain.join("bag"), secured.join("bag")] {
        let (rosbags, mcap_ros2) = counts(&bag);
        let ours = message_counts(&bag);
        for t in LOOP_TOPICS {
            let n = serde_json::json!(ours[t]);
            assert_eq!(rosbags[t], n, "rosbags: {t} in {}", bag.display());
            assert_eq!(mcap_ros2[t], n, "mcap_ros2: {t} in {}", bag.display());
        }
    }
    println!("third-party readers: every loop message of both bags");
}

/// The controller node with `ROS_SECURITY_*` for `keystore` and strategy `strategy`:
/// exit code (or `None` if still running after `wait`) and its stderr.
fn controller(keystore: &Path, strategy: &str, wait: std::time::Duration) -> (Option<i32>, String) {
    let log = keystore.with_extension(format!("{strategy}.log"));
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_brake_launch"))
        .args([
            "node",
            "brake_controller",
            "--ros-args",
            "--enclave",
            "/brake/brake_controller",
        ])
        .env("ROS_SECURITY_ENABLE", "true")
        .env("ROS_SECURITY_STRATEGY", strategy)
        .env("ROS_SECURITY_KEYSTORE", keystore)
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let t0 = std::time::Instant::now();
    let code = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s.code();
        }
        if t0.elapsed() > wait {
            brake_test_kit::nodes::interrupt(&mut child, std::time::Duration::from_secs(3));
            break None;
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    (code, std::fs::read_to_string(&log).unwrap())
}

#[test]
fn a_broken_enclave_stops_the_node_under_enforce_and_warns_under_permissive() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_broken_enclave_stops_the_node_under_enforce_and_warns_under_permissive",
    ) {
        return;
    }
    let dir = scratch("secure_refusals");
    let now = unix_now();
    let ks = dir.join("ks");
    let store = keystore(&ks, now);
    let enclave = ks.join("enclaves/brake/brake_controller");
    let long = std::time::Duration::from_secs(20);

    // Tampered permissions: one granted topic changed after signing.
    let p7s = enclave.join("permissions.p7s");
    let good = std::fs::read_to_string(&p7s).unwrap();
    std::fs::write(
        &p7s,
        good.replacen("rt/brake/pressure", "rt/brake/pressurX", 1),
    )
    .unwrap();
    let (code, err) = controller(&ks, "Enforce", long);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("SECURITY ERROR")
            && err.contains(&p7s.display().to_string())
            && err.contains("not signed by permissions_ca.cert.pem"),
        "{err}"
    );
    // Permissive: a warning naming the same file, then the node runs (unsecured).
    let (code, err) = controller(&ks, "Permissive", std::time::Duration::from_secs(4));
    assert_eq!(code, None, "still running after 4 s:\n{err}");
    assert!(
        err.contains("SECURITY WARNING") && err.contains(&p7s.display().to_string()),
        "{err}"
    );
    assert!(err.contains("node up"), "{err}");
    std::fs::write(&p7s, &good).unwrap();

    // An expired certificate: the enclave's identity made 3 651 days ago.
    let policy = brake_security::product::policy_xml(&["/brake"]);
    let grants = brake_security::policy::grants_for(&policy, "/brake/brake_controller").unwrap();
    store
        .create_enclave("/brake/brake_controller", &grants, 0, now - 3651 * 86_400)
        .unwrap();
    let (code, err) = controller(&ks, "Enforce", long);
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains(&enclave.join("cert.pem").display().to_string()) && err.contains("expired"),
        "{err}"
    );

    // No such enclave, and a missing keystore variable's counterpart: no directory.
    std::fs::remove_dir_all(&enclave).unwrap();
    let (code, err) = controller(&ks, "Enforce", long);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("does not exist"), "{err}");
    println!("refusals as expected");
}
