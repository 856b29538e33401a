//! Recorder throughput: the recorder's pipeline (the bounded queue and writer thread the
//! DDS pumps feed, here fed by a producer thread that allocates each sample as DDS would)
//! next to the bare `mcap` crate writer and a sequential `std::fs::File` write of the same
//! bytes, in the same run, for BrakeState samples (CDR, ~140 B) and 64 KiB samples.
//!
//! For each size: the bare writer's rate B; the pipeline with the producer flat out (what
//! the writer thread sustains, and what a too-fast source loses); and the pipeline with the
//! producer paced at fixed rates (fractions of B, and 200k/s for small samples), counting
//! drops. Each figure is the median of `BENCH_REPEATS` (default 3) runs. Every run ends
//! with the file finished and `sync_data`, so disk time is included.
//!
//! cargo bench -p brake_recorder --bench recorder_throughput
//! (BENCH_QUICK=1 for a short smoke run; BENCH_DIR=... to choose the disk, default temp.)

use brake_bag::writer::{Compression, WriterOptions, RELIABLE_VOLATILE_10};
use brake_msgs::{BrakeState, Header, Time};
use brake_recorder::pipeline::{Pipeline, PipelineOptions, TopicSpec};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

fn scratch() -> PathBuf {
    let base = std::env::var_os("BENCH_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(std::env::temp_dir);
    base.join(format!("brake_recorder_bench_{}", std::process::id()))
}

fn small_payloads(n: usize) -> Vec<Vec<u8>> {
    // A handful of distinct samples, cycled: values change as in a run.
    (0..n)
        .map(|k| {
            let x = k as f64;
            brake_bag::encode_cdr(&BrakeState {
                header: Header {
                    stamp: Time {
                        sec: 1,
                        nanosec: (k as u32) * 50_000,
                    },
                    frame_id: "brake".into(),
                },
                pressure: 50e5 + x,
                normal_force: 15_700.0 + 0.1 * x,
                friction_force: 5966.0 - 0.01 * x,
                supporting_force: 1570.8 + 0.001 * x,
                brake_torque: 1790.0,
                friction_coefficient: 0.38,
                alpha: 0.1316,
                spool_position: 8.9e-6,
                piston_position: 1.2e-3,
                piston_velocity: 1e-4,
                angular_velocity: 80.0,
                disc_temperature: 320.0 + 1e-3 * x,
                suspension_travel: 0.004,
                arm_length_change: -0.001,
            })
            .expect("encode")
        })
        .collect()
}

fn large_payloads(n: usize) -> Vec<Vec<u8>> {
    // 64 KiB of pseudo-random bytes (incompressible, like a raw sensor blob).
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    (0..n)
        .map(|_| {
            let mut v = vec![0u8; 64 << 10];
            for c in v.chunks_mut(8) {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                c.copy_from_slice(&s.to_le_bytes()[..c.len()]);
            }
            v
        })
        .collect()
}

struct Run {
    secs: f64,
    msgs: u64,
    bytes: u64,
    dropped: u64,
    /// Rate the producer offered at [msg/s] (pipeline runs).
    offered: f64,
}

impl Run {
    fn rate(&self) -> f64 {
        self.msgs as f64 / self.secs
    }
    fn mb_s(&self) -> f64 {
        self.bytes as f64 / self.secs / 1e6
    }
}

fn median(mut v: Vec<Run>) -> Run {
    v.sort_by(|a, b| a.rate().total_cmp(&b.rate()));
    let m = v.len() / 2;
    v.swap_remove(m)
}

fn writer_opts(c: Compression) -> WriterOptions {
    WriterOptions {
        compression: c,
        ..Default::default()
    }
}

/// `n` messages cycling through `payloads`, written as one sequential file.
fn seq_write(dir: &Path, payloads: &[Vec<u8>], n: usize) -> Run {
    let path = dir.join("seq.bin");
    let t0 = Instant::now();
    let mut f = std::fs::File::create(&path).expect("create");
    let mut buf = Vec::with_capacity(1 << 20);
    let mut bytes = 0u64;
    for k in 0..n {
        let p = &payloads[k % payloads.len()];
        buf.extend_from_slice(p);
        bytes += p.len() as u64;
        if buf.len() >= 1 << 20 {
            f.write_all(&buf).expect("write");
            buf.clear();
        }
    }
    f.write_all(&buf).expect("write");
    f.sync_data().expect("sync");
    let secs = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&path);
    Run {
        secs,
        msgs: n as u64,
        bytes,
        dropped: 0,
        offered: 0.0,
    }
}

/// The bare mcap writer with the options the bag writer uses (ros2 profile, 1 MiB chunks).
fn bare_mcap(dir: &Path, payloads: &[Vec<u8>], n: usize, c: Compression) -> Run {
    let path = dir.join("bare.mcap");
    let t0 = Instant::now();
    let file =
        std::io::BufWriter::with_capacity(64 << 10, std::fs::File::create(&path).expect("create"));
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(match c {
            Compression::None => None,
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
        })
        .chunk_size(Some(WriterOptions::DEFAULT_CHUNK_SIZE))
        .compression_threads(0)
        .create(file)
        .expect("mcap");
    let schema = brake_bag::schema::ros2msg("brake_msgs/msg/BrakeState").expect("schema");
    let sid = w
        .add_schema("brake_msgs/msg/BrakeState", "ros2msg", schema.as_bytes())
        .expect("schema");
    let mut meta = std::collections::BTreeMap::new();
    meta.insert(
        "offered_qos_profiles".to_string(),
        RELIABLE_VOLATILE_10.to_string(),
    );
    let cid = w
        .add_channel(sid, "/brake/brake_state", "cdr", &meta)
        .expect("channel");
    let mut bytes = 0u64;
    for k in 0..n {
        let p = &payloads[k % payloads.len()];
        let t = 1_000_000_000 + k as u64 * 1000;
        w.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: cid,
                sequence: k as u32,
                log_time: t,
                publish_time: t,
            },
            p,
        )
        .expect("write");
        bytes += p.len() as u64;
    }
    w.finish().expect("finish");
    let f = w.into_inner().into_inner().expect("flush");
    f.sync_data().expect("sync");
    let secs = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_file(&path);
    Run {
        secs,
        msgs: n as u64,
        bytes,
        dropped: 0,
        offered: 0.0,
    }
}

/// The recorder's BagWriter on the calling thread (no queue): what the writer thread does.
fn bag_writer(dir: &Path, payloads: &[Vec<u8>], n: usize, c: Compression) -> Run {
    let bag = dir.join(format!("direct_{}", rand_tag()));
    let t0 = Instant::now();
    let mut w = brake_bag::BagWriter::create_with(&bag, &writer_opts(c)).expect("bag");
    let id = w
        .add_topic_id(
            "/brake/brake_state",
            "brake_msgs/msg/BrakeState",
            RELIABLE_VOLATILE_10,
        )
        .expect("topic");
    let mut bytes = 0u64;
    for k in 0..n {
        let p = &payloads[k % payloads.len()];
        let t = 1_000_000_000 + k as u64 * 1000;
        w.write_id(id, t, t, p).expect("write");
        bytes += p.len() as u64;
    }
    w.finish().expect("finish");
    let secs = t0.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&bag);
    Run {
        secs,
        msgs: n as u64,
        bytes,
        dropped: 0,
        offered: 0.0,
    }
}

/// The recorder pipeline fed by a producer thread at `rate` samples/s (`None`: flat out).
/// Each sample is copied into a buffer from the feed, as a DDS pump encodes one.
fn pipeline(dir: &Path, payloads: &[Vec<u8>], n: usize, c: Compression, rate: Option<f64>) -> Run {
    let bag = dir.join(format!("bag_{}", rand_tag()));
    let topics = [TopicSpec {
        name: "/brake/brake_state".into(),
        ros_type: "brake_msgs/msg/BrakeState".into(),
        qos: RELIABLE_VOLATILE_10.into(),
    }];
    let opts = PipelineOptions {
        writer: writer_opts(c),
        ..Default::default()
    };
    let t0 = Instant::now();
    let p = Pipeline::start(&bag, &topics, &opts).expect("pipeline");
    let feed = p.feed();
    let offered = std::thread::scope(|s| {
        let h = s.spawn(|| {
            let start = Instant::now();
            // Paced: release the samples due in each millisecond at once and sleep in
            // between, as DDS hands a pump a burst per wake-up (a spinning producer would
            // take the writer's core on a 2-core machine).
            let burst = rate.map_or(usize::MAX, |r| ((r * 1e-3) as usize).max(1));
            for k in 0..n {
                if let Some(r) = rate {
                    if k % burst == 0 {
                        let due = start + Duration::from_secs_f64(k as f64 / r);
                        let now = Instant::now();
                        if due > now {
                            std::thread::sleep(due - now);
                        }
                    }
                }
                let src = &payloads[k % payloads.len()];
                let t = 1_000_000_000 + k as u64 * 1000;
                let mut buf = feed.buffer();
                buf.extend_from_slice(src);
                feed.offer(0, t, buf);
            }
            n as f64 / start.elapsed().as_secs_f64()
        });
        h.join().unwrap_or(0.0)
    });
    drop(feed);
    let summary = p.finish();
    let secs = t0.elapsed().as_secs_f64();
    assert!(summary.error.is_none(), "{:?}", summary.error);
    let c = summary.total();
    let bytes = payloads[0].len() as u64 * c.written;
    let _ = std::fs::remove_dir_all(&bag);
    Run {
        secs,
        msgs: c.written,
        bytes,
        dropped: c.dropped,
        offered,
    }
}

fn rand_tag() -> u64 {
    static N: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    N.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

fn main() {
    // `cargo bench` passes --bench; nothing else to parse.
    let quick = std::env::var_os("BENCH_QUICK").is_some();
    let repeats: usize = std::env::var("BENCH_REPEATS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(if quick { 1 } else { 3 });
    let dir = scratch();
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    println!(
        "recorder throughput, {} cores, scratch {}, medians of {repeats}",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        dir.display()
    );
    let cases: [(&str, Vec<Vec<u8>>, usize, Compression); 3] = [
        (
            "BrakeState",
            small_payloads(4096),
            if quick { 200_000 } else { 1_000_000 },
            Compression::Zstd,
        ),
        (
            "BrakeState",
            small_payloads(4096),
            if quick { 200_000 } else { 1_000_000 },
            Compression::None,
        ),
        (
            "64 KiB",
            large_payloads(64),
            if quick { 2_000 } else { 8_000 },
            Compression::Zstd,
        ),
    ];
    println!("| sample | compression | writer | offered [msg/s] | written [msg/s] | MB/s | dropped | vs bare mcap |");
    println!("|---|---|---|---|---|---|---|---|");
    for (name, payloads, n, comp) in &cases {
        let size = payloads[0].len();
        let label = format!("{name} ({size} B)");
        let rep = |f: &dyn Fn() -> Run| median((0..repeats).map(|_| f()).collect());
        let seq = rep(&|| seq_write(&dir, payloads, *n));
        let bare = rep(&|| bare_mcap(&dir, payloads, *n, *comp));
        let b = bare.rate();
        let row = |what: &str, offered: String, r: &Run| {
            println!(
                "| {label} | {} | {what} | {offered} | {:.0} | {:.1} | {} | {:.2} |",
                comp.name(),
                r.rate(),
                r.mb_s(),
                r.dropped,
                r.rate() / b
            );
        };
        row("sequential File write", "-".into(), &seq);
        row("bare mcap writer", "-".into(), &bare);
        let direct = rep(&|| bag_writer(&dir, payloads, *n, *comp));
        row("BagWriter, same thread", "-".into(), &direct);
        let flat = rep(&|| pipeline(&dir, payloads, *n, *comp, None));
        row(
            "recorder pipeline, producer flat out",
            format!("{:.0}", flat.offered),
            &flat,
        );
        let mut rates: Vec<f64> = [0.8, 0.9, 1.0].iter().map(|f| f * b).collect();
        if size < 1024 {
            rates.insert(0, 200_000.0);
        }
        for r in rates {
            // Paced runs last about 1 s (quick: 0.25 s) whatever the rate.
            let m = ((r * if quick { 0.25 } else { 1.0 }) as usize).max(100);
            let paced = rep(&|| pipeline(&dir, payloads, m, *comp, Some(r)));
            row(
                "recorder pipeline, paced",
                format!(
                    "{:.0} ({:.0} % of bare)",
                    paced.offered,
                    100.0 * paced.offered / b
                ),
                &paced,
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
