//! Real time at 1 kHz over DDS: the plant killed with SIGKILL. The disturbance generator
//! and the controller go on past the point where a dead reliable reader would have filled
//! their writers' windows (8192 samples, 8.2 s at 1 kHz): `friction` keeps coming without
//! a gap, and the controller's loop keeps running (its once-a-second timing status).

use super::realtime_rig::{commanded, controller, disturbance, kill, logs, plant, watch};
use brake_test_kit::dds::runtime;
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, Procs};
use std::time::{Duration, Instant};

#[test]
fn a_killed_plant_stops_neither_controller_nor_disturbance_generator() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_killed_plant_stops_neither_controller_nor_disturbance_generator",
    ) {
        return;
    }
    let dir = scratch("rt_plant_loss");
    runtime().block_on(async {
        let w = watch();
        let _others = Procs::from(vec![controller(&dir, "controller.log"), disturbance(&dir)]);
        let mut p = plant(&dir);
        assert!(
            commanded(&w.seen, Duration::from_secs(60)).await,
            "the loop never settled at the demand\n{}",
            logs(&dir)
        );
        let t_kill = Instant::now();
        kill(&mut p);
        tokio::time::sleep(Duration::from_secs(10)).await;
        let end = Instant::now();
        let s = w.seen.lock().unwrap();
        let from = t_kill - Duration::from_millis(500);
        let fgap = s.largest_friction_gap(from, end);
        let sgap = s.largest_status_gap("brake_controller", from, end);
        println!(
            "largest gaps, kill-0.5 s .. kill+10 s: friction {:.1} ms, controller statuses {:.0} ms",
            fgap.as_secs_f64() * 1e3,
            sgap.as_secs_f64() * 1e3
        );
        // As in realtime_controller_restart: twice the 0.1 s target for a loaded host.
        assert!(fgap <= Duration::from_millis(200), "friction gap {fgap:?}\n{}", logs(&dir));
        // The controller reports its loop timing once a second: 2.5 s allows one late
        // report, and still rules out a loop frozen from 8.2 s on.
        assert!(sgap <= Duration::from_millis(2500), "status gap {sgap:?}\n{}", logs(&dir));
    });
}
