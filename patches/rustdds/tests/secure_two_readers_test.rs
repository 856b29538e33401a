//! Patched (brake suite, PATCHES.md): two secured participants, one reliable writer
//! in the first, three readers of its topic in the second (two reliable, then one
//! best-effort, as a ROS node's own `/clock` reader sits beside ros2-client's), samples
//! whose CDR length is not a multiple of 4 (so the DATA submessage pads the encrypted
//! payload). Every sample must reach every reader and both reliable readers must
//! acknowledge. On the released crate the key exchange of the second and third reader
//! was skipped (it was keyed by the remote writer alone, so the writer could not
//! decode their ACKNACKs), a protected DATA went to the first approved reader only
//! (the best-effort reader, which nothing repairs, got none), and a padded encrypted
//! payload failed its MAC.
#![cfg(feature = "security")]

use std::time::{Duration, Instant};

use rustdds::{
  policy, DomainParticipant, DomainParticipantBuilder, DomainParticipantSecurityConfigFiles,
  QosPolicies, QosPolicyBuilder, TopicKind,
};
use serde::{Deserialize, Serialize};

// 4 (encapsulation) + 4 + 1 = 9 bytes of CDR: three bytes of submessage padding.
#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
struct Odd {
  seq: u32,
  flag: u8,
}

fn secured(domain_id: u16) -> DomainParticipant {
  let dir = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/examples/security_configuration_files"
  );
  DomainParticipantBuilder::new(domain_id)
    .builtin_security(
      DomainParticipantSecurityConfigFiles::with_ros_default_names(dir, "password123".to_string()),
    )
    .build()
    .unwrap()
}

fn qos() -> QosPolicies {
  QosPolicyBuilder::new()
    .reliability(policy::Reliability::Reliable {
      max_blocking_time: rustdds::Duration::from_secs(1),
    })
    .durability(policy::Durability::Volatile)
    .history(policy::History::KeepAll)
    .build()
}

fn best_effort() -> QosPolicies {
  QosPolicyBuilder::new()
    .reliability(policy::Reliability::BestEffort)
    .durability(policy::Durability::Volatile)
    .history(policy::History::KeepAll)
    .build()
}

#[test]
fn every_secured_reader_of_one_writer_gets_every_padded_sample() {
  // The example permissions grant domain 0 only; this binary holds no other test.
  let domain_id = 0;
  // "Square" is the topic the example governance protects (ENCRYPT data and
  // metadata) and the example permissions grant.
  let topic_name = "Square".to_string();
  let type_name = "Odd".to_string();

  let writer_participant = secured(domain_id);
  let topic = writer_participant
    .create_topic(
      topic_name.clone(),
      type_name.clone(),
      &qos(),
      TopicKind::NoKey,
    )
    .unwrap();
  let writer = writer_participant
    .create_publisher(&qos())
    .unwrap()
    .create_datawriter_no_key_cdr::<Odd>(&topic, None)
    .unwrap();

  let reader_participant = secured(domain_id);
  let topic = reader_participant
    .create_topic(topic_name, type_name, &qos(), TopicKind::NoKey)
    .unwrap();
  let subscriber = reader_participant.create_subscriber(&qos()).unwrap();
  // Created in this order, so the best-effort reader has the highest entity id and
  // comes last among the candidate readers of a DATA addressed to no reader.
  let mut readers = [
    subscriber
      .create_datareader_no_key_cdr::<Odd>(&topic, None)
      .unwrap(),
    subscriber
      .create_datareader_no_key_cdr::<Odd>(&topic, None)
      .unwrap(),
    subscriber
      .create_datareader_no_key_cdr::<Odd>(&topic, Some(best_effort()))
      .unwrap(),
  ];

  // Authentication, key exchange and matching take a few seconds: probe (flag 0)
  // until both readers have one, then the samples under test (flag 1).
  let mut probed = [false; 3];
  let deadline = Instant::now() + Duration::from_secs(30);
  let mut probe = 0;
  while probed.contains(&false) {
    assert!(
      Instant::now() < deadline,
      "the secured readers got no probe in 30 s: {probed:?}"
    );
    writer
      .write(
        Odd {
          seq: probe,
          flag: 0,
        },
        None,
      )
      .unwrap();
    probe += 1;
    std::thread::sleep(Duration::from_millis(200));
    for (reader, done) in readers.iter_mut().zip(probed.iter_mut()) {
      while let Ok(Some(_)) = reader.take_next_sample() {
        *done = true;
      }
    }
  }

  const N: u32 = 20;
  for seq in 0..N {
    writer.write(Odd { seq, flag: 1 }, None).unwrap();
  }

  let mut received: [Vec<u32>; 3] = Default::default();
  let deadline = Instant::now() + Duration::from_secs(20);
  while received.iter().any(|r| r.len() < N as usize) && Instant::now() < deadline {
    for (reader, got) in readers.iter_mut().zip(received.iter_mut()) {
      while let Ok(Some(sample)) = reader.take_next_sample() {
        let value = sample.into_value();
        if value.flag == 1 {
          got.push(value.seq);
        }
      }
    }
    std::thread::sleep(Duration::from_millis(20));
  }
  assert!(
    matches!(
      writer.wait_for_acknowledgments(Duration::from_secs(10)),
      Ok(true)
    ),
    "the reliable readers did not acknowledge every sample"
  );
  for (i, got) in received.iter().enumerate() {
    assert_eq!(
      got,
      &(0..N).collect::<Vec<_>>(),
      "secured reader {i} did not get every sample in order"
    );
  }
}
