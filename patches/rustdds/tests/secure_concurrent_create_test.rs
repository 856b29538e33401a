//! Patched (brake suite, PATCHES.md): with DDS Security on, creating a topic locks the
//! participant and then the security plugins; creating a DataReader or DataWriter
//! locked the plugins and then, to read the domain id, the participant. Two threads
//! doing both at once (ros2-client creates topics on one task while another creates
//! its discovery-info reader) deadlocked the participant for good: every later call
//! and its event loop waited for ever. Here one thread creates topics and another
//! endpoints, many times; both must finish.
#![cfg(feature = "security")]

use std::{
  sync::mpsc,
  time::{Duration, Instant},
};

use rustdds::{
  DomainParticipantBuilder, DomainParticipantSecurityConfigFiles, QosPolicyBuilder, TopicKind,
};
use serde::{Deserialize, Serialize};

#[derive(Serialize, Deserialize, Debug, Clone, PartialEq)]
struct Sample {
  seq: u32,
}

#[derive(Clone, Copy, Debug)]
enum Endpoint {
  Reader,
  Writer,
}

/// One thread creates the topic `ROUNDS` times while another creates `ROUNDS / 2`
/// endpoints of `kind` on it; both must finish within 30 s. Only one kind per
/// participant: readers and writers of one topic in one participant all match each
/// other, and the key exchanges of 150 x 150 matches fill the bounded command
/// channels between the event loop and discovery (a different limit, see PATCHES.md).
fn create_at_once(kind: Endpoint) {
  let dir = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/examples/security_configuration_files"
  );
  // The example permissions grant domain 0 and the topic "Square" only.
  let participant = DomainParticipantBuilder::new(0)
    .builtin_security(
      DomainParticipantSecurityConfigFiles::with_ros_default_names(dir, "password123".to_string()),
    )
    .build()
    .unwrap();
  let qos = QosPolicyBuilder::new().build();
  let topic = participant
    .create_topic(
      "Square".to_string(),
      "Sample".to_string(),
      &qos,
      TopicKind::NoKey,
    )
    .unwrap();
  let subscriber = participant.create_subscriber(&qos).unwrap();
  let publisher = participant.create_publisher(&qos).unwrap();

  const ROUNDS: usize = 200;
  let (done_tx, done_rx) = mpsc::channel();
  let topics = {
    let participant = participant.clone();
    let qos = qos.clone();
    let done = done_tx.clone();
    std::thread::spawn(move || {
      for _ in 0..ROUNDS {
        participant
          .create_topic(
            "Square".to_string(),
            "Sample".to_string(),
            &qos,
            TopicKind::NoKey,
          )
          .unwrap();
      }
      done.send("topics").unwrap();
    })
  };
  let endpoints = {
    let topic = topic.clone();
    let done = done_tx;
    std::thread::spawn(move || {
      // Keep them, so that each round creates a new endpoint. A creation may fail
      // when the event loop's command channel is full ("sending on a full channel"):
      // that is an error returned, not a hang, and is retried after a pause.
      let mut readers = Vec::new();
      let mut writers = Vec::new();
      let mut refused = 0;
      while readers.len() + writers.len() < ROUNDS / 2 {
        let created = match kind {
          Endpoint::Reader => subscriber
            .create_datareader_no_key_cdr::<Sample>(&topic, None)
            .map(|r| readers.push(r))
            .is_ok(),
          Endpoint::Writer => publisher
            .create_datawriter_no_key_cdr::<Sample>(&topic, None)
            .map(|w| writers.push(w))
            .is_ok(),
        };
        if !created {
          refused += 1;
          std::thread::sleep(Duration::from_millis(10));
        }
      }
      println!("{kind:?}: {} created, {refused} refused first", ROUNDS / 2);
      done.send("endpoints").unwrap();
    })
  };
  let deadline = Instant::now() + Duration::from_secs(30);
  let mut finished = Vec::new();
  while finished.len() < 2 {
    let left = deadline.saturating_duration_since(Instant::now());
    match done_rx.recv_timeout(left) {
      Ok(who) => finished.push(who),
      Err(_) => panic!(
        "deadlock creating {kind:?}s: after 30 s only {finished:?} of the topic and endpoint \
         threads finished"
      ),
    }
  }
  topics.join().unwrap();
  endpoints.join().unwrap();
}

// Fixed, each half finishes in about 1 s (debug build); the released code hung in the
// reader half (checked). One test, so the two participants do not run at once.
#[test]
fn creating_topics_and_endpoints_at_once_does_not_deadlock() {
  create_at_once(Endpoint::Reader);
  create_at_once(Endpoint::Writer);
}
