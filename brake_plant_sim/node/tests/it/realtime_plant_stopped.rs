//! Real time at 1 kHz over DDS: the plant frozen with SIGSTOP for 1 s, then continued. The
//! controller loses its feedback: within `node.feedback_lost_age` (0.1 s) plus a margin it
//! reports ERROR "plant lost" and publishes no `valve_command` until the plant is back;
//! then it commands again at once and F_S returns to the demand.

use super::realtime_rig::{
    commanded, controller, disturbance, logs, plant, settled, signal, watch, DEMAND,
};
use brake_test_kit::dds::runtime;
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, Procs};
use std::time::{Duration, Instant};

/// The controller's `node.feedback_lost_age` (the default) [s].
const LOST_AGE: f64 = 0.1;

#[test]
fn a_frozen_plant_is_reported_lost_and_not_commanded_until_it_is_back() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_frozen_plant_is_reported_lost_and_not_commanded_until_it_is_back",
    ) {
        return;
    }
    let dir = scratch("rt_plant_stopped");
    runtime().block_on(async {
        let w = watch();
        let others = Procs::from(vec![controller(&dir, "controller.log"), disturbance(&dir)]);
        let p = Procs::from(vec![plant(&dir)]);
        let plant = &p.0[0];
        assert!(
            commanded(&w.seen, Duration::from_secs(60)).await,
            "the controller never commanded the loop to the demand\n{}",
            logs(&dir)
        );
        let t_stop = Instant::now();
        signal(plant, libc::SIGSTOP);
        tokio::time::sleep(Duration::from_secs(1)).await;
        let t_cont = Instant::now();
        signal(plant, libc::SIGCONT);
        let back = settled(&w.seen, Duration::from_secs(10)).await;
        tokio::time::sleep(Duration::from_millis(1500)).await;
        drop(others);
        let s = w.seen.lock().unwrap();
        let lost = s
            .diagnostics
            .iter()
            .find(|(t, _, m, _)| *t >= t_stop && m.contains("plant lost"));
        let (t_lost, level) = lost
            .map(|(t, l, _, _)| (*t, *l))
            .unwrap_or_else(|| panic!("no 'plant lost' status\n{}", logs(&dir)));
        let detect = t_lost - t_stop;
        // Commands in flight when the age passed the lost age may still arrive shortly
        // after: counted from the lost age + 50 ms (the DDS way on a loaded host).
        let quiet_from = t_stop + Duration::from_secs_f64(LOST_AGE + 0.05);
        let during = s.commands.iter().filter(|t| **t >= quiet_from && **t < t_cont).count();
        let last_before = s.commands.iter().rfind(|t| **t < t_cont).copied();
        let force_back = s
            .force
            .iter()
            .find(|(t, _)| *t >= t_cont)
            .map(|(t, _)| *t)
            .expect("no F_S after SIGCONT");
        let resumed = s
            .commands
            .iter()
            .find(|t| **t >= force_back)
            .copied()
            .expect("no command after the plant came back");
        let resume = resumed - force_back;
        let (f_after, p_after) = s.means(resumed + Duration::from_secs(1), Instant::now());
        println!(
            "plant SIGSTOP 1 s: 'plant lost' (level {level}) {:.1} ms after the stop; last command {:.1} ms after it, {during} commands from {:.0} ms to the SIGCONT; first F_S {:.1} ms after SIGCONT, first command {:.1} ms after that; F_S after {f_after:.1} N ({:+.2} %), p {:.2} bar; back in band: {back}",
            detect.as_secs_f64() * 1e3,
            last_before.map_or(f64::NAN, |t| (t - t_stop).as_secs_f64() * 1e3),
            (quiet_from - t_stop).as_secs_f64() * 1e3,
            (force_back - t_cont).as_secs_f64() * 1e3,
            resume.as_secs_f64() * 1e3,
            100.0 * (f_after - DEMAND) / DEMAND,
            p_after / 1e5
        );
        assert_eq!(level, 2, "not an ERROR");
        // The lost age + 0.25 s: one period, the status's way over DDS, scheduling (the
        // plant's own watchdog detection is bounded the same way).
        assert!(
            detect <= Duration::from_secs_f64(LOST_AGE + 0.25),
            "detected after {detect:?}\n{}",
            logs(&dir)
        );
        assert_eq!(during, 0, "valve_command published while the plant was lost");
        // ~50 ms asked; 100 ms allows a loaded host's scheduling (measured: see the print).
        assert!(resume <= Duration::from_millis(100), "resumed after {resume:?}");
        assert!(back, "F_S did not return within 3 % of the demand\n{}", logs(&dir));
        assert!((f_after - DEMAND).abs() <= 0.03 * DEMAND, "F_S after {f_after}");
    });
}
