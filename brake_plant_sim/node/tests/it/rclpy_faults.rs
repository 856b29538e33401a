//! rclpy on Fast DDS as a second writer beside a running lockstep loop
//! (`tests/interop/rclpy_faults.py`): sim-synchronised rogue samples on every loop topic
//! (`valve_command`, `supporting_force`, also stamped 1 s ahead, `pressure`, `friction`,
//! `suspension`) and a wall-stamped `/clock`, then wall-stamped zero demands.
//!
//! The rogue samples are refused before they act, so every step up to the demand window
//! equals the undisturbed in-process loop (1e-9 relative: the run's own repeatability,
//! see `lockstep_matches_in_process`); each node names the second writer's topic in an
//! ERROR status; a wall-stamped zero demand applies at receipt and the scenario's next
//! demand wins again, so the run ends within 1 % of the undisturbed one.

use super::ingress_rig::{run_scenario, Loop};
use brake_test_kit::netns::{inside, rerun_test_in_netns};

const SCENARIO: &str = "
name: rclpy_faults
duration: 1.0
demand: {ramp: {start_time: 0.0, duration: 0.02, from: 0.0, to: 1570.8}}
friction: {sinusoid: {offset: 0.36, amplitude: 0.02, frequency: 50.0}}
suspension_travel: {sinusoid: {offset: 0.0, amplitude: 0.004, frequency: 30.0}}
arm_length_change: {ramp: {start_time: 0.0, duration: 1.0, from: 0.0, to: 0.003}}
";
/// Start of the script's wall-stamped demand window [s] (`DEMAND_S` in the script).
const DEMAND_WINDOW_S: f64 = 0.6;

#[test]
fn rclpy_second_writers_are_refused_and_a_wall_stamped_demand_does_not_lock_out() {
    if !inside() {
        brake_test_kit::ros2_env::ensure().unwrap_or_else(|e| panic!("{e}"));
    }
    if !rerun_test_in_netns(
        module_path!(),
        "rclpy_second_writers_are_refused_and_a_wall_stamped_demand_does_not_lock_out",
    ) {
        return;
    }
    let script = std::sync::Arc::new(std::sync::Mutex::new(None));
    let s2 = script.clone();
    let out = run_scenario(
        "rclpy_faults",
        Loop {
            scenario: SCENARIO,
            duration: 1.0,
            extra_controller: &[],
            // Controller, this test's reader and the script's: the plant starts once the
            // script listens, so it sees every window.
            extra_plant: &["-p", "node.wait_for_subscribers:=3"],
        },
        1,
        Box::new(move |_node| {
            // Started before the loop; the plant waits for its reader.
            let child = std::thread::spawn(|| {
                brake_test_kit::ros2_env::python("tests/interop/rclpy_faults.py").unwrap()
            });
            Box::pin(async move {
                let o = tokio::task::spawn_blocking(move || child.join().unwrap())
                    .await
                    .unwrap();
                *s2.lock().unwrap() = Some(o);
            })
        }),
    );
    let o = script
        .lock()
        .unwrap()
        .take()
        .expect("the script ran to its end");
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success() && stdout.contains("ALL OK"),
        "rclpy_faults.py failed\n{stdout}\n{}\n{}",
        String::from_utf8_lossy(&o.stderr),
        out.tail()
    );
    println!("{stdout}");
    // The rogue samples changed nothing: every step before the demand window is the
    // undisturbed loop's.
    let before = (DEMAND_WINDOW_S / 50e-6) as usize;
    assert!(out.force.len() >= before, "steps seen\n{}", out.tail());
    let mut worst = 0.0f64;
    for (k, f) in out.force.values().take(before).enumerate() {
        let r = out.reference[k];
        worst = worst.max((f - r).abs() / r.abs().max(1.0));
    }
    assert!(
        worst <= 1e-9,
        "worst relative difference {worst:e} before the demand window\n{}",
        out.tail()
    );
    // Each receiving node names the second writer on its topic, as an ERROR.
    for topic in [
        "valve_command",
        "friction",
        "suspension",
        "supporting_force",
        "pressure",
        "/clock",
    ] {
        let named = out.diagnostics.iter().any(|(level, msg, _)| {
            *level == 2 && msg.contains(topic) && msg.contains("takes one writer")
        });
        assert!(
            named,
            "no ERROR status names a second writer on {topic}: {:?}\n{}",
            out.diagnostics,
            out.tail()
        );
    }
    out.assert_final_within(0.01);
}
