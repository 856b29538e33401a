//! A flood of NaN demands (about 10 kHz for 2 s) from a second writer: every sample is
//! rejected and counted, but the controller logs about one line per (topic, reason) per
//! second, and the loop still ends as undisturbed.

use super::ingress_rig::{publisher, run};
use brake_msgs::{ForceDemand, Header};
use brake_test_kit::netns::rerun_test_in_netns;
use std::time::{Duration, Instant};

#[test]
fn a_flood_of_rejected_samples_gives_about_one_line_per_second() {
    if !rerun_test_in_netns(
        module_path!(),
        "a_flood_of_rejected_samples_gives_about_one_line_per_second",
    ) {
        return;
    }
    const FLOOD: Duration = Duration::from_secs(2);
    let out = run(
        "flood",
        100,
        Box::new(|node| {
            let p = publisher::<ForceDemand>(node, "force_demand", "brake_msgs", "ForceDemand");
            Box::pin(async move {
                let t0 = Instant::now();
                let mut tick = tokio::time::interval(Duration::from_micros(100));
                tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Burst);
                while t0.elapsed() < FLOOD {
                    tick.tick().await;
                    let _ = p.publish(ForceDemand {
                        header: Header::default(),
                        force: f64::NAN,
                    });
                }
            })
        }),
        &[],
    );
    let ctl = &out.logs["controller"];
    let lines = ctl
        .lines()
        .filter(|l| l.contains("rejected sample") && l.contains("not_finite"))
        .count();
    let statuses: Vec<_> = out
        .diagnostics
        .iter()
        .filter(|(_, m, _)| m.contains("force_demand") && m.contains("not a finite"))
        .collect();
    let counted: u64 = statuses
        .iter()
        .filter_map(|(_, _, v)| {
            v.split(' ')
                .find_map(|kv| kv.strip_prefix("count_since_last_report="))
                .and_then(|n| n.parse::<u64>().ok())
        })
        .sum();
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
        (1..=bound).contains(&statuses.len()),
        "{} statuses for {counted} rejections (bound {bound})\n{}",
        statuses.len(),
        out.tail()
    );
    out.assert_final_within(0.01);
}
