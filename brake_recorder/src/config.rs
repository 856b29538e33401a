//! The recorder's ROS parameters and which topics they select.
//!
//! Lists (`namespaces`, `topics`) are comma-separated strings: the parameter tree serves
//! numbers, booleans, strings and number arrays, and `-p topics:=/a,/b` is what a user types.

use brake_bag::writer::{Compression, WriterOptions};
use brake_params::ParamError;
use serde::{Deserialize, Serialize};
use std::sync::RwLock;
use std::time::Duration;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecorderConfig {
    /// Bag directory to create (must not exist).
    pub output: String,
    /// Brake unit namespaces to record, comma separated (`/car1/bogie1/disc1,...`); empty:
    /// the node's own namespace (`-r __ns:=...`, default `/brake`).
    pub namespaces: String,
    /// Explicit topics, comma separated, absolute or relative to the node's namespace. With
    /// `include_regex` empty, only these are recorded.
    pub topics: String,
    /// Records every known topic of the units (and `/clock`, `/diagnostics`) whose name
    /// matches (`ros2 bag record --regex`); added to `topics`.
    pub include_regex: String,
    /// Leaves out topics whose name matches (`--exclude-regex`).
    pub exclude_regex: String,
    /// MCAP chunk compression: `zstd`, `lz4` or `none`.
    pub compression: Compression,
    /// Uncompressed bytes per chunk [B].
    pub chunk_size: u64,
    /// Start the next file of the bag at this size [B]; 0: never (`--max-bag-size`).
    pub max_bag_size: u64,
    /// Start the next file once it spans this long [s]; 0: never (`--max-bag-duration`).
    pub max_bag_duration: f64,
    /// Start with recording paused (`--start-paused`); `paused` then starts true.
    pub start_paused: bool,
    /// Pause / resume while running: `ros2 param set /brake/brake_recorder paused true`.
    /// Samples that arrive while paused are counted as received, not written.
    pub paused: bool,
    /// Seconds between chunk flushes [s]: a crash loses at most about this much.
    pub flush_period: f64,
    /// Bytes the queue between DDS and the writer holds before it drops samples [B]
    /// (`--max-cache-size`).
    pub max_cache_size: u64,
    /// Samples the queue holds before it drops (with `max_cache_size`, whichever is
    /// reached first; 1 Mi samples of ~140 B fit in the 100 MiB default).
    pub queue_depth: u64,
    /// A JSON file rewritten every 0.2 s while recording with the samples received and
    /// missed so far per topic (`{"topics": {name: {"received", "missed"}}, "final"}`),
    /// for a supervisor that waits until the recorder has a run's last samples (as
    /// `brake_launch` does); empty: none.
    pub progress_file: String,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        Self {
            output: "out/bags/brake".into(),
            namespaces: String::new(),
            topics: String::new(),
            include_regex: String::new(),
            exclude_regex: String::new(),
            compression: Compression::Zstd,
            chunk_size: WriterOptions::DEFAULT_CHUNK_SIZE,
            max_bag_size: 0,
            max_bag_duration: 0.0,
            start_paused: false,
            paused: false,
            flush_period: 1.0,
            max_cache_size: 100 << 20,
            queue_depth: 1 << 20,
            progress_file: String::new(),
        }
    }
}

/// The configuration of the running recorder; while set, parameter sets may change only
/// `paused`.
static RUNNING: RwLock<Option<RecorderConfig>> = RwLock::new(None);

/// Marks `cfg` as the running configuration (see [`RUNNING`]); `None` lifts it.
pub fn set_running(cfg: Option<RecorderConfig>) {
    if let Ok(mut g) = RUNNING.write() {
        *g = cfg;
    }
}

fn bad(field: &str, message: impl Into<String>) -> ParamError {
    ParamError::Inconsistent {
        field: field.into(),
        message: message.into(),
    }
}

/// Splits a comma-separated list, dropping blanks.
pub fn list(s: &str) -> Vec<String> {
    s.split(',')
        .map(str::trim)
        .filter(|x| !x.is_empty())
        .map(String::from)
        .collect()
}

fn valid_name(s: &str) -> bool {
    let s = s.strip_prefix("~/").unwrap_or(s);
    let s = s.strip_prefix('/').unwrap_or(s);
    !s.is_empty()
        && s.split('/').all(|seg| {
            seg.chars()
                .next()
                .is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
                && seg.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
        })
}

impl RecorderConfig {
    /// Checks every value (ranges, names, regexes) without the running-recorder rule.
    pub fn check(&self) -> Result<(), ParamError> {
        use brake_params::{check, Rule};
        if self.output.trim().is_empty() {
            return Err(bad("output", "needs a bag directory"));
        }
        check("flush_period", self.flush_period, Rule::Within(0.01, 60.0))?;
        check(
            "max_bag_duration",
            self.max_bag_duration,
            Rule::Within(0.0, 1e9),
        )?;
        for ns in list(&self.namespaces) {
            if !ns.starts_with('/') || !valid_name(&ns) {
                return Err(bad(
                    "namespaces",
                    format!("`{ns}` is not an absolute ROS namespace like /car1/bogie1/disc1"),
                ));
            }
        }
        for t in list(&self.topics) {
            if !valid_name(&t) {
                return Err(bad("topics", format!("`{t}` is not a ROS topic name")));
            }
            let base = t.rsplit('/').next().unwrap_or(&t);
            if known(base, &t).is_none() {
                return Err(bad(
                    "topics",
                    format!(
                        "`{t}`: no known type; the recorder knows {} and a unit's own clock in a unit namespace, and {}",
                        UNIT_TOPICS.map(|u| u.0).join(", "),
                        GLOBAL_TOPICS.map(|u| u.0).join(", ")
                    ),
                ));
            }
        }
        for (field, re) in [
            ("include_regex", &self.include_regex),
            ("exclude_regex", &self.exclude_regex),
        ] {
            if !re.is_empty() {
                regex::Regex::new(re)
                    .map_err(|e| bad(field, format!("`{re}` is not a regular expression: {e}")))?;
            }
        }
        self.writer_options()
            .validate()
            .map_err(|e| bad(e.name_as_param(), e.to_string()))?;
        if self.max_cache_size < 1 << 16 {
            return Err(bad(
                "max_cache_size",
                format!("{} B: must be at least 65536 B", self.max_cache_size),
            ));
        }
        if !(16..=1 << 24).contains(&self.queue_depth) {
            return Err(bad(
                "queue_depth",
                format!("{}: must be within [16, 16777216]", self.queue_depth),
            ));
        }
        Ok(())
    }

    /// The bag writer options these parameters give.
    pub fn writer_options(&self) -> WriterOptions {
        WriterOptions {
            compression: self.compression,
            chunk_size: self.chunk_size,
            max_file_size: (self.max_bag_size > 0).then_some(self.max_bag_size),
            // (a NaN or negative duration is refused by validation; never a panic here)
            max_file_duration: (self.max_bag_duration > 0.0)
                .then(|| Duration::try_from_secs_f64(self.max_bag_duration).ok())
                .flatten(),
        }
    }
}

trait ParamName {
    fn name_as_param(&self) -> &'static str;
}

impl ParamName for brake_bag::writer::InvalidOption {
    fn name_as_param(&self) -> &'static str {
        match self.name {
            "max_file_size" => "max_bag_size",
            "max_file_duration" => "max_bag_duration",
            other => other,
        }
    }
}

impl brake_params::Validate for RecorderConfig {
    fn validate(&self) -> Result<(), ParamError> {
        self.check()?;
        let running = RUNNING.read().ok().and_then(|g| g.clone());
        if let Some(run) = running {
            let (a, b) = (
                serde_json::to_value(&run).unwrap_or_default(),
                serde_json::to_value(self).unwrap_or_default(),
            );
            if let (Some(a), Some(b)) = (a.as_object(), b.as_object()) {
                for (k, v) in b {
                    if k != "paused" && a.get(k) != Some(v) {
                        return Err(bad(
                            k,
                            "fixed while recording; only `paused` changes live (restart the recorder to change it)",
                        ));
                    }
                }
            }
        }
        Ok(())
    }
}

/// Topics of one brake unit: (base name, package, type).
pub const UNIT_TOPICS: [brake_msgs::topics::TopicType; 8] = brake_msgs::topics::UNIT;

/// Topics outside the units.
pub const GLOBAL_TOPICS: [brake_msgs::topics::TopicType; 2] = brake_msgs::topics::GLOBAL;

/// The (package, type) of a topic by its base name, or its full name for the globals.
fn known(base: &str, full: &str) -> Option<(&'static str, &'static str)> {
    GLOBAL_TOPICS
        .iter()
        .find(|g| g.0 == full || (!full.starts_with('/') && g.0[1..] == *full))
        .or_else(|| UNIT_TOPICS.iter().find(|u| u.0 == base))
        .map(|&(_, p, t)| (p, t))
        // A unit's own clock (`brake_launch --units N` remaps each plant's /clock to
        // `<ns>/clock` so lockstep units do not share one).
        .or_else(|| {
            use brake_msgs::{standard::Clock, RosMessage};
            (base == "clock").then_some((Clock::PACKAGE, Clock::NAME))
        })
}

/// One recorded topic.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Selected {
    /// Absolute, resolved name.
    pub name: String,
    pub package: &'static str,
    pub type_name: &'static str,
}

impl Selected {
    /// `pkg/msg/Type`.
    pub fn ros_type(&self) -> String {
        format!("{}/msg/{}", self.package, self.type_name)
    }
}

/// The topics `cfg` selects, in a stable order, for a node in namespace `node_ns`;
/// `resolve` turns a relative or absolute name into the resolved one (remaps applied).
/// Without `topics` and `include_regex`, every known topic of the namespaces is selected.
pub fn select_topics(
    cfg: &RecorderConfig,
    node_ns: &str,
    resolve: impl Fn(&str) -> String,
) -> Result<Vec<Selected>, ParamError> {
    let mut namespaces = list(&cfg.namespaces);
    if namespaces.is_empty() {
        namespaces.push(node_ns.trim_end_matches('/').to_string());
    }
    let mut candidates = Vec::new();
    for ns in &namespaces {
        for (base, p, t) in UNIT_TOPICS {
            candidates.push(Selected {
                name: resolve(&format!("{}/{base}", ns.trim_end_matches('/'))),
                package: p,
                type_name: t,
            });
        }
    }
    for (name, p, t) in GLOBAL_TOPICS {
        candidates.push(Selected {
            name: resolve(name),
            package: p,
            type_name: t,
        });
    }
    let explicit = list(&cfg.topics);
    let mut out: Vec<Selected> = Vec::new();
    let push = |s: Selected, out: &mut Vec<Selected>| {
        if !out.iter().any(|o| o.name == s.name) {
            out.push(s);
        }
    };
    for t in &explicit {
        let base = t.rsplit('/').next().unwrap_or(t);
        let (p, ty) =
            known(base, t).ok_or_else(|| bad("topics", format!("`{t}`: no known type")))?;
        push(
            Selected {
                name: resolve(t),
                package: p,
                type_name: ty,
            },
            &mut out,
        );
    }
    let regex = |field: &str, re: &str| {
        regex::Regex::new(re)
            .map_err(|e| bad(field, format!("`{re}` is not a regular expression: {e}")))
    };
    if !cfg.include_regex.is_empty() {
        let inc = regex("include_regex", &cfg.include_regex)?;
        for c in candidates {
            if inc.is_match(&c.name) {
                push(c, &mut out);
            }
        }
    } else if explicit.is_empty() {
        for c in candidates {
            push(c, &mut out);
        }
    }
    if !cfg.exclude_regex.is_empty() {
        let exc = regex("exclude_regex", &cfg.exclude_regex)?;
        out.retain(|s| !exc.is_match(&s.name));
    }
    if out.is_empty() {
        return Err(bad(
            "topics",
            "the topic list, include_regex and exclude_regex select no topic",
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use brake_params::Validate;

    fn resolve(t: &str) -> String {
        brake_node::names::resolve("/brake", "brake_recorder", t)
    }

    fn names(cfg: &RecorderConfig) -> Vec<String> {
        select_topics(cfg, "/brake", resolve)
            .unwrap()
            .into_iter()
            .map(|s| s.name)
            .collect()
    }

    #[test]
    fn default_records_the_unit_and_the_globals() {
        let n = names(&RecorderConfig::default());
        assert_eq!(n.len(), 10);
        assert!(n.contains(&"/brake/brake_state".to_string()));
        assert!(n.contains(&"/clock".to_string()));
    }

    #[test]
    fn many_units_lists_and_regexes() {
        let cfg = RecorderConfig {
            namespaces: "/car1/bogie1/disc1, /car1/bogie1/disc2".into(),
            ..Default::default()
        };
        let n = names(&cfg);
        assert_eq!(n.len(), 18);
        assert!(n.contains(&"/car1/bogie1/disc2/valve_command".to_string()));
        let cfg = RecorderConfig {
            namespaces: "/car1/bogie1/disc1,/car1/bogie1/disc2".into(),
            include_regex: "disc2/.*force".into(),
            exclude_regex: "demand".into(),
            topics: "/clock".into(),
            ..Default::default()
        };
        assert_eq!(
            names(&cfg),
            ["/clock", "/car1/bogie1/disc2/supporting_force"]
        );
        let cfg = RecorderConfig {
            topics: "pressure,/car9/disc/brake_state".into(),
            ..Default::default()
        };
        assert_eq!(names(&cfg), ["/brake/pressure", "/car9/disc/brake_state"]);
        let cfg = RecorderConfig {
            exclude_regex: ".*".into(),
            ..Default::default()
        };
        assert!(select_topics(&cfg, "/brake", resolve).is_err());
    }

    #[test]
    fn bad_values_name_the_parameter_and_value() {
        for (cfg, needle) in [
            (
                RecorderConfig {
                    include_regex: "(".into(),
                    ..Default::default()
                },
                "include_regex",
            ),
            (
                RecorderConfig {
                    topics: "/brake/unknown_thing".into(),
                    ..Default::default()
                },
                "unknown_thing",
            ),
            (
                RecorderConfig {
                    namespaces: "car1".into(),
                    ..Default::default()
                },
                "`car1`",
            ),
            (
                RecorderConfig {
                    chunk_size: 3,
                    ..Default::default()
                },
                "chunk_size` = 3 B",
            ),
            (
                RecorderConfig {
                    max_bag_size: 10,
                    ..Default::default()
                },
                "max_bag_size",
            ),
            (
                RecorderConfig {
                    flush_period: f64::NAN,
                    ..Default::default()
                },
                "flush_period",
            ),
            (
                RecorderConfig {
                    max_bag_duration: -1.0,
                    ..Default::default()
                },
                "max_bag_duration",
            ),
        ] {
            let e = cfg.check().unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        }
    }

    #[test]
    fn while_running_only_paused_changes() {
        let cfg = RecorderConfig::default();
        set_running(Some(cfg.clone()));
        let mut p = cfg.clone();
        p.paused = true;
        assert!(p.validate().is_ok());
        let mut o = cfg.clone();
        o.compression = Compression::Lz4;
        let e = o.validate().unwrap_err().to_string();
        assert!(e.contains("compression"), "{e}");
        set_running(None);
        assert!(o.validate().is_ok());
    }
}
