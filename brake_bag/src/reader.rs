//! Reading a bag: a bag directory (`<name>_0.mcap`, `<name>_1.mcap`, ... in split order) or
//! a bare `.mcap` file. Files are read through ordinary reads, a chunk at a time, so a large
//! bag costs neither RAM nor a mapping. A memory map was faster to write against but a file
//! truncated while mapped (a recorder or a user rewriting it during `brake_bag play`)
//! kills the process with SIGBUS on the next access; a read past the new end just returns
//! end-of-file, which ends the iteration with an error naming the file.
//!
//! Every file is checked when the bag is opened: not MCAP, cut short (no footer: the
//! recorder was killed or the disk filled) and damaged summaries are reported with the path,
//! before anything is decoded. A damaged chunk found while iterating ends the iteration with
//! an error naming the file.

use crate::BagError;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One message of a bag, as recorded.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMessage {
    /// Full topic name, e.g. `/brake/brake_state`.
    pub topic: String,
    /// ROS type, e.g. `brake_msgs/msg/BrakeState`.
    pub type_name: String,
    /// Receive time [ns since the epoch, or since sim-time zero].
    pub log_time: u64,
    /// Source time (the message's header stamp) [ns].
    pub publish_time: u64,
    /// CDR bytes with their 4-byte encapsulation header.
    pub data: Vec<u8>,
}

/// A topic as a bag declares it.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    pub type_name: String,
    /// rosbag2 `offered_qos_profiles` YAML of the channel (may be empty).
    pub offered_qos_profiles: String,
    /// Messages on the topic.
    pub count: u64,
    /// Receive time of the first and last message [ns].
    pub first_ns: u64,
    pub last_ns: u64,
}

impl TopicInfo {
    /// Mean message rate over the topic's own span [Hz]; 0 for fewer than two messages.
    pub fn rate_hz(&self) -> f64 {
        if self.count < 2 || self.last_ns <= self.first_ns {
            return 0.0;
        }
        (self.count - 1) as f64 / ((self.last_ns - self.first_ns) as f64 * 1e-9)
    }
}

/// What `brake_bag info` prints: per topic type, count, span and rate, and the bag's totals.
#[derive(Debug, Clone, PartialEq)]
pub struct BagInfo {
    pub files: Vec<PathBuf>,
    /// Bytes on disk over all files.
    pub size_bytes: u64,
    /// MCAP profile of the first file (`ros2` for rosbag2 bags).
    pub profile: String,
    /// Chunk compression seen (`zstd`, `lz4`, or empty for none).
    pub compression: String,
    pub topics: BTreeMap<String, TopicInfo>,
    /// First and last receive time over all topics [ns].
    pub start_ns: u64,
    pub end_ns: u64,
}

impl BagInfo {
    pub fn message_count(&self) -> u64 {
        self.topics.values().map(|t| t.count).sum()
    }
    /// Bag duration [s].
    pub fn duration_s(&self) -> f64 {
        self.end_ns.saturating_sub(self.start_ns) as f64 * 1e-9
    }
}

struct McapFile {
    path: PathBuf,
    /// Size when the bag was opened [bytes]; reading stops there.
    len: u64,
    /// Read once when the file is checked.
    summary: Option<mcap::Summary>,
    /// Profile of the header record (`ros2` for rosbag2 bags).
    profile: Option<String>,
}

/// An opened, checked bag.
pub struct BagReader {
    files: Vec<McapFile>,
}

const MAGIC: &[u8] = mcap::MAGIC;

fn io_err(path: &Path, e: std::io::Error) -> BagError {
    BagError::io(path, e)
}

/// `<stem>_<N>.mcap` sorts by N, so `_10` comes after `_9`.
fn split_index(p: &Path) -> (u64, String) {
    let stem = p
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let n = stem
        .rsplit_once('_')
        .and_then(|(_, n)| n.parse().ok())
        .unwrap_or(0);
    (n, stem)
}

/// The MCAP files of a bag path: the file itself, or a directory's `*.mcap` in split order.
pub fn bag_files(path: &Path) -> Result<Vec<PathBuf>, BagError> {
    let meta = std::fs::metadata(path).map_err(|e| io_err(path, e))?;
    if meta.is_file() {
        return Ok(vec![path.to_path_buf()]);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .map_err(|e| io_err(path, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap") && p.is_file())
        .collect();
    if files.is_empty() {
        return Err(BagError::NotABag {
            path: path.to_path_buf(),
            message: "the directory holds no .mcap file".into(),
        });
    }
    files.sort_by_key(|p| split_index(p));
    Ok(files)
}

/// Opens one file and checks its magic, footer and summary, reading only its head and the
/// summary section at its end.
fn open_checked(path: &Path) -> Result<McapFile, BagError> {
    use std::os::unix::fs::FileExt;
    let file = std::fs::File::open(path).map_err(|e| io_err(path, e))?;
    let meta = file.metadata().map_err(|e| io_err(path, e))?;
    if !meta.is_file() {
        return Err(BagError::NotABag {
            path: path.to_path_buf(),
            message: "not a regular file".into(),
        });
    }
    let len = meta.len();
    let mut head = vec![0u8; len.min(HEAD_BYTES) as usize];
    file.read_exact_at(&mut head, 0)
        .map_err(|e| io_err(path, e))?;
    if !head.starts_with(MAGIC) {
        return Err(BagError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    let truncated = |message: &str| BagError::Truncated {
        path: path.to_path_buf(),
        len,
        message: message.to_string(),
    };
    let tail_len = (FOOTER_RECORD_LEN + MAGIC.len()) as u64;
    if len < MAGIC.len() as u64 + tail_len {
        return Err(truncated(
            "the file ends without the MCAP footer (recording was cut short)",
        ));
    }
    // The footer check wants start magic, footer record and end magic in one buffer.
    let mut ends = MAGIC.to_vec();
    ends.resize(MAGIC.len() + tail_len as usize, 0);
    file.read_exact_at(&mut ends[MAGIC.len()..], len - tail_len)
        .map_err(|e| io_err(path, e))?;
    if !ends.ends_with(MAGIC) {
        return Err(truncated(
            "the file ends without the MCAP footer (recording was cut short)",
        ));
    }
    mcap::read::footer(&ends).map_err(|e| BagError::Corrupt {
        path: path.to_path_buf(),
        message: format!("footer: {e}"),
    })?;
    let summary = read_summary(&file, len).map_err(|e| BagError::Corrupt {
        path: path.to_path_buf(),
        message: format!("summary section: {e}"),
    })?;
    Ok(McapFile {
        path: path.to_path_buf(),
        len,
        summary,
        profile: header_profile(&head),
    })
}

/// Bytes of a file's start read at open: the magic and the header record with its profile.
const HEAD_BYTES: u64 = 4096;

/// Footer record: opcode, length, summary start, summary offset start, summary CRC.
const FOOTER_RECORD_LEN: usize = 1 + 8 + 8 + 8 + 4;

/// [`mcap::Summary::read`] on a file instead of a buffer: only the summary section is read.
fn read_summary(file: &std::fs::File, len: u64) -> mcap::McapResult<Option<mcap::Summary>> {
    use mcap::sans_io::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
    use std::io::{Read, Seek};
    let mut f = file;
    let mut reader =
        SummaryReader::new_with_options(SummaryReaderOptions::default().with_file_size(len));
    while let Some(event) = reader.next_event() {
        match event? {
            SummaryReadEvent::ReadRequest(n) => {
                let read = f.read(reader.insert(n))?;
                reader.notify_read(read);
            }
            SummaryReadEvent::SeekRequest(to) => {
                let pos = f.seek(to)?;
                reader.notify_seeked(pos);
            }
        }
    }
    Ok(reader.finish())
}

/// The messages of one file of the bag, read from its start up to its length at open. An
/// error names the file; one that shrank meanwhile is reported as truncated with both sizes.
fn file_messages(
    f: &McapFile,
) -> Box<dyn Iterator<Item = Result<mcap::Message<'static>, BagError>>> {
    use std::io::Read;
    let path = f.path.clone();
    let opened_len = f.len;
    let file = match std::fs::File::open(&path) {
        Ok(file) => file,
        Err(e) => return Box::new(std::iter::once(Err(io_err(&path, e)))),
    };
    let source = std::io::BufReader::with_capacity(1 << 16, file.take(opened_len));
    Box::new(stream(source, false).map(move |r| {
        r.map_err(|e| {
            let now = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
            if now < opened_len {
                BagError::Truncated {
                    path: path.clone(),
                    len: now,
                    message: format!(
                        "the file shrank from {opened_len} to {now} bytes while it was read ({e})"
                    ),
                }
            } else {
                corrupt(&path, e)
            }
        })
    }))
}

/// Classifies what is wrong with an MCAP byte buffer, if anything; else its summary
/// section (`None` if the file has none).
pub fn check(path: &Path, buf: &[u8]) -> Result<Option<mcap::Summary>, BagError> {
    if !buf.starts_with(MAGIC) {
        return Err(BagError::NotMcap {
            path: path.to_path_buf(),
        });
    }
    let truncated = |message: &str| BagError::Truncated {
        path: path.to_path_buf(),
        len: buf.len() as u64,
        message: message.to_string(),
    };
    if buf.len() < 2 * MAGIC.len() + 29 || !buf.ends_with(MAGIC) {
        return Err(truncated(
            "the file ends without the MCAP footer (recording was cut short)",
        ));
    }
    mcap::read::footer(buf).map_err(|e| BagError::Corrupt {
        path: path.to_path_buf(),
        message: format!("footer: {e}"),
    })?;
    let summary = mcap::Summary::read(buf).map_err(|e| BagError::Corrupt {
        path: path.to_path_buf(),
        message: format!("summary section: {e}"),
    })?;
    Ok(summary)
}

impl BagReader {
    /// Opens a bag directory or a `.mcap` file and checks every file in it.
    pub fn open(path: &Path) -> Result<Self, BagError> {
        let files = bag_files(path)?
            .iter()
            .map(|p| open_checked(p))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self { files })
    }

    pub fn files(&self) -> Vec<PathBuf> {
        self.files.iter().map(|f| f.path.clone()).collect()
    }

    /// Every message in file order (within a file, the order it was written: receive order).
    /// A damaged chunk yields one error and ends the iteration.
    pub fn messages(&self) -> impl Iterator<Item = Result<BagMessage, BagError>> + '_ {
        let mut failed = false;
        self.files
            .iter()
            .flat_map(file_messages)
            .map(|r| {
                r.map(|m| BagMessage {
                    topic: m.channel.topic.clone(),
                    type_name: m
                        .channel
                        .schema
                        .as_ref()
                        .map(|s| s.name.clone())
                        .unwrap_or_default(),
                    log_time: m.log_time,
                    publish_time: m.publish_time,
                    data: m.data.into_owned(),
                })
            })
            .take_while(move |r| {
                let go = !failed;
                failed |= r.is_err();
                go
            })
    }

    /// Topics, types, counts, spans and rates, from a full pass over the messages (the
    /// summary has no per-topic spans).
    pub fn info(&self) -> Result<BagInfo, BagError> {
        let mut topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
        let mut compression = String::new();
        let mut profile = String::new();
        for (i, f) in self.files.iter().enumerate() {
            if let Some(summary) = &f.summary {
                for ch in summary.channels.values() {
                    topics.entry(ch.topic.clone()).or_insert_with(|| TopicInfo {
                        type_name: ch
                            .schema
                            .as_ref()
                            .map(|s| s.name.clone())
                            .unwrap_or_default(),
                        offered_qos_profiles: ch
                            .metadata
                            .get("offered_qos_profiles")
                            .cloned()
                            .unwrap_or_default(),
                        count: 0,
                        first_ns: u64::MAX,
                        last_ns: 0,
                    });
                }
                if let Some(c) = summary.chunk_indexes.first() {
                    compression.clone_from(&c.compression);
                }
            }
            if i == 0 {
                profile = f.profile.clone().unwrap_or_default();
            }
        }
        for m in self.messages() {
            let m = m?;
            let t = topics.entry(m.topic.clone()).or_insert_with(|| TopicInfo {
                type_name: m.type_name.clone(),
                offered_qos_profiles: String::new(),
                count: 0,
                first_ns: u64::MAX,
                last_ns: 0,
            });
            t.count += 1;
            t.first_ns = t.first_ns.min(m.log_time);
            t.last_ns = t.last_ns.max(m.log_time);
        }
        let start_ns = topics
            .values()
            .filter(|t| t.count > 0)
            .map(|t| t.first_ns)
            .min()
            .unwrap_or(0);
        let end_ns = topics.values().map(|t| t.last_ns).max().unwrap_or(0);
        for t in topics.values_mut().filter(|t| t.count == 0) {
            t.first_ns = 0;
        }
        Ok(BagInfo {
            files: self.files(),
            size_bytes: self.files.iter().map(|f| f.len).sum(),
            profile,
            compression,
            topics,
            start_ns,
            end_ns,
        })
    }
}

/// Largest record or decompressed chunk a reader accepts [bytes]: far above what the
/// recorder writes (1 MiB chunks, 64 KiB messages), low enough that a corrupt length field
/// cannot make the reader allocate without bound.
pub const RECORD_LENGTH_LIMIT: usize = 256 << 20;

/// Streams the messages of one MCAP source, decompressing one chunk at a time and checking
/// each chunk's CRC before yielding from it. `unfinished` accepts a file without its end
/// magic (what a killed writer leaves).
pub(crate) fn stream<R: std::io::Read>(source: R, unfinished: bool) -> mcap::io::MessageReader<R> {
    mcap::io::MessageReader::new_with_options(
        source,
        mcap::sans_io::LinearReaderOptions::default()
            .with_skip_end_magic(unfinished)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(RECORD_LENGTH_LIMIT),
    )
}

fn corrupt(path: &Path, e: mcap::McapError) -> BagError {
    BagError::Corrupt {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The profile string of the header record at the start of `head` (magic, opcode 0x01,
/// u64 record length, u32 string length, string).
fn header_profile(head: &[u8]) -> Option<String> {
    let rec = head.get(MAGIC.len()..)?;
    if *rec.first()? != 0x01 {
        return None;
    }
    let n = u32::from_le_bytes(rec.get(9..13)?.try_into().ok()?) as usize;
    let s = rec.get(13..13usize.checked_add(n)?)?;
    String::from_utf8(s.to_vec()).ok()
}
