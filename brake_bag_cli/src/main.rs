//! `brake_bag`: tools for the brake suite's bags (rosbag2-compatible MCAP).
//!
//! ```text
//! brake_bag info BAG [--json]                 topics, types, counts, duration, rate per topic
//! brake_bag recover BAG OUTPUT                a killed recorder's bag -> a complete bag
//! brake_bag play BAG [--rate R] [--loop] [--start-offset S] [--topics T..] [--regex P]
//!                [--exclude P] [--remap FROM:=TO..] [--clock HZ] [--wait-for-subscribers N]
//!                [--delay S] [--answer-topic T [--answer-type pkg/msg/Type]]
//!                [--ros-args ...]             publish the bag back onto DDS (with
//!                                             --answer-topic: closed loop, one stamp at a
//!                                             time, for a lockstep controller under test)
//! brake_bag regress BAG [--namespace NS] [--order stamp|receive] [--tolerance M] [--json]
//!                [--ros-args --params-file F -p name:=value]
//!                                             replay the recorded inputs through the
//!                                             controller offline and compare its commands
//! ```
//! Exit codes: 0 success, 1 error (the message names the file and what is wrong),
//! 2 usage error, 3 `regress` found commands that differ from the recorded ones.

use anyhow::Context as _;
use brake_bag::BagReader;
use brake_bag_cli::{info, play, regress};
use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser, Debug)]
#[command(
    name = "brake_bag",
    version,
    about = "Inspect, recover, replay and regress brake bags"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Topics, types, message counts, duration and rate per topic.
    Info {
        /// Bag directory or .mcap file.
        bag: PathBuf,
        /// Print JSON instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Rebuild a complete bag from one whose recorder was killed (keeps every message up to
    /// the first damaged record).
    Recover {
        bag: PathBuf,
        /// New bag directory (must not exist).
        output: PathBuf,
    },
    /// Publish a bag onto DDS at its recorded pace.
    Play {
        bag: PathBuf,
        /// Speed relative to the recording.
        #[arg(long, default_value_t = 1.0)]
        rate: f64,
        /// Play again from the start offset when the end is reached.
        #[arg(long = "loop")]
        looping: bool,
        /// Skip this much of the bag's beginning [s].
        #[arg(long, default_value_t = 0.0)]
        start_offset: f64,
        /// Only these topics (full names).
        #[arg(long, num_args = 1..)]
        topics: Vec<String>,
        /// Only topics matching this regular expression.
        #[arg(long)]
        regex: Option<String>,
        /// Never topics matching this regular expression.
        #[arg(long)]
        exclude: Option<String>,
        /// Publish topic FROM under the name TO (full names).
        #[arg(long, num_args = 1..)]
        remap: Vec<String>,
        /// Publish /clock with the bag time at this rate [Hz] (the bag's own /clock is then
        /// not played).
        #[arg(long)]
        clock: Option<f64>,
        /// Wait until every topic has this many readers before playing.
        #[arg(long, default_value_t = 0)]
        wait_for_subscribers: usize,
        /// Give up waiting for readers after this long [s].
        #[arg(long, default_value_t = 30.0)]
        wait_timeout: f64,
        /// Sleep this long before the first message, after the readers are there [s].
        #[arg(long, default_value_t = 0.0)]
        delay: f64,
        /// Closed-loop replay: wait for this topic to answer each stamp before sending
        /// later ones (e.g. the valve_command of a lockstep controller under test).
        #[arg(long)]
        answer_topic: Option<String>,
        /// ROS type of --answer-topic (any type that starts with a std_msgs/Header).
        #[arg(long, default_value = "brake_msgs/msg/ValveCommand")]
        answer_type: String,
        /// Go on without an answer after this long [s].
        #[arg(long, default_value_t = 1.0)]
        answer_timeout: f64,
    },
    /// Feed a bag's recorded controller inputs through the controller offline and report
    /// where its valve commands differ from the recorded ones.
    Regress {
        bag: PathBuf,
        /// Brake unit to replay (default: the bag's only unit).
        #[arg(long)]
        namespace: Option<String>,
        /// Feed order of the inputs.
        #[arg(long, value_enum, default_value_t = regress::FeedOrder::Stamp)]
        order: regress::FeedOrder,
        /// Largest spool-position difference still counted as equal [m].
        #[arg(long, default_value_t = 1e-12)]
        tolerance: f64,
        /// How many differing stamps to list.
        #[arg(long, default_value_t = 10)]
        max_reported: usize,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> ExitCode {
    // `--ros-args ...` (node name, remaps, parameters, params files) is split off first, as
    // every node of the suite does.
    let start = match brake_node::ros::startup_from(std::env::args().collect()) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("brake_bag: error: {e:#}");
            return ExitCode::from(2);
        }
    };
    let cli = match Cli::try_parse_from(&start.own_args) {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return ExitCode::from(if e.use_stderr() { 2 } else { 0 });
        }
    };
    let rt = match brake_node::ros::runtime("brake_bag") {
        Ok(rt) => rt,
        Err(code) => return code,
    };
    match rt.block_on(execute(cli.command, start)) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("brake_bag: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

async fn execute(cmd: Command, start: brake_node::ros::Startup) -> anyhow::Result<ExitCode> {
    match cmd {
        Command::Info { bag, json } => {
            let info = BagReader::open(&bag)?.info()?;
            if json {
                println!("{}", serde_json::to_string_pretty(&info::json(&info))?);
            } else {
                print!("{}", info::render(&info));
            }
        }
        Command::Recover { bag, output } => {
            let r = brake_bag::recover(&bag, &output)?;
            for (file, why) in &r.damaged {
                eprintln!("brake_bag: {}: {why}", file.display());
            }
            println!(
                "{}",
                serde_json::json!({
                    "output": r.output,
                    "messages": r.message_count(),
                    "topics": r.topics,
                    "last_log_time_ns": r.last_log_time,
                    "damaged_files": r.damaged.iter().map(|d| d.0.clone()).collect::<Vec<_>>(),
                })
            );
        }
        Command::Play {
            bag,
            rate,
            looping,
            start_offset,
            topics,
            regex,
            exclude,
            remap,
            clock,
            wait_for_subscribers,
            wait_timeout,
            delay,
            answer_topic,
            answer_type,
            answer_timeout,
        } => {
            let opts = play::PlayOptions {
                pace: play::Pace {
                    rate,
                    start_offset,
                    looping,
                },
                selection: play::Selection::new(
                    topics,
                    regex.as_deref(),
                    exclude.as_deref(),
                    &remap,
                )?,
                clock_hz: clock,
                wait_for_subscribers,
                wait_timeout,
                delay,
                answer: answer_topic.map(|t| (t, answer_type)),
                answer_timeout,
            };
            let s = play::play(&start, &bag, &opts)
                .await
                .with_context(|| format!("playing {}", bag.display()))?;
            println!("{}", serde_json::to_string(&s)?);
        }
        Command::Regress {
            bag,
            namespace,
            order,
            tolerance,
            max_reported,
            json,
        } => {
            let tree = brake_node::ros::load_params::<brake_controller_node::ControllerNodeConfig>(
                &start,
                "brake_controller",
            )?;
            let reader = BagReader::open(&bag)?;
            let r = regress::regress(
                &reader,
                tree.config().clone(),
                namespace.as_deref(),
                order,
                tolerance,
                max_reported,
            )
            .await?;
            if json {
                println!("{}", serde_json::to_string_pretty(&r)?);
            } else {
                print!("{}", regress::render(&r));
            }
            if !r.reproduced() {
                return Ok(ExitCode::from(3));
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
