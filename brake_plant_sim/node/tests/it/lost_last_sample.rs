//! A reliable writer that has stopped writing repairs the last sample a reader lost: its
//! periodic HEARTBEAT tells the reader what it lacks, and the reader asks for it. Two
//! participants in the test's own namespace (multicast on loopback, as the network-fault
//! tests have it); the last sample's datagrams (its DATA and the HEARTBEAT piggybacked on
//! it) are dropped by an iptables partition while it is written, and nothing is written
//! after it. This is the repair the lockstep tests under loss rely on for their last
//! steps; that they at times still lack one (docs/fail_safe.md, "A lost last sample") is
//! therefore not this path failing on its own.

use brake_msgs::{Header, SupportingForce, Time};
use brake_node::env::DiscoveryRange;
use brake_node::ros::reliable_qos;
use brake_test_kit::dds::{runtime, spin, test_node};
use brake_test_kit::netfault::{unavailable, Fault, Kind};
use brake_test_kit::netns::rerun_test_in_netns;
use futures::StreamExt;
use ros2_client::{MessageTypeName, Name};
use std::time::{Duration, Instant};

fn sample(k: u32) -> SupportingForce {
    SupportingForce {
        header: Header {
            stamp: Time { sec: 0, nanosec: k },
            frame_id: String::new(),
        },
        force: f64::from(k),
    }
}

#[test]
fn a_lost_last_sample_is_repaired_after_the_writer_stopped_writing() {
    if let Some(why) = unavailable() {
        eprintln!("SKIPPED: network-fault test without iptables: {why}");
        return;
    }
    if !rerun_test_in_netns(
        module_path!(),
        "a_lost_last_sample_is_repaired_after_the_writer_stopped_writing",
    ) {
        return;
    }
    runtime().block_on(async {
        let topic_of = |node: &mut ros2_client::Node| {
            node.create_topic(
                &Name::new("/probe", "last_sample").unwrap(),
                MessageTypeName::new("brake_msgs", "SupportingForce"),
                &reliable_qos(),
            )
            .unwrap()
        };
        let (_wctx, mut wnode) = test_node("last_sample_writer", DiscoveryRange::Subnet);
        let (_rctx, mut rnode) = test_node("last_sample_reader", DiscoveryRange::Subnet);
        // The writer's node spins: its graph knows the reader's match.
        spin(&mut wnode);
        let wt = topic_of(&mut wnode);
        let rt = topic_of(&mut rnode);
        let publisher = wnode
            .create_publisher::<SupportingForce>(&wt, None)
            .unwrap();
        let sub = rnode
            .create_subscription::<SupportingForce>(&rt, None)
            .unwrap();
        let t = Instant::now();
        while publisher.get_subscription_count(&wnode) == 0 && t.elapsed() < Duration::from_secs(20)
        {
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        assert!(
            publisher.get_subscription_count(&wnode) > 0,
            "no match in 20 s"
        );
        let mut stream = Box::pin(sub.async_stream());
        // Ten samples through a healthy link, each received.
        for k in 1..=10u32 {
            publisher.publish(sample(k)).unwrap();
            match tokio::time::timeout(Duration::from_secs(5), stream.next()).await {
                Ok(Some(Ok((m, _)))) => assert_eq!(m.force, f64::from(k)),
                other => panic!("sample {k} of a healthy link: {other:?}"),
            }
        }
        // The last one's datagrams (DATA with its piggybacked HEARTBEAT) are dropped.
        let partition = Fault::apply(&[Kind::Partition]).expect("partition");
        publisher.publish(sample(11)).unwrap();
        tokio::time::sleep(Duration::from_millis(100)).await;
        drop(partition);
        let healed = Instant::now();
        // Nothing more is written: only the writer's periodic HEARTBEAT can bring it.
        match tokio::time::timeout(Duration::from_secs(10), stream.next()).await {
            Ok(Some(Ok((m, _)))) => {
                assert_eq!(m.force, 11.0);
                println!(
                    "the lost last sample arrived {:.0} ms after the link healed",
                    healed.elapsed().as_secs_f64() * 1e3
                );
            }
            other => panic!("the lost last sample never arrived (10 s after the heal): {other:?}"),
        }
    });
}
