//! rosbag2's `metadata.yaml`, version 8 (the layout Humble..Rolling and `rosbags` read),
//! as serde structs: field names and nesting are rosbag2's, so serialising them gives the
//! file and parsing a bag's file gives them back.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

use crate::BagError;

/// The QoS a brake topic is published with, in rosbag2's `offered_qos_profiles` YAML.
pub const RELIABLE_VOLATILE_10: &str = "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: automatic\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n";

/// One file of a bag as `metadata.yaml` lists it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BagFile {
    /// File name relative to the bag directory.
    pub path: String,
    /// Earliest log time [ns since the epoch] (0 with no messages).
    pub start_ns: u64,
    /// Latest minus earliest log time [ns].
    pub duration_ns: u64,
    pub message_count: u64,
}

/// The whole `metadata.yaml`: one top-level key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metadata {
    pub rosbag2_bagfile_information: BagInformation,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BagInformation {
    pub version: u32,
    pub storage_identifier: String,
    pub duration: Duration,
    pub starting_time: StartingTime,
    pub message_count: u64,
    pub topics_with_message_count: Vec<TopicWithCount>,
    /// rosbag2's own file/message compression; MCAP chunk compression is a storage option
    /// to rosbag2, so the writer leaves both empty.
    pub compression_format: String,
    pub compression_mode: String,
    pub relative_file_paths: Vec<String>,
    pub files: Vec<FileInformation>,
    /// Written as null: rosbag2 reads an absent map and null alike.
    pub custom_data: Option<BTreeMap<String, String>>,
    pub ros_distro: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Duration {
    pub nanoseconds: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StartingTime {
    pub nanoseconds_since_epoch: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopicWithCount {
    pub topic_metadata: TopicMetadata,
    pub message_count: u64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TopicMetadata {
    pub name: String,
    #[serde(rename = "type")]
    pub type_name: String,
    pub serialization_format: String,
    /// Version 8 keeps the QoS list as one YAML document inside a string.
    pub offered_qos_profiles: String,
    pub type_description_hash: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileInformation {
    pub path: String,
    pub starting_time: StartingTime,
    pub duration: Duration,
    pub message_count: u64,
}

/// A topic as the metadata lists it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TopicEntry<'a> {
    pub name: &'a str,
    /// ROS type `pkg/msg/Type`.
    pub type_name: &'a str,
    /// `offered_qos_profiles` YAML.
    pub qos: &'a str,
    pub message_count: u64,
}

impl Metadata {
    /// rosbag2 version 8 metadata for `files` and `topics`; the bag spans from the
    /// earliest to the latest message of the files that hold any.
    pub fn new(files: &[BagFile], topics: &[TopicEntry<'_>]) -> Self {
        let with_msgs = files.iter().filter(|f| f.message_count > 0);
        let start = with_msgs.clone().map(|f| f.start_ns).min().unwrap_or(0);
        let end = with_msgs
            .map(|f| f.start_ns + f.duration_ns)
            .max()
            .unwrap_or(0);
        Self {
            rosbag2_bagfile_information: BagInformation {
                version: 8,
                storage_identifier: "mcap".into(),
                duration: Duration {
                    nanoseconds: end.saturating_sub(start),
                },
                starting_time: StartingTime {
                    nanoseconds_since_epoch: start,
                },
                message_count: files.iter().map(|f| f.message_count).sum(),
                topics_with_message_count: topics
                    .iter()
                    .map(|t| TopicWithCount {
                        topic_metadata: TopicMetadata {
                            name: t.name.into(),
                            type_name: t.type_name.into(),
                            serialization_format: "cdr".into(),
                            offered_qos_profiles: t.qos.into(),
                            type_description_hash: String::new(),
                        },
                        message_count: t.message_count,
                    })
                    .collect(),
                compression_format: String::new(),
                compression_mode: String::new(),
                relative_file_paths: files.iter().map(|f| f.path.clone()).collect(),
                files: files
                    .iter()
                    .map(|f| FileInformation {
                        path: f.path.clone(),
                        starting_time: StartingTime {
                            nanoseconds_since_epoch: f.start_ns,
                        },
                        duration: Duration {
                            nanoseconds: f.duration_ns,
                        },
                        message_count: f.message_count,
                    })
                    .collect(),
                custom_data: None,
                ros_distro: "jazzy".into(),
            },
        }
    }

    pub fn to_yaml(&self) -> Result<String, BagError> {
        serde_yaml_ng::to_string(self).map_err(BagError::Metadata)
    }

    pub fn from_yaml(text: &str) -> Result<Self, BagError> {
        serde_yaml_ng::from_str(text).map_err(BagError::Metadata)
    }
}

/// `metadata.yaml` text for `files` and `topics` (see [`Metadata::new`]).
pub fn bag_metadata_yaml(files: &[BagFile], topics: &[TopicEntry<'_>]) -> Result<String, BagError> {
    Metadata::new(files, topics).to_yaml()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> (Vec<BagFile>, Vec<TopicEntry<'static>>) {
        let files = vec![
            BagFile {
                path: "run_0.mcap".into(),
                start_ns: 2_000,
                duration_ns: 500,
                message_count: 3,
            },
            // an empty file must not pull the start to 0
            BagFile {
                path: "run_1.mcap".into(),
                ..Default::default()
            },
            BagFile {
                path: "run_2.mcap".into(),
                start_ns: 1_000,
                duration_ns: 4_000,
                message_count: 2,
            },
        ];
        let topics = vec![
            TopicEntry {
                name: "/brake/brake_state",
                type_name: "brake_msgs/msg/BrakeState",
                qos: RELIABLE_VOLATILE_10,
                message_count: 4,
            },
            TopicEntry {
                // quotes, a colon and a backslash must survive as data, not YAML syntax
                name: "/odd: \"x\\y\"",
                type_name: "rosgraph_msgs/msg/Clock",
                qos: "- depth: 1\n",
                message_count: 1,
            },
        ];
        (files, topics)
    }

    #[test]
    fn round_trips_and_spans_the_files_with_messages() {
        let (files, topics) = sample();
        let text = bag_metadata_yaml(&files, &topics).unwrap();
        let m = Metadata::from_yaml(&text).unwrap();
        assert_eq!(m, Metadata::new(&files, &topics));
        let i = &m.rosbag2_bagfile_information;
        assert_eq!(i.version, 8);
        assert_eq!(i.storage_identifier, "mcap");
        assert_eq!(i.message_count, 5);
        assert_eq!(i.starting_time.nanoseconds_since_epoch, 1_000);
        // latest end is file 2: 1000 + 4000
        assert_eq!(i.duration.nanoseconds, 4_000);
        assert_eq!(
            i.topics_with_message_count[1].topic_metadata.name,
            "/odd: \"x\\y\""
        );
        assert_eq!(
            i.relative_file_paths,
            ["run_0.mcap", "run_1.mcap", "run_2.mcap"]
        );
        assert_eq!(i.files[2].starting_time.nanoseconds_since_epoch, 1_000);
        assert!(text.starts_with("rosbag2_bagfile_information:\n  version: 8\n"));
        assert!(
            text.contains("  custom_data: null\n  ros_distro: jazzy\n"),
            "{text}"
        );
    }

    #[test]
    fn qos_is_a_string_holding_a_yaml_list() {
        let (files, topics) = sample();
        let text = bag_metadata_yaml(&files, &topics).unwrap();
        // rosbag2 version 8 parses the string a second time: it must be YAML text, not a
        // nested list in the outer document.
        let v: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).unwrap();
        let qos = &v["rosbag2_bagfile_information"]["topics_with_message_count"][0]
            ["topic_metadata"]["offered_qos_profiles"];
        let s = qos.as_str().expect("offered_qos_profiles is a string");
        assert_eq!(s, RELIABLE_VOLATILE_10);
        let inner: serde_yaml_ng::Value = serde_yaml_ng::from_str(s).unwrap();
        assert_eq!(inner[0]["reliability"].as_str(), Some("reliable"));
        assert_eq!(inner[0]["depth"].as_u64(), Some(10));
    }

    #[test]
    fn an_empty_bag_has_empty_lists_and_zero_times() {
        let m = Metadata::new(&[], &[]);
        let text = m.to_yaml().unwrap();
        let back = Metadata::from_yaml(&text).unwrap();
        let i = &back.rosbag2_bagfile_information;
        assert!(i.topics_with_message_count.is_empty() && i.files.is_empty());
        assert_eq!((i.message_count, i.duration.nanoseconds), (0, 0));
    }
}
