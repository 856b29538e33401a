//! A flood of NaN demands (about 10 kHz for 2 s) from a second writer: every sample is
//! rejected and counted, but the controller logs about one line per (topic, reason) per
//! second, and the loop still ends as undisturbed. The writer is quarantined (its samples
//! discarded by DDS on arrival) and heard again once each quarantine ends.

use super::ingress_rig::{publisher, run, Fault};
use brake_msgs::{ForceDemand, Header};
use brake_test_kit::netns::rerun_test_in_netns;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

const FLOOD: Duration = Duration::from_secs(2);

/// NaN demands every 0.1 ms for [`FLOOD`], counting those sent into `sent`.
fn nan_flood(sent: Arc<AtomicU64>) -> Fault {
    Box::new(move |node| {
        let p = publisher::<ForceDemand>(node, "force_demand", "brake_msgs", "ForceDemand");
        Box::pin(async move {
            let t0 = Instant::now();
            let mut tick = tokio::time::interval(Duration::from_micros(100));
            tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
            while t0.elapsed() < FLOOD {
                tick.tick().await;
                let ok = p.publish(ForceDemand {
                    header: Header::default(),
                    force: f64::NAN,
                });
                sent.fetch_add(u64::from(ok.is_ok()), Ordering::Relaxed);
            }
        })
    })
}

/// The rejections the statuses of `out` report for NaN demands (their counts since the
/// previous report, summed).
fn nan_demands_reported(out: &super::ingress_rig::Outcome) -> (usize, u64) {
    let statuses: Vec<_> = out
        .diagnostics
        .iter()
        .filter(|(_, m, _)| m.contains("force_demand") && m.contains("not a finite"))
        .collect();
    let counted = statuses
        .iter()
        .filter_map(|(_, _, v)| {
            v.split(' ')
                .find_map(|kv| kv.strip_prefix("count_since_last_report="))
                .and_then(|n| n.parse::<u64>().ok())
        })
        .sum();
    (statuses.len(), counted)
}

#[test]
fn a_flood_of_rejected_samples_gives_about_one_line_per_second() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_flood_of_rejected_samples_gives_about_one_line_per_second",
    ) {
        return;
    }
    let out = run(
        "flood",
        100,
        nan_flood(Arc::default()),
        // No quarantine: every sample of the flood reaches the controller.
        &["-p", "node.quarantine.rejections:=0"],
    );
    let ctl = &out.logs["controller"];
    let lines = ctl
        .lines()
        .filter(|l| l.contains("rejected sample") && l.contains("not_finite"))
        .count();
    let (statuses, counted) = nan_demands_reported(&out);
    // Reported counts cover many samples (the flood reached the node) ...
    assert!(
        counted >= 100,
        "only {counted} rejections reported\n{}",
        out.tail()
    );
    // ... in at most one line per second of flood, plus the first and a trailing one.
    let bound = FLOOD.as_secs() as usize + 2;
    assert!(
        (1..=bound).contains(&lines),
        "{lines} log lines for {counted} rejections (bound {bound})\n{}",
        out.tail()
    );
    // ... and as many `/diagnostics` statuses.
    assert!(
        (1..=bound).contains(&statuses),
        "{statuses} statuses for {counted} rejections (bound {bound})\n{}",
        out.tail()
    );
    out.assert_final_within(0.01);
}

#[test]
fn a_writer_sending_only_bad_samples_is_quarantined_and_heard_again() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_writer_sending_only_bad_samples_is_quarantined_and_heard_again",
    ) {
        return;
    }
    let sent = Arc::new(AtomicU64::new(0));
    let out = run(
        "quarantine",
        100,
        nan_flood(sent.clone()),
        &["-p", "node.quarantine.duration:=0.5"],
    );
    let sent = sent.load(Ordering::Relaxed);
    // ERROR statuses naming the writer (32 hex digits) and the topic: the first after the
    // default 1000 rejections within a second, then one per quarantine of 0.5 s while the
    // 2 s flood lasts.
    let quarantines: Vec<_> = out
        .diagnostics
        .iter()
        .filter(|(_, m, _)| m.starts_with("quarantined writer"))
        .collect();
    assert!(
        (1..=5).contains(&quarantines.len()),
        "{} quarantines of a 2 s flood of {sent} samples\n{}",
        quarantines.len(),
        out.tail()
    );
    for (level, m, v) in &quarantines {
        assert_eq!(*level, 2, "ERROR: {m}");
        assert!(
            m.contains("force_demand") && m.contains("not_finite"),
            "{m}"
        );
        let writer = v
            .split(' ')
            .find_map(|kv| kv.strip_prefix("writer="))
            .unwrap_or_default();
        assert!(
            writer.len() == 32 && writer.chars().all(|c| c.is_ascii_hexdigit()),
            "{v}"
        );
    }
    // DDS discarded most of the flood: the controller judged far fewer samples than were
    // sent, and says how many it never saw once each quarantine ended.
    let (_, counted) = nan_demands_reported(&out);
    assert!(
        sent > 5_000 && counted < sent / 2,
        "{counted} of {sent} flood samples reached the controller\n{}",
        out.tail()
    );
    let ctl = &out.logs["controller"];
    let discarded: u64 = ctl
        .lines()
        .filter(|l| l.contains("heard again after its"))
        .filter_map(|l| {
            l.split("quarantine: ")
                .nth(1)
                .and_then(|r| r.split(' ').next())
                .and_then(|n| n.parse::<u64>().ok())
        })
        .sum();
    assert!(
        discarded > 1000,
        "{discarded} samples discarded by the ended quarantines\n{}",
        out.tail()
    );
    // The loop followed the scenario's demand throughout.
    out.assert_final_within(0.01);
}
