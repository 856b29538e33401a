//! Real time at 2 kHz over DDS: the plant frozen with SIGSTOP for 40 ms, less than the
//! controller's `node.feedback_lost_age` (0.1 s) but far beyond the delay margin (1.63 ms
//! at 50 bar): the feedback it acts on grows old, so the controller holds the feedforward
//! spool (`MODE_SAFE_FALLBACK` on `valve_command`) instead of stopping, and closes the loop
//! again once the late samples have left its 1 s window (asserted when the loop was closed
//! before the fault: a loaded host may keep it in the fallback, realtime_closed_share.rs).

use super::realtime_rig::{
    commanded, controller_at, disturbance, logs, plant_at, settled, signal, watch, Rate, DEMAND,
};
use brake_msgs::ValveCommand;
use brake_test_kit::dds::runtime;
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, Procs};
use std::time::{Duration, Instant};

#[test]
fn late_feedback_falls_back_then_closes_within_a_window() {
    if !rerun_test_in_netns(
        module_path!(),
        "late_feedback_falls_back_then_closes_within_a_window",
    ) {
        return;
    }
    let dir = scratch("rt_feedback_delayed");
    runtime().block_on(async {
        let w = watch();
        let others = Procs::from(vec![
            controller_at(&dir, "controller.log", Rate::Khz2),
            disturbance(&dir),
        ]);
        let p = Procs::from(vec![plant_at(&dir, Rate::Khz2)]);
        let plant = &p.0[0];
        assert!(
            commanded(&w.seen, Duration::from_secs(60)).await,
            "the controller never commanded the loop to the demand\n{}",
            logs(&dir)
        );
        // Whether the loop was closed before the fault: on a loaded host it may not be
        // (realtime_closed_share.rs), and then "closes again" cannot be checked.
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let before = Instant::now();
        let (was_closed, n0, c0) = w.seen.lock().unwrap().ran_closed_before(before);
        let t_stop = Instant::now();
        signal(plant, libc::SIGSTOP);
        std::thread::sleep(Duration::from_millis(40));
        signal(plant, libc::SIGCONT);
        let t_cont = Instant::now();
        tokio::time::sleep(Duration::from_secs(3)).await;
        let back = settled(&w.seen, Duration::from_secs(5)).await;
        drop(others);
        let s = w.seen.lock().unwrap();
        let stopped = t_cont - t_stop;
        let fallback = s.first_mode(t_stop, ValveCommand::MODE_SAFE_FALLBACK);
        let closed = s.first_mode(t_cont, ValveCommand::MODE_HYDROMECHANICAL);
        let lost = s
            .diagnostics
            .iter()
            .any(|(t, _, m, _)| *t >= t_stop && *t <= t_cont + Duration::from_secs(1) && m.contains("plant lost"));
        let (n_after, c_after) = closed.map_or((0, 0), |c| {
            s.mode_count(c, c + Duration::from_secs(1), ValveCommand::MODE_HYDROMECHANICAL)
        });
        let (f_after, _) = s.means(t_cont + Duration::from_secs(2), Instant::now());
        // The controller goes on commanding while the plant is frozen (stale, not lost),
        // every one of those commands the feedforward hold.
        let (n_stop, fb_stop) = s.mode_count(
            t_stop + Duration::from_millis(10),
            t_cont,
            ValveCommand::MODE_SAFE_FALLBACK,
        );
        println!(
            "closed before: {was_closed} ({c0} of {n0} in 0.5 s); during the stop {fb_stop} of {n_stop} commands MODE_SAFE_FALLBACK; plant SIGSTOP {:.1} ms: first MODE_SAFE_FALLBACK {:.1} ms after the stop, closed again {:.0} ms after SIGCONT ({c_after} of {n_after} closed in the next 1 s), 'plant lost' reported: {lost}, F_S after {f_after:.1} N ({:+.2} %)",
            stopped.as_secs_f64() * 1e3,
            fallback.map_or(f64::NAN, |t| (t - t_stop).as_secs_f64() * 1e3),
            closed.map_or(f64::NAN, |t| (t - t_cont).as_secs_f64() * 1e3),
            100.0 * (f_after - DEMAND) / DEMAND,
        );
        let fallback = fallback.unwrap_or_else(|| panic!("no MODE_SAFE_FALLBACK\n{}", logs(&dir)));
        // Stale from the tick whose age passes the margin (a few ms); the commands come
        // from the controller, not the frozen plant, so they arrive during the stop, or
        // within the DDS way on a loaded host after it.
        assert!(
            fallback <= t_cont + Duration::from_millis(100),
            "fallback {:?} after the stop",
            fallback - t_stop
        );
        assert!(n_stop > 0, "no command while the plant was frozen for {stopped:?}");
        assert_eq!(fb_stop, n_stop, "closed-loop commands on frozen feedback");
        if was_closed {
            let closed = closed.unwrap_or_else(|| panic!("never closed again\n{}", logs(&dir)));
            // The late samples leave the 1 s window 1 s after the last of them. On a
            // loaded host the plant's first samples after the SIGCONT come late too
            // (CI: closed 1.66 s after it), so 1 s for those and the scheduling; the
            // defect this rules out is a loop that never closes again.
            assert!(
                closed - t_cont <= Duration::from_millis(2000),
                "closed {:?} after SIGCONT",
                closed - t_cont
            );
            assert!(c_after * 2 >= n_after, "{c_after} of {n_after} closed after");
        } else {
            println!("not closed before the fault (loaded host): closing again not asserted");
        }
        if stopped < Duration::from_millis(90) {
            assert!(!lost, "a {stopped:?} gap was reported as a lost plant");
        }
        assert!(back, "F_S not back within 3 % of the demand\n{}", logs(&dir));
    });
}
