//! `brake_fuzz`: runs the fuzz targets with a seeded mutation engine, catches panics and
//! hangs per input, keeps every crashing input under `regressions/<target>/<hash>`.

use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use brake_fuzz::{error_kind, input_hash, run_catching, targets, Ctx, Fuzzer, Rng, TARGETS};
use clap::Parser;

#[derive(Parser, Debug)]
#[command(
    version,
    about = "Fuzz the brake parsers with seeded, structured random input"
)]
struct Args {
    /// Target name, or `all`; `--list` shows them.
    #[arg(long, default_value = "all")]
    target: String,
    /// Executions per target (for the file-based MCAP targets see --file-execs).
    #[arg(long, default_value_t = 100_000)]
    execs: u64,
    /// Executions of each file-based target (MCAP reader, recover); default execs / 20.
    #[arg(long)]
    file_execs: Option<u64>,
    /// Seed of the run; the same seed and counts give the same inputs.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Longest input [B]; default per target.
    #[arg(long)]
    max_len: Option<usize>,
    /// An input that takes more CPU time than this is a hang [ms].
    #[arg(long, default_value_t = 1000)]
    budget_ms: u64,
    /// Where crashing and hanging inputs are written (one directory per target).
    #[arg(long, default_value = "brake_fuzz/regressions")]
    regressions: PathBuf,
    /// Scratch directory of the file-based targets (removed at the end).
    #[arg(long)]
    scratch: Option<PathBuf>,
    /// List the targets and exit.
    #[arg(long)]
    list: bool,
    /// Write up to this many corpus inputs that reached a new outcome per target into
    /// `--corpus-dir` (a seed corpus for the replay test).
    #[arg(long, default_value_t = 0)]
    save_corpus: usize,
    #[arg(long, default_value = "brake_fuzz/corpus")]
    corpus_dir: PathBuf,
    /// Print, per target, every distinct outcome (error kind) seen.
    #[arg(long)]
    show_outcomes: bool,
}

#[derive(Default)]
struct Row {
    name: &'static str,
    execs: u64,
    secs: f64,
    panics: u64,
    hangs: u64,
    kinds: usize,
    corpus: usize,
    slowest: Duration,
}

/// What the watchdog thread sees of the input being run: it ends the process when one
/// input runs far past the budget (a real infinite loop never returns to be timed).
struct Current {
    target: Mutex<(&'static str, Vec<u8>)>,
    started_ms: AtomicU64,
    running: AtomicBool,
}

/// CPU time consumed by the calling thread.
fn thread_cpu() -> Duration {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; the clock id is a constant Linux knows.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return Duration::ZERO;
    }
    Duration::new(ts.tv_sec as u64, ts.tv_nsec as u32)
}

fn keep(dir: &std::path::Path, target: &str, data: &[u8]) -> anyhow::Result<PathBuf> {
    let d = dir.join(target);
    std::fs::create_dir_all(&d).with_context(|| format!("creating {}", d.display()))?;
    let f = d.join(input_hash(data));
    std::fs::write(&f, data).with_context(|| format!("writing {}", f.display()))?;
    Ok(f)
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if args.list {
        for t in TARGETS {
            println!("{:<22} {}", t.name, t.covers);
        }
        return Ok(());
    }
    let chosen: Vec<_> = if args.target == "all" {
        TARGETS.iter().collect()
    } else {
        match targets::find(&args.target) {
            Some(t) => vec![t],
            None => bail!(
                "unknown target `{}`; `--list` shows the targets",
                args.target
            ),
        }
    };
    let file_execs = args.file_execs.unwrap_or(args.execs / 20);
    let scratch = args
        .scratch
        .clone()
        .unwrap_or_else(|| std::env::temp_dir().join(format!("brake_fuzz-{}", std::process::id())));
    let mut ctx = Ctx::new(&scratch).map_err(anyhow::Error::msg)?;

    // Panics are counted and kept, not printed per input.
    let last_panic: Arc<Mutex<String>> = Arc::default();
    let hook_panic = last_panic.clone();
    std::panic::set_hook(Box::new(move |info| {
        if let Ok(mut p) = hook_panic.lock() {
            *p = info.to_string();
        }
    }));

    let epoch = Instant::now();
    let current = Arc::new(Current {
        target: Mutex::new(("", Vec::new())),
        started_ms: AtomicU64::new(0),
        running: AtomicBool::new(false),
    });
    // Wall time, so generous: at nice 19 on a busy machine the thread may wait long for a
    // core; an endless loop still ends the run.
    let hard_limit_ms = args.budget_ms.saturating_mul(60).max(60_000);
    {
        let current = current.clone();
        let dir = args.regressions.clone();
        std::thread::spawn(move || loop {
            std::thread::sleep(Duration::from_millis(200));
            let now = epoch.elapsed().as_millis() as u64;
            let started = current.started_ms.load(Ordering::Relaxed);
            if current.running.load(Ordering::Relaxed)
                && now.saturating_sub(started) > hard_limit_ms
            {
                let (name, data) = current.target.lock().map(|g| g.clone()).unwrap_or_default();
                let kept = keep(&dir, name, &data);
                eprintln!(
                    "brake_fuzz: HANG: target {name} ran {} ms on one input (kept: {kept:?})",
                    now - started
                );
                std::process::exit(3);
            }
        });
    }

    let mut rows = Vec::new();
    let mut findings = 0u64;
    for (i, t) in chosen.iter().enumerate() {
        let execs = if t.file_based { file_execs } else { args.execs };
        // One generator per target, derived from the seed and the target's position in
        // the full list, so `--target X` replays what `all` did for X.
        let index = TARGETS.iter().position(|x| x.name == t.name).unwrap_or(i) as u64;
        let mut rng = Rng::new(args.seed ^ index.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let seeds = (t.seeds)(&ctx);
        let seed_count = seeds.len();
        let mut fuzzer = Fuzzer::new(
            seeds,
            t.dictionary.to_vec(),
            t.generator,
            args.max_len.unwrap_or(t.max_len),
        );
        let mut row = Row {
            name: t.name,
            ..Row::default()
        };
        let start = Instant::now();
        for _ in 0..execs {
            let input = fuzzer.next_input(&mut rng);
            if let Ok(mut g) = current.target.lock() {
                *g = (t.name, input.clone());
            }
            current
                .started_ms
                .store(epoch.elapsed().as_millis() as u64, Ordering::Relaxed);
            current.running.store(true, Ordering::Relaxed);
            let t0 = thread_cpu();
            let result = run_catching(t, &mut ctx, &input);
            let took = thread_cpu().saturating_sub(t0);
            current.running.store(false, Ordering::Relaxed);
            row.execs += 1;
            row.slowest = row.slowest.max(took);
            if took > Duration::from_millis(args.budget_ms) {
                row.hangs += 1;
                findings += 1;
                let f = keep(&args.regressions, t.name, &input)?;
                eprintln!(
                    "brake_fuzz: HANG: {} took {} ms of CPU, kept {}",
                    t.name,
                    took.as_millis(),
                    f.display()
                );
            }
            let outcome = match result {
                Ok(Ok(())) => "ok".to_string(),
                Ok(Err(e)) => error_kind(&e),
                Err(msg) => {
                    row.panics += 1;
                    findings += 1;
                    let f = keep(&args.regressions, t.name, &input)?;
                    let detail = last_panic.lock().map(|p| p.clone()).unwrap_or(msg);
                    eprintln!(
                        "brake_fuzz: PANIC in {}: {detail}; kept {}",
                        t.name,
                        f.display()
                    );
                    "panic".to_string()
                }
            };
            fuzzer.feedback(&mut rng, &input, &outcome);
        }
        row.secs = start.elapsed().as_secs_f64();
        row.kinds = fuzzer.outcomes();
        if args.show_outcomes {
            let mut seen = fuzzer.outcome_kinds();
            seen.sort();
            eprintln!("{} (seeds: {seed_count}):", t.name);
            for k in seen {
                eprintln!("    {k}");
            }
        }
        row.corpus = fuzzer.corpus_len();
        // Evenly over the corpus past the seeds, so early and late finds are both kept.
        let found = &fuzzer.corpus()[seed_count.min(fuzzer.corpus_len())..];
        if args.save_corpus > 0 && !found.is_empty() {
            let step = found.len().div_ceil(args.save_corpus);
            for input in found.iter().step_by(step) {
                keep(&args.corpus_dir, t.name, input)?;
            }
        }
        rows.push(row);
    }
    let _ = std::fs::remove_dir_all(&scratch);

    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "| target | execs | execs/s | panics | hangs | outcomes | corpus | slowest input [ms CPU] |"
    )?;
    writeln!(out, "|---|---:|---:|---:|---:|---:|---:|---:|")?;
    let mut total = Row::default();
    for r in &rows {
        writeln!(
            out,
            "| {} | {} | {:.0} | {} | {} | {} | {} | {:.2} |",
            r.name,
            r.execs,
            r.execs as f64 / r.secs.max(1e-9),
            r.panics,
            r.hangs,
            r.kinds,
            r.corpus,
            r.slowest.as_secs_f64() * 1e3
        )?;
        total.execs += r.execs;
        total.secs += r.secs;
        total.panics += r.panics;
        total.hangs += r.hangs;
        total.slowest = total.slowest.max(r.slowest);
    }
    writeln!(
        out,
        "| **all** | {} | {:.0} | {} | {} | | | {:.2} |",
        total.execs,
        total.execs as f64 / total.secs.max(1e-9),
        total.panics,
        total.hangs,
        total.slowest.as_secs_f64() * 1e3
    )?;
    writeln!(
        out,
        "seed {}, {:.1} s; outcomes = distinct error kinds plus ok",
        args.seed, total.secs
    )?;
    if findings > 0 {
        std::process::exit(1);
    }
    Ok(())
}
