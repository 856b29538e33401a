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

mod hosts;
mod locate;
mod plan;
mod report;
mod supervise;
mod train_report;

use anyhow::Context;
use brake_plant_sim::scenario::Scenario;
use clap::Parser;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser, Debug)]
#[command(
    name = "brake_launch",
    version,
    about = "Start the brake node suite as separate processes for a scenario",
    after_help = "Parameter and scenario files are looked up in launch_scripts/ of the checkout \
                  the executable (or the current directory) is in; elsewhere pass --params-dir \
                  and a scenario path.\n\
                  `brake_launch node <name> --ros-args ...` runs one node (brake_plant_sim, \
                  brake_controller, brake_disturbance, brake_recorder), as the launcher does."
)]
pub struct Args {
    /// Scenario name (a file stem in launch_scripts/scenarios/, `paper` = paper_steps) or a
    /// path [default: paper; with --train: train_brake_step].
    #[arg(long)]
    scenario: Option<String>,
    /// Number of brake units, each with its own plant, controller and disturbance generator.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..=64))]
    units: u32,
    /// A train of CARS cars, eight composed brake units each (`/car<c>/bogie<b>/disc<d>`:
    /// plant and valve in one node, as on the vehicle), in real time: containers of
    /// units (one process and DDS participant each), their disturbance generators (which
    /// also play the scenario's demand to every unit: the train's brake command) and the
    /// recorder of every unit's brake_state and force_demand.
    #[arg(long, value_name = "CARS", conflicts_with_all = ["units", "secure"],
          value_parser = clap::value_parser!(u32).range(1..=64))]
    train: Option<u32>,
    /// With --train: containers to share the cars among [default: one per core, at most
    /// one per car].
    #[arg(long, requires = "train", value_parser = clap::value_parser!(u32).range(1..=64))]
    containers: Option<u32>,
    /// With --train: samples per second of each unit's mu, dy, dx and demand [Hz]; the
    /// units ramp between samples (node.input_hold: first_order).
    #[arg(long, default_value_t = 20.0, requires = "train", value_parser = rate)]
    disturbance_rate: f64,
    /// With --train: the generators send no demand; bogie software (or `ros2 topic pub`)
    /// commands each unit's force_demand.
    #[arg(long, requires = "train")]
    external_demand: bool,
    /// With --train (at least 2 cars): split the train over two simulated hosts, network
    /// namespaces of the run's own joined by one veth link (like two cars' networks):
    /// the first half of the containers on the first, the rest and the recorder on the
    /// second, so every state of the first half crosses the link. Needs root (ip netns);
    /// the nodes discover over the link (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET).
    #[arg(long, requires = "train")]
    two_hosts: bool,
    /// Discovery range when ROS_AUTOMATIC_DISCOVERY_RANGE is not set: localhost or subnet.
    #[arg(long, default_value = "localhost", value_parser = ["localhost", "subnet"])]
    discovery: String,
    /// Directory for the nodes' log files [default: <run dir>/logs].
    #[arg(long)]
    log_dir: Option<PathBuf>,
    /// Directory with brake_plant_sim.yaml and brake_controller.yaml
    /// [default: launch_scripts/params of the checkout].
    #[arg(long)]
    params_dir: Option<PathBuf>,
    /// Seconds to wait for the nodes to stop after SIGINT before killing them.
    #[arg(long, default_value_t = 3.0, value_parser = seconds)]
    stop_timeout: f64,
    /// Directory for this run's logs, bag and analysis (must not exist)
    /// [default: out/runs/<scenario>-<unix time>].
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Do not record a bag (and so do not analyse the run).
    #[arg(long)]
    no_record: bool,
    /// Run every node secured (SROS2: DDS Security, one enclave per node, strategy
    /// Enforce), with a keystore made for the run in <run dir>/keystore unless --keystore
    /// names one.
    #[arg(long)]
    secure: bool,
    /// With --secure: an existing keystore (brake_keystore or `ros2 security`) holding an
    /// enclave for every node of the run (`brake_keystore policy` lists them).
    #[arg(long, requires = "secure")]
    keystore: Option<PathBuf>,
}

/// A finite, non-negative number of seconds below a day (what `Duration` can hold).
fn seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if v.is_finite() && (0.0..86_400.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{s} is not between 0 and 86400 s"))
    }
}

/// A sample rate within 0.1 Hz to 10 kHz (the generator's `publish_rate` range and a 2 kHz
/// loop's sense).
fn rate(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if v.is_finite() && (0.1..=10_000.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("{s} Hz is not between 0.1 and 10000 Hz"))
    }
}

/// Finds the files and reads the scenario: everything [`plan::plan`] needs from outside.
fn resolve(args: &Args) -> anyhow::Result<(plan::Resolved, Scenario)> {
    let share = locate::find_share_dir(&locate::search_starts());
    let default = if args.train.is_some() {
        "train_brake_step"
    } else {
        "paper"
    };
    let name = args.scenario.as_deref().unwrap_or(default);
    let scenario_path = locate::scenario_path(name, share.as_deref())?;
    let text = brake_params::read_file(&scenario_path)?;
    let scenario = Scenario::from_yaml(&text, &scenario_path.display().to_string())?;
    let params_dir = locate::params_dir(args.params_dir.as_deref(), share.as_deref())?;
    let resolved = plan::Resolved {
        exe: std::env::current_exe().context("locating brake_launch itself")?,
        scenario_path,
        scenario_name: scenario.name.clone(),
        duration: scenario.duration,
        params_dir,
        discovery_env: std::env::var("ROS_AUTOMATIC_DISCOVERY_RANGE").ok(),
        unix_time_s: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_secs())
            .unwrap_or(0),
        cores: std::thread::available_parallelism().map_or(1, |n| n.get() as u32),
        uses_plant_state: scenario.uses_plant_state(),
        pid: std::process::id(),
    };
    Ok((resolved, scenario))
}

fn launch(args: Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        !args.two_hosts || args.train.is_some_and(|cars| cars >= 2),
        "--two-hosts needs a train of at least 2 cars (one container on each host)"
    );
    let (resolved, scenario) = resolve(&args)?;
    let plan = plan::plan(&args, &resolved);
    supervise::create_dirs(&plan)?;
    // Removed when the launch ends, however it ends.
    let hosts = hosts::Hosts::create(&plan.hosts)?;
    if let Some(line) = hosts.describe() {
        println!("brake_launch: {line}");
    }
    if let Some(ks) = &plan.keystore {
        if args.keystore.is_none() {
            make_run_keystore(&plan, ks, resolved.unix_time_s as i64)?;
        }
    }
    let stop = supervise::stop_on_signals()?;
    let finished = supervise::supervise(&plan, &stop, Duration::from_secs_f64(args.stop_timeout))?;
    match &plan.recorder {
        Some(rec) => report_run(&plan, rec, &scenario, &finished),
        None => Ok(()),
    }
}

/// The keystore of a `--secure` run: the suite's policy for the run's units, one enclave
/// per node it starts.
fn make_run_keystore(plan: &plan::Plan, dir: &std::path::Path, now: i64) -> anyhow::Result<()> {
    let namespaces: Vec<&str> = plan.units.iter().map(|u| u.namespace.as_str()).collect();
    let policy = brake_security::product::policy_xml(&namespaces);
    let enclaves = brake_security::policy::parse(&policy)?;
    let domain = brake_security::env::domain_id(|k| std::env::var(k).ok())?;
    let ks = brake_security::Keystore::create(dir, domain, now)
        .with_context(|| format!("making the run's keystore {}", dir.display()))?;
    std::fs::write(dir.join("policy.xml"), &policy)
        .with_context(|| format!("writing {}", dir.join("policy.xml").display()))?;
    for e in plan.processes().filter_map(|p| p.enclave.as_deref()) {
        let grants = enclaves
            .iter()
            .find(|x| x.path == e)
            .map(|x| x.grants.clone())
            .with_context(|| format!("the suite's policy has no enclave {e}"))?;
        ks.create_enclave(e, &grants, domain, now)?;
    }
    println!("brake_launch: secured, keystore {}", dir.display());
    Ok(())
}

/// After a recorded run: the recorder's counts, and the bag analysed per unit next to it.
fn report_run(
    plan: &plan::Plan,
    rec: &plan::RecorderPlan,
    scenario: &Scenario,
    finished: &supervise::Finished,
) -> anyhow::Result<()> {
    let mut summary = report::RecorderSummary::read(&rec.summary, &rec.process.log)?;
    let tails = summary.count_missing_tails(&finished.expected);
    if let Some(e) = &summary.error {
        anyhow::bail!(
            "the recorder stopped early: {e}; the bag {} keeps what it wrote before",
            rec.bag.display()
        );
    }
    let (written, dropped, missed) = summary.totals();
    println!(
        "brake_launch: bag {} ({written} messages written, {dropped} dropped by the recorder, \
         {missed} lost in transport before it)",
        rec.bag.display()
    );
    for (topic, tail) in &tails {
        eprintln!(
            "brake_launch: warning: {tail} samples of {topic} never reached the recorder, \
             at the start or the end of the topic (no gap between those it has; counted as \
             lost in transport)"
        );
    }
    for (ns, lacking) in summary.incomplete_units(&finished.expected) {
        let published = finished.expected[&format!("{ns}/brake_state")];
        eprintln!(
            "brake_launch: warning: the bag lacks {lacking} of {ns}'s {published} states: \
             samples of its brake_state did not reach the recorder"
        );
    }
    if let Some(namespaces) = &plan.train {
        return report_train(plan, rec, namespaces);
    }
    for unit in &plan.units {
        let ns = &unit.namespace;
        let out = plan.analysis_dir(ns);
        // `brake_analysis bag` for one unit: its metrics next to the model of the scenario.
        let report = brake_analysis::recorded::analyse_bag(
            &rec.bag,
            Some(ns),
            Some(scenario),
            &Default::default(),
            &out,
        )
        .with_context(|| format!("analysing {ns} in {}", rec.bag.display()))?;
        if let Some(c) = report
            .model
            .as_ref()
            .filter(|c| c.recording_ends_early_by > 0.0)
        {
            eprintln!(
                "brake_launch: warning: the analysis of {ns} covers {:.4} s less than the \
                 scenario: its recording ends early",
                c.recording_ends_early_by
            );
        }
        println!(
            "brake_launch: analysis of {ns}: {}",
            out.join("report.md").display()
        );
    }
    Ok(())
}

/// After a recorded train run: how closely each unit's F_S held its demand, from the bag
/// (`train_report.json` in the run directory, the worst units printed).
fn report_train(
    plan: &plan::Plan,
    rec: &plan::RecorderPlan,
    namespaces: &[String],
) -> anyhow::Result<()> {
    let report = train_report::TrainReport::from_bag(&rec.bag, namespaces)?;
    let path = plan.run_dir.join("train_report.json");
    std::fs::write(&path, serde_json::to_string_pretty(&report)?)
        .with_context(|| format!("writing {}", path.display()))?;
    println!("brake_launch: {}", report.headline());
    for u in report.worst(3) {
        println!("brake_launch:   {}", u.line());
    }
    println!("brake_launch: train report {}", path.display());
    Ok(())
}

/// The nodes `brake_launch node <name>` runs.
const NODES: &str =
    "brake_plant_sim, brake_unit, brake_controller, brake_disturbance, brake_recorder";

/// `brake_launch node <name> [--ros-args ...]`: runs one node in this process, as the
/// launcher spawns them.
fn node(argv: &[String]) -> ExitCode {
    let usage = format!(
        "Usage: brake_launch node <NAME> [--ros-args ...]\n\nRuns one node in this process, \
         as brake_launch starts each of them.\nNAME: {NODES}"
    );
    let Some(node) = argv.first() else {
        eprintln!("brake_launch node: name a node\n{usage}");
        return ExitCode::from(2);
    };
    let args: Vec<String> = argv.to_vec();
    match node.as_str() {
        "-h" | "--help" => {
            println!("{usage}");
            ExitCode::SUCCESS
        }
        "brake_plant_sim" => brake_plant_sim_node::plant_shell::node_main(args),
        "brake_unit" => brake_plant_sim_node::plant_shell::unit_main(args),
        "brake_disturbance" => brake_disturbance::shell::node_main(args),
        "brake_controller" => brake_controller_node::shell::node_main(args),
        "brake_recorder" => brake_recorder::shell::node_main(args),
        other => {
            eprintln!("brake_launch node: unknown node `{other}`\n{usage}");
            ExitCode::from(2)
        }
    }
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().collect();
    if argv.get(1).map(String::as_str) == Some("node") {
        return node(&argv[2..]);
    }
    match launch(Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("brake_launch: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stop_timeout_must_be_a_duration() {
        let parse = |v: &str| {
            Args::try_parse_from(["brake_launch".to_string(), format!("--stop-timeout={v}")])
        };
        assert_eq!(parse("0.5").unwrap().stop_timeout, 0.5);
        // Duration::from_secs_f64 panics on these; they must be usage errors instead.
        for bad in ["-1", "NaN", "inf", "1e30", "soon"] {
            let e = parse(bad).unwrap_err().to_string();
            assert!(e.contains("--stop-timeout"), "{bad}: {e}");
        }
    }
}
