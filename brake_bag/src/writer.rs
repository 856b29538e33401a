//! Writing a bag directory: `<name>_0.mcap` plus `metadata.yaml`.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

pub use crate::error::BagError;

/// Per-topic counts of a finished bag.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BagSummary {
    pub path: PathBuf,
    /// topic -> (type, messages written)
    pub topics: BTreeMap<String, (String, u64)>,
    pub start_ns: u64,
    pub end_ns: u64,
}

/// The QoS a brake topic is published with, in rosbag2's `offered_qos_profiles` YAML.
pub const RELIABLE_VOLATILE_10: &str = "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n";

pub struct BagWriter {
    dir: PathBuf,
    file_name: String,
    mcap: mcap::Writer<BufWriter<File>>,
    channels: BTreeMap<String, (u16, String)>,
    counts: BTreeMap<String, u64>,
    sequence: u32,
    bounds: Option<(u64, u64)>,
}

fn io(path: &Path, e: impl std::fmt::Display) -> BagError {
    BagError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

impl BagWriter {
    /// Creates the bag directory `dir` (must not exist yet) and its first MCAP file.
    pub fn create(dir: &Path) -> Result<Self, BagError> {
        if dir.exists() {
            return Err(io(dir, "already exists; choose a new bag directory"));
        }
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        let name = dir
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_else(|| "bag".into());
        let file_name = format!("{name}_0.mcap");
        let path = dir.join(&file_name);
        let file = File::create(&path).map_err(|e| io(&path, e))?;
        let opts = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(1 << 20));
        let mcap = opts
            .create(BufWriter::new(file))
            .map_err(|e| BagError::Mcap(e.to_string()))?;
        Ok(Self {
            dir: dir.to_path_buf(),
            file_name,
            mcap,
            channels: BTreeMap::new(),
            counts: BTreeMap::new(),
            sequence: 0,
            bounds: None,
        })
    }

    /// Adds a topic of ROS type `ty` (`pkg/msg/Type`) with the given offered QoS YAML.
    pub fn add_topic(&mut self, topic: &str, ty: &str, qos_yaml: &str) -> Result<(), BagError> {
        if self.channels.contains_key(topic) {
            return Ok(());
        }
        let schema =
            crate::schema::ros2msg(ty).ok_or_else(|| BagError::UnknownType(ty.to_string()))?;
        let sid = self
            .mcap
            .add_schema(ty, "ros2msg", schema.as_bytes())
            .map_err(|e| BagError::Mcap(e.to_string()))?;
        let mut meta = BTreeMap::new();
        meta.insert("offered_qos_profiles".to_string(), qos_yaml.to_string());
        meta.insert("topic_type_hash".to_string(), String::new());
        let cid = self
            .mcap
            .add_channel(sid, topic, "cdr", &meta)
            .map_err(|e| BagError::Mcap(e.to_string()))?;
        self.channels
            .insert(topic.to_string(), (cid, ty.to_string()));
        self.counts.insert(topic.to_string(), 0);
        Ok(())
    }

    /// Writes one CDR message. `log_time` is the receive time, `publish_time` the source
    /// time, both [ns since the epoch].
    pub fn write(
        &mut self,
        topic: &str,
        log_time: u64,
        publish_time: u64,
        cdr: &[u8],
    ) -> Result<(), BagError> {
        let cid = self
            .channels
            .get(topic)
            .ok_or_else(|| BagError::UnknownTopic(topic.to_string()))?
            .0;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: cid,
            sequence: self.sequence,
            log_time,
            publish_time,
        };
        self.mcap
            .write_to_known_channel(&header, cdr)
            .map_err(|e| BagError::Mcap(e.to_string()))?;
        *self.counts.entry(topic.to_string()).or_default() += 1;
        self.bounds = Some(self.bounds.map_or((log_time, log_time), |(a, b)| {
            (a.min(log_time), b.max(log_time))
        }));
        Ok(())
    }

    /// Closes the open chunk and flushes it to disk, so a crash loses only what came after.
    pub fn flush(&mut self) -> Result<(), BagError> {
        self.mcap.flush().map_err(|e| BagError::Mcap(e.to_string()))
    }

    /// Closes the MCAP file (summary, footer) and writes `metadata.yaml`.
    pub fn finish(mut self) -> Result<BagSummary, BagError> {
        let (start, end) = self.bounds.unwrap_or((0, 0));
        let topics: BTreeMap<String, (String, u64)> = self
            .channels
            .iter()
            .map(|(t, (_, ty))| {
                (
                    t.clone(),
                    (ty.clone(), self.counts.get(t).copied().unwrap_or(0)),
                )
            })
            .collect();
        let yaml = metadata_yaml(&self.file_name, &topics, start, end);
        let mut meta = BTreeMap::new();
        meta.insert("serialized_metadata".to_string(), yaml.clone());
        self.mcap
            .write_metadata(&mcap::records::Metadata {
                name: "rosbag2".into(),
                metadata: meta,
            })
            .map_err(|e| BagError::Mcap(e.to_string()))?;
        self.mcap
            .finish()
            .map_err(|e| BagError::Mcap(e.to_string()))?;
        let path = self.dir.join("metadata.yaml");
        std::fs::write(&path, yaml).map_err(|e| io(&path, e))?;
        Ok(BagSummary {
            path: self.dir.clone(),
            topics,
            start_ns: start,
            end_ns: end,
        })
    }
}

/// rosbag2 `metadata.yaml`, version 8 (QoS as a YAML string), as Humble..Rolling read it.
pub fn metadata_yaml(
    file_name: &str,
    topics: &BTreeMap<String, (String, u64)>,
    start_ns: u64,
    end_ns: u64,
) -> String {
    let total: u64 = topics.values().map(|(_, n)| n).sum();
    let mut s =
        String::from("rosbag2_bagfile_information:\n  version: 8\n  storage_identifier: mcap\n");
    s += &format!(
        "  duration:\n    nanoseconds: {}\n  starting_time:\n    nanoseconds_since_epoch: {}\n",
        end_ns.saturating_sub(start_ns),
        start_ns
    );
    s += &format!("  message_count: {total}\n  topics_with_message_count:\n");
    for (topic, (ty, n)) in topics {
        let qos = RELIABLE_VOLATILE_10
            .replace('\n', "\\n")
            .replace('"', "\\\"");
        s += &format!("    - topic_metadata:\n        name: {topic}\n        type: {ty}\n        serialization_format: cdr\n        offered_qos_profiles: \"{qos}\"\n        type_description_hash: \"\"\n      message_count: {n}\n");
    }
    s += "  compression_format: \"\"\n  compression_mode: \"\"\n  relative_file_paths:\n";
    s += &format!("    - {file_name}\n  files:\n    - path: {file_name}\n      starting_time:\n        nanoseconds_since_epoch: {start_ns}\n      duration:\n        nanoseconds: {}\n      message_count: {total}\n", end_ns.saturating_sub(start_ns));
    s += "  custom_data: ~\n  ros_distro: jazzy\n";
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use brake_msgs::{BrakeState, Header, Time};

    #[test]
    fn writes_a_bag_that_reads_back() {
        let dir = std::env::temp_dir().join(format!("brake_bag_unit_{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut w = BagWriter::create(&dir).unwrap();
        w.add_topic(
            "/brake/brake_state",
            "brake_msgs/msg/BrakeState",
            RELIABLE_VOLATILE_10,
        )
        .unwrap();
        let m = BrakeState {
            header: Header {
                stamp: Time { sec: 1, nanosec: 5 },
                frame_id: "brake".into(),
            },
            supporting_force: 1570.8,
            ..Default::default()
        };
        for k in 0..10u64 {
            w.write(
                "/brake/brake_state",
                1_000 + k,
                900 + k,
                &crate::encode_cdr(&m).unwrap(),
            )
            .unwrap();
        }
        assert!(matches!(
            w.write("/nope", 0, 0, &[]),
            Err(BagError::UnknownTopic(_))
        ));
        let s = w.finish().unwrap();
        assert_eq!(s.topics["/brake/brake_state"].1, 10);
        let bytes = std::fs::read(dir.join(format!(
            "{}_0.mcap",
            dir.file_name().unwrap().to_string_lossy()
        )))
        .unwrap();
        let mut n = 0;
        for msg in mcap::MessageStream::new(&bytes).unwrap() {
            let msg = msg.unwrap();
            let back: BrakeState = crate::decode_cdr(&msg.data).unwrap();
            assert_eq!(back, m);
            assert_eq!(msg.channel.schema.as_ref().unwrap().encoding, "ros2msg");
            n += 1;
        }
        assert_eq!(n, 10);
        assert!(std::fs::read_to_string(dir.join("metadata.yaml"))
            .unwrap()
            .contains("message_count: 10"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
