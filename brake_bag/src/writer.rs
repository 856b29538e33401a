//! Writing a bag directory: `<name>_0.mcap`, `<name>_1.mcap`, ... plus `metadata.yaml`.
//!
//! Chunks are compressed with zstd (default), lz4 or not at all — MCAP's internal chunk
//! compression, which rosbag2 treats as a storage option: `metadata.yaml` keeps
//! `compression_format: ""` and `compression_mode: ""` (its own file/message compression is
//! not used). The writer closes a chunk itself once it holds `chunk_size` bytes and hands it
//! to the operating system at once, so a killed process leaves every complete chunk on disk.
//! Split options start the next file, a complete MCAP with every schema and channel declared
//! again, once the current one reaches a size or spans a duration.
//!
//! A storage error (ENOSPC, EACCES, EIO...) is returned as [`BagError::Io`] naming the file;
//! after it the writer refuses further messages, and [`BagWriter::close`] cuts the broken
//! file back to its last complete chunk and gives it a footer, so the file stays readable
//! with everything that reached the disk before the error.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

pub use crate::error::BagError;
pub use crate::metadata::{BagFile, RELIABLE_VOLATILE_10};
pub use crate::options::{Compression, InvalidOption, WriterOptions};

use crate::metadata::{Metadata, TopicEntry};
use std::io::ErrorKind;

/// Per-topic counts of a finished bag.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BagSummary {
    pub path: PathBuf,
    /// topic -> (type, messages written)
    pub topics: BTreeMap<String, (String, u64)>,
    pub start_ns: u64,
    pub end_ns: u64,
}

/// What [`BagWriter::close`] leaves behind.
#[derive(Debug)]
pub struct Closed {
    pub summary: BagSummary,
    pub files: Vec<BagFile>,
    /// The storage error that stopped writing, if any; `summary` then counts only the
    /// messages that are in the files (those in complete chunks before the error).
    pub error: Option<BagError>,
}

/// A topic added with [`BagWriter::add_topic_id`]; writing through it skips the name lookup.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct TopicId(pub usize);

/// The file as written so far; the position is shared so the writer can see it while the
/// mcap writer owns the file.
struct CountingFile {
    file: File,
    pos: Arc<AtomicU64>,
}

impl Write for CountingFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.file.write(buf)?;
        self.pos.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.file.flush()
    }
}

impl Seek for CountingFile {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        let p = self.file.seek(to)?;
        self.pos.store(p, Ordering::Relaxed);
        Ok(p)
    }
}

type Mcap = mcap::Writer<BufWriter<CountingFile>>;

struct Topic {
    name: String,
    ty: String,
    qos: String,
    schema: String,
    /// Channel id in the open file.
    channel: u16,
    /// Messages accepted (including those in the open chunk).
    written: u64,
    /// Messages in complete chunks on disk.
    durable: u64,
}

struct OpenFile {
    mcap: Mcap,
    path: PathBuf,
    pos: Arc<AtomicU64>,
    /// File offset just after the last complete chunk (or the header).
    good_end: u64,
    /// Uncompressed bytes in the open chunk.
    pending: u64,
    stats: BagFile,
    /// `stats` as of the last complete chunk.
    durable: BagFile,
}

impl OpenFile {
    fn size_estimate(&self) -> u64 {
        self.pos.load(Ordering::Relaxed) + self.pending
    }
}

/// Bytes of a Message record besides its data: opcode, length, channel, sequence, times.
const MESSAGE_RECORD_OVERHEAD: u64 = 1 + 8 + 2 + 4 + 8 + 8;

/// Space held on disk for the footer a broken file gets after a storage error [bytes],
/// as a file of its own in the bag directory (deleted just before that footer is written,
/// and when the bag is closed). Cutting the file back to its last complete chunk frees no
/// block when the chunk that failed had not reached the disk yet, and the footer's 50
/// bytes need a new block whenever they cross a block boundary: two 4 KiB blocks cover
/// that on any block size up to 8 KiB.
const FOOTER_RESERVE_BYTES: usize = 8192;
const FOOTER_RESERVE_FILE: &str = ".footer_reserve";

/// DataEnd (CRC 0 = not computed), Footer without summary section, closing magic.
fn bare_footer() -> Vec<u8> {
    let mut b = Vec::with_capacity(9 + 4 + 9 + 20 + 8);
    b.push(0x0F);
    b.extend_from_slice(&4u64.to_le_bytes());
    b.extend_from_slice(&0u32.to_le_bytes());
    b.push(0x02);
    b.extend_from_slice(&20u64.to_le_bytes());
    b.extend_from_slice(&0u64.to_le_bytes());
    b.extend_from_slice(&0u64.to_le_bytes());
    b.extend_from_slice(&0u32.to_le_bytes());
    b.extend_from_slice(mcap::MAGIC);
    b
}

pub struct BagWriter {
    dir: PathBuf,
    base: String,
    opts: WriterOptions,
    topics: Vec<Topic>,
    index: HashMap<String, usize>,
    open: Option<OpenFile>,
    files: Vec<BagFile>,
    sequence: u32,
    bounds: Option<(u64, u64)>,
    /// The storage error that stopped writing: (file, kind, message). Kept as parts
    /// because `io::Error` is not `Clone` and every later call reports it again.
    failed: Option<(PathBuf, ErrorKind, String)>,
    closed: bool,
    /// Bytes `metadata.yaml` occupies on disk, held so the final one fits on a full disk.
    meta_reserved: u64,
    /// (topics, files) when the reservation was last checked.
    meta_key: (usize, usize),
    /// The file a split closed, its `sync_data` running on a thread of its own: waiting
    /// for the disk there stalled the writer (and the queue of a recorder behind it) at
    /// every split. Joined at the next split and when the bag closes, where its error is
    /// reported.
    syncing: Option<(PathBuf, std::thread::JoinHandle<std::io::Result<()>>)>,
}

fn io(path: &Path, e: std::io::Error) -> BagError {
    BagError::io(path, e)
}

/// An mcap error on `path`: I/O failures become [`BagError::Io`] naming the file.
fn mcap_err(path: &Path, e: mcap::McapError) -> BagError {
    match e {
        mcap::McapError::Io(e) => io(path, e),
        other => BagError::Mcap(format!("{}: {other}", path.display())),
    }
}

impl BagWriter {
    /// Creates the bag directory `dir` (must not exist yet) and its first MCAP file, with
    /// the default options (zstd chunks of 1 MiB, no split).
    pub fn create(dir: &Path) -> Result<Self, BagError> {
        Self::create_with(dir, &WriterOptions::default())
    }

    /// Creates the bag directory `dir` (must not exist yet) and its first MCAP file.
    pub fn create_with(dir: &Path, opts: &WriterOptions) -> Result<Self, BagError> {
        opts.validate()?;
        if dir.exists() {
            return Err(BagError::io_msg(
                dir,
                ErrorKind::AlreadyExists,
                "already exists; choose a new bag directory".into(),
            ));
        }
        std::fs::create_dir_all(dir).map_err(|e| io(dir, e))?;
        let base = dir
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_else(|| "bag".into());
        let mut w = Self {
            dir: dir.to_path_buf(),
            base,
            opts: opts.clone(),
            topics: Vec::new(),
            index: HashMap::new(),
            open: None,
            files: Vec::new(),
            sequence: 0,
            bounds: None,
            failed: None,
            closed: false,
            meta_reserved: 0,
            meta_key: (usize::MAX, 0),
            syncing: None,
        };
        w.open_next()?;
        w.reserve_metadata()?;
        let reserve = w.dir.join(FOOTER_RESERVE_FILE);
        std::fs::write(&reserve, vec![0u8; FOOTER_RESERVE_BYTES]).map_err(|e| io(&reserve, e))?;
        Ok(w)
    }

    /// The bag directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Files finished so far (the open one is not listed yet).
    pub fn files(&self) -> &[BagFile] {
        &self.files
    }

    /// Path of the file being written.
    pub fn current_file(&self) -> Option<&Path> {
        self.open.as_ref().map(|o| o.path.as_path())
    }

    /// The storage error that stopped this writer, if any.
    pub fn failure(&self) -> Option<BagError> {
        self.failed
            .as_ref()
            .map(|(p, k, m)| BagError::io_msg(p, *k, m.clone()))
    }

    fn check_failed(&self) -> Result<(), BagError> {
        match &self.failed {
            Some((p, k, m)) => Err(BagError::io_msg(
                p,
                *k,
                format!("the bag stopped after an earlier error: {m}"),
            )),
            None => Ok(()),
        }
    }

    fn fail(&mut self, e: BagError) -> BagError {
        if self.failed.is_none() {
            self.failed = Some(match &e {
                BagError::Io { path, source } => (path.clone(), source.kind(), source.to_string()),
                other => (
                    self.current_file()
                        .map(Path::to_path_buf)
                        .unwrap_or_else(|| self.dir.clone()),
                    ErrorKind::Other,
                    other.to_string(),
                ),
            });
        }
        e
    }

    /// Opens `<name>_<k>.mcap` and declares every topic added so far in it.
    fn open_next(&mut self) -> Result<(), BagError> {
        let name = format!("{}_{}.mcap", self.base, self.files.len());
        let path = self.dir.join(&name);
        let file = File::create(&path).map_err(|e| io(&path, e))?;
        let pos = Arc::new(AtomicU64::new(0));
        let sink = BufWriter::with_capacity(
            64 << 10,
            CountingFile {
                file,
                pos: pos.clone(),
            },
        );
        let mcap = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("brake_bag ", env!("CARGO_PKG_VERSION")))
            .compression(self.opts.compression.to_mcap())
            // The writer closes chunks itself (see `write`), so it knows when one is on disk.
            .chunk_size(None)
            .compression_threads(0)
            .create(sink)
            .map_err(|e| mcap_err(&path, e))?;
        let mut open = OpenFile {
            mcap,
            path: path.clone(),
            pos,
            good_end: 0,
            pending: 0,
            stats: BagFile {
                path: name.clone(),
                ..Default::default()
            },
            durable: BagFile {
                path: name,
                ..Default::default()
            },
        };
        open.mcap.flush().map_err(|e| mcap_err(&path, e))?;
        open.good_end = open.pos.load(Ordering::Relaxed);
        for t in &mut self.topics {
            t.channel = declare(&mut open.mcap, &path, t)?;
        }
        self.open = Some(open);
        Ok(())
    }

    /// Adds a topic of ROS type `ty` (`pkg/msg/Type`) with the given offered QoS YAML.
    /// Adding a topic again is a no-op.
    pub fn add_topic(&mut self, topic: &str, ty: &str, qos_yaml: &str) -> Result<(), BagError> {
        self.add_topic_id(topic, ty, qos_yaml).map(|_| ())
    }

    /// [`add_topic`](Self::add_topic), returning the handle [`write_id`](Self::write_id) takes.
    pub fn add_topic_id(
        &mut self,
        topic: &str,
        ty: &str,
        qos_yaml: &str,
    ) -> Result<TopicId, BagError> {
        if let Some(&i) = self.index.get(topic) {
            return Ok(TopicId(i));
        }
        self.check_failed()?;
        let schema =
            crate::schema::ros2msg(ty).ok_or_else(|| BagError::UnknownType(ty.to_string()))?;
        let mut t = Topic {
            name: topic.to_string(),
            ty: ty.to_string(),
            qos: qos_yaml.to_string(),
            schema,
            channel: 0,
            written: 0,
            durable: 0,
        };
        let Some(open) = self.open.as_mut() else {
            return Err(closed_err(&self.dir));
        };
        let path = open.path.clone();
        match declare(&mut open.mcap, &path, &t) {
            Ok(c) => t.channel = c,
            Err(e) => return Err(self.fail(e)),
        }
        let i = self.topics.len();
        self.topics.push(t);
        self.index.insert(topic.to_string(), i);
        Ok(TopicId(i))
    }

    /// The handle of a topic added before.
    pub fn topic_id(&self, topic: &str) -> Option<TopicId> {
        self.index.get(topic).copied().map(TopicId)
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
        let id = self
            .topic_id(topic)
            .ok_or_else(|| BagError::UnknownTopic(topic.to_string()))?;
        self.write_id(id, log_time, publish_time, cdr)
    }

    /// [`write`](Self::write) by topic handle.
    pub fn write_id(
        &mut self,
        id: TopicId,
        log_time: u64,
        publish_time: u64,
        cdr: &[u8],
    ) -> Result<(), BagError> {
        self.check_failed()?;
        if id.0 >= self.topics.len() {
            return Err(BagError::UnknownTopic(format!("#{}", id.0)));
        }
        if self.split_due(log_time) {
            if let Err(e) = self.rotate() {
                return Err(self.fail(e));
            }
        }
        let Some(open) = self.open.as_mut() else {
            return Err(closed_err(&self.dir));
        };
        let t = &mut self.topics[id.0];
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: t.channel,
            sequence: self.sequence,
            log_time,
            publish_time,
        };
        if let Err(e) = open.mcap.write_to_known_channel(&header, cdr) {
            let e = mcap_err(&open.path, e);
            return Err(self.fail(e));
        }
        t.written += 1;
        let s = &mut open.stats;
        if s.message_count == 0 {
            s.start_ns = log_time;
            s.duration_ns = 0;
        } else {
            let end = (s.start_ns + s.duration_ns).max(log_time);
            s.start_ns = s.start_ns.min(log_time);
            s.duration_ns = end - s.start_ns;
        }
        s.message_count += 1;
        self.bounds = Some(self.bounds.map_or((log_time, log_time), |(a, b)| {
            (a.min(log_time), b.max(log_time))
        }));
        open.pending += MESSAGE_RECORD_OVERHEAD + cdr.len() as u64;
        if open.pending >= self.opts.chunk_size {
            self.flush()?;
        }
        Ok(())
    }

    fn split_due(&self, log_time: u64) -> bool {
        let Some(open) = &self.open else { return false };
        if open.stats.message_count == 0 {
            return false;
        }
        let by_size = self
            .opts
            .max_file_size
            .is_some_and(|max| open.size_estimate() >= max);
        let by_time = self.opts.max_file_duration.is_some_and(|d| {
            log_time.saturating_sub(open.stats.start_ns)
                >= d.as_nanos().min(u64::MAX as u128) as u64
        });
        by_size || by_time
    }

    /// Finishes the open file and starts the next one.
    fn rotate(&mut self) -> Result<(), BagError> {
        self.wait_synced()?;
        self.finish_open(true)?;
        self.open_next()?;
        self.reserve_metadata()
    }

    /// Waits for the sync of the file the last split closed.
    fn wait_synced(&mut self) -> Result<(), BagError> {
        let Some((path, t)) = self.syncing.take() else {
            return Ok(());
        };
        match t.join() {
            Ok(r) => r.map_err(|e| io(&path, e)),
            Err(_) => Err(BagError::io_msg(
                &path,
                ErrorKind::Other,
                "the thread syncing it panicked".into(),
            )),
        }
    }

    /// Writes the open file's `rosbag2` metadata record, summary and footer, and syncs it:
    /// on a thread of its own when `in_background` (a split; see `syncing`).
    fn finish_open(&mut self, in_background: bool) -> Result<(), BagError> {
        let Some(mut open) = self.open.take() else {
            return Ok(());
        };
        let mut files = self.files.clone();
        files.push(open.stats.clone());
        let path = open.path.clone();
        let yaml = match self.yaml(&files, |t| t.written) {
            Ok(y) => y,
            Err(e) => {
                self.open = Some(open);
                return Err(e);
            }
        };
        let done = (|| {
            let mut meta = BTreeMap::new();
            meta.insert("serialized_metadata".to_string(), yaml);
            open.mcap
                .write_metadata(&mcap::records::Metadata {
                    name: "rosbag2".into(),
                    metadata: meta,
                })
                .map_err(|e| mcap_err(&path, e))?;
            open.mcap.finish().map_err(|e| mcap_err(&path, e))?;
            Ok::<(), BagError>(())
        })();
        if let Err(e) = done {
            self.open = Some(open);
            return Err(e);
        }
        let stats = open.stats.clone();
        let file = open
            .mcap
            .into_inner()
            .into_inner()
            .map_err(|e| io(&path, e.into_error()))?;
        if in_background {
            let f = file.file;
            let t = std::thread::Builder::new()
                .name("bag-sync".into())
                .spawn(move || f.sync_data())
                .map_err(|e| io(&path, e))?;
            self.syncing = Some((path, t));
        } else {
            file.file.sync_data().map_err(|e| io(&path, e))?;
        }
        for t in &mut self.topics {
            t.durable = t.written;
        }
        self.files.push(stats);
        Ok(())
    }

    /// Closes the open chunk and hands it to the operating system, so a crash loses only
    /// what came after.
    pub fn flush(&mut self) -> Result<(), BagError> {
        self.check_failed()?;
        let Some(open) = self.open.as_mut() else {
            return Ok(());
        };
        if let Err(e) = open.mcap.flush() {
            let e = mcap_err(&open.path, e);
            return Err(self.fail(e));
        }
        open.pending = 0;
        open.good_end = open.pos.load(Ordering::Relaxed);
        open.durable = open.stats.clone();
        for t in &mut self.topics {
            t.durable = t.written;
        }
        if let Err(e) = self.reserve_metadata() {
            return Err(self.fail(e));
        }
        Ok(())
    }

    /// Keeps `metadata.yaml` on disk at twice the size the final one needs (a comment pads
    /// it), so writing the final one over it needs no new space even when the disk is full.
    fn reserve_metadata(&mut self) -> Result<(), BagError> {
        let key = (self.topics.len(), self.files.len());
        if key == self.meta_key {
            return Ok(());
        }
        let mut files = self.files.clone();
        files.extend(self.open.as_ref().map(|o| o.durable.clone()));
        let yaml = self.yaml(&files, |t| t.durable)?;
        let need = 2 * yaml.len() as u64 + 4096;
        if need > self.meta_reserved {
            let mut text = yaml;
            text.push_str("# space held for the final metadata ");
            text.push_str(&" ".repeat((need as usize).saturating_sub(text.len() + 1)));
            text.push('\n');
            let path = self.dir.join("metadata.yaml");
            std::fs::write(&path, &text).map_err(|e| io(&path, e))?;
            self.meta_reserved = text.len() as u64;
        }
        self.meta_key = key;
        Ok(())
    }

    /// Writes the final `metadata.yaml`: over the reserved file when it fits (no new disk
    /// space needed), else to a temporary file renamed over it, so it is never left half
    /// written.
    fn write_metadata(&self, yaml: &str) -> Result<(), BagError> {
        let path = self.dir.join("metadata.yaml");
        if (yaml.len() as u64) <= self.meta_reserved {
            let r = (|| {
                let mut f = std::fs::OpenOptions::new().write(true).open(&path)?;
                f.write_all(yaml.as_bytes())?;
                f.set_len(yaml.len() as u64)?;
                f.sync_data()
            })();
            return r.map_err(|e| io(&path, e));
        }
        let tmp = self.dir.join(".metadata.yaml.tmp");
        let r = std::fs::write(&tmp, yaml).and_then(|_| std::fs::rename(&tmp, &path));
        if r.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        r.map_err(|e| io(&path, e))
    }

    /// After a storage error: cuts the open file back to its last complete chunk and ends
    /// it with a footer (no summary section; readers scan it), so what reached the disk
    /// stays readable. Returns how it went.
    fn salvage(&mut self) -> Result<(), String> {
        let Some(open) = self.open.take() else {
            return Ok(());
        };
        let OpenFile {
            mcap,
            path,
            good_end,
            durable,
            ..
        } = open;
        // The held blocks make room for the footer on a full disk.
        let _ = std::fs::remove_file(self.dir.join(FOOTER_RESERVE_FILE));
        // Take the file back without letting the mcap writer or the buffer write more.
        let (counting, _unwritten) = mcap.into_inner().into_parts();
        let mut file = counting.file;
        let r = (|| {
            file.set_len(good_end)?;
            file.seek(SeekFrom::Start(good_end))?;
            file.write_all(&bare_footer())?;
            file.sync_data()
        })();
        self.files.push(durable);
        for t in &mut self.topics {
            t.written = t.durable;
        }
        r.map_err(|e| {
            format!(
                "{}: closing it after the error failed too: {e}",
                path.display()
            )
        })
    }

    fn yaml(&self, files: &[BagFile], count: impl Fn(&Topic) -> u64) -> Result<String, BagError> {
        let topics: Vec<TopicEntry<'_>> = self
            .topics
            .iter()
            .map(|t| TopicEntry {
                name: &t.name,
                type_name: &t.ty,
                qos: &t.qos,
                message_count: count(t),
            })
            .collect();
        Metadata::new(files, &topics).to_yaml()
    }

    /// Finishes the bag: closes the open file (summary, footer) and writes
    /// `metadata.yaml`. After a storage error the files keep what reached the disk and the
    /// error is returned (see [`close`](Self::close) for the counts in that case).
    pub fn finish(self) -> Result<BagSummary, BagError> {
        let c = self.close();
        match c.error {
            Some(e) => Err(e),
            None => Ok(c.summary),
        }
    }

    /// Like [`finish`](Self::finish), but always reports what the bag holds.
    pub fn close(mut self) -> Closed {
        self.close_inner()
    }

    fn close_inner(&mut self) -> Closed {
        self.closed = true;
        let mut error = None;
        let synced = self.wait_synced();
        if self.failed.is_none() {
            if let Err(e) = synced.and_then(|()| self.finish_open(false)) {
                self.fail(e);
            }
        }
        if let Some((path, kind, message)) = self.failed.clone() {
            let mut message = message;
            if let Err(more) = self.salvage() {
                message = format!("{message}; {more}");
            }
            let kept: u64 = self.topics.iter().map(|t| t.durable).sum();
            error = Some(BagError::io_msg(
                &path,
                kind,
                format!("{message} (the bag keeps the {kept} messages written before)"),
            ));
        }
        let _ = std::fs::remove_file(self.dir.join(FOOTER_RESERVE_FILE));
        let files = self.files.clone();
        if let Err(e) = self
            .yaml(&files, |t| t.durable)
            .and_then(|yaml| self.write_metadata(&yaml))
        {
            error.get_or_insert(e);
        }
        let (start, end) = files
            .iter()
            .filter(|f| f.message_count > 0)
            .fold(None, |acc: Option<(u64, u64)>, f| {
                let (a, b) = (f.start_ns, f.start_ns + f.duration_ns);
                Some(acc.map_or((a, b), |(x, y)| (x.min(a), y.max(b))))
            })
            .unwrap_or((0, 0));
        let summary = BagSummary {
            path: self.dir.clone(),
            topics: self
                .topics
                .iter()
                .map(|t| (t.name.clone(), (t.ty.clone(), t.durable)))
                .collect(),
            start_ns: start,
            end_ns: end,
        };
        Closed {
            summary,
            files,
            error,
        }
    }
}

impl Drop for BagWriter {
    /// A writer dropped without `finish` still leaves complete files and `metadata.yaml`.
    fn drop(&mut self) {
        if !self.closed {
            let _ = self.close_inner();
        }
    }
}

fn closed_err(dir: &Path) -> BagError {
    BagError::io_msg(dir, ErrorKind::Other, "the bag is closed".into())
}

/// Declares `t`'s schema and channel in `mcap`; returns the channel id.
fn declare(mcap: &mut Mcap, path: &Path, t: &Topic) -> Result<u16, BagError> {
    let sid = mcap
        .add_schema(&t.ty, "ros2msg", t.schema.as_bytes())
        .map_err(|e| mcap_err(path, e))?;
    let mut meta = BTreeMap::new();
    meta.insert("offered_qos_profiles".to_string(), t.qos.clone());
    meta.insert("topic_type_hash".to_string(), String::new());
    mcap.add_channel(sid, &t.name, "cdr", &meta)
        .map_err(|e| mcap_err(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use brake_msgs::{BrakeState, Header, Time};
    use std::time::Duration;

    fn metadata(dir: &Path) -> crate::metadata::BagInformation {
        let text = std::fs::read_to_string(dir.join("metadata.yaml")).unwrap();
        Metadata::from_yaml(&text)
            .unwrap_or_else(|e| panic!("{e}\n{text}"))
            .rosbag2_bagfile_information
    }

    /// A bag directory that does not exist yet (the writer creates it) inside a temporary
    /// directory removed when the guard drops.
    fn tmp(tag: &str) -> (tempfile::TempDir, PathBuf) {
        let root = tempfile::tempdir().unwrap();
        let d = root.path().join(tag);
        (root, d)
    }

    fn state(k: u32) -> BrakeState {
        BrakeState {
            header: Header {
                stamp: Time { sec: 1, nanosec: k },
                frame_id: "brake".into(),
            },
            supporting_force: 1570.8,
            ..Default::default()
        }
    }

    fn read_all(path: &Path) -> Vec<(String, u64, BrakeState)> {
        let bytes = std::fs::read(path).unwrap();
        mcap::MessageStream::new(&bytes)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                assert_eq!(m.channel.schema.as_ref().unwrap().encoding, "ros2msg");
                (
                    m.channel.topic.clone(),
                    m.log_time,
                    crate::decode_cdr(&m.data).unwrap(),
                )
            })
            .collect()
    }

    #[test]
    fn writes_a_bag_that_reads_back() {
        let (_root, dir) = tmp("basic");
        let mut w = BagWriter::create(&dir).unwrap();
        w.add_topic(
            "/brake/brake_state",
            "brake_msgs/msg/BrakeState",
            RELIABLE_VOLATILE_10,
        )
        .unwrap();
        let m = state(5);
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
        let msgs = read_all(&dir.join(format!(
            "{}_0.mcap",
            dir.file_name().unwrap().to_string_lossy()
        )));
        assert_eq!(msgs.len(), 10);
        assert!(msgs.iter().all(|(_, _, b)| *b == m));
        assert!(std::fs::read_to_string(dir.join("metadata.yaml"))
            .unwrap()
            .contains("message_count: 10"));
    }

    #[test]
    fn every_compression_reads_back_and_names_itself_in_the_chunks() {
        for c in [Compression::None, Compression::Zstd, Compression::Lz4] {
            let (_root, dir) = tmp(c.name());
            let opts = WriterOptions {
                compression: c,
                chunk_size: 4096,
                ..Default::default()
            };
            let mut w = BagWriter::create_with(&dir, &opts).unwrap();
            let id = w
                .add_topic_id("/b", "brake_msgs/msg/BrakeState", RELIABLE_VOLATILE_10)
                .unwrap();
            for k in 0..500u32 {
                w.write_id(id, k as u64, 0, &crate::encode_cdr(&state(k)).unwrap())
                    .unwrap();
            }
            w.finish().unwrap();
            let file = dir.join(format!(
                "{}_0.mcap",
                dir.file_name().unwrap().to_string_lossy()
            ));
            let msgs = read_all(&file);
            assert_eq!(msgs.len(), 500, "{c:?}");
            assert!(msgs.iter().enumerate().all(|(k, m)| m.2 == state(k as u32)));
            let bytes = std::fs::read(&file).unwrap();
            let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
            assert!(summary.chunk_indexes.len() > 5, "{c:?}: small chunks");
            let want = match c {
                Compression::None => "",
                other => other.name(),
            };
            assert!(summary.chunk_indexes.iter().all(|i| i.compression == want));
            let m = metadata(&dir);
            assert_eq!(
                (m.compression_format.as_str(), m.compression_mode.as_str()),
                ("", "")
            );
        }
    }

    #[test]
    fn splits_by_size_and_by_duration_into_complete_files() {
        for (tag, opts) in [
            (
                "size",
                WriterOptions {
                    compression: Compression::None,
                    chunk_size: 4096,
                    max_file_size: Some(32 << 10),
                    ..Default::default()
                },
            ),
            (
                "duration",
                WriterOptions {
                    max_file_duration: Some(Duration::from_millis(250)),
                    ..Default::default()
                },
            ),
        ] {
            let (_root, dir) = tmp(tag);
            let mut w = BagWriter::create_with(&dir, &opts).unwrap();
            w.add_topic("/a", "brake_msgs/msg/BrakeState", RELIABLE_VOLATILE_10)
                .unwrap();
            w.add_topic("/b", "brake_msgs/msg/BrakeState", RELIABLE_VOLATILE_10)
                .unwrap();
            let n = 2000u32;
            for k in 0..n {
                let t = if k % 2 == 0 { "/a" } else { "/b" };
                // 1 ms apart: 2 s in all
                w.write(
                    t,
                    1_000_000_000 + k as u64 * 1_000_000,
                    0,
                    &crate::encode_cdr(&state(k)).unwrap(),
                )
                .unwrap();
            }
            let c = w.close();
            assert!(c.error.is_none());
            assert!(c.files.len() >= 4, "{tag}: {} files", c.files.len());
            let mut all = Vec::new();
            for (i, f) in c.files.iter().enumerate() {
                assert_eq!(
                    f.path,
                    format!("{}_{i}.mcap", dir.file_name().unwrap().to_string_lossy())
                );
                let path = dir.join(&f.path);
                let bytes = std::fs::read(&path).unwrap();
                // complete: summary with both channels declared again
                let s = mcap::Summary::read(&bytes).unwrap().unwrap();
                assert_eq!(s.channels.len(), 2, "{tag} file {i}");
                let msgs = read_all(&path);
                assert_eq!(msgs.len() as u64, f.message_count);
                assert_eq!(msgs[0].1, f.start_ns);
                assert_eq!(msgs.last().unwrap().1 - msgs[0].1, f.duration_ns);
                if tag == "size" && i + 1 < c.files.len() {
                    // may pass the limit by one chunk plus the summary (schemas again, metadata record)
                    assert!(
                        bytes.len() as u64 <= (32 << 10) + 4096 + (12 << 10),
                        "{}",
                        bytes.len()
                    );
                }
                if tag == "duration" {
                    assert!(f.duration_ns < 250_000_000);
                }
                all.extend(msgs);
            }
            assert_eq!(all.len() as u32, n);
            assert!(all.iter().enumerate().all(|(k, m)| m.2 == state(k as u32)));
            let m = metadata(&dir);
            let listed: Vec<(&str, u64)> = m
                .files
                .iter()
                .map(|f| (f.path.as_str(), f.message_count))
                .collect();
            let written: Vec<(&str, u64)> = c
                .files
                .iter()
                .map(|f| (f.path.as_str(), f.message_count))
                .collect();
            assert_eq!(listed, written, "{tag}");
            assert_eq!(m.message_count, n as u64);
            let per_topic: u64 = m
                .topics_with_message_count
                .iter()
                .map(|t| t.message_count)
                .sum();
            assert_eq!(per_topic, n as u64);
        }
    }

    #[test]
    fn bad_options_are_refused_with_their_values() {
        let (_root, dir) = tmp("badopts");
        for (opts, needle) in [
            (
                WriterOptions {
                    chunk_size: 10,
                    ..Default::default()
                },
                "chunk_size` = 10 B",
            ),
            (
                WriterOptions {
                    max_file_size: Some(100),
                    ..Default::default()
                },
                "max_file_size` = 100 B",
            ),
            (
                WriterOptions {
                    max_file_duration: Some(Duration::ZERO),
                    ..Default::default()
                },
                "max_file_duration` = 0 s",
            ),
        ] {
            let e = BagWriter::create_with(&dir, &opts)
                .err()
                .unwrap()
                .to_string();
            assert!(e.contains(needle), "{e}");
            assert!(!dir.exists());
        }
        assert!("gzip".parse::<Compression>().is_err());
        assert_eq!("LZ4".parse::<Compression>().unwrap(), Compression::Lz4);
    }

    #[test]
    fn a_dropped_writer_leaves_a_complete_bag() {
        let (_root, dir) = tmp("drop");
        {
            let mut w = BagWriter::create(&dir).unwrap();
            w.add_topic("/a", "brake_msgs/msg/BrakeState", RELIABLE_VOLATILE_10)
                .unwrap();
            for k in 0..20u32 {
                w.write("/a", k as u64, 0, &crate::encode_cdr(&state(k)).unwrap())
                    .unwrap();
            }
        }
        let file = dir.join(format!(
            "{}_0.mcap",
            dir.file_name().unwrap().to_string_lossy()
        ));
        assert_eq!(read_all(&file).len(), 20);
        let bytes = std::fs::read(&file).unwrap();
        assert!(mcap::Summary::read(&bytes).unwrap().is_some());
        assert!(std::fs::read_to_string(dir.join("metadata.yaml"))
            .unwrap()
            .contains("message_count: 20"));
    }

    #[test]
    fn a_storage_error_at_a_split_names_the_file_and_keeps_the_finished_ones() {
        let (_root, dir) = tmp("split_enospc");
        let opts = WriterOptions {
            compression: Compression::None,
            chunk_size: 4096,
            max_file_size: Some(16 << 10),
            ..Default::default()
        };
        let mut w = BagWriter::create_with(&dir, &opts).unwrap();
        let id = w
            .add_topic_id("/a", "brake_msgs/msg/BrakeState", RELIABLE_VOLATILE_10)
            .unwrap();
        // The next file is /dev/full: every write to it fails with ENOSPC.
        let base = dir.file_name().unwrap().to_string_lossy().to_string();
        let next = dir.join(format!("{base}_1.mcap"));
        std::os::unix::fs::symlink("/dev/full", &next).unwrap();
        let mut err = None;
        let mut ok = 0u64;
        for k in 0..1000u32 {
            match w.write_id(
                id,
                k as u64 * 1000,
                0,
                &crate::encode_cdr(&state(k)).unwrap(),
            ) {
                Ok(()) => ok += 1,
                Err(e) => {
                    err = Some(e);
                    break;
                }
            }
        }
        let err = err.expect("writing into /dev/full must fail");
        // the OS error itself is the source, so callers can tell a full disk by its kind
        match &err {
            BagError::Io { source, .. } => assert_eq!(source.kind(), ErrorKind::StorageFull),
            other => panic!("expected an I/O error, got {other:?}"),
        }
        assert!(std::error::Error::source(&err).is_some());
        let e = err.to_string();
        assert!(
            e.contains("No space left on device") && e.contains(&format!("{base}_1.mcap")),
            "{e}"
        );
        // refused from now on, naming the same cause
        let again = w.write_id(id, 0, 0, &[0, 1, 0, 0]).unwrap_err().to_string();
        assert!(again.contains("No space left on device"), "{again}");
        let c = w.close();
        let closed = c.error.expect("close reports the error").to_string();
        assert!(
            closed.contains(&format!("the bag keeps the {ok} messages")),
            "{closed}"
        );
        assert_eq!(c.files.len(), 1);
        assert_eq!(c.files[0].message_count, ok);
        assert_eq!(read_all(&dir.join(&c.files[0].path)).len() as u64, ok);
        let m = metadata(&dir);
        assert_eq!(m.message_count, ok);
        assert_eq!(m.relative_file_paths, [c.files[0].path.clone()]);
    }
}
