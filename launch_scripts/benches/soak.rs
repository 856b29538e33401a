//! Soak: the real-time loop (plant, controller, disturbance generator at 1 kHz) and the
//! recorder run for a long time inside a private network namespace (loopback only), and
//! every process's resident memory, open file descriptors and threads are sampled from
//! `/proc`. The table compares the sample at the end of the warm-up (default minute 5)
//! with the last one (default minute 30); the target is growth under 1 % for each.
//!
//! `cargo bench -p launch_scripts --bench soak`. Environment: `BRAKE_SOAK_SECONDS` (total,
//! default 1800), `BRAKE_SOAK_WARMUP_SECONDS` (default 300), `BRAKE_SOAK_SAMPLE_SECONDS`
//! (default 30), `BRAKE_SOAK_RECORDER_PARAMS` (extra recorder parameters, space-separated
//! `name:=value`, e.g. `max_bag_duration:=300` for a bag split every 5 minutes),
//! `BRAKE_SOAK_SMAPS_DIR` (a directory: each sample also copies every process's
//! `/proc/<pid>/smaps` to `<dir>/<node>/smaps.<seconds>`, for
//! `scripts/smaps_growth.py <dir>/<node>`, which tells the mappings that grew). The nodes are the `brake_launch node <name>` entry points of this
//! package's binary, so one release build has all of them. The bag goes to a scratch
//! directory and is removed afterwards (about 1 GB per 30 minutes); its counts are printed.

use brake_test_kit::nodes::{interrupt, scratch, Procs};
use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

const SCENARIO: &str = "
name: soak
duration: 3600.0
demand: {sinusoid: {offset: 1570.796, amplitude: 300.0, frequency: 0.5}}
friction:
  random_walk: {initial: 0.38, sigma: 0.05, sample_period: 0.01, min: 0.3, max: 0.42, seed: 2026}
";

/// Real time at 1 kHz with the default 50 us integration step.
const RT: [&str; 6] = [
    "-p",
    "node.mode:=real_time",
    "-p",
    "integration.step:=0.001",
    "-p",
    "integration.substeps:=20",
];

fn env_u64(name: &str, default: u64) -> u64 {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}

/// One process's footprint.
#[derive(Debug, Clone, Copy, Default)]
struct Footprint {
    /// Resident set [kB].
    rss_kb: u64,
    /// Its anonymous part (heap, stacks, other private mappings) [kB]: what a leak grows.
    /// The rest is file-backed, mostly the binary's and libraries' code, which grows as
    /// code runs for the first time (a bag's first split, say) and is bounded by their size.
    anon_kb: u64,
    fds: u64,
    threads: u64,
}

fn footprint(pid: u32) -> Option<Footprint> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let field = |k: &str| {
        status
            .lines()
            .find_map(|l| l.strip_prefix(k))
            .and_then(|v| v.split_whitespace().next())
            .and_then(|v| v.parse::<u64>().ok())
    };
    let fds = std::fs::read_dir(format!("/proc/{pid}/fd")).ok()?.count() as u64;
    Some(Footprint {
        rss_kb: field("VmRSS:")?,
        anon_kb: field("RssAnon:")?,
        fds,
        threads: field("Threads:")?,
    })
}

/// Starts `brake_launch node <name> <args>`; stderr (its log) to `log`, stdout (the
/// recorder's summary line) to `log` with `.out`.
fn node(bin: &Path, name: &str, args: &[&str], log: &Path) -> Child {
    let f = std::fs::File::create(log).expect("node log");
    let o = std::fs::File::create(log.with_extension("out")).expect("node stdout");
    Command::new(bin)
        .arg("node")
        .arg(name)
        .args(args)
        .stdout(o)
        .stderr(f)
        .spawn()
        .unwrap_or_else(|e| panic!("starting {name}: {e}"))
}

fn growth(a: u64, b: u64) -> f64 {
    if a == 0 {
        return f64::NAN;
    }
    (b as f64 - a as f64) / a as f64 * 100.0
}

fn main() {
    brake_test_kit::netns::rerun_bench_in_netns(|| {});
    let total = Duration::from_secs(env_u64("BRAKE_SOAK_SECONDS", 1800));
    let warmup = Duration::from_secs(env_u64("BRAKE_SOAK_WARMUP_SECONDS", 300));
    let every = Duration::from_secs(env_u64("BRAKE_SOAK_SAMPLE_SECONDS", 30).max(1));
    assert!(warmup < total, "the warm-up must end before the soak does");
    let bin = brake_test_kit::netns::sibling_binary("brake_launch");
    let dir = scratch("soak");
    let scenario = dir.join("scenario.yaml");
    std::fs::write(&scenario, SCENARIO).expect("scenario file");
    let sc = format!("scenario:={}", scenario.display());
    let bag = dir.join("bag");
    let out = format!("output:={}", bag.display());
    let mut rt = vec!["--ros-args"];
    rt.extend_from_slice(&RT);
    let names = [
        "brake_recorder",
        "brake_plant_sim",
        "brake_controller",
        "brake_disturbance",
    ];
    let extra = std::env::var("BRAKE_SOAK_RECORDER_PARAMS").unwrap_or_default();
    let mut recorder_args = vec!["--ros-args", "-p", out.as_str()];
    for p in extra.split_whitespace() {
        recorder_args.extend(["-p", p]);
    }
    let recorder = node(&bin, names[0], &recorder_args, &dir.join("recorder.log"));
    std::thread::sleep(Duration::from_secs(1));
    let children = vec![
        recorder,
        node(&bin, names[1], &rt, &dir.join("plant.log")),
        node(&bin, names[2], &rt, &dir.join("controller.log")),
        node(
            &bin,
            names[3],
            &[
                "--ros-args",
                "-p",
                "mode:=real_time",
                "-p",
                &sc,
                "-p",
                "publish_rate:=1000.0",
            ],
            &dir.join("disturbance.log"),
        ),
    ];
    let pids: Vec<u32> = children.iter().map(Child::id).collect();
    let mut procs = Procs::from(children);
    println!(
        "soak: {} s, warm-up {} s, a sample every {} s, recorder parameters [{extra}], scratch {}",
        total.as_secs(),
        warmup.as_secs(),
        every.as_secs(),
        dir.path().display()
    );
    let smaps_dir = std::env::var_os("BRAKE_SOAK_SMAPS_DIR").map(std::path::PathBuf::from);
    if let Some(d) = &smaps_dir {
        for n in &names {
            std::fs::create_dir_all(d.join(n)).expect("smaps directory");
        }
    }
    let start = Instant::now();
    let mut at_warmup: Option<Vec<Footprint>> = None;
    let mut last: Vec<Footprint> = vec![Footprint::default(); pids.len()];
    // The largest RSS from the warm-up on [kB]: a split bag's recorder grows and shrinks
    // with each file, so the last sample alone can fall low in that cycle.
    let mut peak: Vec<u64> = vec![0; pids.len()];
    let mut next = start;
    while start.elapsed() < total {
        next += every;
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
        for (i, &pid) in pids.iter().enumerate() {
            match footprint(pid) {
                Some(f) => last[i] = f,
                None => panic!(
                    "{} (pid {pid}) is gone at {:.0} s; see its log in {}",
                    names[i],
                    start.elapsed().as_secs_f64(),
                    dir.path().display()
                ),
            }
        }
        let t = start.elapsed();
        if let Some(d) = &smaps_dir {
            for (n, pid) in names.iter().zip(&pids) {
                let to = d.join(n).join(format!("smaps.{}", t.as_secs()));
                if let Err(e) = std::fs::copy(format!("/proc/{pid}/smaps"), &to) {
                    eprintln!("soak: copying the smaps of {n} to {}: {e}", to.display());
                }
            }
        }
        println!(
            "soak: {:5.0} s  {}",
            t.as_secs_f64(),
            names
                .iter()
                .zip(&last)
                .map(|(n, f)| format!(
                    "{n} {} kB ({} anon) {} fd {} thr",
                    f.rss_kb, f.anon_kb, f.fds, f.threads
                ))
                .collect::<Vec<_>>()
                .join(" | ")
        );
        if at_warmup.is_none() && t >= warmup {
            at_warmup = Some(last.clone());
        }
        if at_warmup.is_some() {
            for (p, f) in peak.iter_mut().zip(&last) {
                *p = (*p).max(f.rss_kb);
            }
        }
    }
    // The recorder first, while the writers are up to repair what it still lacks.
    let _ = interrupt(&mut procs.0[0], Duration::from_secs(20));
    drop(procs);
    let a = at_warmup.unwrap_or_else(|| last.clone());
    println!(
        "\n| process | RSS at {} s [kB] | RSS at end [kB] | RSS growth | largest RSS after it [kB] | anonymous RSS [kB] | anonymous growth | fds | fd growth | threads | thread growth |",
        warmup.as_secs()
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for (i, n) in names.iter().enumerate() {
        let (x, y) = (a[i], last[i]);
        println!(
            "| {n} | {} | {} | {:+.2} % | {} ({:+.2} %) | {} -> {} | {:+.2} % | {} -> {} | {:+.2} % | {} -> {} | {:+.2} % |",
            x.rss_kb,
            y.rss_kb,
            growth(x.rss_kb, y.rss_kb),
            peak[i],
            growth(x.rss_kb, peak[i]),
            x.anon_kb,
            y.anon_kb,
            growth(x.anon_kb, y.anon_kb),
            x.fds,
            y.fds,
            growth(x.fds, y.fds),
            x.threads,
            y.threads,
            growth(x.threads, y.threads)
        );
    }
    let out = std::fs::read_to_string(dir.join("recorder.out")).unwrap_or_default();
    let summary = out
        .lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .unwrap_or("(the recorder printed no summary)");
    println!("\nrecorder summary: {summary}");
    let _ = std::fs::remove_dir_all(&bag);
}
