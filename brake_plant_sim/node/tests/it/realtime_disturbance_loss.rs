//! Real time at 1 kHz over DDS: the disturbance generator killed with SIGKILL. Plant and
//! controller go on past the point where the dead generator's reliable `brake_state`
//! reader would have filled the plant's window (8192 samples, 8.2 s at 1 kHz): no gap in
//! F_S or in the commands, F_S held at the last demand, and no pressure fallback.

use super::realtime_rig::{commanded, controller, disturbance, kill, logs, plant, watch, DEMAND};
use brake_test_kit::dds::runtime;
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, Procs};
use std::time::{Duration, Instant};

#[test]
fn a_killed_disturbance_generator_stops_neither_plant_nor_controller() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_killed_disturbance_generator_stops_neither_plant_nor_controller",
    ) {
        return;
    }
    let dir = scratch("rt_disturbance_loss");
    runtime().block_on(async {
        let w = watch();
        let _loop = Procs::from(vec![plant(&dir), controller(&dir, "controller.log")]);
        let mut gen = disturbance(&dir);
        assert!(
            commanded(&w.seen, Duration::from_secs(60)).await,
            "the loop never settled at the demand\n{}",
            logs(&dir)
        );
        let t_kill = Instant::now();
        kill(&mut gen);
        tokio::time::sleep(Duration::from_secs(10)).await;
        let end = Instant::now();
        let s = w.seen.lock().unwrap();
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        let from = t_kill - Duration::from_millis(500);
        let fgap = s.largest_force_stamp_gap(from, end);
        let cgap = s.largest_command_gap(from, end);
        println!(
            "largest gaps, kill-0.5 s .. kill+10 s: supporting_force stamps {:.1} ms, valve_command arrivals {:.1} ms",
            ms(fgap),
            ms(cgap)
        );
        // As in realtime_controller_restart. F_S, in the plant's stamps: twice the 0.1 s
        // target for a loaded host, 20x below the frozen writer's 4 s. Commands, in
        // arrivals (the controller's stamps would not show a frozen writer): these pass
        // through the test's own DDS threads, which a loaded host starves at times (245 ms
        // once in CI), so 2 s, still far below the freeze it rules out (the window fills
        // 8.2 s after the kill and holds the writer until the lease ends, 40 s later).
        assert!(fgap <= Duration::from_millis(200), "F_S gap {fgap:?}\n{}", logs(&dir));
        assert!(cgap <= Duration::from_secs(2), "command gap {cgap:?}\n{}", logs(&dir));
        // The demand is a setpoint: the controller holds it, F_S stays at it (3 %, the
        // controller's band) to the end.
        let (f, p) = s.means(end - Duration::from_secs(2), end);
        println!("last 2 s: F_S = {f:.1} N, p = {:.3} bar", p / 1e5);
        assert!((f - DEMAND).abs() <= 0.03 * DEMAND, "F_S {f}\n{}", logs(&dir));
        assert!(
            s.first_status(t_kill, "mode=pressure_fallback").is_none(),
            "the controller is alive: no pressure fallback\n{}",
            logs(&dir)
        );
    });
}
