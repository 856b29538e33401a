//! One target per parser. Each takes the input bytes and returns `Ok(())` or the message of
//! the error the input was refused with; a panic (a crash or a broken invariant) is a
//! finding.

use std::path::{Path, PathBuf};

use brake_controller_node::ControllerNodeConfig;
use brake_msgs::standard::{Clock, DiagnosticArray, FluidPressure};
use brake_msgs::{
    BrakeState, ForceDemand, Friction, RosMessage, SupportingForce, Suspension, ValveCommand,
};
use brake_node::param_tree::{ParamTree, ParamValue};
use brake_plant_sim::disturbance::SampleContext;
use brake_plant_sim::scenario::Scenario;
use brake_plant_sim_node::plant::PlantNodeConfig;

use crate::engine::{Generator, Rng};
use crate::seeds;

/// What the targets share: a scratch directory for the file-based ones and the parameter
/// trees of the two nodes (built once, cloned per input as a node does per request).
pub struct Ctx {
    scratch: PathBuf,
    plant: ParamTree<PlantNodeConfig>,
    controller: ParamTree<ControllerNodeConfig>,
}

impl Ctx {
    /// `scratch` is created if missing; the caller removes it when done.
    pub fn new(scratch: &Path) -> Result<Self, String> {
        std::fs::create_dir_all(scratch)
            .map_err(|e| format!("creating scratch dir {}: {e}", scratch.display()))?;
        let plant = ParamTree::new(PlantNodeConfig::default(), |c: &PlantNodeConfig| {
            c.validate().map_err(|e| e.to_string())
        })?;
        let controller = ParamTree::new(
            ControllerNodeConfig::default(),
            |c: &ControllerNodeConfig| c.validate().map_err(|e| e.to_string()),
        )?;
        Ok(Self {
            scratch: scratch.to_path_buf(),
            plant,
            controller,
        })
    }

    pub fn scratch(&self) -> &Path {
        &self.scratch
    }
}

/// A fuzz target.
pub struct Target {
    pub name: &'static str,
    /// What it feeds the input to, for the docs and `--list`.
    pub covers: &'static str,
    pub run: fn(&mut Ctx, &[u8]) -> Result<(), String>,
    pub seeds: fn(&Ctx) -> Vec<Vec<u8>>,
    pub dictionary: &'static [&'static str],
    pub generator: Option<Generator>,
    /// Longest input generated [B].
    pub max_len: usize,
    /// Writes a file per input (MCAP reader, recover): far slower, given fewer executions.
    pub file_based: bool,
}

/// A message decoded as DDS delivers it: little-endian CDR behind the encapsulation header
/// (what the nodes and `brake_bag` decode) and big-endian CDR (what a big-endian peer
/// sends). A decoded message must re-encode and decode to the same bytes.
fn cdr<T: RosMessage>(_: &mut Ctx, data: &[u8]) -> Result<(), String> {
    fn round_trip<T: RosMessage>(m: &T) {
        let a = brake_bag::encode_cdr(m).expect("a decoded message encodes");
        let back: T = brake_bag::decode_cdr(&a).expect("an encoded message decodes");
        let b = brake_bag::encode_cdr(&back).expect("a decoded message encodes");
        assert_eq!(a, b, "decode(encode(m)) re-encodes differently");
    }
    let le = brake_bag::decode_cdr::<T>(data);
    if let Ok(m) = &le {
        round_trip(m);
    }
    let be = cdr_encoding::from_bytes::<T, byteorder::BigEndian>(data.get(4..).unwrap_or_default());
    if let Ok((m, _)) = &be {
        round_trip(m);
    }
    match (le, be) {
        (Ok(_), _) => Ok(()),
        (Err(a), Ok(_)) => Err(format!("le: {a}; be: ok")),
        (Err(a), Err(b)) => Err(format!("le: {a}; be: {b}")),
    }
}

fn text(data: &[u8]) -> std::borrow::Cow<'_, str> {
    // Files and arguments that are not UTF-8 are refused before any parser sees them
    // (brake_params::file); lossy conversion keeps the fuzzer's time on the parsers.
    String::from_utf8_lossy(data)
}

/// A ROS 2 parameter file for a node, as `--params-file` loads it; what loads must become a
/// parameter tree.
fn params<T>(data: &[u8], node: &str) -> Result<(), String>
where
    T: serde::Serialize + serde::de::DeserializeOwned + Clone + brake_params::Validate,
{
    let cfg: T = brake_params::load_ros_parameters(&text(data), node, "fuzz.yaml")
        .map_err(|e| e.to_string())?;
    let tree = ParamTree::new(cfg, |_| Ok(())).expect("a loaded config becomes a tree");
    assert!(!tree.list().is_empty(), "a loaded config has parameters");
    Ok(())
}

fn params_plant(_: &mut Ctx, data: &[u8]) -> Result<(), String> {
    params::<PlantNodeConfig>(data, "brake_plant_sim")
}

fn params_controller(_: &mut Ctx, data: &[u8]) -> Result<(), String> {
    params::<ControllerNodeConfig>(data, "brake_controller")
}

/// A scenario file, then its profiles sampled over the first 2 s (as the disturbance
/// generator and the in-process loop do): a valid scenario gives finite values.
fn scenario(_: &mut Ctx, data: &[u8]) -> Result<(), String> {
    let s = Scenario::from_yaml(&text(data), "fuzz.yaml").map_err(|e| e.to_string())?;
    let ctx = SampleContext {
        speed: 20.0,
        temperature: 350.0,
    };
    let end = s.duration.min(2.0);
    for p in [
        &s.demand,
        &s.friction,
        &s.suspension_travel,
        &s.arm_length_change,
    ] {
        let mut sampler = p.sampler();
        for k in 0..=16 {
            let v = sampler.sample(end * f64::from(k) / 16.0, &ctx);
            assert!(v.is_finite(), "a valid scenario samples to {v}");
        }
    }
    Ok(())
}

/// The process arguments (one a line) through `--ros-args` parsing, then the `-p`
/// overrides applied to the plant node's parameters as at node start.
fn ros_args(ctx: &mut Ctx, data: &[u8]) -> Result<(), String> {
    let args: Vec<String> = text(data).split('\n').map(str::to_string).collect();
    let (_, ros) = brake_node::ros_args::split_args(args).map_err(|e| e.to_string())?;
    // As `brake_node::ros::load_params`: `use_sim_time` is the node's, not its config's.
    let own: Vec<_> = ros
        .params
        .into_iter()
        .filter(|(n, _)| n != brake_node::ros::USE_SIM_TIME)
        .collect();
    let mut tree = ctx.plant.clone();
    let before = tree.config().clone();
    match tree.apply_overrides(&own) {
        Ok(()) => Ok(()),
        Err(e) => {
            assert!(
                tree.config() == &before,
                "rejected overrides changed the config"
            );
            Err(e.to_string())
        }
    }
}

/// Decodes a parameter set request from bytes: byte 0 picks the node, byte 1 a declared
/// parameter (or, at 0xff, a name given as text), byte 2 the type, the rest the value.
fn param_request(tree_names: &[(String, ParamValue)], data: &[u8]) -> Option<(String, ParamValue)> {
    let (&sel, rest) = data.split_first()?;
    let (&ty, rest) = rest.split_first()?;
    let (name, rest) = if sel == 0xff {
        let n = *rest.first()? as usize;
        let name = String::from_utf8_lossy(rest.get(1..1 + n)?).into_owned();
        (name, rest.get(1 + n..)?)
    } else {
        let (n, _) = tree_names.get(sel as usize % tree_names.len().max(1))?;
        (n.clone(), rest)
    };
    let f64_at = |b: &[u8]| {
        b.get(..8)
            .map(|x| f64::from_le_bytes(x.try_into().unwrap_or_default()))
    };
    let value = match ty % 5 {
        0 => ParamValue::Bool(rest.first().is_some_and(|b| b & 1 == 1)),
        1 => ParamValue::Integer(
            rest.get(..8)
                .map(|x| i64::from_le_bytes(x.try_into().unwrap_or_default()))
                .unwrap_or(0),
        ),
        2 => ParamValue::Double(f64_at(rest).unwrap_or(0.0)),
        3 => ParamValue::String(String::from_utf8_lossy(rest).into_owned()),
        _ => ParamValue::DoubleArray(rest.chunks_exact(8).filter_map(f64_at).collect()),
    };
    Some((name, value))
}

/// A `SetParameters` request as the node's validator and set action handle it: a set that
/// succeeds leaves a valid config, one that fails leaves it unchanged.
fn param_set(ctx: &mut Ctx, data: &[u8]) -> Result<(), String> {
    fn set<T>(tree: &ParamTree<T>, data: &[u8]) -> Result<(), String>
    where
        T: serde::Serialize
            + serde::de::DeserializeOwned
            + Clone
            + PartialEq
            + brake_params::Validate,
    {
        let (name, value) =
            param_request(&tree.list(), data).ok_or_else(|| "short request".to_string())?;
        let mut trial = tree.clone();
        match trial.set(&name, &value) {
            Ok(()) => {
                assert!(
                    brake_params::Validate::validate(trial.config()).is_ok(),
                    "an accepted set left an invalid config"
                );
                Ok(())
            }
            Err(e) => {
                assert!(
                    trial.config() == tree.config(),
                    "a refused set changed the config"
                );
                Err(e.to_string())
            }
        }
    }
    match data.first() {
        Some(b) if b & 1 == 0 => set(&ctx.plant, &data[1..]),
        Some(_) => set(&ctx.controller, &data[1..]),
        None => Err("empty request".into()),
    }
}

fn param_set_seeds(ctx: &Ctx) -> Vec<Vec<u8>> {
    let mut out = Vec::new();
    for (node, names) in [(0u8, ctx.plant.list()), (1u8, ctx.controller.list())] {
        for (i, (_, v)) in names.iter().enumerate() {
            let mut d = vec![node, i as u8];
            match v {
                ParamValue::Bool(b) => d.extend([0, u8::from(*b)]),
                ParamValue::Integer(x) => {
                    d.push(1);
                    d.extend(x.to_le_bytes());
                }
                ParamValue::Double(x) => {
                    d.push(2);
                    d.extend(x.to_le_bytes());
                }
                ParamValue::String(s) => {
                    d.push(3);
                    d.extend(s.as_bytes());
                }
                ParamValue::DoubleArray(a) => {
                    d.push(4);
                    a.iter().for_each(|x| d.extend(x.to_le_bytes()));
                }
            }
            out.push(d);
        }
    }
    out
}

/// The SPDP rewrite of the static-peer relay. What it rewrites is RTPS with the same
/// header, no longer than the input, and rewriting it again changes nothing.
fn spdp_rewrite(_: &mut Ctx, data: &[u8]) -> Result<(), String> {
    use brake_node::static_peers::{is_from_participant, strip_multicast_locators};
    let prefix: [u8; 12] = data
        .get(8..20)
        .and_then(|p| p.try_into().ok())
        .unwrap_or_default();
    let from = is_from_participant(data, &prefix);
    let Some(out) = strip_multicast_locators(data) else {
        return Err(format!("not relayed (from participant: {from})"));
    };
    assert!(out.len() <= data.len(), "the rewrite grew the datagram");
    assert_eq!(out[..20], data[..20], "the rewrite changed the RTPS header");
    assert_eq!(
        strip_multicast_locators(&out).as_deref(),
        Some(&out[..]),
        "rewriting twice differs from once"
    );
    Ok(())
}

/// The file an MCAP target reads (one per process, rewritten per input).
fn bag_file(ctx: &Ctx, data: &[u8], dir: &str) -> Result<PathBuf, String> {
    let dir = ctx.scratch.join(dir);
    std::fs::create_dir_all(&dir).map_err(|e| format!("scratch: {e}"))?;
    let file = dir.join("bag_0.mcap");
    std::fs::write(&file, data).map_err(|e| format!("scratch: {e}"))?;
    Ok(file)
}

/// The MCAP reader as `brake_bag info`, `play` and `regress` use it: check, open, every
/// message, the info pass.
fn mcap_reader(ctx: &mut Ctx, data: &[u8]) -> Result<(), String> {
    let file = bag_file(ctx, data, "reader")?;
    // The scratch path is in every message; the kind is what follows it.
    let msg = |e: brake_bag::BagError| e.to_string().replace(&file.display().to_string(), "FILE");
    brake_bag::reader::check(&file, data).map_err(msg)?;
    let r = brake_bag::BagReader::open(&file).map_err(msg)?;
    let mut failed = None;
    for m in r.messages() {
        if let Err(e) = m {
            failed = Some(msg(e));
        }
    }
    r.info().map_err(msg)?;
    failed.map_or(Ok(()), Err)
}

/// `brake_bag recover` of a (possibly cut or damaged) file; what it writes must open.
fn recover(ctx: &mut Ctx, data: &[u8]) -> Result<(), String> {
    let file = bag_file(ctx, data, "recover_in")?;
    let out = ctx.scratch.join("recover_out");
    let _ = std::fs::remove_dir_all(&out);
    let result = brake_bag::recover(&file, &out)
        .map_err(|e| e.to_string().replace(&file.display().to_string(), "FILE"));
    if let Ok(report) = &result {
        let r = brake_bag::BagReader::open(&out).expect("a recovered bag opens");
        assert!(
            r.messages().all(|m| m.is_ok()),
            "a recovered bag reads to the end"
        );
        assert_eq!(
            r.info().map(|i| i.message_count()).ok(),
            Some(report.message_count()),
            "a recovered bag holds the messages recover counted"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
    // Where reading stopped tells inputs apart for the engine's feedback.
    match result?.damaged.first() {
        None => Ok(()),
        Some((_, why)) => Err(format!(
            "recovered up to damage: {}",
            why.replace(&file.display().to_string(), "FILE")
        )),
    }
}

/// YAML tokens: structure, the YAML 1.1/1.2 special scalars, numbers at f64's edges.
const YAML_DICT: &[&str] = &[
    ":",
    ": ",
    "\n",
    "\n  ",
    "- ",
    "[",
    "]",
    "{",
    "}",
    ",",
    "&a ",
    "*a",
    "!!str ",
    "!!float ",
    "!!binary ",
    "<<: *a",
    "~",
    "null",
    "true",
    "no",
    ".nan",
    ".inf",
    "-.inf",
    "1e308",
    "1e-320",
    "-0.0",
    "0x7fffffff",
    "9223372036854775808",
    "\"",
    "'",
    "#",
    "|",
    ">",
    "---",
    "...",
    "? ",
    "%YAML 1.2",
    "ros__parameters",
    "brake_plant_sim",
    "brake_controller",
    "/**",
    "steps",
    "piecewise",
    "points",
    "constant",
    "value",
    "random_walk",
    "sinusoid",
    "ramp",
    "sum",
    "speed_temperature",
    "duration",
    "record_period",
    "demand",
    "friction",
    "sample_period",
    "[[0.0, 1.0], [1.0, 2.0]]",
];

const ARGS_DICT: &[&str] = &[
    "\n",
    "--ros-args",
    "-r",
    "--remap",
    "-p",
    "--param",
    "--params-file",
    "--log-level",
    "--",
    ":=",
    "__ns",
    "__node",
    "__name",
    "/",
    "~/",
    "//",
    "use_sim_time",
    "[1.0, 2.0]",
    "{a: 1}",
    ".nan",
    "1e400",
    "-9223372036854775809",
    "&a",
    "*a",
    "!!binary",
    "\u{0}",
    "é",
    "hydraulics.supply_pressure",
    "node.timing_mode",
    "caliper",
    "..",
    "--enable-rosout-logs",
];

const CDR_DICT: &[&str] = &[
    "\u{0}\u{1}\u{0}\u{0}",
    "\u{1}\u{0}\u{0}\u{0}",
    "\u{0}\u{0}\u{0}\u{0}",
];

const RTPS_DICT: &[&str] = &[
    "RTPS",
    "\u{15}\u{5}",
    "\u{15}\u{7}",
    "\u{0}\u{1}\u{0}\u{c2}",
    "\u{0}\u{3}\u{0}\u{0}",
    "\u{0}\u{2}\u{0}\u{0}",
    "\u{33}\u{0}\u{18}\u{0}",
    "\u{48}\u{0}\u{18}\u{0}",
    "\u{1}\u{0}\u{0}\u{0}",
    "\u{0}\u{0}",
];

const MCAP_DICT: &[&str] = &[
    "\u{89}MCAP0\r\n",
    "\u{1}",
    "\u{2}",
    "\u{3}",
    "\u{4}",
    "\u{5}",
    "\u{6}",
    "\u{7}",
    "\u{8}",
    "\u{9}",
    "\u{a}",
    "\u{b}",
    "\u{c}",
    "\u{d}",
    "\u{e}",
    "\u{f}",
    "zstd",
    "lz4",
    "ros2msg",
    "cdr",
    "ros2",
];

/// A random YAML document built from the dictionary: nested mappings and sequences of
/// dictionary keys and scalars.
fn gen_yaml(rng: &mut Rng, dict: &[&'static str]) -> Vec<u8> {
    fn node(rng: &mut Rng, dict: &[&'static str], depth: usize, out: &mut String) {
        let indent = "  ".repeat(depth);
        match rng.below(if depth > 4 { 1 } else { 4 }) {
            0 => {
                let scalars = [
                    "0",
                    "1",
                    "-1",
                    "0.5",
                    "1e9",
                    ".nan",
                    ".inf",
                    "true",
                    "~",
                    "x",
                    "[]",
                    "{}",
                    "[0.0, 1.0]",
                    "[[0, 0], [1, 1]]",
                ];
                out.push(' ');
                let v = if rng.chance(2) {
                    scalars[rng.below(scalars.len())]
                } else {
                    dict[rng.below(dict.len())]
                };
                out.push_str(v);
                out.push('\n');
            }
            1 => {
                out.push('\n');
                for _ in 0..1 + rng.below(3) {
                    out.push_str(&indent);
                    out.push_str("- ");
                    node(rng, dict, depth + 1, out);
                }
            }
            _ => {
                out.push('\n');
                for _ in 0..1 + rng.below(4) {
                    out.push_str(&indent);
                    out.push_str(rng.pick(dict).trim());
                    out.push(':');
                    node(rng, dict, depth + 1, out);
                }
            }
        }
    }
    let mut s = String::new();
    for _ in 0..1 + rng.below(3) {
        s.push_str(rng.pick(dict).trim());
        s.push(':');
        node(rng, dict, 1, &mut s);
    }
    s.into_bytes()
}

/// A random argument list: flags, assignments and names from the dictionary.
fn gen_args(rng: &mut Rng, dict: &[&'static str]) -> Vec<u8> {
    let mut args: Vec<String> = Vec::new();
    for _ in 0..1 + rng.below(8) {
        match rng.below(4) {
            0 => args.push(rng.pick(dict).to_string()),
            1 => args.push(format!("{}:={}", rng.pick(dict), rng.pick(dict))),
            _ => {
                args.push(
                    rng.pick(&["-r", "-p", "--params-file", "--log-level"])
                        .to_string(),
                );
                args.push(format!("{}:={}", rng.pick(dict), rng.pick(dict)));
            }
        }
    }
    args.join("\n").into_bytes()
}

macro_rules! cdr_target {
    ($ty:ty, $name:literal) => {
        Target {
            name: $name,
            covers: concat!("CDR decoder of ", stringify!($ty), " (both byte orders)"),
            run: cdr::<$ty>,
            seeds: |_| seeds::cdr::<$ty>(),
            dictionary: CDR_DICT,
            generator: None,
            max_len: 512,
            file_based: false,
        }
    };
}

pub const TARGETS: &[Target] = &[
    cdr_target!(ForceDemand, "cdr_force_demand"),
    cdr_target!(BrakeState, "cdr_brake_state"),
    cdr_target!(ValveCommand, "cdr_valve_command"),
    cdr_target!(SupportingForce, "cdr_supporting_force"),
    cdr_target!(Friction, "cdr_friction"),
    cdr_target!(Suspension, "cdr_suspension"),
    cdr_target!(FluidPressure, "cdr_fluid_pressure"),
    cdr_target!(Clock, "cdr_clock"),
    Target {
        name: "cdr_diagnostic_array",
        covers: "CDR decoder of DiagnosticArray (nested sequences, bounded strings)",
        run: cdr::<DiagnosticArray>,
        seeds: |_| seeds::diagnostics(),
        dictionary: CDR_DICT,
        generator: None,
        max_len: 2048,
        file_based: false,
    },
    Target {
        name: "params_plant",
        covers: "ROS 2 parameter file of brake_plant_sim (YAML, node entries, validation)",
        run: params_plant,
        seeds: |_| vec![seeds::PLANT_PARAMS.as_bytes().to_vec()],
        dictionary: YAML_DICT,
        generator: Some(gen_yaml),
        max_len: 8192,
        file_based: false,
    },
    Target {
        name: "params_controller",
        covers: "ROS 2 parameter file of brake_controller (YAML, node entries, validation)",
        run: params_controller,
        seeds: |_| vec![seeds::CONTROLLER_PARAMS.as_bytes().to_vec()],
        dictionary: YAML_DICT,
        generator: Some(gen_yaml),
        max_len: 8192,
        file_based: false,
    },
    Target {
        name: "scenario",
        covers: "scenario file (profiles, drive, validation), profiles sampled over 2 s",
        run: scenario,
        seeds: |_| {
            seeds::SCENARIOS
                .iter()
                .map(|s| s.as_bytes().to_vec())
                .collect()
        },
        dictionary: YAML_DICT,
        generator: Some(gen_yaml),
        max_len: 8192,
        file_based: false,
    },
    Target {
        name: "ros_args",
        covers: "--ros-args parsing and the -p overrides applied to the plant's parameters",
        run: ros_args,
        seeds: |_| {
            seeds::ROS_ARGS
                .iter()
                .map(|s| s.as_bytes().to_vec())
                .collect()
        },
        dictionary: ARGS_DICT,
        generator: Some(gen_args),
        max_len: 2048,
        file_based: false,
    },
    Target {
        name: "param_set",
        covers: "parameter set requests on the plant and controller parameter trees",
        run: param_set,
        seeds: param_set_seeds,
        dictionary: &[],
        generator: None,
        max_len: 512,
        file_based: false,
    },
    Target {
        name: "spdp_rewrite",
        covers: "SPDP multicast-locator rewrite of the static-peer relay",
        run: spdp_rewrite,
        seeds: |_| vec![seeds::SPDP_ANNOUNCEMENT.to_vec()],
        dictionary: RTPS_DICT,
        generator: None,
        max_len: 2048,
        file_based: false,
    },
    Target {
        name: "mcap_reader",
        covers: "MCAP reader: check, open, every message, info",
        run: mcap_reader,
        seeds: |c| seeds::bags(c.scratch()),
        dictionary: MCAP_DICT,
        generator: None,
        max_len: 65536,
        file_based: true,
    },
    Target {
        name: "recover",
        covers: "recover of a cut or damaged MCAP file, and reading what it wrote",
        run: recover,
        seeds: |c| seeds::bags(c.scratch()),
        dictionary: MCAP_DICT,
        generator: None,
        max_len: 65536,
        file_based: true,
    },
];

/// The target called `name`.
pub fn find(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}
