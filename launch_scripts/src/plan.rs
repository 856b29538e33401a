//! What a launch starts, decided before anything is started: per unit the namespace and
//! each process's program, arguments, environment and log file; the recorder's
//! configuration; the run directory. [`plan`] is pure: the files it names were found
//! beforehand ([`Resolved`]), so it is tested without processes, DDS or a file system.

use crate::Args;
use std::path::{Path, PathBuf};

/// The nodes that end with the scenario stay up until the launcher stops them, so that it
/// can stop the recorder first, while every writer is still there to repair a sample the
/// recorder lacks (DDS drops samples that arrive after their writer left).
const STAY_UNTIL_SIGNAL: &str = "stay_until_signal";

/// Niceness of a recorded unit's loop nodes (the recorder keeps the launcher's).
pub const LOOP_NICE: i32 = 10;

/// Everything [`plan`] needs from outside the command line, looked up once beforehand.
#[derive(Debug, Clone, PartialEq)]
pub struct Resolved {
    /// The multi-call binary that runs each node (`<exe> node <name> ...`).
    pub exe: PathBuf,
    pub scenario_path: PathBuf,
    pub scenario_name: String,
    /// Simulated duration of the scenario [s].
    pub duration: f64,
    /// Holds brake_plant_sim.yaml and brake_controller.yaml.
    pub params_dir: PathBuf,
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE` of the launcher's environment, if set.
    pub discovery_env: Option<String>,
    /// Wall-clock time [s since the epoch], for the default run directory's name.
    pub unix_time_s: u64,
    /// Cores of this host (a train gets at most one container per core by default).
    pub cores: u32,
    /// The scenario has a profile of the plant's speed or temperature: a container's
    /// generator then reads every unit's `brake_state`.
    pub uses_plant_state: bool,
    /// The launcher's process id: names the network namespaces of `--two-hosts`.
    pub pid: u32,
}

/// Which node a process runs; the supervisor treats plants (the time masters) specially.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Recorder,
    Controller,
    Disturbance,
    Plant,
    /// A train's container of composed units (`brake_unit` with `container.*`): like a
    /// plant, it ends the scenario and writes an end summary.
    Container,
}

impl Role {
    /// The node name, as `brake_launch node <name>` takes it.
    pub fn node(self) -> &'static str {
        match self {
            Role::Recorder => "brake_recorder",
            Role::Controller => "brake_controller",
            Role::Disturbance => "brake_disturbance",
            Role::Plant => "brake_plant_sim",
            Role::Container => "brake_unit",
        }
    }

    /// Whether the process ends the scenario (a plant or a container: the time masters).
    pub fn ends_scenario(self) -> bool {
        matches!(self, Role::Plant | Role::Container)
    }
}

/// One process to start.
#[derive(Debug, Clone, PartialEq)]
pub struct ProcessPlan {
    /// `<namespace>/<node>`, as progress and errors name it.
    pub label: String,
    pub role: Role,
    pub program: PathBuf,
    pub args: Vec<String>,
    /// Set on top of the launcher's own environment.
    pub env: Vec<(String, String)>,
    /// The node's stderr (its log).
    pub log: PathBuf,
    /// The node's stdout: a file (the recorder's summary line) or discarded.
    pub stdout: Option<PathBuf>,
    /// A plant's end-of-run summary (`node.summary_file`): once it exists the plant's
    /// scenario ended; the plant stays up (`node.at_end: stay_until_signal`) until stopped.
    pub end_summary: Option<PathBuf>,
    /// Scheduling niceness the process starts with (0: the launcher's own).
    pub nice: i32,
    /// Its security enclave (`--enclave`) in a `--secure` run.
    pub enclave: Option<String>,
    /// The simulated host (a named network namespace, [`Plan::hosts`]) it runs in; none:
    /// the launcher's own network.
    pub host: Option<String>,
}

/// The recorder of a recorded run.
#[derive(Debug, Clone, PartialEq)]
pub struct RecorderPlan {
    pub process: ProcessPlan,
    /// The rosbag2 directory it writes.
    pub bag: PathBuf,
    /// Where its summary JSON line (stdout) goes.
    pub summary: PathBuf,
    /// Its live per-topic counts (`progress_file`): the launcher waits on them for every
    /// unit's last step before it stops the recorder.
    pub progress: PathBuf,
}

/// One brake unit: controller, disturbance generator and plant, in start order; or, in
/// a train, one container of units (`namespace` then names its cars, `/car1..car4`) with
/// its disturbance generator.
#[derive(Debug, Clone, PartialEq)]
pub struct UnitPlan {
    pub namespace: String,
    pub processes: Vec<ProcessPlan>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    pub scenario_name: String,
    pub duration: f64,
    /// This run's directory (must not exist yet): logs, and when recording bag and analysis.
    pub run_dir: PathBuf,
    pub log_dir: PathBuf,
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE` every node gets.
    pub discovery_range: String,
    pub recorder: Option<RecorderPlan>,
    pub units: Vec<UnitPlan>,
    /// The keystore of a `--secure` run (every process gets `ROS_SECURITY_*` and its
    /// enclave).
    pub keystore: Option<PathBuf>,
    /// A `--train` run: every unit's namespace, in train order (its `units` are then the
    /// containers).
    pub train: Option<Vec<String>>,
    /// `--two-hosts`: the named network namespaces to make (`ip netns`), joined by one
    /// veth link, that the processes run in (`ProcessPlan::host`); empty otherwise.
    pub hosts: Vec<String>,
}

impl Plan {
    /// Every process in start order: the recorder first, so that it is listening before
    /// any plant takes its first step.
    pub fn processes(&self) -> impl Iterator<Item = &ProcessPlan> {
        self.recorder
            .iter()
            .map(|r| &r.process)
            .chain(self.units.iter().flat_map(|u| u.processes.iter()))
    }

    /// The directory `analysis/<unit>/` of one unit's report.
    pub fn analysis_dir(&self, namespace: &str) -> PathBuf {
        self.run_dir.join("analysis").join(file_stem(namespace))
    }
}

/// Namespace of `unit` (1-based) among `units`: `/brake` alone, else
/// `/car<c>/bogie<b>/disc<d>` with two discs per bogie and two bogies per car.
pub fn namespace(unit: u32, units: u32) -> String {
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

/// `/car1/bogie2/disc1` -> `car1_bogie2_disc1`, for file names.
fn file_stem(namespace: &str) -> String {
    namespace.trim_start_matches('/').replace('/', "_")
}

/// The run directory (`--run-dir`, else `out/runs/<stem>-<unix time>`), the log directory
/// and the discovery range every node gets.
fn dirs_and_discovery(args: &Args, r: &Resolved, stem: &str) -> (PathBuf, PathBuf, String) {
    let run_dir = args
        .run_dir
        .clone()
        .unwrap_or_else(|| Path::new("out/runs").join(format!("{stem}-{}", r.unix_time_s)));
    let log_dir = args.log_dir.clone().unwrap_or_else(|| run_dir.join("logs"));
    let discovery_range = r
        .discovery_env
        .clone()
        .unwrap_or_else(|| args.discovery.to_uppercase());
    (run_dir, log_dir, discovery_range)
}

/// The full plan for `args`, given the files and environment found beforehand.
pub fn plan(args: &Args, r: &Resolved) -> Plan {
    if let Some(cars) = args.train {
        return train_plan(args, r, cars);
    }
    let (run_dir, log_dir, discovery_range) = dirs_and_discovery(args, r, &r.scenario_name);
    let mut env = vec![(
        "ROS_AUTOMATIC_DISCOVERY_RANGE".to_string(),
        discovery_range.clone(),
    )];
    let keystore = args.secure.then(|| {
        args.keystore
            .clone()
            .unwrap_or_else(|| run_dir.join("keystore"))
    });
    if let Some(ks) = &keystore {
        env.extend([
            ("ROS_SECURITY_ENABLE".to_string(), "true".to_string()),
            ("ROS_SECURITY_STRATEGY".to_string(), "Enforce".to_string()),
            (
                "ROS_SECURITY_KEYSTORE".to_string(),
                ks.display().to_string(),
            ),
        ]);
    }
    let record = !args.no_record;
    let namespaces: Vec<String> = (1..=args.units).map(|u| namespace(u, args.units)).collect();
    // A unit's process is named and logged by namespace and node; the recorder by node.
    let process = |ns: Option<&str>, role: Role, ros_args: Vec<String>, stdout| {
        let (label, log) = match ns {
            Some(ns) => (
                format!("{ns}/{}", role.node()),
                log_dir.join(format!("{}_{}.log", file_stem(ns), role.node())),
            ),
            None => (
                role.node().to_string(),
                log_dir.join(format!("{}.log", role.node())),
            ),
        };
        let mut a = vec!["node".to_string(), role.node().to_string()];
        a.extend(ros_args);
        let enclave = keystore.as_ref().map(|_| match ns {
            Some(ns) => brake_security::product::enclave_of(ns, role.node()),
            None => brake_security::product::RECORDER_ENCLAVE.to_string(),
        });
        if let Some(e) = &enclave {
            a.extend(["--enclave".to_string(), e.clone()]);
        }
        ProcessPlan {
            label,
            role,
            program: r.exe.clone(),
            args: a,
            env: env.clone(),
            log,
            stdout,
            end_summary: None,
            // A lockstep loop has no deadline and runs as fast as the host lets it; below
            // the recorder's priority it runs at the pace the recorder can follow, instead
            // of overflowing the recorder's socket buffers (the kernel drops what does not
            // fit, and a writer repairs a lost last sample only if its multicast heartbeat
            // arrives).
            nice: if record && ns.is_some() { LOOP_NICE } else { 0 },
            enclave,
            host: None,
        }
    };
    let recorder = record.then(|| {
        let bag = run_dir.join("bag");
        let summary = run_dir.join("recorder_summary.json");
        let progress = run_dir.join("recorder_progress.json");
        let mut a: Vec<String> = vec!["--ros-args".into(), "-r".into(), "__ns:=/".into()];
        a.extend(["-p".into(), format!("output:={}", bag.display())]);
        a.extend([
            "-p".into(),
            format!("progress_file:={}", progress.display()),
        ]);
        a.extend(["-p".into(), format!("namespaces:={}", namespaces.join(","))]);
        if namespaces.len() > 1 {
            // Every unit topic and each unit's own clock (remapped to `<ns>/clock` below)
            // besides the global ones.
            let clocks: Vec<String> = namespaces.iter().map(|n| format!("{n}/clock")).collect();
            a.extend(["-p".into(), "include_regex:=.*".into()]);
            a.extend(["-p".into(), format!("topics:={}", clocks.join(","))]);
        }
        RecorderPlan {
            process: process(None, Role::Recorder, a, Some(summary.clone())),
            bag,
            summary,
            progress,
        }
    });
    // Each plant waits for its controller (and the recorder) to read supporting_force and,
    // when recording, for the recorder's reader on every topic it publishes, so that each
    // unit's bag starts at step 0; the controller and the disturbance generator wait the
    // same way for their loop reader and the recorder on theirs (with SROS2 the recorder
    // matches a node only after authenticating it, which no head start covers).
    let readers = format!("node.wait_for_subscribers:={}", 1 + u32::from(record));
    let every_topic = format!("node.min_readers_per_topic:={}", 2 * u32::from(record));
    let every_topic_disturbance = format!("min_readers_per_topic:={}", 2 * u32::from(record));
    let plant_params = r.params_dir.join("brake_plant_sim.yaml");
    let controller_params = r.params_dir.join("brake_controller.yaml");
    let units = namespaces
        .iter()
        .map(|ns| {
            let mut common: Vec<String> = vec!["--ros-args".into(), "-r".into()];
            common.push(format!("__ns:={ns}"));
            if args.units > 1 {
                // Several lockstep plants must not share /clock: each unit keeps its own.
                common.extend(["-r".into(), format!("/clock:={ns}/clock")]);
            }
            let with = |extra: Vec<String>| common.iter().cloned().chain(extra).collect();
            let controller = process(
                Some(ns),
                Role::Controller,
                with(vec![
                    "--params-file".into(),
                    controller_params.display().to_string(),
                    "-p".into(),
                    "node.wait_for_demand:=true".into(),
                    "-p".into(),
                    every_topic.clone(),
                ]),
                None,
            );
            let disturbance = process(
                Some(ns),
                Role::Disturbance,
                with(vec![
                    "-p".into(),
                    format!("scenario:={}", r.scenario_path.display()),
                    "-p".into(),
                    format!("at_end:={STAY_UNTIL_SIGNAL}"),
                    "-p".into(),
                    every_topic_disturbance.clone(),
                ]),
                None,
            );
            let summary = log_dir.join(format!("{}_brake_plant_sim.summary.json", file_stem(ns)));
            let mut plant = process(
                Some(ns),
                Role::Plant,
                with(vec![
                    "--params-file".into(),
                    plant_params.display().to_string(),
                    "-p".into(),
                    "node.wait_for_disturbance:=true".into(),
                    "-p".into(),
                    format!("node.duration:={}", r.duration),
                    "-p".into(),
                    readers.clone(),
                    "-p".into(),
                    every_topic.clone(),
                    "-p".into(),
                    format!("node.at_end:={STAY_UNTIL_SIGNAL}"),
                    "-p".into(),
                    format!("node.summary_file:={}", summary.display()),
                ]),
                None,
            );
            plant.end_summary = Some(summary);
            let processes = vec![controller, disturbance, plant];
            UnitPlan {
                namespace: ns.clone(),
                processes,
            }
        })
        .collect();
    Plan {
        scenario_name: r.scenario_name.clone(),
        duration: r.duration,
        run_dir,
        log_dir,
        discovery_range,
        recorder,
        units,
        keystore,
        train: None,
        hosts: Vec::new(),
    }
}

/// Recorded topics of a train: each unit's state (its vehicle-network output, which holds
/// F_S, p, mu, spool travel...) and demand, and `/diagnostics`.
pub const TRAIN_RECORD_REGEX: &str = "/(brake_state|force_demand)$|^/diagnostics$";

/// Each container's cars: `cars` split into `containers` runs of consecutive cars, as
/// even as they go (the first ones one car longer): `(first car, cars)`.
pub fn car_ranges(cars: u32, containers: u32) -> Vec<(u32, u32)> {
    let k = containers.clamp(1, cars.max(1));
    let (each, extra) = (cars / k, cars % k);
    let mut first = 1;
    (0..k)
        .map(|i| {
            let n = each + u32::from(i < extra);
            let r = (first, n);
            first += n;
            r
        })
        .collect()
}

/// A train of `cars` cars, eight composed units each (`/car<c>/bogie<b>/disc<d>`), in
/// real time: per container (one per core unless `--containers` says) a `brake_unit`
/// container of its cars and a disturbance generator for them, which plays the
/// scenario's demand to every unit (the train-level brake command) and per unit its own
/// reseeded mu, dy and dx at `--disturbance-rate`; the recorder takes every unit's
/// `brake_state` and `force_demand` into one bag.
fn train_plan(args: &Args, r: &Resolved, cars: u32) -> Plan {
    let stem = format!("train{cars}-{}", r.scenario_name);
    let (run_dir, log_dir, mut discovery_range) = dirs_and_discovery(args, r, &stem);
    // Two simulated hosts: each its own network, so discovery must reach the link.
    let hosts: Vec<String> = if args.two_hosts {
        discovery_range = "SUBNET".into();
        (1..=2)
            .map(|h| format!("brake_host{h}_{}", r.pid))
            .collect()
    } else {
        Vec::new()
    };
    let env = vec![(
        "ROS_AUTOMATIC_DISCOVERY_RANGE".to_string(),
        discovery_range.clone(),
    )];
    let record = !args.no_record;
    // With two hosts, at least one container on each.
    let min_containers = if hosts.is_empty() { 1 } else { 2 };
    let containers = car_ranges(cars, args.containers.unwrap_or(r.cores).max(min_containers));
    // Loop threads per container: the cores shared out, at least one each.
    let threads = (r.cores / containers.len() as u32).max(1);
    let layout = |first: u32, n: u32| brake_node::layout::ContainerLayout {
        cars: n,
        first_car: first,
        ..Default::default()
    };
    let namespaces: Vec<String> = layout(1, cars).namespaces(None).unwrap_or_default();
    let proc = |label: String, role: Role, args: Vec<String>, stdout, host: Option<&String>| {
        let stem = label.trim_start_matches('/').replace('/', "_");
        let mut a = vec!["node".to_string(), role.node().to_string()];
        a.extend(args);
        ProcessPlan {
            log: log_dir.join(format!("{stem}.log")),
            label,
            role,
            program: r.exe.clone(),
            args: a,
            env: env.clone(),
            stdout,
            end_summary: None,
            nice: 0,
            enclave: None,
            host: host.cloned(),
        }
    };
    let p = |kv: String| ["-p".to_string(), kv];
    let recorder = record.then(|| {
        let bag = run_dir.join("bag");
        let summary = run_dir.join("recorder_summary.json");
        let progress = run_dir.join("recorder_progress.json");
        let mut a: Vec<String> = vec!["--ros-args".into(), "-r".into(), "__ns:=/".into()];
        a.extend(p(format!("output:={}", bag.display())));
        a.extend(p(format!("progress_file:={}", progress.display())));
        a.extend(p(format!("namespaces:={}", namespaces.join(","))));
        a.extend(p(format!("include_regex:={TRAIN_RECORD_REGEX}")));
        // At the loops' priority: at niceness 10 beside 64 real-time units it fell
        // behind, and whole topics of units never reached it.
        RecorderPlan {
            // On the last host: the first host's states all cross the link to it.
            process: proc(
                "brake_recorder".into(),
                Role::Recorder,
                a,
                Some(summary.clone()),
                hosts.last(),
            ),
            bag,
            summary,
            progress,
        }
    });
    let unit_params = r.params_dir.join("brake_unit.yaml");
    let units = containers
        .iter()
        .enumerate()
        .map(|(i, &(first, n))| {
            // The first half of the containers on the first host, the rest on the second.
            let host = hosts.get(i * hosts.len() / containers.len());
            let last = first + n - 1;
            let name = if n == 1 {
                format!("/car{first}")
            } else {
                format!("/car{first}..car{last}")
            };
            let cars_args = [
                p(format!("container.cars:={n}")),
                p(format!("container.first_car:={first}")),
            ]
            .concat();
            let mut d = vec!["--ros-args".to_string()];
            d.extend(p(format!("scenario:={}", r.scenario_path.display())));
            d.extend(p("mode:=real_time".into()));
            d.extend(p(format!("publish_rate:={}", args.disturbance_rate)));
            d.extend(p(format!("at_end:={STAY_UNTIL_SIGNAL}")));
            // Each unit's friction, suspension and demand have its unit's reader.
            d.extend(p("min_readers_per_topic:=1".into()));
            if args.external_demand {
                d.extend(p("publish_demand:=false".into()));
            }
            d.extend(cars_args.iter().cloned());
            let disturbance = proc(
                format!("{name}/brake_disturbance"),
                Role::Disturbance,
                d,
                None,
                host,
            );
            let summary = log_dir.join(format!(
                "{}_brake_unit.summary.json",
                name.trim_start_matches('/')
            ));
            let mut u = vec!["--ros-args".to_string()];
            u.extend(["--params-file".into(), unit_params.display().to_string()]);
            u.extend(p("node.mode:=real_time".into()));
            u.extend(p(format!("node.duration:={}", r.duration)));
            u.extend(p(format!("node.at_end:={STAY_UNTIL_SIGNAL}")));
            u.extend(p(format!("node.summary_file:={}", summary.display())));
            // The recorder reads each unit's state, and so does the generator for a
            // scenario of speed or temperature.
            let readers = u32::from(record) + u32::from(r.uses_plant_state);
            u.extend(p(format!("unit.wait_for_state_readers:={readers}")));
            u.extend(p(format!("container.threads:={threads}")));
            u.extend(cars_args);
            let mut container = proc(format!("{name}/brake_unit"), Role::Container, u, None, host);
            container.end_summary = Some(summary);
            UnitPlan {
                namespace: name,
                processes: vec![disturbance, container],
            }
        })
        .collect();
    Plan {
        scenario_name: r.scenario_name.clone(),
        duration: r.duration,
        run_dir,
        log_dir,
        discovery_range,
        recorder,
        units,
        keystore: None,
        train: Some(namespaces),
        hosts,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use std::collections::BTreeSet;

    fn resolved() -> Resolved {
        Resolved {
            exe: "/opt/brake/bin/brake_launch".into(),
            scenario_path: "/srv/sc/short.yaml".into(),
            scenario_name: "short".into(),
            duration: 0.2,
            params_dir: "/srv/params".into(),
            discovery_env: None,
            unix_time_s: 1_700_000_000,
            cores: 2,
            uses_plant_state: false,
            pid: 4242,
        }
    }

    fn plan_for(cli: &[&str]) -> Plan {
        let args = Args::try_parse_from(std::iter::once("brake_launch").chain(cli.iter().copied()))
            .unwrap_or_else(|e| panic!("{cli:?}: {e}"));
        plan(&args, &resolved())
    }

    /// The value of `-p name:=value` among `args`.
    fn param<'a>(args: &'a [String], name: &str) -> Option<&'a str> {
        let key = format!("{name}:=");
        args.windows(2)
            .filter(|w| w[0] == "-p")
            .find_map(|w| w[1].strip_prefix(&key))
    }

    /// The value of `-r from:=to` among `args`.
    fn remap<'a>(args: &'a [String], from: &str) -> Option<&'a str> {
        let key = format!("{from}:=");
        args.windows(2)
            .filter(|w| w[0] == "-r")
            .find_map(|w| w[1].strip_prefix(&key))
    }

    #[test]
    fn a_secure_run_gives_every_process_the_security_environment_and_its_own_enclave() {
        let p = plan_for(&["--units", "2", "--secure", "--run-dir", "/tmp/r"]);
        assert_eq!(p.keystore.as_deref(), Some(Path::new("/tmp/r/keystore")));
        let policy = brake_security::product::policy_xml(
            &p.units
                .iter()
                .map(|u| u.namespace.as_str())
                .collect::<Vec<_>>(),
        );
        let in_policy: Vec<String> = brake_security::policy::parse(&policy)
            .unwrap()
            .into_iter()
            .map(|e| e.path)
            .collect();
        let mut seen = BTreeSet::new();
        for proc in p.processes() {
            let e = proc.enclave.clone().unwrap();
            let at = proc.args.iter().position(|a| a == "--enclave").unwrap();
            assert_eq!(proc.args[at + 1], e);
            assert!(at > proc.args.iter().position(|a| a == "--ros-args").unwrap());
            assert!(in_policy.contains(&e), "{e} is not in the policy");
            assert!(seen.insert(e.clone()), "{e} used twice");
            for (k, v) in [
                ("ROS_SECURITY_ENABLE", "true"),
                ("ROS_SECURITY_STRATEGY", "Enforce"),
                ("ROS_SECURITY_KEYSTORE", "/tmp/r/keystore"),
            ] {
                assert!(
                    proc.env.contains(&(k.into(), v.into())),
                    "{}: {k}",
                    proc.label
                );
            }
        }
        assert_eq!(seen.len(), 1 + 2 * 3);
        let given = plan_for(&["--secure", "--keystore", "/ks"]);
        assert_eq!(given.keystore.as_deref(), Some(Path::new("/ks")));
        assert!(Args::try_parse_from(["brake_launch", "--keystore", "/ks"]).is_err());
        let plain = plan_for(&[]);
        assert!(plain.keystore.is_none());
        assert!(plain
            .processes()
            .all(|p| p.enclave.is_none() && !p.args.iter().any(|a| a == "--enclave")));
    }

    #[test]
    fn cars_are_shared_among_containers_in_runs_of_consecutive_cars() {
        assert_eq!(car_ranges(8, 2), [(1, 4), (5, 4)]);
        assert_eq!(car_ranges(3, 2), [(1, 2), (3, 1)]);
        assert_eq!(
            car_ranges(1, 2),
            [(1, 1)],
            "never more containers than cars"
        );
        assert_eq!(car_ranges(5, 0), [(1, 5)], "at least one");
    }

    #[test]
    fn a_train_runs_a_container_and_a_generator_per_core_and_records_the_train_topics() {
        let p = plan_for(&["--train", "3", "--run-dir", "/tmp/t"]);
        let ns = p.train.clone().expect("a train");
        assert_eq!(ns.len(), 24);
        assert_eq!(ns[0], "/car1/bogie1/disc1");
        assert_eq!(ns[23], "/car3/bogie2/disc4");
        // Two cores: two containers (cars 1-2 and 3), one loop thread each.
        assert_eq!(p.units.len(), 2);
        assert_eq!(p.units[0].namespace, "/car1..car2");
        assert_eq!(p.units[1].namespace, "/car3");
        for (u, (first, cars)) in p.units.iter().zip([(1, 2), (3, 1)]) {
            let roles: Vec<Role> = u.processes.iter().map(|p| p.role).collect();
            assert_eq!(roles, [Role::Disturbance, Role::Container]);
            for proc in &u.processes {
                let a = &proc.args;
                assert_eq!(param(a, "container.cars"), Some(cars.to_string().as_str()));
                assert_eq!(
                    param(a, "container.first_car"),
                    Some(first.to_string().as_str())
                );
            }
            let (gen, unit) = (&u.processes[0].args, &u.processes[1]);
            assert_eq!(param(gen, "mode"), Some("real_time"));
            assert_eq!(param(gen, "publish_rate"), Some("20"));
            assert_eq!(param(&unit.args, "node.mode"), Some("real_time"));
            assert_eq!(param(&unit.args, "container.threads"), Some("1"));
            assert_eq!(param(&unit.args, "unit.wait_for_state_readers"), Some("1"));
            assert_eq!(param(&unit.args, "node.duration"), Some("0.2"));
            assert!(unit
                .args
                .contains(&"/srv/params/brake_unit.yaml".to_string()));
            let summary = unit.end_summary.as_deref().unwrap();
            assert_eq!(param(&unit.args, "node.summary_file"), summary.to_str());
            assert!(summary.starts_with("/tmp/t/logs"));
        }
        let rec = p.recorder.as_ref().unwrap();
        assert_eq!(
            param(&rec.process.args, "namespaces")
                .unwrap()
                .split(',')
                .count(),
            24
        );
        assert_eq!(
            param(&rec.process.args, "include_regex"),
            Some(TRAIN_RECORD_REGEX)
        );
        assert_eq!(param(&p.units[0].processes[0].args, "publish_demand"), None);
        let external = plan_for(&["--train", "1", "--external-demand"]);
        let gen = &external.units[0].processes[0].args;
        assert_eq!(param(gen, "publish_demand"), Some("false"));
        let one = plan_for(&["--train", "2", "--containers", "1", "--no-record"]);
        assert_eq!(one.units.len(), 1);
        assert!(one.recorder.is_none());
        let unit = &one.units[0].processes[1].args;
        assert_eq!(param(unit, "container.threads"), Some("2"));
        assert_eq!(param(unit, "unit.wait_for_state_readers"), Some("0"));
        let r = Resolved {
            uses_plant_state: true,
            ..resolved()
        };
        let args = Args::try_parse_from(["brake_launch", "--train", "1"]).unwrap();
        let context = plan(&args, &r);
        let unit = &context.units[0].processes[1].args;
        assert_eq!(param(unit, "unit.wait_for_state_readers"), Some("2"));
        for bad in [
            &["--train", "2", "--units", "2"][..],
            &["--train", "2", "--secure"],
            &["--containers", "2"],
            &["--train", "0"],
            &["--train", "2", "--disturbance-rate", "0"],
        ] {
            let cli = std::iter::once("brake_launch").chain(bad.iter().copied());
            assert!(Args::try_parse_from(cli).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn one_unit_runs_in_brake_with_a_recorder_of_that_namespace() {
        let p = plan_for(&[]);
        assert_eq!(p.run_dir, Path::new("out/runs/short-1700000000"));
        assert_eq!(p.log_dir, p.run_dir.join("logs"));
        assert_eq!(p.discovery_range, "LOCALHOST");
        assert_eq!(p.units.len(), 1);
        let u = &p.units[0];
        assert_eq!(u.namespace, "/brake");
        let roles: Vec<Role> = u.processes.iter().map(|p| p.role).collect();
        assert_eq!(roles, [Role::Controller, Role::Disturbance, Role::Plant]);
        for proc in p.processes() {
            assert_eq!(proc.program, Path::new("/opt/brake/bin/brake_launch"));
            assert_eq!(proc.args[..2], ["node", proc.role.node()]);
            assert_eq!(proc.args[2], "--ros-args");
            assert!(proc.log.starts_with(&p.log_dir), "{proc:?}");
            assert_eq!(
                proc.env,
                [("ROS_AUTOMATIC_DISCOVERY_RANGE".into(), "LOCALHOST".into())]
            );
        }
        for proc in &u.processes {
            assert_eq!(remap(&proc.args, "__ns"), Some("/brake"));
            // One unit keeps the global /clock.
            assert_eq!(remap(&proc.args, "/clock"), None);
            assert_eq!(proc.stdout, None);
        }
        let plant = &u.processes[2];
        assert_eq!(plant.label, "/brake/brake_plant_sim");
        assert_eq!(plant.log, p.log_dir.join("brake_brake_plant_sim.log"));
        assert_eq!(param(&plant.args, "node.duration"), Some("0.2"));
        // Controller and recorder read supporting_force; the recorder every topic.
        assert_eq!(param(&plant.args, "node.wait_for_subscribers"), Some("2"));
        assert_eq!(param(&plant.args, "node.min_readers_per_topic"), Some("2"));
        // Controller and generator wait for their loop reader and the recorder too.
        let (controller, disturbance) = (&u.processes[0], &u.processes[1]);
        assert_eq!(controller.label, "/brake/brake_controller");
        assert_eq!(
            param(&controller.args, "node.min_readers_per_topic"),
            Some("2")
        );
        assert_eq!(disturbance.label, "/brake/brake_disturbance");
        assert_eq!(param(&disturbance.args, "min_readers_per_topic"), Some("2"));
        assert_eq!(
            param(&plant.args, "node.wait_for_disturbance"),
            Some("true")
        );
        let w = plant.args.windows(2);
        assert!(w
            .clone()
            .any(|w| w == ["--params-file", "/srv/params/brake_plant_sim.yaml"]));
        let ctl = &u.processes[0];
        assert!(ctl
            .args
            .windows(2)
            .any(|w| w == ["--params-file", "/srv/params/brake_controller.yaml"]));
        assert_eq!(param(&ctl.args, "node.wait_for_demand"), Some("true"));
        assert_eq!(
            param(&u.processes[1].args, "scenario"),
            Some("/srv/sc/short.yaml")
        );
        // The nodes that end with the scenario stay up for the recorder; the plant says
        // when it ended with its summary file.
        assert_eq!(param(&plant.args, "node.at_end"), Some("stay_until_signal"));
        assert_eq!(
            param(&u.processes[1].args, "at_end"),
            Some("stay_until_signal")
        );
        let summary = p.log_dir.join("brake_brake_plant_sim.summary.json");
        assert_eq!(plant.end_summary.as_ref(), Some(&summary));
        assert_eq!(param(&plant.args, "node.summary_file"), summary.to_str());
        // The loop yields the CPU to the recorder.
        assert!(u.processes.iter().all(|p| p.nice == LOOP_NICE));
        let rec = p.recorder.as_ref().expect("records by default");
        assert_eq!(rec.process.nice, 0);
        assert_eq!(rec.bag, p.run_dir.join("bag"));
        assert_eq!(rec.summary, p.run_dir.join("recorder_summary.json"));
        assert_eq!(rec.process.stdout.as_ref(), Some(&rec.summary));
        assert_eq!(rec.process.log, p.log_dir.join("brake_recorder.log"));
        let a = &rec.process.args;
        assert_eq!(remap(a, "__ns"), Some("/"));
        assert_eq!(param(a, "output"), Some("out/runs/short-1700000000/bag"));
        assert_eq!(param(a, "namespaces"), Some("/brake"));
        assert_eq!(param(a, "include_regex"), None);
        assert_eq!(p.processes().next().map(|p| p.role), Some(Role::Recorder));
        assert_eq!(p.analysis_dir("/brake"), p.run_dir.join("analysis/brake"));
    }

    #[test]
    fn two_units_get_distinct_namespaces_clocks_and_logs() {
        let p = plan_for(&["--units", "2"]);
        let ns: Vec<&str> = p.units.iter().map(|u| u.namespace.as_str()).collect();
        assert_eq!(ns, ["/car1/bogie1/disc1", "/car1/bogie1/disc2"]);
        for u in &p.units {
            for proc in &u.processes {
                assert_eq!(remap(&proc.args, "__ns"), Some(u.namespace.as_str()));
                let clock = format!("{}/clock", u.namespace);
                assert_eq!(remap(&proc.args, "/clock"), Some(clock.as_str()));
                assert_eq!(proc.label, format!("{}/{}", u.namespace, proc.role.node()));
            }
        }
        let logs: BTreeSet<&PathBuf> = p.processes().map(|p| &p.log).collect();
        assert_eq!(logs.len(), 7, "one log per process");
        assert!(logs.contains(&p.log_dir.join("car1_bogie1_disc2_brake_controller.log")));
        let a = &p.recorder.as_ref().unwrap().process.args;
        assert_eq!(
            param(a, "namespaces"),
            Some("/car1/bogie1/disc1,/car1/bogie1/disc2")
        );
        assert_eq!(param(a, "include_regex"), Some(".*"));
        assert_eq!(
            param(a, "topics"),
            Some("/car1/bogie1/disc1/clock,/car1/bogie1/disc2/clock")
        );
        assert_eq!(
            p.analysis_dir("/car1/bogie1/disc2"),
            p.run_dir.join("analysis/car1_bogie1_disc2")
        );
    }

    #[test]
    fn sixty_four_units_fill_sixteen_cars_without_collisions() {
        let p = plan_for(&["--units", "64"]);
        assert_eq!(p.units.len(), 64);
        let ns: BTreeSet<&str> = p.units.iter().map(|u| u.namespace.as_str()).collect();
        assert_eq!(ns.len(), 64);
        assert_eq!(p.units[4].namespace, "/car2/bogie1/disc1");
        assert_eq!(p.units[63].namespace, "/car16/bogie2/disc2");
        assert_eq!(p.processes().count(), 1 + 64 * 3);
        let logs: BTreeSet<&PathBuf> = p.processes().map(|p| &p.log).collect();
        assert_eq!(logs.len(), 1 + 64 * 3);
        let labels: BTreeSet<&str> = p.processes().map(|p| p.label.as_str()).collect();
        assert_eq!(labels.len(), 1 + 64 * 3);
        let a = &p.recorder.as_ref().unwrap().process.args;
        assert_eq!(param(a, "namespaces").unwrap().split(',').count(), 64);
        assert!(
            Args::try_parse_from(["brake_launch", "--units", "65"]).is_err(),
            "more units than namespaces are planned for"
        );
        assert!(Args::try_parse_from(["brake_launch", "--units", "0"]).is_err());
    }

    #[test]
    fn two_hosts_split_the_containers_and_put_the_recorder_on_the_second() {
        let p = plan_for(&["--train", "4", "--two-hosts", "--containers", "1"]);
        assert_eq!(p.hosts, ["brake_host1_4242", "brake_host2_4242"]);
        // Discovery must cross the link; at least one container per host.
        assert_eq!(p.discovery_range, "SUBNET");
        assert!(p.processes().all(|q| q
            .env
            .contains(&("ROS_AUTOMATIC_DISCOVERY_RANGE".into(), "SUBNET".into()))));
        assert_eq!(p.units.len(), 2);
        let host_of = |u: usize| -> Vec<Option<&str>> {
            p.units[u]
                .processes
                .iter()
                .map(|q| q.host.as_deref())
                .collect()
        };
        assert_eq!(p.units[0].namespace, "/car1..car2");
        assert_eq!(host_of(0), [Some("brake_host1_4242"); 2]);
        assert_eq!(host_of(1), [Some("brake_host2_4242"); 2]);
        let rec = &p.recorder.as_ref().unwrap().process;
        assert_eq!(rec.host.as_deref(), Some("brake_host2_4242"));
        // Without the option every process stays in the launcher's network.
        let one = plan_for(&["--train", "4"]);
        assert!(one.hosts.is_empty() && one.processes().all(|q| q.host.is_none()));
        assert!(Args::try_parse_from(["brake_launch", "--two-hosts"]).is_err());
    }

    #[test]
    fn no_record_starts_no_recorder_and_plants_wait_only_for_their_controller() {
        let p = plan_for(&["--no-record"]);
        assert!(p.recorder.is_none());
        assert_eq!(p.processes().count(), 3);
        // The run directory still holds the logs.
        assert_eq!(p.log_dir, Path::new("out/runs/short-1700000000/logs"));
        let plant = &p.units[0].processes[2];
        assert_eq!(param(&plant.args, "node.wait_for_subscribers"), Some("1"));
        assert_eq!(param(&plant.args, "node.min_readers_per_topic"), Some("0"));
        let controller = &p.units[0].processes[0];
        assert_eq!(
            param(&controller.args, "node.min_readers_per_topic"),
            Some("0")
        );
        // Nothing to yield to.
        assert_eq!(plant.nice, 0);
    }

    #[test]
    fn run_dir_and_log_dir_are_taken_as_given() {
        let p = plan_for(&["--run-dir", "/data/r1"]);
        assert_eq!(p.run_dir, Path::new("/data/r1"));
        assert_eq!(p.log_dir, Path::new("/data/r1/logs"));
        let rec = p.recorder.as_ref().unwrap();
        assert_eq!(rec.bag, Path::new("/data/r1/bag"));
        assert_eq!(param(&rec.process.args, "output"), Some("/data/r1/bag"));
        let p = plan_for(&["--run-dir", "/data/r1", "--log-dir", "/var/log/brake"]);
        assert_eq!(p.log_dir, Path::new("/var/log/brake"));
        assert!(p.processes().all(|p| p.log.starts_with("/var/log/brake")));
    }

    #[test]
    fn discovery_follows_the_option_unless_the_environment_sets_it() {
        let p = plan_for(&["--discovery", "subnet"]);
        assert_eq!(p.discovery_range, "SUBNET");
        assert!(p
            .processes()
            .all(|p| p.env == [("ROS_AUTOMATIC_DISCOVERY_RANGE".into(), "SUBNET".into())]));
        let args = Args::try_parse_from(["brake_launch", "--discovery", "subnet"]).unwrap();
        let r = Resolved {
            discovery_env: Some("OFF".into()),
            ..resolved()
        };
        assert_eq!(plan(&args, &r).discovery_range, "OFF");
        assert!(Args::try_parse_from(["brake_launch", "--discovery", "wan"]).is_err());
    }
}
