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
        let (file, len) = open_unfinished(path)?;
        let source = std::io::BufReader::with_capacity(1 << 16, std::io::Read::take(&file, len));
        for m in crate::reader::stream(source, true) {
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
        if !ends_with_magic(&file, len) && report.damaged.iter().all(|d| &d.0 != path) {
            report
                .damaged
                .push((path.clone(), "no footer: the file was not finished".into()));
        }
    }
    writer.finish()?;
    Ok(report)
}

/// Opens one file of a bag to recover: a regular file that starts with the MCAP magic.
/// It is streamed, never read whole, so a bag of any size recovers in bounded memory.
fn open_unfinished(path: &Path) -> Result<(std::fs::File, u64), BagError> {
    use std::os::unix::fs::FileExt;
    let file = std::fs::File::open(path).map_err(|e| BagError::io(path, e))?;
    let meta = file.metadata().map_err(|e| BagError::io(path, e))?;
    if !meta.is_file() {
        return Err(BagError::NotABag {
            path: path.to_path_buf(),
            message: "not a regular file".into(),
        });
    }
    let mut head = [0u8; 8];
    if meta.len() < head.len() as u64
        || file.read_exact_at(&mut head, 0).is_err()
        || !head.starts_with(mcap::MAGIC)
    {
        return Err(BagError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    Ok((file, meta.len()))
}

/// A finished MCAP file ends with the magic after its footer.
fn ends_with_magic(file: &std::fs::File, len: u64) -> bool {
    use std::os::unix::fs::FileExt;
    const N: u64 = 8;
    let mut tail = [0u8; N as usize];
    len >= 2 * N && file.read_exact_at(&mut tail, len - N).is_ok() && tail[..] == mcap::MAGIC[..]
}
