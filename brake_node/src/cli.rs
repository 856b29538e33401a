//! The node binaries' own command line: `--help`/`-h` and `--version`/`-V`, answered before
//! anything opens DDS, reads a parameter file or creates a file. Everything else a node is
//! told goes after `--ros-args` (remaps, `-p name:=value`, `--params-file`), as in ROS 2.

use crate::param_tree::{ParamTree, ParamValue};
use crate::ros_args::split_args;
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::fmt::Write as _;

/// What `--help` says about one node.
pub struct NodeUsage {
    /// Executable and default node name, e.g. `brake_plant_sim`.
    pub name: &'static str,
    /// The node crate's version (`env!("CARGO_PKG_VERSION")`).
    pub version: &'static str,
    /// One line: what the node does.
    pub about: &'static str,
    /// Topics it subscribes and publishes, one per line, relative to its namespace.
    pub topics: &'static str,
}

/// What the node's own arguments (those outside `--ros-args`) ask for.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum OwnRequest {
    /// No own arguments: run the node.
    Run,
    Help,
    Version,
    /// An argument the node does not take.
    Unexpected(String),
}

/// Reads the own arguments of `args` (program name first). Malformed `--ros-args` are left
/// for the node's start-up to report, with its usual error.
pub fn own_request(args: &[String]) -> OwnRequest {
    let Ok((own, _)) = split_args(args.iter().cloned()) else {
        return OwnRequest::Run;
    };
    // Help wins over everything else on the line, as with clap.
    let rest = own.get(1..).unwrap_or_default();
    if rest.iter().any(|a| a == "-h" || a == "--help") {
        return OwnRequest::Help;
    }
    if rest.iter().any(|a| a == "-V" || a == "--version") {
        return OwnRequest::Version;
    }
    match rest.first() {
        Some(a) => OwnRequest::Unexpected(a.clone()),
        None => OwnRequest::Run,
    }
}

impl NodeUsage {
    /// The `--help` text, with every parameter of `T` and its default value.
    pub fn help<T: Serialize + DeserializeOwned + Clone + Default>(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(s, "{} {}: {}\n", self.name, self.version, self.about);
        let _ = writeln!(
            s,
            "Usage: {} [--ros-args [-r FROM:=TO] [-r __ns:=/NS] [-r __node:=NAME]\n{:w$}[-p NAME:=VALUE] [--params-file FILE] [--log-level LEVEL]]\n",
            self.name,
            "",
            w = self.name.len() + 20
        );
        let _ = writeln!(s, "Topics (relative to the namespace, default /brake):");
        for line in self.topics.lines() {
            let _ = writeln!(s, "  {line}");
        }
        let defaults = ParamTree::new(T::default(), |_| Ok(()))
            .map(|t| t.list())
            .unwrap_or_default();
        let _ = writeln!(
            s,
            "\nParameters (-p NAME:=VALUE; defaults shown, SI units):"
        );
        let width = defaults.iter().map(|(n, _)| n.len()).max().unwrap_or(0);
        for (name, value) in &defaults {
            let _ = writeln!(s, "  {name:width$}  {}", show(value));
        }
        let _ = writeln!(
            s,
            "  {:width$}  false (follow /clock instead of the wall clock)",
            crate::ros::USE_SIM_TIME
        );
        let _ = writeln!(
            s,
            "\nOptions:\n  -h, --help     print this help and exit\n  -V, --version  print the version and exit\n\n\
             Environment: ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE (SUBNET, LOCALHOST, OFF),\n\
             ROS_LOCALHOST_ONLY, ROS_STATIC_PEERS (';'-separated IPv4 addresses), RUST_LOG."
        );
        s
    }
}

fn show(v: &ParamValue) -> String {
    match v {
        ParamValue::Bool(b) => b.to_string(),
        ParamValue::Integer(i) => i.to_string(),
        ParamValue::Double(d) => format!("{d:?}"),
        ParamValue::String(s) if s.is_empty() => "\"\"".into(),
        ParamValue::String(s) => s.clone(),
        ParamValue::DoubleArray(a) => format!("{a:?}"),
    }
}

/// Answers `--help`, `--version` or an unexpected argument for node `usage` with `T` as its
/// parameters: `Some(exit code)` when the process should stop here, `None` to run the node.
pub fn answer<T: Serialize + DeserializeOwned + Clone + Default>(
    usage: &NodeUsage,
    args: &[String],
) -> Option<std::process::ExitCode> {
    match own_request(args) {
        OwnRequest::Run => None,
        OwnRequest::Help => {
            print!("{}", usage.help::<T>());
            Some(std::process::ExitCode::SUCCESS)
        }
        OwnRequest::Version => {
            println!("{} {}", usage.name, usage.version);
            Some(std::process::ExitCode::SUCCESS)
        }
        OwnRequest::Unexpected(a) => {
            eprintln!(
                "{}: error: unexpected argument `{a}`: node settings go after --ros-args \
                 (-p NAME:=VALUE, --params-file FILE); see `{} --help`",
                usage.name, usage.name
            );
            // clap's code for a usage error.
            Some(std::process::ExitCode::from(2))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| s.to_string()).collect()
    }

    #[test]
    fn own_arguments_outside_ros_args_decide() {
        assert_eq!(own_request(&args(&["n"])), OwnRequest::Run);
        assert_eq!(
            own_request(&args(&["n", "--ros-args", "-p", "a:=1"])),
            OwnRequest::Run
        );
        assert_eq!(own_request(&args(&["n", "-h"])), OwnRequest::Help);
        assert_eq!(
            own_request(&args(&["n", "--version", "--help"])),
            OwnRequest::Help
        );
        assert_eq!(own_request(&args(&["n", "-V"])), OwnRequest::Version);
        assert_eq!(
            own_request(&args(&[
                "n",
                "--ros-args",
                "-r",
                "__ns:=/x",
                "--",
                "--help"
            ])),
            OwnRequest::Help
        );
        assert_eq!(
            own_request(&args(&["n", "scenario.yaml"])),
            OwnRequest::Unexpected("scenario.yaml".into())
        );
    }

    #[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
    struct Cfg {
        gain: f64,
        inner: Inner,
    }
    #[derive(Debug, Clone, Default, serde::Serialize, serde::Deserialize)]
    struct Inner {
        name: String,
    }

    #[test]
    fn help_lists_every_parameter_with_its_default() {
        let u = NodeUsage {
            name: "demo",
            version: "1.2.3",
            about: "does things",
            topics: "in:  a\nout: b",
        };
        let h = u.help::<Cfg>();
        assert!(h.starts_with("demo 1.2.3: does things"), "{h}");
        assert!(h.contains("gain        0.0"), "{h}");
        assert!(h.contains("inner.name  \"\""), "{h}");
        assert!(h.contains("use_sim_time"), "{h}");
        assert!(h.contains("  out: b"), "{h}");
    }
}
