//! `brake_launch`: one command for the closed loop across processes.
//!
//! ```text
//! brake_launch --scenario paper --units 4          # 4 brake units, lockstep, localhost discovery
//! brake_launch node brake_controller --ros-args ... # run one node (what the launcher spawns)
//! ```
//! Each unit gets a plant, a controller and a disturbance generator, each its own process,
//! in namespace `/brake` (one unit) or `/car<c>/bogie<b>/disc<d>` (several). The launcher
//! supervises them: when every plant has run the scenario it stops the rest with SIGINT;
//! if any node fails it stops all and exits non-zero naming the node. SIGINT/SIGTERM to the
//! launcher stop everything cleanly. Discovery is restricted to localhost unless
//! `ROS_AUTOMATIC_DISCOVERY_RANGE` is set or `--discovery subnet` is given.

use anyhow::{bail, Context};
use clap::Parser;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

const REPO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/..");

#[derive(Parser)]
#[command(
    name = "brake_launch",
    version,
    about = "Start the brake node suite as separate processes for a scenario"
)]
struct Args {
    /// Scenario name (a file stem in launch_scripts/scenarios/, `paper` = paper_steps) or a path.
    #[arg(long, default_value = "paper")]
    scenario: String,
    /// Number of brake units, each with its own plant, controller and disturbance generator.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=64))]
    units: u32,
    /// Discovery range when ROS_AUTOMATIC_DISCOVERY_RANGE is not set: localhost or subnet.
    #[arg(long, default_value = "localhost", value_parser = ["localhost", "subnet"])]
    discovery: String,
    /// Directory for the nodes' log files.
    #[arg(long, default_value = "out/launch")]
    log_dir: PathBuf,
    /// Directory with brake_plant_sim.yaml and brake_controller.yaml.
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/params"))]
    params_dir: PathBuf,
    /// Seconds to wait for a node to stop after SIGINT before killing it.
    #[arg(long, default_value_t = 3.0)]
    stop_timeout: f64,
    /// Directory for this run's bag and analysis (must not exist); default
    /// `out/runs/<scenario>-<unix time>`.
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Do not record a bag (and so do not analyse the run).
    #[arg(long)]
    no_record: bool,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

fn namespace(unit: u32, units: u32) -> String {
    if units == 1 {
        return "/brake".into();
    }
    let i = unit - 1;
    format!(
        "/car{}/bogie{}/disc{}",
        i / 4 + 1,
        (i / 2) % 2 + 1,
        i % 2 + 1
    )
}

fn resolve_scenario(s: &str) -> anyhow::Result<PathBuf> {
    let p = Path::new(s);
    if p.exists() {
        return Ok(p.to_path_buf());
    }
    let stem = if s == "paper" { "paper_steps" } else { s };
    let p = Path::new(REPO)
        .join("launch_scripts/scenarios")
        .join(format!("{stem}.yaml"));
    if p.exists() {
        return Ok(p);
    }
    let known: Vec<String> = std::fs::read_dir(Path::new(REPO).join("launch_scripts/scenarios"))
        .map(|d| {
            d.filter_map(|e| e.ok())
                .map(|e| {
                    e.path()
                        .file_stem()
                        .unwrap_or_default()
                        .to_string_lossy()
                        .to_string()
                })
                .collect()
        })
        .unwrap_or_default();
    bail!("no scenario `{s}`: not a file, and not one of {known:?}")
}

struct Proc {
    label: String,
    log: PathBuf,
    child: Child,
    is_plant: bool,
    done: bool,
}

fn signal(p: &Proc, sig: libc::c_int) {
    // SAFETY: kill(2) on a child pid we own; failure (already gone) is harmless.
    unsafe {
        libc::kill(p.child.id() as libc::pid_t, sig);
    }
}

fn stop_all(procs: &mut [Proc], timeout: Duration) {
    for p in procs.iter().filter(|p| !p.done) {
        signal(p, libc::SIGINT);
    }
    let end = Instant::now() + timeout;
    for p in procs.iter_mut().filter(|p| !p.done) {
        loop {
            match p.child.try_wait() {
                Ok(Some(_)) => break,
                _ if Instant::now() >= end => {
                    eprintln!("brake_launch: {} did not stop in time, killing it", p.label);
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

fn launch(args: Args) -> anyhow::Result<()> {
    let scenario_path = resolve_scenario(&args.scenario)?;
    let text = std::fs::read_to_string(&scenario_path)
        .with_context(|| format!("reading {}", scenario_path.display()))?;
    let scenario = brake_plant_sim::scenario::Scenario::from_yaml(
        &text,
        &scenario_path.display().to_string(),
    )?;
    for f in ["brake_plant_sim.yaml", "brake_controller.yaml"] {
        let p = args.params_dir.join(f);
        anyhow::ensure!(p.exists(), "parameter file {} is missing", p.display());
    }
    std::fs::create_dir_all(&args.log_dir)
        .with_context(|| format!("creating {}", args.log_dir.display()))?;
    let exe = std::env::current_exe().context("locating brake_launch")?;
    let range = std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE")
        .unwrap_or_else(|_| args.discovery.to_uppercase());
    // SAFETY: installing a handler that only stores to an atomic.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
    let plant_params = args.params_dir.join("brake_plant_sim.yaml");
    let controller_params = args.params_dir.join("brake_controller.yaml");
    let scenario_arg = format!("scenario:={}", scenario_path.display());
    let duration_arg = format!("node.duration:={}", scenario.duration);
    let mut procs: Vec<Proc> = Vec::new();
    let run_dir = match (&args.run_dir, args.no_record) {
        (_, true) => None,
        (Some(d), false) => Some(d.clone()),
        (None, false) => {
            let secs = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0);
            Some(PathBuf::from(format!("out/runs/{}-{secs}", scenario.name)))
        }
    };
    let units: Vec<String> = (1..=args.units).map(|u| namespace(u, args.units)).collect();
    if let Some(dir) = &run_dir {
        anyhow::ensure!(
            !dir.exists(),
            "run directory {} already exists; choose another with --run-dir",
            dir.display()
        );
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let bag = dir.join("bag");
        let log = args.log_dir.join("brake_recorder.log");
        let summary = dir.join("recorder_summary.json");
        let child = Command::new(&exe)
            .args(["node", "brake_recorder", "--ros-args", "-r", "__ns:=/"])
            .arg("-p")
            .arg(format!("output:={}", bag.display()))
            .arg("-p")
            .arg(format!("namespaces:={}", units.join(",")))
            // Every unit topic and, with several units, each unit's own clock (remapped to
            // `<ns>/clock` below) besides the global ones.
            .args(if units.len() > 1 {
                vec![
                    "-p".to_string(),
                    "include_regex:=.*".to_string(),
                    "-p".to_string(),
                    format!(
                        "topics:={}",
                        units
                            .iter()
                            .map(|u| format!("{u}/clock"))
                            .collect::<Vec<_>>()
                            .join(",")
                    ),
                ]
            } else {
                vec![]
            })
            .env("ROS_AUTOMATIC_DISCOVERY_RANGE", &range)
            .stdout(
                std::fs::File::create(&summary)
                    .with_context(|| format!("creating {}", summary.display()))?,
            )
            .stderr(
                std::fs::File::create(&log)
                    .with_context(|| format!("creating {}", log.display()))?,
            )
            .spawn()
            .context("starting the recorder")?;
        procs.push(Proc {
            label: "brake_recorder".into(),
            log,
            child,
            is_plant: false,
            done: false,
        });
        // Each plant waits for the recorder's readers on all its topics (below); the head
        // start covers the recorder's readers of the other nodes' topics.
        std::thread::sleep(Duration::from_secs(1));
    }
    // Each plant waits for its controller (and the recorder) to read supporting_force and,
    // when recording, for the recorder's reader on every topic it publishes, so that each
    // unit's bag starts at step 0.
    let readers = format!(
        "node.wait_for_subscribers:={}",
        1 + u32::from(run_dir.is_some())
    );
    let every_topic = format!(
        "node.min_readers_per_topic:={}",
        2 * u32::from(run_dir.is_some())
    );
    println!(
        "brake_launch: scenario `{}` ({} s), {} unit(s), discovery {range}, logs in {}",
        scenario.name,
        scenario.duration,
        args.units,
        args.log_dir.display()
    );
    for unit in 1..=args.units {
        let ns = namespace(unit, args.units);
        let ns_arg = format!("__ns:={ns}");
        // Several lockstep plants must not share /clock: each unit keeps its own.
        let clock_remap = format!("/clock:={}/clock", ns.trim_end_matches('/'));
        let mut common: Vec<String> = vec!["--ros-args".into(), "-r".into(), ns_arg];
        if args.units > 1 {
            common.extend(["-r".into(), clock_remap]);
        }
        let nodes: [(&str, Vec<String>, bool); 3] = [
            (
                "brake_controller",
                vec![
                    "--params-file".into(),
                    controller_params.display().to_string(),
                    "-p".into(),
                    "node.wait_for_demand:=true".into(),
                ],
                false,
            ),
            (
                "brake_disturbance",
                vec!["-p".into(), scenario_arg.clone()],
                false,
            ),
            (
                "brake_plant_sim",
                vec![
                    "--params-file".into(),
                    plant_params.display().to_string(),
                    "-p".into(),
                    "node.wait_for_disturbance:=true".into(),
                    "-p".into(),
                    duration_arg.clone(),
                    "-p".into(),
                    readers.clone(),
                    "-p".into(),
                    every_topic.clone(),
                ],
                true,
            ),
        ];
        for (node, extra, is_plant) in nodes {
            let label = format!("{}/{node}", ns.trim_end_matches('/'));
            let log = args.log_dir.join(format!(
                "{}_{node}.log",
                ns.trim_start_matches('/').replace('/', "_")
            ));
            let stderr = std::fs::File::create(&log)
                .with_context(|| format!("creating {}", log.display()))?;
            let child = Command::new(&exe)
                .arg("node")
                .arg(node)
                .args(&common)
                .args(&extra)
                .env("ROS_AUTOMATIC_DISCOVERY_RANGE", &range)
                .stdout(Stdio::null())
                .stderr(stderr)
                .spawn()
                .with_context(|| format!("starting {label}"))?;
            procs.push(Proc {
                label,
                log,
                child,
                is_plant,
                done: false,
            });
        }
    }
    let started = Instant::now();
    let timeout = Duration::from_secs_f64(args.stop_timeout);
    loop {
        if STOP.load(Ordering::SeqCst) {
            println!("brake_launch: stopping all nodes");
            stop_all(&mut procs, timeout);
            bail!("interrupted");
        }
        let mut failed = None;
        for p in procs.iter_mut().filter(|p| !p.done) {
            if let Some(status) = p.child.try_wait().context("polling a node")? {
                p.done = true;
                if !(status.success() && p.is_plant) {
                    failed = Some(format!("{} exited with {status}", p.label));
                    break;
                }
                println!(
                    "brake_launch: {} finished the scenario after {:.1} s",
                    p.label,
                    started.elapsed().as_secs_f64()
                );
                let summary = std::fs::read_to_string(&p.log).ok().and_then(|t| {
                    t.lines()
                        .rev()
                        .find(|l| l.contains("plant finished"))
                        .map(|l| {
                            l.split("plant finished")
                                .nth(1)
                                .unwrap_or("")
                                .trim()
                                .to_string()
                        })
                });
                if let Some(s) = summary {
                    println!("  {s}");
                }
            }
        }
        if let Some(f) = failed {
            stop_all(&mut procs, timeout);
            bail!("{f}; see the logs in {}", args.log_dir.display());
        }
        if procs.iter().filter(|p| p.is_plant).all(|p| p.done) {
            // The last samples still reach the recorder.
            std::thread::sleep(Duration::from_millis(300));
            stop_all(&mut procs, timeout);
            println!(
                "brake_launch: all {} unit(s) done in {:.1} s",
                args.units,
                started.elapsed().as_secs_f64()
            );
            if let Some(dir) = &run_dir {
                report_run(dir, &scenario, &units)?;
            }
            return Ok(());
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// After a recorded run: the recorder's counts, and the bag analysed per unit next to it.
fn report_run(
    dir: &Path,
    scenario: &brake_plant_sim::scenario::Scenario,
    units: &[String],
) -> anyhow::Result<()> {
    let bag = dir.join("bag");
    let summary = std::fs::read_to_string(dir.join("recorder_summary.json")).unwrap_or_default();
    let v: serde_json::Value = serde_json::from_str(summary.trim())
        .with_context(|| format!("the recorder left no summary in {}", dir.display()))?;
    let (mut written, mut dropped, mut missed) = (0u64, 0u64, 0u64);
    if let Some(t) = v["topics"].as_object() {
        for c in t.values() {
            written += c["written"].as_u64().unwrap_or(0);
            dropped += c["dropped"].as_u64().unwrap_or(0);
            missed += c["missed"].as_u64().unwrap_or(0);
        }
    }
    println!(
        "brake_launch: bag {} ({written} messages written, {dropped} dropped by the recorder, \
         {missed} lost in transport before it)",
        bag.display()
    );
    for ns in units {
        let out = dir
            .join("analysis")
            .join(ns.trim_start_matches('/').replace('/', "_"));
        // `brake_analysis bag` for one unit: its metrics next to the model of the scenario.
        brake_analysis::recorded::analyse_bag(
            &bag,
            Some(ns),
            Some(scenario),
            &Default::default(),
            &out,
        )
        .with_context(|| format!("analysing {ns} in {}", bag.display()))?;
        println!(
            "brake_launch: analysis of {ns}: {}",
            out.join("report.md").display()
        );
    }
    Ok(())
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().collect();
    if argv.get(1).map(String::as_str) == Some("node") {
        let Some(node) = argv.get(2) else {
            eprintln!("brake_launch node: name a node (brake_plant_sim, brake_controller, brake_disturbance)");
            return ExitCode::FAILURE;
        };
        let mut args = vec![node.clone()];
        args.extend(argv[3..].iter().cloned());
        return match node.as_str() {
            "brake_plant_sim" => brake_plant_sim_node::plant_shell::node_main(args),
            "brake_disturbance" => brake_plant_sim_node::disturbance_shell::node_main(args),
            "brake_controller" => brake_controller_node::shell::node_main(args),
            "brake_recorder" => brake_recorder::shell::node_main(args),
            other => {
                eprintln!("brake_launch node: unknown node `{other}` (brake_plant_sim, brake_controller, brake_disturbance, brake_recorder)");
                ExitCode::FAILURE
            }
        };
    }
    match launch(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("brake_launch: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
