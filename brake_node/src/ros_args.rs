//! The standard ROS 2 command-line arguments, which `ros2-client` does not parse:
//!
//! ```text
//! node_binary [own args] --ros-args [-r from:=to] [-r __ns:=/ns] [-r __node:=name]
//!             [-p name:=value] [--params-file FILE] [--log-level LEVEL] [--] [own args]
//! ```
//! `--remap`/`--param` are the long forms. Several `--ros-args` blocks may appear; each
//! ends at `--` or at the end. Parameter values are YAML scalars, as in ROS 2.

use serde_yaml_ng::Value;

/// What the `--ros-args` blocks said.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RosArgs {
    /// `-r __ns:=...`
    pub namespace: Option<String>,
    /// `-r __node:=...`
    pub node_name: Option<String>,
    /// Topic remaps `from:=to`, in order.
    pub remaps: Vec<(String, String)>,
    /// `-p name:=value`, in order (later wins).
    pub params: Vec<(String, Value)>,
    /// `--params-file FILE`, in order.
    pub params_files: Vec<String>,
    /// `--log-level LEVEL` (global) if given.
    pub log_level: Option<String>,
    /// `--enclave PATH` (`-e`): the security enclave, as rcl reads it.
    pub enclave: Option<String>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RosArgsError {
    #[error("`{flag}` needs a value")]
    MissingValue { flag: String },
    #[error("`{flag} {value}`: expected `name:=value`")]
    NotAssignment { flag: String, value: String },
    #[error("`-p {name}:={value}`: {message}")]
    BadValue {
        name: String,
        value: String,
        message: String,
    },
    #[error("`-r __ns:={0}`: a namespace must start with `/`")]
    RelativeNamespace(String),
    #[error("`{0}` is not a valid ROS name")]
    BadName(String),
    #[error("unknown ROS argument `{0}`")]
    Unknown(String),
}

/// Splits the process arguments into the node's own and the ROS ones.
pub fn split_args(
    args: impl IntoIterator<Item = String>,
) -> Result<(Vec<String>, RosArgs), RosArgsError> {
    let mut own = Vec::new();
    let mut ros = RosArgs::default();
    let mut it = args.into_iter().peekable();
    let mut in_ros = false;
    while let Some(a) = it.next() {
        if !in_ros {
            if a == "--ros-args" {
                in_ros = true;
            } else {
                own.push(a);
            }
            continue;
        }
        match a.as_str() {
            "--" => in_ros = false,
            "--ros-args" => {}
            "-r" | "--remap" => {
                let v = it
                    .next()
                    .ok_or_else(|| RosArgsError::MissingValue { flag: a.clone() })?;
                let (from, to) = assignment(&a, &v)?;
                match from.as_str() {
                    "__ns" => {
                        if !to.starts_with('/') {
                            return Err(RosArgsError::RelativeNamespace(to));
                        }
                        check_name(to.trim_start_matches('/'), true)?;
                        ros.namespace = Some(to);
                    }
                    "__node" | "__name" => {
                        check_name(&to, false)?;
                        ros.node_name = Some(to);
                    }
                    _ => {
                        check_name(from.trim_start_matches(['/', '~']), true)?;
                        check_name(to.trim_start_matches(['/', '~']), true)?;
                        ros.remaps.push((from, to));
                    }
                }
            }
            "-p" | "--param" => {
                let v = it
                    .next()
                    .ok_or_else(|| RosArgsError::MissingValue { flag: a.clone() })?;
                let (name, raw) = assignment(&a, &v)?;
                let value: Value =
                    serde_yaml_ng::from_str(&raw).map_err(|e| RosArgsError::BadValue {
                        name: name.clone(),
                        value: raw.clone(),
                        message: e.to_string(),
                    })?;
                ros.params.push((name, value));
            }
            "-e" | "--enclave" => {
                let v = it
                    .next()
                    .ok_or_else(|| RosArgsError::MissingValue { flag: a.clone() })?;
                ros.enclave = Some(v);
            }
            "--params-file" => {
                let v = it
                    .next()
                    .ok_or_else(|| RosArgsError::MissingValue { flag: a.clone() })?;
                ros.params_files.push(v);
            }
            "--log-level" => {
                let v = it
                    .next()
                    .ok_or_else(|| RosArgsError::MissingValue { flag: a.clone() })?;
                // `--log-level name:=level` sets one logger; we keep only the global level.
                if !v.contains(":=") {
                    ros.log_level = Some(v.to_lowercase());
                }
            }
            "--enable-rosout-logs"
            | "--disable-rosout-logs"
            | "--enable-stdout-logs"
            | "--disable-stdout-logs"
            | "--enable-external-lib-logs"
            | "--disable-external-lib-logs" => {}
            other => return Err(RosArgsError::Unknown(other.to_string())),
        }
    }
    Ok((own, ros))
}

fn assignment(flag: &str, v: &str) -> Result<(String, String), RosArgsError> {
    match v.split_once(":=") {
        Some((a, b)) if !a.is_empty() => Ok((a.to_string(), b.to_string())),
        _ => Err(RosArgsError::NotAssignment {
            flag: flag.to_string(),
            value: v.to_string(),
        }),
    }
}

/// ROS names: tokens of [A-Za-z0-9_] not starting with a digit, joined by `/` if allowed.
pub fn check_name(name: &str, allow_slash: bool) -> Result<(), RosArgsError> {
    let bad = || RosArgsError::BadName(name.to_string());
    if name.is_empty() {
        return if allow_slash { Ok(()) } else { Err(bad()) };
    }
    let tokens: Vec<&str> = if allow_slash {
        name.split('/').collect()
    } else {
        vec![name]
    };
    for t in tokens {
        let ok = !t.is_empty()
            && !t.starts_with(|c: char| c.is_ascii_digit())
            && t.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
            && !t.contains("__");
        if !ok {
            return Err(bad());
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(v: &[&str]) -> Vec<String> {
        v.iter().map(|x| x.to_string()).collect()
    }

    #[test]
    fn parses_the_standard_forms() {
        let (own, r) = split_args(s(&[
            "bin",
            "--scenario",
            "paper",
            "--ros-args",
            "-r",
            "__ns:=/car1/bogie1/disc1",
            "-r",
            "__node:=ctrl",
            "-r",
            "force_demand:=/vehicle/demand",
            "-p",
            "mode:=open_loop",
            "-p",
            "spool.damping:=1500.0",
            "--params-file",
            "p.yaml",
            "--log-level",
            "DEBUG",
            "--",
            "--verbose",
        ]))
        .unwrap();
        assert_eq!(own, s(&["bin", "--scenario", "paper", "--verbose"]));
        assert_eq!(r.namespace.as_deref(), Some("/car1/bogie1/disc1"));
        assert_eq!(r.node_name.as_deref(), Some("ctrl"));
        assert_eq!(
            r.remaps,
            vec![("force_demand".to_string(), "/vehicle/demand".to_string())]
        );
        assert_eq!(
            r.params[0],
            ("mode".to_string(), Value::String("open_loop".into()))
        );
        assert_eq!(r.params[1].1.as_f64(), Some(1500.0));
        assert_eq!(r.params_files, s(&["p.yaml"]));
        assert_eq!(r.log_level.as_deref(), Some("debug"));
    }

    #[test]
    fn takes_the_enclave_in_both_spellings_and_needs_its_value() {
        let (_, r) = split_args(s(&["b", "--ros-args", "--enclave", "/brake/plant"])).unwrap();
        assert_eq!(r.enclave.as_deref(), Some("/brake/plant"));
        let (_, r) = split_args(s(&["b", "--ros-args", "-e", "/x", "-e", "/y"])).unwrap();
        assert_eq!(r.enclave.as_deref(), Some("/y"));
        let (_, r) = split_args(s(&["b"])).unwrap();
        assert_eq!(r.enclave, None);
        assert_eq!(
            split_args(s(&["b", "--ros-args", "-e"])).unwrap_err(),
            RosArgsError::MissingValue { flag: "-e".into() }
        );
    }

    #[test]
    fn rejects_malformed_arguments_with_a_message() {
        assert!(matches!(
            split_args(s(&["b", "--ros-args", "-r"])),
            Err(RosArgsError::MissingValue { .. })
        ));
        assert!(matches!(
            split_args(s(&["b", "--ros-args", "-p", "novalue"])),
            Err(RosArgsError::NotAssignment { .. })
        ));
        assert!(matches!(
            split_args(s(&["b", "--ros-args", "-r", "__ns:=relative"])),
            Err(RosArgsError::RelativeNamespace(_))
        ));
        assert!(matches!(
            split_args(s(&["b", "--ros-args", "-r", "__node:=bad name"])),
            Err(RosArgsError::BadName(_))
        ));
        assert!(matches!(
            split_args(s(&["b", "--ros-args", "--frobnicate"])),
            Err(RosArgsError::Unknown(_))
        ));
        assert!(matches!(
            split_args(s(&["b", "--ros-args", "-p", "x:=[1, "])),
            Err(RosArgsError::BadValue { .. })
        ));
    }
}
