//! A clean stop drops nothing the recorder counted as received, even with samples still
//! pouring in while the bag is finished (a recorder stopped next to a running loop): each
//! sample is either counted and written, or it came after the stop and is not counted.
//! Before, the samples offered during the writer's last batch were counted and then
//! cleared with the queue (19-20 `dropped` per topic next to a lockstep loop). Also: the
//! progress file a supervisor waits on ends with the final counts.

use super::common::scratch;
use brake_recorder::pipeline::{Pipeline, PipelineOptions, TopicSpec};
use brake_recorder::{run, RecorderConfig, RecorderIo};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

fn topics(n: usize) -> Vec<TopicSpec> {
    (0..n)
        .map(|i| TopicSpec {
            name: format!("/brake/t{i}"),
            ros_type: "brake_msgs/msg/SupportingForce".into(),
            qos: String::new(),
        })
        .collect()
}

/// A CDR-shaped payload of a typical loop sample's size.
fn sample() -> Vec<u8> {
    vec![0u8; 64]
}

#[test]
fn samples_arriving_during_the_stop_are_written_or_not_counted() {
    let dir = scratch("rec_clean_stop");
    // Several rounds: the race needs a sample to land in the writer's last batch window.
    for round in 0..5 {
        let specs = topics(3);
        let p = Pipeline::start(
            &dir.join(format!("bag{round}")),
            &specs,
            &PipelineOptions::default(),
        )
        .expect("pipeline");
        let feed = p.feed();
        let done = Arc::new(AtomicBool::new(false));
        let offered = Arc::new(AtomicU64::new(0));
        let producers: Vec<_> = (0..specs.len())
            .map(|i| {
                let (feed, done, offered) = (feed.clone(), done.clone(), offered.clone());
                std::thread::spawn(move || {
                    let mut t = 0u64;
                    while !done.load(Ordering::Relaxed) {
                        feed.offer(i, t, sample());
                        offered.fetch_add(1, Ordering::Relaxed);
                        t += 1;
                    }
                })
            })
            .collect();
        std::thread::sleep(Duration::from_millis(30));
        // Finish while the producers keep offering.
        let summary = p.finish();
        done.store(true, Ordering::Relaxed);
        for h in producers {
            h.join().unwrap();
        }
        assert!(summary.error.is_none(), "{summary:?}");
        let total = summary.total();
        assert!(total.received > 1000, "round {round}: {total:?}");
        assert!(
            offered.load(Ordering::Relaxed) > total.received,
            "round {round}: some samples came after the stop (and are not counted)"
        );
        for (name, c) in &summary.topics {
            assert_eq!(c.dropped, 0, "round {round}, {name}: {c:?}");
            assert_eq!(c.received, c.written, "round {round}, {name}: {c:?}");
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_progress_file_ends_with_the_final_counts() {
    let dir = scratch("rec_progress");
    let progress = dir.join("progress.json");
    let cfg = RecorderConfig {
        output: dir.join("bag").display().to_string(),
        progress_file: progress.display().to_string(),
        ..Default::default()
    };
    const N: u64 = 2000;
    let seen_live = Arc::new(AtomicBool::new(false));
    let (live, path) = (seen_live.clone(), progress.clone());
    let io = RecorderIo {
        topics: topics(2),
        connect: Box::new(move |feed| {
            std::thread::spawn(move || {
                for k in 0..N {
                    feed.offer((k % 2) as usize, k, sample());
                    if k == N / 2 {
                        // The file is rewritten every 0.2 s while recording.
                        std::thread::sleep(Duration::from_millis(500));
                        live.store(path.exists(), Ordering::SeqCst);
                    }
                }
            });
            Ok(())
        }),
        updates: tokio::sync::watch::channel(cfg.clone()).1,
        stop: Box::pin(tokio::time::sleep(Duration::from_millis(1000))),
        sim_time: false,
        wall_clock: brake_recorder::pipeline::wall_ns,
    };
    let summary = run(cfg, io).await.expect("recording");
    assert!(
        seen_live.load(Ordering::SeqCst),
        "no progress file while recording"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&progress).unwrap()).unwrap();
    assert_eq!(v["final"], true, "{v}");
    for (name, c) in &summary.topics {
        assert_eq!(c.received, N / 2, "{name}: {c:?}");
        assert_eq!(v["topics"][name]["received"], N / 2, "{v}");
        assert_eq!(v["topics"][name]["missed"], 0, "{v}");
    }
}
