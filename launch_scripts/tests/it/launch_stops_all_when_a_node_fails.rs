//! When one node fails, `brake_launch` stops all the others and exits non-zero naming the
//! node and its log (inside a private network namespace). Here the controller's parameter
//! file has a negative spool mass, which the controller refuses at start.

use crate::common::*;
use brake_test_kit::netns::rerun_test_in_netns;

#[test]
fn a_failing_node_stops_the_launch_and_is_named() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_failing_node_stops_the_launch_and_is_named",
    ) {
        return;
    }
    let dir = scratch("node_fails");
    let params = dir.join("params");
    std::fs::create_dir_all(&params).unwrap();
    for f in [
        "brake_plant_sim.yaml",
        "brake_controller.yaml",
        "brake_unit.yaml",
    ] {
        std::fs::copy(params_dir().join(f), params.join(f)).unwrap();
    }
    let ctl = std::fs::read_to_string(params.join("brake_controller.yaml")).unwrap();
    let broken = ctl.replacen("moving_mass: 0.37", "moving_mass: -0.37", 1);
    assert_ne!(broken, ctl, "the fixture edit applies");
    std::fs::write(params.join("brake_controller.yaml"), broken).unwrap();
    let run = dir.join("run");
    let started = std::time::Instant::now();
    let out = launch_with_params(&dir, &params, &["--run-dir", run.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
    let log = run.join("logs/brake_brake_controller.log");
    assert!(
        stderr.contains("/brake/brake_controller exited with")
            && stderr.contains(&log.display().to_string()),
        "names the node and its log:\n{stderr}"
    );
    assert!(
        std::fs::read_to_string(&log)
            .unwrap()
            .contains("moving_mass"),
        "the controller's log says what was wrong"
    );
    // Every node the launcher started is gone (it waited for each, so none is a zombie).
    for pid in pids(&stdout) {
        assert!(
            !std::path::Path::new(&format!("/proc/{pid}")).exists(),
            "pid {pid} outlived the launcher"
        );
    }
    // Stopped at once, not after the plant's input timeout or the scenario.
    assert!(
        started.elapsed().as_secs_f64() < 20.0,
        "{:?}",
        started.elapsed()
    );
}
