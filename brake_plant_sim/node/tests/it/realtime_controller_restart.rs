//! Real time at 1 kHz over DDS: the controller killed with SIGKILL. The plant keeps
//! publishing (no freeze when the window of 8192 unacknowledged samples of the dead reader
//! would have filled, 8.2 s after the kill), detects the loss within its watchdog, brakes
//! as the conventional pressure-controlled brake at the last demand, and hands the valve
//! back to a restarted controller, after which F_S returns to the demand.
//! Figures printed here are the table of docs/fail_safe.md.

use super::realtime_rig::{
    commanded, controller, disturbance, kill, logs, plant, watch, DEMAND, WATCHDOG,
};
use brake_plant_sim_node::fallback::fallback_params;
use brake_test_kit::dds::runtime;
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, Procs};
use std::time::{Duration, Instant};

#[test]
fn a_killed_controller_gives_the_pressure_fallback_and_a_restarted_one_takes_over() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_killed_controller_gives_the_pressure_fallback_and_a_restarted_one_takes_over",
    ) {
        return;
    }
    let dir = scratch("rt_controller_restart");
    let p_set = fallback_params(&Default::default(), 0.38)
        .open_loop
        .pressure_for(DEMAND);
    runtime().block_on(async {
        let w = watch();
        let mut others = Procs::from(vec![plant(&dir), disturbance(&dir)]);
        let mut first = controller(&dir, "controller.log");
        assert!(
            commanded(&w.seen, Duration::from_secs(60)).await,
            "the loop never settled at the demand\n{}",
            logs(&dir)
        );
        let t_kill = Instant::now();
        kill(&mut first);
        // Long enough past the kill for the dead reader's window (8192 samples at 1 kHz)
        // to fill: the old QoS froze the plant there.
        let t_restart = t_kill + Duration::from_secs(3);
        tokio::time::sleep_until(t_restart.into()).await;
        let second = controller(&dir, "controller2.log");
        others.push(second);
        tokio::time::sleep_until((t_kill + Duration::from_secs(10)).into()).await;
        let end = Instant::now();
        let s = w.seen.lock().unwrap();
        let ms = |d: Duration| d.as_secs_f64() * 1e3;

        // 1. Liveness: the plant published all along.
        let from = t_kill - Duration::from_millis(500);
        let gap = s.largest_force_gap(from, end);
        let stamp_gap = s.largest_force_stamp_gap(from, end);
        println!(
            "largest supporting_force gap, kill-0.5 s .. kill+10 s: {:.1} ms in its stamps, {:.1} ms in arrivals",
            ms(stamp_gap),
            ms(gap)
        );
        // The plant's own publishing (stamps): twice the 0.1 s target, room for two
        // cores shared with other builds, 20x below the 4 s of the frozen writer it must
        // rule out. Arrivals also pass through the test's own DDS threads, which a
        // loaded host starves at times (1.3 s once in six runs): 2 s, still far below
        // the freeze (39 s).
        assert!(stamp_gap <= Duration::from_millis(200), "stamp gap {stamp_gap:?}\n{}", logs(&dir));
        assert!(gap <= Duration::from_secs(2), "arrival gap {gap:?}\n{}", logs(&dir));

        // 2. Detection: the plant's ERROR within the watchdog plus a margin (one period,
        // the status's way over DDS, scheduling on a loaded host).
        let (t_lost, level, msg) = s
            .first_status(t_kill, "mode=pressure_fallback")
            .unwrap_or_else(|| panic!("no pressure-fallback status\n{}", logs(&dir)));
        let detect = t_lost - t_kill;
        println!("time to detect (ERROR on /diagnostics): {:.1} ms", ms(detect));
        assert_eq!(level, 2, "{msg}");
        assert!(msg.contains("valve_command"), "names the missing topic: {msg}");
        assert!(
            detect <= Duration::from_secs_f64(WATCHDOG) + Duration::from_millis(250),
            "detected after {detect:?}"
        );

        // 3. Safe state: the open-loop pressure of the demand, and F_S of it at nominal
        // mu. 2 %: the in-process fallback sits within 0.5 % (unit test); the rest is
        // the plant's step jitter on a loaded host.
        let (f, p) = s.means(t_kill + Duration::from_secs(1), t_restart);
        println!(
            "in the fallback: p = {:.3} bar (open-loop law {:.3} bar), F_S = {f:.1} N (demand {DEMAND} N)",
            p / 1e5,
            p_set / 1e5
        );
        assert!((p - p_set).abs() <= 0.02 * p_set, "p {p} vs {p_set}");
        assert!((f - DEMAND).abs() <= 0.02 * DEMAND, "F_S {f}");
        // When p entered and stayed within 2 % of the open-loop pressure.
        let safe_at = s
            .pressure
            .iter()
            .filter(|(t, _)| *t >= t_kill && *t <= t_restart)
            .rev()
            .take_while(|(_, x)| (x - p_set).abs() <= 0.02 * p_set)
            .last()
            .map(|(t, _)| *t - t_kill);
        println!("time to the safe state (p within 2 % of the law): {:?}", safe_at.map(ms));
        let safe_at = safe_at.expect("p in the band before the restart");
        // Measured 0.08-0.76 s: single excursions out of the 2 % band (loop jitter on a
        // loaded host) count until the last one. 2 s leaves the mean check of 1-3 s
        // above meaningful.
        assert!(safe_at <= Duration::from_secs(2), "safe after {safe_at:?}");

        // 4. Resume: the plant hands the valve back once the new controller commands.
        let first_cmd = s
            .commands
            .iter()
            .find(|t| **t > t_restart)
            .copied()
            .unwrap_or_else(|| panic!("no command from the restarted controller\n{}", logs(&dir)));
        let (t_back, level, msg) = s
            .first_status(t_restart, "mode=controller")
            .unwrap_or_else(|| panic!("no resume status\n{}", logs(&dir)));
        println!(
            "restart: first command {:.1} ms after the spawn, fallback left {:.1} ms after it",
            ms(first_cmd - t_restart),
            ms(t_back.saturating_duration_since(first_cmd))
        );
        assert_eq!(level, 0, "{msg}");
        // The plant takes the new writer at its first command (the old one is silent
        // past the watchdog): well within the brief's second.
        assert!(
            t_back.saturating_duration_since(first_cmd) <= Duration::from_secs(1),
            "{msg}"
        );
        let (f, p) = s.means(t_back + Duration::from_secs(1), t_back + Duration::from_secs(3));
        println!("after the restart: F_S = {f:.1} N, p = {:.3} bar", p / 1e5);
        // 3 %: the controller's own band (its safe fallback, if its latency supervisor
        // holds it there, is also calibrated at nominal mu).
        assert!((f - DEMAND).abs() <= 0.03 * DEMAND, "F_S {f}\n{}", logs(&dir));
        drop(s);
        drop(others);
    });
}
