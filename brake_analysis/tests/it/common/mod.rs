//! Helpers shared by the recorded-run tests: shipped scenarios, model runs, and bags written
//! the way the recorder writes them from the split loop (what the lockstep nodes exchange).

use brake_analysis::experiments::Setup;
use brake_analysis::recorded::RecordedRun;
use brake_bag::writer::RELIABLE_VOLATILE_10;
use brake_bag::{encode_cdr, BagWriter};
use brake_controller::closed_loop::run_scenario;
use brake_controller::split_loop::run_split;
use brake_msgs::{BrakeState, ForceDemand, Header, Time, ValveCommand};
use brake_plant_sim::scenario::Scenario;
use std::path::{Path, PathBuf};

pub fn scenario(file: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../launch_scripts/scenarios")
        .join(file);
    let text = std::fs::read_to_string(&path).unwrap();
    Scenario::from_yaml(&text, &path.display().to_string()).unwrap()
}

/// The scenario on the coupled model, recorded every `record_period` [s].
pub fn model_run(setup: &Setup, sc: &Scenario, record_period: f64) -> RecordedRun {
    let mut lp = setup.build(setup.controller.mode).unwrap();
    let mut sc = sc.clone();
    sc.record_period = record_period;
    let start = lp.initial_state();
    let (trace, _) = run_scenario(&mut lp, &sc, start).unwrap();
    RecordedRun::from_trace(sc.name.clone(), &trace)
}

/// A path `name` that does not exist yet (bag writers and `--out` create it) in a fresh
/// temporary directory, removed with whatever the test put there when this drops.
pub struct TmpPath {
    _root: tempfile::TempDir,
    path: PathBuf,
}

impl std::ops::Deref for TmpPath {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<Path> for TmpPath {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<std::ffi::OsStr> for TmpPath {
    fn as_ref(&self) -> &std::ffi::OsStr {
        self.path.as_os_str()
    }
}

pub fn tmp(name: &str) -> TmpPath {
    let root = tempfile::Builder::new()
        .prefix("brake_analysis_")
        .tempdir()
        .unwrap();
    let path = root.path().join(name);
    TmpPath { _root: root, path }
}

fn time_of(ns: i64) -> Time {
    Time {
        sec: (ns / 1_000_000_000) as i32,
        nanosec: (ns % 1_000_000_000) as u32,
    }
}

/// What `write_split_bag` put into the bag for one unit, in SI units.
pub struct Written {
    pub t: Vec<f64>,
    pub demand: Vec<f64>,
    pub supporting_force: Vec<f64>,
    pub pressure: Vec<f64>,
    pub spool_position: Vec<f64>,
}

/// Runs `sc` through the split loop and writes, per namespace, what the lockstep nodes
/// publish each period k (all stamped t_k = k dt): `brake_state` (twice, as a plant asking
/// again does), `force_demand` and `valve_command`. `with_demand` = false leaves
/// `force_demand` out. Returns what was written for the first namespace.
pub fn write_split_bag(
    dir: &Path,
    setup: &Setup,
    sc: &Scenario,
    namespaces: &[&str],
    with_demand: bool,
) -> Written {
    let mut bag = BagWriter::create(dir).unwrap();
    for ns in namespaces {
        for (topic, ty) in [
            ("brake_state", "brake_msgs/msg/BrakeState"),
            ("force_demand", "brake_msgs/msg/ForceDemand"),
            ("valve_command", "brake_msgs/msg/ValveCommand"),
        ] {
            bag.add_topic(&format!("{ns}/{topic}"), ty, RELIABLE_VOLATILE_10)
                .unwrap();
        }
    }
    let dt_ns = (setup.plant.integration.step * 1e9).round() as i64;
    let law = brake_controller::valve::ControlLaw::new(setup.controller.clone()).unwrap();
    let mut w = Written {
        t: vec![],
        demand: vec![],
        supporting_force: vec![],
        pressure: vec![],
        spool_position: vec![],
    };
    let mut k = 0i64;
    let mut last_spool = 0.0;
    run_split(setup.plant.clone(), setup.controller.clone(), sc, |s| {
        let ns_t = k * dt_ns;
        let header = Header {
            stamp: time_of(ns_t),
            frame_id: String::new(),
        };
        let o = &s.outputs;
        let state = BrakeState {
            header: header.clone(),
            pressure: o.pressure,
            normal_force: o.normal_force,
            friction_force: o.friction_force,
            supporting_force: o.supporting_force,
            brake_torque: o.brake_torque,
            friction_coefficient: s.friction_coefficient,
            alpha: o.alpha,
            spool_position: last_spool,
            ..Default::default()
        };
        let demand = ForceDemand {
            header: header.clone(),
            force: s.demand,
        };
        let valve = ValveCommand {
            header,
            spool_position: s.spool_position,
            set_force: law.set_force(s.demand),
            mode: ValveCommand::MODE_HYDROMECHANICAL,
        };
        let log = ns_t as u64 + 1000;
        for (i, ns) in namespaces.iter().enumerate() {
            let st = encode_cdr(&state).unwrap();
            bag.write(&format!("{ns}/brake_state"), log, ns_t as u64, &st)
                .unwrap();
            if with_demand {
                bag.write(
                    &format!("{ns}/force_demand"),
                    log + 1,
                    ns_t as u64,
                    &encode_cdr(&demand).unwrap(),
                )
                .unwrap();
            }
            bag.write(&format!("{ns}/brake_state"), log + 2, ns_t as u64, &st)
                .unwrap();
            bag.write(
                &format!("{ns}/valve_command"),
                log + 3,
                ns_t as u64,
                &encode_cdr(&valve).unwrap(),
            )
            .unwrap();
            if i == 0 {
                w.t.push(ns_t as f64 * 1e-9);
                w.demand.push(s.demand);
                w.supporting_force.push(o.supporting_force);
                w.pressure.push(o.pressure);
                w.spool_position.push(last_spool);
            }
        }
        last_spool = s.spool_position;
        k += 1;
    })
    .unwrap();
    bag.finish().unwrap();
    w
}
