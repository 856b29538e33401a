//! `brake_analysis`: reproduce the paper (`paper --out DIR`), run a scenario file
//! (`simulate`), print the linear analysis at an operating point (`linear`), or analyse a
//! recorded bag next to the model (`bag BAG --out DIR [--scenario YAML]`).

use anyhow::Context;
use brake_analysis::experiments::Setup;
use brake_analysis::paper;
use brake_controller::closed_loop::{run_scenario, LoopInputs};
use brake_controller::linear::analyse;
use brake_controller::ControllerParams;
use brake_params::{load_ros_parameters, read_file};
use brake_plant_sim::scenario::Scenario;
use brake_plant_sim::PlantParams;
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Parser)]
#[command(
    name = "brake_analysis",
    version,
    about = "Offline analysis of the hydromechanically controlled railway disc brake"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(clap::Args)]
struct ParamFiles {
    /// ROS 2 parameter file with a `brake_plant_sim:` entry (defaults: docs/model.md, Parameters).
    #[arg(long)]
    plant_params: Option<PathBuf>,
    /// ROS 2 parameter file with a `brake_controller:` entry.
    #[arg(long)]
    controller_params: Option<PathBuf>,
}

impl ParamFiles {
    fn load(&self) -> anyhow::Result<(PlantParams, ControllerParams)> {
        let plant = match &self.plant_params {
            Some(p) => {
                load_ros_parameters(&read_file(p)?, "brake_plant_sim", &p.display().to_string())?
            }
            None => PlantParams::default(),
        };
        let controller = match &self.controller_params {
            Some(p) => {
                load_ros_parameters(&read_file(p)?, "brake_controller", &p.display().to_string())?
            }
            None => ControllerParams::default(),
        };
        Ok((plant, controller))
    }
}

#[derive(Subcommand)]
enum Command {
    /// Runs every experiment of the paper and writes figures, CSV, report.md and results.json.
    Paper {
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        jobs: Option<usize>,
        #[command(flatten)]
        params: ParamFiles,
    },
    /// Runs one scenario file on the in-process loop and writes its time series as CSV.
    Simulate {
        /// Scenario YAML (see launch_scripts/scenarios/).
        #[arg(long)]
        scenario: PathBuf,
        /// Output CSV file.
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        params: ParamFiles,
    },
    /// Analyses a recorded bag (steps, error response, Bode of sine segments) and, with
    /// --scenario, the model running the same scenario; writes report.md, analysis.json, PNGs.
    Bag {
        /// Bag directory (metadata.yaml and *.mcap) or a .mcap file.
        bag: PathBuf,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// Scenario YAML the recorded run used (see launch_scripts/scenarios/): the model
        /// runs it and is analysed alongside.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Namespace of the brake unit, e.g. /brake or /car1/bogie1/disc1 (default: the only
        /// unit in the bag, or the first in sorted order).
        #[arg(long)]
        namespace: Option<String>,
        /// Smallest jump of a held demand counted as a step [N].
        #[arg(long, default_value_t = 0.5)]
        step_threshold: f64,
        /// Largest deviation between samples of one held demand [N] (0: held exactly; for a
        /// measured demand about twice its noise).
        #[arg(long, default_value_t = 0.0)]
        demand_tolerance: f64,
        /// Model for --scenario: `coupled` (the paper's model) or `split` (the loop split as
        /// the nodes run it; a lockstep recording matches it exactly).
        #[arg(long, default_value = "coupled", value_parser = ["coupled", "split"])]
        model: String,
        #[command(flatten)]
        params: ParamFiles,
    },
    /// Prints the linear analysis (operating point, eq. 7 coefficients, margins) as JSON.
    Linear {
        /// Set pressure p_set [bar].
        #[arg(long)]
        p_set_bar: f64,
        /// Friction coefficient [1].
        #[arg(long, default_value_t = 0.38)]
        mu: f64,
        #[command(flatten)]
        params: ParamFiles,
    },
}

fn init_tracing() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .try_init();
}

fn main() -> std::process::ExitCode {
    init_tracing();
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Paper { out, jobs, params } => {
            if let Some(n) = jobs {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build_global()
                    .context("configuring worker threads")?;
            }
            let (plant, controller) = params.load()?;
            let setup = Setup {
                plant,
                controller,
                ..Setup::default()
            };
            let started = Instant::now();
            let bar = indicatif::ProgressBar::new(0);
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{elapsed:>4} [{bar:40}] {pos}/{len} experiments",
                )
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
                .progress_chars("=> "),
            );
            let (results, artifacts) =
                paper::compute(&setup, |n| bar.set_length(n), || bar.inc(1))?;
            bar.finish_and_clear();
            let computed = started.elapsed();
            paper::write_outputs(&out, &results, &artifacts)?;
            tracing::info!(
                out = %out.display(),
                compute_s = computed.as_secs_f64(),
                total_s = started.elapsed().as_secs_f64(),
                threads = rayon::current_num_threads(),
                "paper reproduction written"
            );
            println!(
                "wrote {}/report.md, results.json, *.png and csv/ in {:.1} s",
                out.display(),
                started.elapsed().as_secs_f64()
            );
            Ok(())
        }
        Command::Simulate {
            scenario,
            out,
            params,
        } => {
            let (plant, controller) = params.load()?;
            let text = read_file(&scenario)?;
            let sc = Scenario::from_yaml(&text, &scenario.display().to_string())?;
            let mut lp = brake_controller::BrakeLoop::new(plant, controller)?;
            let start = lp.initial_state();
            let (trace, end) = run_scenario(&mut lp, &sc, start)
                .with_context(|| format!("running scenario {}", sc.name))?;
            paper::write_trace(&out, &trace)?;
            println!(
                "{}: {} samples to {}; final F_S {:.3} N, p {:.4} bar",
                sc.name,
                trace.len(),
                out.display(),
                trace.supporting_force.last().copied().unwrap_or(0.0),
                end.plant.pressure / 1e5
            );
            Ok(())
        }
        Command::Bag {
            bag,
            out,
            scenario,
            namespace,
            step_threshold,
            demand_tolerance,
            model,
            params,
        } => {
            anyhow::ensure!(
                step_threshold.is_finite() && step_threshold > 0.0,
                "--step-threshold {step_threshold} must be a finite number > 0"
            );
            anyhow::ensure!(
                demand_tolerance.is_finite() && demand_tolerance >= 0.0,
                "--demand-tolerance {demand_tolerance} must be a finite number >= 0"
            );
            let options = brake_analysis::recorded::AnalysisOptions {
                step_threshold,
                demand_tolerance,
                model: if model == "split" {
                    brake_analysis::recorded::ModelKind::Split
                } else {
                    brake_analysis::recorded::ModelKind::Coupled
                },
                ..Default::default()
            };
            let (plant, controller) = params.load()?;
            let setup = Setup {
                plant,
                controller,
                ..Setup::default()
            };
            // Read the scenario first: a bad file fails before the bag is decoded.
            let scenario = match &scenario {
                Some(p) => Some(Scenario::from_yaml(
                    &read_file(p)?,
                    &p.display().to_string(),
                )?),
                None => None,
            };
            let report = brake_analysis::recorded::analyse_bag_with(
                &bag,
                namespace.as_deref(),
                scenario.as_ref(),
                &setup,
                &options,
                &out,
            )?;
            let a = &report.recorded;
            println!(
                "{} ({}): {} samples over {:.3} s; {} steps, {} steady periods, {} sine segments",
                report.source,
                a.namespace,
                a.samples,
                a.duration,
                a.steps.len(),
                a.error_windows.len(),
                a.sweeps.iter().map(|s| s.points.len()).sum::<usize>()
            );
            if let Some(c) = &report.model {
                let d = c.max_abs_fs_difference;
                let shown = if d != 0.0 && d < 1e-3 {
                    format!("{d:.3e}")
                } else {
                    format!("{d:.4}")
                };
                println!(
                    "model {}: max |F_S recorded - F_S model| {shown} N at {:.4} s",
                    c.scenario, c.max_abs_fs_difference_time
                );
            }
            println!(
                "wrote {}/report.md, analysis.json and figures",
                out.display()
            );
            Ok(())
        }
        Command::Linear {
            p_set_bar,
            mu,
            params,
        } => {
            let (plant, controller) = params.load()?;
            anyhow::ensure!(
                p_set_bar.is_finite() && p_set_bar >= 0.0,
                "--p-set-bar {p_set_bar} must be a finite number >= 0"
            );
            anyhow::ensure!((0.0..=1.0).contains(&mu), "--mu {mu} must lie in [0, 1]");
            let demand = p_set_bar * 1e5 * controller.spool.set_area();
            let mut lp = brake_controller::BrakeLoop::new(plant, controller)?;
            let report = analyse(&mut lp, &LoopInputs::constant(demand, mu))?;
            println!("{}", serde_json::to_string_pretty(&report)?);
            Ok(())
        }
    }
}
