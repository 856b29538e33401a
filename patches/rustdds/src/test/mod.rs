pub(crate) mod random_data;
pub(crate) mod shape_type;
pub(crate) mod test_data;
pub(crate) mod test_domain;
pub(crate) mod test_properties;

use std::{env::VarError, thread, time::Duration};

use anyhow::Result;

use self::test_domain::{test_domain_base, test_domain_id};
use crate::{
  policy::{Durability, History, Reliability},
  DomainParticipant, QosPolicyBuilder, Timestamp, TopicKind,
};

#[derive(serde::Serialize, serde::Deserialize, Debug)]
struct TestType;

#[test]
fn timestamp() -> Result<()> {
  let participant = DomainParticipant::new(test_domain_id(0))?;
  let qos = QosPolicyBuilder::new()
    .history(History::KeepAll)
    .reliability(Reliability::Reliable {
      max_blocking_time: Duration::from_secs(0).into(),
    })
    .durability(Durability::TransientLocal)
    .build();
  let p1_topic = participant.create_topic(
    "test".to_string(),
    "TestType".to_string(),
    &qos,
    TopicKind::NoKey,
  )?;
  let writer = participant
    .create_publisher(&qos)?
    .create_datawriter_no_key_cdr::<TestType>(&p1_topic, None)?;
  let participant2 = DomainParticipant::new(test_domain_id(0))?;
  let p2_topic = participant2.create_topic(
    "test".to_string(),
    "TestType".to_string(),
    &qos,
    TopicKind::NoKey,
  )?;
  let mut reader = participant2
    .create_subscriber(&qos)?
    .create_datareader_no_key_cdr::<TestType>(&p2_topic, None)?;
  let timestamp = Timestamp::now();
  writer.write(TestType, Some(timestamp))?;
  thread::sleep(Duration::from_secs(3));
  loop {
    if let Ok(Some(sample)) = reader.take_next_sample() {
      assert_eq!(timestamp, sample.sample_info().source_timestamp().unwrap());
      break;
    }
    thread::sleep(Duration::from_millis(100));
  }
  Ok(())
}

#[test]
fn test_domain_base_parsing() {
  assert_eq!(test_domain_base(Err(VarError::NotPresent)), Ok(0));
  assert_eq!(test_domain_base(Ok(String::new())), Ok(0));
  assert_eq!(test_domain_base(Ok("42".to_string())), Ok(42));
  // 147 + MAX_TEST_DOMAIN_OFFSET = 199, just below the lock-order test's domains.
  assert_eq!(test_domain_base(Ok("147".to_string())), Ok(147));
  for bad in ["148", "180", "65535", "65536", "-1", " 42", "forty-two"] {
    assert!(test_domain_base(Ok(bad.to_string())).is_err(), "{bad:?}");
  }
  assert!(test_domain_base(Err(VarError::NotUnicode("x".into()))).is_err());
}

// Patched (brake suite, PATCHES.md): a reliable SimpleDataReader with a deep History
// does not keep what it took: its topic cache holds about one garbage collection's worth
// (every 64 small samples), not the depth. Released RustDDS kept all 1 000.
#[test]
fn taken_samples_leave_the_readers_topic_cache() -> Result<()> {
  #[derive(serde::Serialize, serde::Deserialize, Debug)]
  struct Count(u32);
  let qos = QosPolicyBuilder::new()
    .history(History::KeepLast { depth: 1000 })
    .reliability(Reliability::Reliable {
      max_blocking_time: Duration::from_secs(1).into(),
    })
    .build();
  let domain = test_domain_id(50);
  let writer_dp = DomainParticipant::new(domain)?;
  let reader_dp = DomainParticipant::new(domain)?;
  let topic = |dp: &DomainParticipant| {
    dp.create_topic(
      "taken_samples".to_string(),
      "Count".to_string(),
      &qos,
      TopicKind::NoKey,
    )
  };
  let writer = writer_dp
    .create_publisher(&qos)?
    .create_datawriter_no_key_cdr::<Count>(&topic(&writer_dp)?, None)?;
  let reader = reader_dp
    .create_subscriber(&qos)?
    .create_simple_datareader_no_key::<Count, crate::CDRDeserializerAdapter<Count>>(
      &topic(&reader_dp)?,
      None,
    )?;
  let start = std::time::Instant::now();
  loop {
    use crate::dds::statusevents::{DataWriterStatus, StatusEvented};
    if let Some(DataWriterStatus::PublicationMatched { .. }) = writer.try_recv_status() {
      break;
    }
    assert!(start.elapsed() < Duration::from_secs(10), "no match");
    thread::sleep(Duration::from_millis(20));
  }
  let (n, mut next) = (640u32, 0u32);
  for i in 0..n {
    writer.write(Count(i), None)?;
    // Taking as they come, as a subscription's stream does.
    while let Some(s) = reader.try_take_one()? {
      assert_eq!(s.into_value().0, next, "in order, none lost");
      next += 1;
    }
  }
  while next < n {
    assert!(
      start.elapsed() < Duration::from_secs(20),
      "took {next} of {n}"
    );
    match reader.try_take_one()? {
      Some(s) => {
        assert_eq!(s.into_value().0, next);
        next += 1;
      }
      None => thread::sleep(Duration::from_millis(5)),
    }
  }
  // Garbage collection runs at every 64th sample received and on the participant's
  // 4 s cache timer; the samples taken after the last insert go at the timer.
  let held = || -> Result<usize> {
    Ok(
      reader_dp
        .dds_cache()
        .read()
        .unwrap()
        .get_existing_topic_cache("taken_samples")?
        .lock()
        .unwrap()
        .change_count(),
    )
  };
  let taken_at = std::time::Instant::now();
  while held()? > 0 && taken_at.elapsed() < Duration::from_secs(10) {
    thread::sleep(Duration::from_millis(100));
  }
  let left = held()?;
  assert_eq!(
    left, 0,
    "{left} of {n} taken samples still in the topic cache"
  );
  Ok(())
}
