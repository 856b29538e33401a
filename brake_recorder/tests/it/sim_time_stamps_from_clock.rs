//! With `use_sim_time` the recorder's core stamps each message's log time with the latest
//! `/clock` (before the first `/clock`: the message's own stamp), not the wall clock; and
//! split options give complete files that together hold every message. Driven in-process
//! through `run(cfg, io)` with the same feed the DDS pumps use.

use brake_bag::writer::RELIABLE_VOLATILE_10;
use brake_recorder::{run, RecorderConfig, RecorderIo, TopicSpec};
use std::time::Duration;

fn topics() -> Vec<TopicSpec> {
    [
        ("/clock", "rosgraph_msgs/msg/Clock"),
        ("/brake/brake_state", "brake_msgs/msg/BrakeState"),
    ]
    .iter()
    .map(|(n, t)| TopicSpec {
        name: n.to_string(),
        ros_type: t.to_string(),
        qos: RELIABLE_VOLATILE_10.into(),
    })
    .collect()
}

fn state(stamp_ns: u64) -> Vec<u8> {
    brake_bag::encode_cdr(&brake_msgs::BrakeState {
        header: brake_msgs::Header {
            stamp: brake_msgs::Time {
                sec: (stamp_ns / 1_000_000_000) as i32,
                nanosec: (stamp_ns % 1_000_000_000) as u32,
            },
            frame_id: "brake".into(),
        },
        ..Default::default()
    })
    .unwrap()
}

fn clock(ns: u64) -> Vec<u8> {
    brake_bag::encode_cdr(&brake_msgs::standard::Clock {
        clock: brake_msgs::Time {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        },
    })
    .unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sim_time_log_times_follow_clock_and_split_files_hold_everything() {
    let dir = crate::common::scratch("simtime");
    let bag = dir.join("sim");
    let cfg = RecorderConfig {
        output: bag.display().to_string(),
        // 0.2 s of sim time per file: 1 s of sim time gives 5 files.
        max_bag_duration: 0.2,
        ..Default::default()
    };
    let (_utx, urx) = tokio::sync::watch::channel(cfg.clone());
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel::<()>();
    let io = RecorderIo {
        topics: topics(),
        connect: Box::new(move |feed| {
            std::thread::spawn(move || {
                // Two samples before any /clock: stamped with their own time.
                feed.offer(1, 7_000, state(7_000));
                feed.offer(1, 8_000, state(8_000));
                // 1 s of sim time at 1 kHz, starting at 100 s; each step: /clock, then a
                // BrakeState stamped 1 us earlier.
                for k in 0..1000u64 {
                    let t = 100_000_000_000 + k * 1_000_000;
                    feed.set_clock(t);
                    feed.offer(0, t, clock(t));
                    feed.offer(1, t - 1000, state(t - 1000));
                }
                let _ = stop_tx.send(());
            });
            Ok(())
        }),
        updates: urx,
        stop: Box::pin(async move {
            let _ = stop_rx.await;
        }),
        sim_time: true,
        // A wall clock far from the sim clock, so a wrong stamp shows.
        wall_clock: || 42,
    };
    let summary = tokio::time::timeout(Duration::from_secs(60), run(cfg, io))
        .await
        .expect("run hung")
        .expect("run failed");
    let total = summary.total();
    assert_eq!(
        (total.received, total.written, total.dropped),
        (2002, 2002, 0)
    );
    assert!(summary.files.len() >= 5, "{:?}", summary.files);
    let mut all = Vec::new();
    for f in &summary.files {
        assert!(f.duration_ns < 200_000_000, "{f:?}");
        let bytes = std::fs::read(bag.join(&f.path)).unwrap();
        // every file is complete and declares both channels
        let s = mcap::Summary::read(&bytes).unwrap().unwrap();
        assert_eq!(s.channels.len(), 2);
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            all.push((m.channel.topic.clone(), m.log_time, m.publish_time));
        }
    }
    assert_eq!(all.len(), 2002);
    assert_eq!(all[0].1, 7_000, "before the first /clock: the source stamp");
    assert_eq!(all[1].1, 8_000);
    for (topic, log_time, publish_time) in &all[2..] {
        assert!(*log_time >= 100_000_000_000, "{topic}: {log_time}");
        if topic == "/clock" {
            assert_eq!(log_time, publish_time);
        } else {
            // the latest /clock, not the wall clock (42) and not the stamp
            assert_eq!(*log_time, publish_time + 1000);
        }
    }
    let yaml = std::fs::read_to_string(bag.join("metadata.yaml")).unwrap();
    assert!(yaml.contains("  message_count: 2002\n"), "{yaml}");
    assert_eq!(yaml.matches("- path: sim_").count(), summary.files.len());
}
