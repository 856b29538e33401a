//! Starting a [`Plan`]'s processes and supervising them: when every plant has run the
//! scenario (its end summary appeared), the recorder is stopped first, while every writer
//! is still up to repair what it lacks, then the rest, with SIGINT; when any node fails,
//! or the launcher gets SIGINT/SIGTERM, all are stopped and the launch fails naming why.

use crate::plan::{Plan, ProcessPlan, Role};
use crate::report::{expected_of_plant, plant_report, ContainerEnd, Expected};
use anyhow::{bail, Context};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use std::collections::BTreeMap;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Head start of the recorder: each plant waits for the recorder's readers on its own
/// topics, this covers its readers of the other nodes' topics.
const RECORDER_HEAD_START: Duration = Duration::from_secs(1);
const POLL: Duration = Duration::from_millis(50);
/// How often a long run says how far it got.
const PROGRESS_EVERY: Duration = Duration::from_secs(10);

/// A flag set by SIGINT or SIGTERM to the launcher. The handlers are installed before this
/// returns (so no signal after it kills the launcher and orphans the nodes) and are served
/// by tokio's signal handling on a thread of its own.
pub fn stop_on_signals() -> anyhow::Result<Arc<AtomicBool>> {
    use tokio::signal::unix::{signal, SignalKind};
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the signal watcher")?;
    let (mut int, mut term) = {
        let _in_rt = rt.enter();
        (
            signal(SignalKind::interrupt()).context("handling SIGINT")?,
            signal(SignalKind::terminate()).context("handling SIGTERM")?,
        )
    };
    let flag = Arc::new(AtomicBool::new(false));
    let set = flag.clone();
    std::thread::Builder::new()
        .name("signals".into())
        .spawn(move || {
            rt.block_on(async {
                tokio::select! {
                    _ = int.recv() => {}
                    _ = term.recv() => {}
                }
            });
            set.store(true, Ordering::SeqCst);
        })
        .context("starting the signal watcher")?;
    Ok(flag)
}

struct Proc<'a> {
    plan: &'a ProcessPlan,
    child: Child,
    /// The process has exited (or was killed).
    done: bool,
    /// A plant whose scenario ended (reported once).
    finished: bool,
}

fn spawn(p: &ProcessPlan) -> anyhow::Result<Child> {
    let file = |path: &std::path::Path| {
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))
    };
    let stdout = match &p.stdout {
        Some(path) => Stdio::from(file(path)?),
        None => Stdio::null(),
    };
    let mut cmd = Command::new(&p.program);
    cmd.args(&p.args)
        .envs(p.env.iter().map(|(k, v)| (k, v)))
        .stdin(Stdio::null())
        .stdout(stdout)
        .stderr(file(&p.log)?);
    if let Some(host) = &p.host {
        let path = crate::hosts::netns_path(host);
        let netns = std::fs::File::open(&path)
            .with_context(|| format!("opening the network namespace {}", path.display()))?;
        // SAFETY: setns is async-signal-safe and moves only the child into its host's
        // network; the file stays open in the parent until the child has exec'd.
        unsafe {
            use std::os::fd::AsRawFd;
            let fd = netns.as_raw_fd();
            cmd.pre_exec(move || {
                if libc::setns(fd, libc::CLONE_NEWNET) == 0 {
                    Ok(())
                } else {
                    Err(std::io::Error::last_os_error())
                }
            });
        }
        return spawn_with(cmd, p, netns);
    }
    spawn_with(cmd, p, ())
}

/// Sets the niceness of `p` (between fork and exec) and spawns it; `_keep` (what the
/// child still needs open at exec) lives until then.
fn spawn_with<T>(mut cmd: Command, p: &ProcessPlan, _keep: T) -> anyhow::Result<Child> {
    if p.nice != 0 {
        let nice = p.nice;
        // SAFETY: setpriority is async-signal-safe and touches only the child's own
        // scheduling; it is all that runs between fork and exec here.
        unsafe {
            cmd.pre_exec(move || {
                if libc::setpriority(libc::PRIO_PROCESS, 0, nice) == 0 {
                    Ok(())
                } else {
                    Err(std::io::Error::last_os_error())
                }
            });
        }
    }
    cmd.spawn()
        .with_context(|| format!("starting {} ({})", p.label, p.program.display()))
}

/// SIGINT to every running process, then waits up to `timeout` in all for them to exit and
/// kills the rest.
fn stop_all(procs: &mut [Proc], timeout: Duration) {
    stop_where(procs, |_| true, timeout)
}

/// Stops the recorder alone: it takes what its readers still get (at most
/// [`brake_recorder::DRAIN_FOR`]) before it finalises the bag, so it gets that long on top
/// of `timeout`.
fn stop_recorder(procs: &mut [Proc], timeout: Duration) {
    let drain = brake_recorder::DRAIN_FOR + Duration::from_secs(1);
    stop_where(procs, |p| p.plan.role == Role::Recorder, timeout + drain)
}

/// SIGINT to every running process `which` selects, then waits up to `timeout` in all for
/// them to exit and kills the rest.
fn stop_where(procs: &mut [Proc], which: impl Fn(&Proc) -> bool, timeout: Duration) {
    for p in procs.iter().filter(|p| !p.done && which(p)) {
        // A pid that does not fit or a child already gone: nothing to stop.
        if let Ok(pid) = i32::try_from(p.child.id()) {
            let _ = kill(Pid::from_raw(pid), Signal::SIGINT);
        }
    }
    let end = Instant::now() + timeout;
    for p in procs.iter_mut().filter(|p| !p.done && which(p)) {
        loop {
            match p.child.try_wait() {
                Ok(Some(_)) => break,
                _ if Instant::now() >= end => {
                    eprintln!(
                        "brake_launch: {} did not stop in time, killing it",
                        p.plan.label
                    );
                    let _ = p.child.kill();
                    let _ = p.child.wait();
                    break;
                }
                _ => std::thread::sleep(Duration::from_millis(20)),
            }
        }
        p.done = true;
    }
}

/// Creates the run directory (which must not exist) and the log directory: before
/// anything of the run is written ([`supervise`] expects them).
pub fn create_dirs(plan: &Plan) -> anyhow::Result<()> {
    if let Some(parent) = plan.run_dir.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent)
            .with_context(|| format!("creating {}", parent.display()))?;
    }
    match std::fs::create_dir(&plan.run_dir) {
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => bail!(
            "run directory {} already exists; choose another with --run-dir",
            plan.run_dir.display()
        ),
        r => r.with_context(|| format!("creating {}", plan.run_dir.display()))?,
    }
    std::fs::create_dir_all(&plan.log_dir)
        .with_context(|| format!("creating {}", plan.log_dir.display()))
}

/// How a launch ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Finished {
    /// Wall time from the last unit's start to the last plant's end.
    pub took: Duration,
    /// Steps each unit's plant reported taking, by namespace (absent if its log said not).
    pub steps: BTreeMap<String, u64>,
    /// Samples the units published of each recorded topic: what the bag must account for.
    pub expected: Expected,
}

/// What the ended units reported, as they end.
#[derive(Debug, Default)]
struct Ends {
    steps: BTreeMap<String, u64>,
    expected: Expected,
}

/// Runs `plan` to the end of the scenario, in the directories [`create_dirs`] made.
pub fn supervise(
    plan: &Plan,
    stop: &AtomicBool,
    stop_timeout: Duration,
) -> anyhow::Result<Finished> {
    let what = match &plan.train {
        Some(units) => format!(
            "a train of {} units in {} container(s)",
            units.len(),
            plan.units.len()
        ),
        None => format!("{} unit(s)", plan.units.len()),
    };
    println!(
        "brake_launch: scenario `{}` ({} s sim time), {what} ({} processes), discovery {}, \
         run directory {}, logs in {}",
        plan.scenario_name,
        plan.duration,
        plan.processes().count(),
        plan.discovery_range,
        plan.run_dir.display(),
        plan.log_dir.display()
    );
    let mut procs: Vec<Proc> = Vec::new();
    let mut ends = Ends::default();
    let result =
        start_and_watch(plan, stop, stop_timeout, &mut procs, &mut ends).map(|took| Finished {
            took,
            steps: ends.steps,
            expected: ends.expected,
        });
    // Whatever happened, nothing outlives the launcher.
    stop_all(&mut procs, stop_timeout);
    result
}

fn start_and_watch<'a>(
    plan: &'a Plan,
    stop: &AtomicBool,
    stop_timeout: Duration,
    procs: &mut Vec<Proc<'a>>,
    ends: &mut Ends,
) -> anyhow::Result<Duration> {
    let interrupted = || -> anyhow::Result<()> {
        if stop.load(Ordering::SeqCst) {
            println!("brake_launch: interrupted, stopping all nodes");
            bail!("interrupted");
        }
        Ok(())
    };
    if let Some(rec) = &plan.recorder {
        let child = spawn(&rec.process)?;
        println!(
            "brake_launch: started {} (pid {}), bag {}",
            rec.process.label,
            child.id(),
            rec.bag.display()
        );
        procs.push(Proc {
            plan: &rec.process,
            child,
            done: false,
            finished: false,
        });
        let end = Instant::now() + RECORDER_HEAD_START;
        while Instant::now() < end {
            interrupted()?;
            check_exits(procs, plan, ends)?;
            std::thread::sleep(POLL);
        }
    }
    for unit in &plan.units {
        interrupted()?;
        let mut started = Vec::new();
        for p in &unit.processes {
            let child = spawn(p)?;
            started.push(format!("{} (pid {})", p.role.node(), child.id()));
            procs.push(Proc {
                plan: p,
                child,
                done: false,
                finished: false,
            });
        }
        println!(
            "brake_launch: started {}: {}",
            unit.namespace,
            started.join(", ")
        );
    }
    let started = Instant::now();
    let mut next_progress = started + PROGRESS_EVERY;
    let plants = plan.units.len();
    loop {
        interrupted()?;
        check_exits(procs, plan, ends)?;
        check_ends(procs, plan, ends);
        let done = procs.iter().filter(|p| p.finished).count();
        if done == plants {
            if let Some(rec) = &plan.recorder {
                await_recorder(&rec.progress, ends, stop)?;
            }
            stop_recorder(procs, stop_timeout);
            stop_all(procs, stop_timeout);
            let took = started.elapsed();
            let what = if plan.train.is_some() {
                "container(s)"
            } else {
                "unit(s)"
            };
            println!(
                "brake_launch: all {plants} {what} done in {:.1} s",
                took.as_secs_f64()
            );
            return Ok(took);
        }
        if Instant::now() >= next_progress {
            next_progress += PROGRESS_EVERY;
            println!(
                "brake_launch: {:.0} s: {done} of {plants} unit(s) finished",
                started.elapsed().as_secs_f64()
            );
        }
        std::thread::sleep(POLL);
    }
}

/// Longest wait for the recorder to have every unit's last step after the plants ended:
/// a reliable writer's repairs of a reader that fell behind come within a few heartbeat
/// periods (0.1 s each in RustDDS), so this is ample; past it the samples are lost.
const RECORDER_CATCH_UP: Duration = Duration::from_secs(10);

/// Waits until the recorder's progress file accounts for every per-step sample of every
/// unit (received or known missing) or [`RECORDER_CATCH_UP`] passed, and says which. The
/// plants stay up meanwhile (`node.at_end: stay_until_signal`), so their writers can
/// still repair what the recorder lacks.
fn await_recorder(progress: &Path, ends: &Ends, stop: &AtomicBool) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let mut outstanding = Vec::new();
    while t0.elapsed() < RECORDER_CATCH_UP {
        if stop.load(Ordering::SeqCst) {
            println!("brake_launch: interrupted, stopping all nodes");
            bail!("interrupted");
        }
        if let Some(p) = crate::report::RecorderProgress::read(progress) {
            outstanding = p.outstanding(&ends.expected);
            if outstanding.is_empty() {
                println!(
                    "brake_launch: the recorder has every step of {} unit(s) ({:.1} s after the last plant ended)",
                    ends.steps.len(),
                    t0.elapsed().as_secs_f64()
                );
                return Ok(());
            }
        }
        std::thread::sleep(POLL);
    }
    let short: Vec<String> = outstanding
        .iter()
        .map(|(t, got, n)| format!("{t} {got}/{n}"))
        .collect();
    eprintln!(
        "brake_launch: warning: after {} s the recorder still lacks samples: {}",
        RECORDER_CATCH_UP.as_secs(),
        if short.is_empty() {
            "(it wrote no progress file)".to_string()
        } else {
            short.join(", ")
        }
    );
    Ok(())
}

/// Marks exited processes done. A plant that exits with success has finished its scenario
/// (reported, if its end summary was not seen first); any other exit is a failure.
fn check_exits(procs: &mut [Proc], plan: &Plan, ends: &mut Ends) -> anyhow::Result<()> {
    for p in procs.iter_mut().filter(|p| !p.done) {
        let Some(status) = p
            .child
            .try_wait()
            .with_context(|| format!("polling {}", p.plan.label))?
        else {
            continue;
        };
        p.done = true;
        if !(status.success() && p.plan.role.ends_scenario()) {
            bail!(
                "{} exited with {status}; see its log {} (all logs in {})",
                p.plan.label,
                p.plan.log.display(),
                plan.log_dir.display()
            );
        }
        finish(p, plan, ends);
    }
    Ok(())
}

/// Marks the plants whose end summary appeared as finished.
fn check_ends(procs: &mut [Proc], plan: &Plan, ends: &mut Ends) {
    for p in procs.iter_mut().filter(|p| !p.finished) {
        if p.plan.end_summary.as_deref().is_some_and(Path::exists) {
            finish(p, plan, ends);
        }
    }
}

/// Largest node log read back for the report [bytes] (64 MiB): a plant logs a few kB per
/// run; a log far larger is a node stuck in an error loop, not worth loading.
const LOG_READ_CAP: u64 = 64 << 20;

/// Reports a plant's or container's end once: its steps and what it published (for the
/// bag's completeness check) and the summary line of its log.
fn finish(p: &mut Proc, plan: &Plan, ends: &mut Ends) {
    if std::mem::replace(&mut p.finished, true) {
        return;
    }
    if p.plan.role == Role::Container {
        return finish_container(p, ends);
    }
    // A log past the cap is skipped like a missing one: the report then lacks the step count.
    let log = brake_params::read_text_capped(&p.plan.log, LOG_READ_CAP).unwrap_or_default();
    let r = plant_report(&log);
    if let (Some(n), Some(ns)) = (r.steps, p.plan.label.strip_suffix("/brake_plant_sim")) {
        ends.steps.insert(ns.to_string(), n);
        ends.expected.extend(expected_of_plant(ns, n));
    }
    let reached = r
        .sim_time()
        .map(|t| format!(", sim time {t:.4} s of {} s", plan.duration))
        .unwrap_or_default();
    println!(
        "brake_launch: {} finished{reached}: {}",
        p.plan.label,
        r.finished.as_deref().unwrap_or("(no summary in its log)")
    );
}

/// A train container's end: its units' steps and the states each published (the
/// recorder takes `brake_state` of every unit), from its end summary.
fn finish_container(p: &Proc, ends: &mut Ends) {
    let Some(path) = p.plan.end_summary.as_deref() else {
        return;
    };
    match ContainerEnd::read(path) {
        Ok(end) => {
            let steps = end.units.values().map(|u| u.steps).max().unwrap_or(0);
            let states: u64 = end.units.values().map(|u| u.states_published).sum();
            for (ns, u) in &end.units {
                ends.steps.insert(ns.clone(), u.steps);
                ends.expected
                    .insert(format!("{ns}/brake_state"), u.states_published);
            }
            println!(
                "brake_launch: {} finished: {} units, {steps} steps, {states} states published",
                p.plan.label,
                end.units.len()
            );
        }
        Err(e) => eprintln!(
            "brake_launch: warning: {}: {e:#} (the bag's completeness is not checked for its units)",
            p.plan.label
        ),
    }
}
