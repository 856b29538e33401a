//! Real time at 2 kHz over DDS with a network delay far beyond the delay margin: 5 ms on
//! every UDP datagram (NFQUEUE queue program, brake_test_kit::netfault; both directions,
//! so the plant's F_S reaches the controller 5 ms old) for 2 s, then healed. The margin is
//! 1.63 ms at 50 bar and mu 0.38; 5 ms is far below `node.feedback_lost_age` (0.1 s), so
//! the controller must hold the feedforward spool (`MODE_SAFE_FALLBACK`, ERROR on
//! `/diagnostics`), not stop commanding, and close the loop again within about one latency
//! window (1 s) of the heal. The test's own node sees every sample 5 ms late too.
//!
//! As in realtime_feedback_delayed.rs, "enters the fallback within N periods" and "closes
//! again" are asserted when the loop was closed before the fault: on a loaded host it may
//! already hold the fallback (realtime_closed_share.rs); the rest is asserted always.

use super::network_faults::tools_or_skip;
use super::realtime_rig::{
    commanded, controller_at, disturbance, logs, plant_at, settled, watch, Rate, DEMAND,
};
use brake_msgs::ValveCommand;
use brake_test_kit::dds::runtime;
use brake_test_kit::netfault::{Fault, Kind};
use brake_test_kit::netns::rerun_test_in_netns;
use brake_test_kit::nodes::{scratch, Procs};
use std::time::{Duration, Instant};

/// The one-way delay [s].
const DELAY: f64 = 0.005;
/// How long the delay stays [s]: two latency windows.
const HOLD: Duration = Duration::from_secs(2);
/// `diagnostic_msgs/DiagnosticStatus` ERROR.
const ERROR: u8 = 2;
/// Commands arriving this long after the rule is in place must all be the fallback [s]:
/// 100 periods at 2 kHz, against about 1 ms for the age to pass the margin plus the 5 ms
/// the command itself takes to the test's node; the rest is for a loaded host.
const DETECT: Duration = Duration::from_millis(50);
/// The controller's `node.latency_recover_fraction` (the default).
const RECOVER: f64 = 0.7;

fn value(v: &str, key: &str) -> Option<f64> {
    v.split(' ')
        .find_map(|kv| kv.strip_prefix(key)?.strip_prefix('='))
        .and_then(|x| x.parse().ok())
}

#[test]
fn network_delay_beyond_the_margin_falls_back_then_closes_after_the_heal() {
    if !tools_or_skip() {
        return;
    }
    if !rerun_test_in_netns(
        module_path!(),
        "network_delay_beyond_the_margin_falls_back_then_closes_after_the_heal",
    ) {
        return;
    }
    let dir = scratch("rt_network_delay");
    runtime().block_on(async {
        let w = watch();
        let _procs = Procs::from(vec![
            controller_at(&dir, "controller.log", Rate::Khz2),
            disturbance(&dir),
            plant_at(&dir, Rate::Khz2),
        ]);
        assert!(
            commanded(&w.seen, Duration::from_secs(60)).await,
            "the controller never commanded the loop to the demand\n{}",
            logs(&dir)
        );
        tokio::time::sleep(Duration::from_millis(1500)).await;
        let before = Instant::now();
        let (was_closed, n0, c0) = w.seen.lock().unwrap().ran_closed_before(before);
        let (_, p_before) = w
            .seen
            .lock()
            .unwrap()
            .means(before - Duration::from_millis(1000), before);
        let fault = Fault::apply(&[Kind::Delay {
            mean: DELAY,
            jitter: 0.0,
        }])
        .unwrap_or_else(|e| panic!("{e}"));
        let t_apply = Instant::now();
        tokio::time::sleep(HOLD).await;
        let stats = fault.heal();
        let t_heal = Instant::now();
        tokio::time::sleep(Duration::from_secs(3)).await;
        let back = settled(&w.seen, Duration::from_secs(5)).await;
        let s = w.seen.lock().unwrap();
        let fallback = s.first_mode(before, ValveCommand::MODE_SAFE_FALLBACK);
        let (n_fault, fb_fault) =
            s.mode_count(t_apply + DETECT, t_heal, ValveCommand::MODE_SAFE_FALLBACK);
        // The supervisor's own account: an ERROR for the stale feedback (or, where the
        // plant itself stalled beyond the lost age, for a lost plant) after the rule.
        let stale = s.diagnostics.iter().find(|(t, l, m, _)| {
            *t >= t_apply
                && *l == ERROR
                && (m.contains("ms delay margin at mu") || m.contains("plant lost"))
        });
        let oldest = s
            .diagnostics
            .iter()
            .filter(|(t, _, _, _)| *t >= t_apply && *t <= t_heal)
            .filter_map(|(_, _, _, v)| value(v, "feedback_age_max_ms"))
            .fold(f64::NAN, f64::max);
        let lost = s
            .diagnostics
            .iter()
            .any(|(t, _, m, _)| *t >= before && *t <= t_heal + Duration::from_secs(1) && m.contains("plant lost"));
        // How long the plant itself published nothing in the fault (a loaded host starves
        // it at times): beyond the lost age that is a lost plant, rightly reported.
        let stamp_gap = s.largest_force_stamp_gap(t_apply, t_heal);
        let (f_fb, p_fb) = s.means(t_apply + Duration::from_millis(500), t_heal);
        let closed = s.first_mode(t_heal, ValveCommand::MODE_HYDROMECHANICAL);
        let (n_after, c_after) = closed.map_or((0, 0), |c| {
            s.mode_count(c, c + Duration::from_secs(1), ValveCommand::MODE_HYDROMECHANICAL)
        });
        let (f_after, _) = s.means(t_heal + Duration::from_secs(2), Instant::now());
        let ms = |t: Option<Instant>, from: Instant| {
            t.map_or(f64::NAN, |t| t.saturating_duration_since(from).as_secs_f64() * 1e3)
        };
        println!(
            "closed before: {was_closed} ({c0} of {n0} in 0.5 s); delay {:.1} ms for {:.2} s (queue {stats:?}): first MODE_SAFE_FALLBACK {:.1} ms after the rule, {fb_fault} of {n_fault} commands in the fault MODE_SAFE_FALLBACK, stale ERROR {:.1} ms after the rule ({:?}), largest feedback age in the fault's statuses {oldest:.2} ms, largest gap in the plant's F_S stamps {stamp_gap:?}, 'plant lost': {lost}; in the fallback F_S {f_fb:.1} N ({:+.2} % of the demand), p {:.2} bar ({:+.2} % of before); closed again {:.0} ms after the heal ({c_after} of {n_after} closed in the next 1 s); F_S after {f_after:.1} N ({:+.2} %)",
            DELAY * 1e3,
            (t_heal - t_apply).as_secs_f64(),
            ms(fallback, t_apply),
            ms(stale.map(|x| x.0), t_apply),
            stale.map(|x| &x.2),
            100.0 * (f_fb - DEMAND) / DEMAND,
            p_fb * 1e-5,
            100.0 * (p_fb - p_before) / p_before,
            ms(closed, t_heal),
            100.0 * (f_after - DEMAND) / DEMAND,
        );
        assert!(
            stats.len() == 1 && stats[0].queued > 0 && stats[0].errors == 0,
            "queue program {stats:?}"
        );
        if was_closed {
            let fb = fallback.unwrap_or_else(|| panic!("no MODE_SAFE_FALLBACK\n{}", logs(&dir)));
            assert!(
                fb <= t_apply + DETECT,
                "first fallback command {:?} after the rule",
                fb.saturating_duration_since(t_apply)
            );
        }
        // Stale, not lost: commands go on through the fault, every one the feedforward hold.
        assert!(n_fault > 0, "no command during the delay\n{}", logs(&dir));
        assert_eq!(fb_fault, n_fault, "closed-loop commands on 5 ms old feedback");
        if stamp_gap < Duration::from_millis(90) {
            assert!(!lost, "a 5 ms delay was reported as a lost plant");
        }
        let (t_stale, _, _, _) =
            stale.unwrap_or_else(|| panic!("no ERROR after the rule\n{}", logs(&dir)));
        // A status goes out on a change of state and once a second; already in the window
        // fallback (a loaded host) the stale age comes with a later one: 0.63 and 1.59 s
        // measured. Two status periods and 0.5 s for the way.
        assert!(
            *t_stale <= t_apply + Duration::from_millis(2500),
            "stale ERROR {:?} after the rule",
            t_stale.saturating_duration_since(t_apply)
        );
        assert!(oldest >= DELAY * 1e3, "largest age {oldest} ms: the delay never reached the controller");
        // The feedforward spool at the nominal mu (the scenario's 0.38): F_S within the
        // controller's 3 % band of the demand (docs: within 0.3 % measured), p within 3 %
        // of the pressure before the fault at the same operating point.
        assert!((f_fb - DEMAND).abs() <= 0.03 * DEMAND, "F_S in the fallback {f_fb} N");
        assert!((p_fb - p_before).abs() <= 0.03 * p_before, "p in the fallback {p_fb} Pa vs {p_before} Pa");
        // The supervisor's p99 of the effective delay over its window, as a share of the
        // margin at each tick (what it decides on), in the statuses from 1 s after the heal (the window free of the fault):
        // it closes again only below RECOVER. A host that keeps it above (its own pauses,
        // seen in 1 of 3 runs on the shared 2 cores) rightly keeps the fallback.
        let after_heal_p99 = s
            .diagnostics
            .iter()
            .filter(|(t, _, _, _)| *t >= t_heal + Duration::from_secs(1))
            .filter_map(|(_, _, _, v)| value(v, "delay_p99_share_of_margin"))
            .fold(f64::NAN, f64::min);
        if was_closed && closed.is_none() && after_heal_p99 >= RECOVER {
            println!(
                "not closed again: the window's p99 after the heal stayed at {after_heal_p99:.2} of the margin or more (recovery below {RECOVER}; loaded host)"
            );
        } else if was_closed {
            let closed = closed.unwrap_or_else(|| {
                panic!(
                    "never closed again, though the p99 fell to {after_heal_p99:.2} of the margin\n{}",
                    logs(&dir)
                )
            });
            // The late delays leave the 1 s window 1 s after the heal; 0.5 s for scheduling.
            assert!(
                closed - t_heal <= Duration::from_millis(1500),
                "closed {:?} after the heal",
                closed - t_heal
            );
            assert!(c_after * 2 >= n_after, "{c_after} of {n_after} closed after");
        } else {
            println!("not closed before the fault (loaded host): entering and leaving the fallback not timed");
        }
        assert!(back, "F_S not back within 3 % of the demand\n{}", logs(&dir));
    });
}
