//! Turning a bag whose recorder died (SIGKILL, power loss, full disk) back into a complete
//! one. An unfinished MCAP file has no summary or footer, and its last chunk may be cut
//! short; every record before the cut is intact. Recovery reads the files linearly up to the
//! first damaged record and writes those messages into a new, finished bag (schemas,
//! channels, QoS metadata, `metadata.yaml`), leaving the input untouched.

use crate::{BagError, BagWriter};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What recovery kept.
#[derive(Debug, Clone, PartialEq)]
pub struct RecoverReport {
    /// The new bag directory.
    pub output: PathBuf,
    /// Messages kept per topic.
    pub topics: BTreeMap<String, u64>,
    /// Files that were cut short or damaged, with where reading stopped and why.
    pub damaged: Vec<(PathBuf, String)>,
    /// Receive time of the last message kept [ns].
    pub last_log_time: u64,
}

impl RecoverReport {
    pub fn message_count(&self) -> u64 {
        self.topics.values().sum()
    }
}

/// Recovers the bag at `input` (a bag directory or a `.mcap` file) into `output_dir`, which
/// must not exist yet. Files that are not MCAP at all are an error; a file cut anywhere
/// after its header keeps every message before the cut.
pub fn recover(input: &Path, output_dir: &Path) -> Result<RecoverReport, BagError> {
    let files = crate::reader::bag_files(input)?;
    let mut writer = BagWriter::create(output_dir)?;
    let mut report = RecoverReport {
        output: output_dir.to_path_buf(),
        topics: BTreeMap::new(),
        damaged: Vec::new(),
        last_log_time: 0,
    };
    for path in &files {
        let buf = std::fs::read(path).map_err(|e| BagError::io(path, e))?;
        if !buf.starts_with(mcap::MAGIC) {
            return Err(BagError::NotMcap { path: path.clone() });
        }
        for m in crate::reader::stream(std::io::Cursor::new(&buf[..]), true) {
            let m = match m {
                Ok(m) => m,
                Err(e) => {
                    report
                        .damaged
                        .push((path.clone(), format!("stopped reading: {e}")));
                    break;
                }
            };
            let ty = m
                .channel
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default();
            let qos = m
                .channel
                .metadata
                .get("offered_qos_profiles")
                .map(String::as_str)
                .unwrap_or(crate::metadata::RELIABLE_VOLATILE_10);
            writer.add_topic(&m.channel.topic, &ty, qos)?;
            writer.write(&m.channel.topic, m.log_time, m.publish_time, &m.data)?;
            *report.topics.entry(m.channel.topic.clone()).or_default() += 1;
            report.last_log_time = report.last_log_time.max(m.log_time);
        }
        if crate::reader::check(path, &buf).is_err() && report.damaged.iter().all(|d| &d.0 != path)
        {
            report
                .damaged
                .push((path.clone(), "no footer: the file was not finished".into()));
        }
    }
    writer.finish()?;
    Ok(report)
}
