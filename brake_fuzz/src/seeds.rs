//! Valid inputs the corpus starts from: real messages encoded as DDS sends them, the real
//! parameter and scenario files, `--ros-args` lines as the launcher writes them, a real
//! SPDP announcement, real bags written by `brake_bag`'s writer.

use std::path::Path;

use brake_msgs::RosMessage;
use serde_json::Value as Json;

/// Every number in `v` replaced: integers by `int`, floats by `float`; every string by `s`.
fn fill(v: &mut Json, int: u64, float: f64, s: &str) {
    match v {
        Json::Number(n) if n.is_f64() => *v = Json::from(float),
        Json::Number(_) => *v = Json::from(int),
        Json::String(_) => *v = Json::from(s),
        Json::Array(a) => a.iter_mut().for_each(|x| fill(x, int, float, s)),
        Json::Object(o) => o.values_mut().for_each(|x| fill(x, int, float, s)),
        _ => {}
    }
}

/// A default message, and the same with every field set (a frame id, non-zero values).
pub fn cdr<T: RosMessage + Default>() -> Vec<Vec<u8>> {
    let mut out = vec![brake_bag::encode_cdr(&T::default()).unwrap_or_default()];
    if let Ok(mut j) = serde_json::to_value(T::default()) {
        fill(&mut j, 2, 1570.796, "car1/bogie1/disc1");
        if let Ok(m) = serde_json::from_value::<T>(j) {
            out.push(brake_bag::encode_cdr(&m).unwrap_or_default());
        }
    }
    out
}

/// A diagnostics array with two statuses and key/value pairs (the sequences of the type).
pub fn diagnostics() -> Vec<Vec<u8>> {
    use brake_msgs::standard::{DiagnosticArray, DiagnosticStatus, KeyValue};
    let status = |level, name: &str| DiagnosticStatus {
        level,
        name: name.into(),
        message: "input rejected".into(),
        hardware_id: "disc1".into(),
        values: vec![
            KeyValue {
                key: "rejected".into(),
                value: "3".into(),
            },
            KeyValue {
                key: "reason".into(),
                value: "stamp in the future".into(),
            },
        ],
    };
    let mut a = DiagnosticArray::default();
    a.header.frame_id = "brake".into();
    a.status = vec![status(1, "brake_plant_sim: input"), status(0, "timing")];
    let mut out = cdr::<DiagnosticArray>();
    out.push(brake_bag::encode_cdr(&a).unwrap_or_default());
    out
}

pub const PLANT_PARAMS: &str = include_str!("../../launch_scripts/params/brake_plant_sim.yaml");
pub const CONTROLLER_PARAMS: &str =
    include_str!("../../launch_scripts/params/brake_controller.yaml");

pub const SCENARIOS: [&str; 4] = [
    include_str!("../../launch_scripts/scenarios/paper_steps.yaml"),
    include_str!("../../launch_scripts/scenarios/mu_ramp_50bar.yaml"),
    include_str!("../../launch_scripts/scenarios/sweep_50bar.yaml"),
    include_str!("../../launch_scripts/scenarios/wet_rail_random_friction.yaml"),
];

/// A SPDP participant announcement as RustDDS sends it (captured on loopback).
pub const SPDP_ANNOUNCEMENT: &[u8] =
    include_bytes!("../../brake_node/tests/data/spdp_announcement_rustdds.bin");

/// Argument lists (one argument a line) as the launcher and `ros2 run` pass them.
pub const ROS_ARGS: [&str; 4] = [
    "--ros-args\n-r\n__ns:=/car1/bogie1/disc1\n-r\n__node:=brake_plant_sim\n--params-file\nplant.yaml\n-p\nuse_sim_time:=true",
    "--ros-args\n-p\nhydraulics.supply_pressure:=1.2e7\n-p\nnode.mode:=lockstep\n--log-level\nwarn\n--",
    "--scenario\npaper\n--ros-args\n-r\nforce_demand:=/car1/demand\n-p\ncaliper.piston_mass:=2\n--enable-rosout-logs",
    "--ros-args\n-p\nintegration.substeps:=4\n-r\n~/x:=/y\n--log-level\nbrake_plant_sim:=debug",
];

/// Bags as the recorder writes them: several topics and chunks, each compression, and one
/// file cut off before its footer (what a killed recorder leaves).
pub fn bags(scratch: &Path) -> Vec<Vec<u8>> {
    use brake_bag::{Compression, WriterOptions};
    let mut out = Vec::new();
    for (k, compression) in [Compression::Zstd, Compression::Lz4, Compression::None]
        .into_iter()
        .enumerate()
    {
        let dir = scratch.join(format!("seed_bag_{k}"));
        let _ = std::fs::remove_dir_all(&dir);
        let opts = WriterOptions {
            compression,
            chunk_size: WriterOptions::MIN_CHUNK_SIZE,
            ..WriterOptions::default()
        };
        let Ok(mut w) = brake_bag::BagWriter::create_with(&dir, &opts) else {
            continue;
        };
        let qos =
            "- history: keep_last\n  depth: 10\n  reliability: reliable\n  durability: volatile\n";
        let ok = w
            .add_topic("/brake/brake_state", "brake_msgs/msg/BrakeState", qos)
            .and_then(|_| w.add_topic("/brake/force_demand", "brake_msgs/msg/ForceDemand", qos))
            .is_ok();
        for i in 0..12u64 {
            let mut s = brake_msgs::BrakeState::default();
            s.header.stamp.nanosec = (i * 500_000) as u32;
            s.pressure = 5e6 + i as f64;
            let mut d = brake_msgs::ForceDemand::default();
            d.header.stamp = s.header.stamp;
            d.force = 1570.8;
            if let (true, Ok(a), Ok(b)) = (ok, brake_bag::encode_cdr(&s), brake_bag::encode_cdr(&d))
            {
                let _ = w.write("/brake/brake_state", i * 500_000, i * 500_000, &a);
                let _ = w.write("/brake/force_demand", i * 500_000, i * 500_000, &b);
            }
        }
        let mcap_files = || -> Vec<Vec<u8>> {
            let Ok(entries) = std::fs::read_dir(&dir) else {
                return Vec::new();
            };
            let mut names: Vec<_> = entries
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
                .collect();
            names.sort();
            names.iter().filter_map(|p| std::fs::read(p).ok()).collect()
        };
        if k == 2 {
            // Flushed but never finished: the file a killed recorder leaves.
            let _ = w.flush();
            out.extend(mcap_files());
            drop(w);
        } else if w.finish().is_ok() {
            out.extend(mcap_files());
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
    out
}
