//! What the launcher reads back from its nodes: the recorder's summary line (typed) and the
//! plant's start and finish log lines (for progress output only).

use anyhow::Context;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Final counts of one recorded topic, as the recorder prints them:
/// `received = written + paused + dropped`; `missed` never arrived.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
pub struct TopicCounts {
    pub received: u64,
    pub written: u64,
    pub dropped: u64,
    #[serde(default)]
    pub paused: u64,
    #[serde(default)]
    pub missed: u64,
}

/// The recorder's summary JSON line (stdout). Fields the launcher does not use (the bag's
/// files) are ignored, so the recorder may add more.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct RecorderSummary {
    pub bag: PathBuf,
    pub topics: BTreeMap<String, TopicCounts>,
    /// The storage error that stopped recording.
    #[serde(default)]
    pub error: Option<String>,
}

impl RecorderSummary {
    /// Parses the summary the recorder left in `path`; `log` is named when it left none.
    pub fn read(path: &Path, log: &Path) -> anyhow::Result<Self> {
        let text = brake_params::read_text_capped(path, brake_params::TEXT_FILE_CAP)?;
        let line = text.lines().rev().find(|l| !l.trim().is_empty());
        let Some(line) = line else {
            anyhow::bail!(
                "the recorder left no summary in {}; see its log {}",
                path.display(),
                log.display()
            );
        };
        serde_json::from_str(line.trim()).with_context(|| {
            format!(
                "the recorder's summary in {} is not what this launcher reads",
                path.display()
            )
        })
    }

    /// Units whose `brake_state` the recorder wrote fewer times than it was published
    /// (`expected` samples by topic, [`Expected`]), with how many lack.
    pub fn incomplete_units(&self, expected: &Expected) -> Vec<(String, u64)> {
        expected
            .iter()
            .filter_map(|(topic, &n)| {
                let ns = topic.strip_suffix("/brake_state")?;
                let written = self.topics.get(topic).map_or(0, |c| c.written);
                (written < n).then(|| (ns.to_string(), n - written))
            })
            .collect()
    }

    /// Counts what is missing at either end of every topic of `expected` as missed: its
    /// writer published that many samples (sequence numbers 1 to n), so whatever is
    /// neither received nor already counted as a gap came before the first sample that
    /// arrived or after the last. Sequence gaps only show a loss with samples on both
    /// sides; a lost start (the recorder matched late) or end has none. Returns the
    /// counts added, by topic.
    pub fn count_missing_tails(&mut self, expected: &Expected) -> Vec<(String, u64)> {
        let mut tails = Vec::new();
        for (name, &n) in expected {
            let c = self.topics.entry(name.clone()).or_default();
            let tail = n.saturating_sub(c.received + c.missed);
            if tail > 0 {
                c.missed += tail;
                tails.push((name.clone(), tail));
            }
        }
        tails
    }

    /// Sums of (written, dropped, missed) over all topics.
    pub fn totals(&self) -> (u64, u64, u64) {
        self.topics.values().fold((0, 0, 0), |(w, d, m), c| {
            (w + c.written, d + c.dropped, m + c.missed)
        })
    }
}

/// Topics a plant publishes once per step: the bag must hold `steps` of each per unit.
pub const PER_STEP_TOPICS: [&str; 3] = ["supporting_force", "pressure", "brake_state"];

/// Samples the recorder must account for, by topic: what the units published of each
/// recorded topic, from their end summaries.
pub type Expected = BTreeMap<String, u64>;

/// What a split unit's plant in `ns` published in `steps` steps: each per-step topic once
/// per step.
pub fn expected_of_plant(ns: &str, steps: u64) -> impl Iterator<Item = (String, u64)> + '_ {
    PER_STEP_TOPICS
        .iter()
        .map(move |t| (format!("{ns}/{t}"), steps))
}

/// One unit of a train container's end summary (`node.summary_file` of `brake_unit` with
/// `container.*`): the fields the launcher reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
pub struct ContainerUnitEnd {
    pub steps: u64,
    pub states_published: u64,
}

/// A train container's end summary: each unit's end by namespace.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
pub struct ContainerEnd {
    pub units: BTreeMap<String, ContainerUnitEnd>,
}

impl ContainerEnd {
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let text = brake_params::read_text_capped(path, brake_params::TEXT_FILE_CAP)?;
        serde_json::from_str(text.trim())
            .with_context(|| format!("the container summary {} does not parse", path.display()))
    }
}

/// The recorder's live counts (`progress_file`), per topic: received, missed, repeated.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
pub struct RecorderProgress {
    pub topics: BTreeMap<String, ProgressCounts>,
    /// Recording has ended.
    #[serde(default, rename = "final")]
    pub finished: bool,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
pub struct ProgressCounts {
    pub received: u64,
    #[serde(default)]
    pub missed: u64,
    /// Received again with the same stamp (lockstep resends): in `received`, not new.
    #[serde(default)]
    pub repeated: u64,
}

impl RecorderProgress {
    /// The last complete progress file at `path`; `None` while there is none (the
    /// recorder writes it whole, so a partial read means it is being replaced).
    pub fn read(path: &Path) -> Option<Self> {
        let text = brake_params::read_text_capped(path, brake_params::TEXT_FILE_CAP).ok()?;
        serde_json::from_str(text.trim()).ok()
    }

    /// The topics of `expected` whose samples the recorder has neither received nor given
    /// up on (missed) yet: `(topic, accounted, expected)`.
    pub fn outstanding(&self, expected: &Expected) -> Vec<(String, u64, u64)> {
        let mut out = Vec::new();
        for (name, &n) in expected {
            let c = self.topics.get(name).copied().unwrap_or_default();
            let accounted = (c.received + c.missed).saturating_sub(c.repeated);
            if accounted < n {
                out.push((name.clone(), accounted, n));
            }
        }
        out
    }
}

/// What a plant's log says about its run.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantReport {
    /// Exchange period from the `plant running` line [s].
    pub step: Option<f64>,
    /// Steps taken, from the `plant finished` line.
    pub steps: Option<u64>,
    /// The fields of the `plant finished` line as logged (`steps=... accepted=...`).
    pub finished: Option<String>,
}

impl PlantReport {
    /// Simulated time reached [s], when both the step and the count were logged.
    pub fn sim_time(&self) -> Option<f64> {
        Some(self.steps? as f64 * self.step?)
    }
}

/// `key=value` of a structured log line, up to the next space.
fn field<'a>(line: &'a str, key: &str) -> Option<&'a str> {
    line.split_whitespace()
        .find_map(|w| w.strip_prefix(key)?.strip_prefix('='))
}

/// Reads the plant's lines out of its log text; absent lines leave `None`.
pub fn plant_report(log: &str) -> PlantReport {
    let after = |marker: &str| {
        log.lines().rev().find_map(|l| {
            l.split_once(marker)
                .map(|(_, rest)| rest.trim().to_string())
        })
    };
    let running = after("plant running");
    let finished = after("plant finished");
    PlantReport {
        step: running
            .as_deref()
            .and_then(|l| field(l, "step"))
            .and_then(|v| v.parse().ok()),
        steps: finished
            .as_deref()
            .and_then(|l| field(l, "steps"))
            .and_then(|v| v.parse().ok()),
        finished,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recorders_summary_line_parses_into_counts() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        let p = dir.join("summary.json");
        std::fs::write(
            &p,
            r#"{"bag":"out/b","topics":{"/brake/clock":{"received":5,"written":4,"dropped":1,"paused":0,"missed":2},"/brake/pressure":{"received":3,"written":3,"dropped":0,"paused":0,"missed":0}},"files":[{"path":"out/b/b_0.mcap"}],"error":null}
"#,
        )
        .unwrap();
        let s = RecorderSummary::read(&p, Path::new("rec.log")).unwrap();
        assert_eq!(s.bag, Path::new("out/b"));
        assert_eq!(s.topics.len(), 2);
        assert_eq!(s.totals(), (7, 1, 2));
        assert_eq!(s.error, None);
        let steps = |n: u64| -> Expected { expected_of_plant("/brake", n).collect() };
        std::fs::write(
            &p,
            r#"{"bag":"b","topics":{"/brake/brake_state":{"received":9,"written":9,"dropped":0}}}"#,
        )
        .unwrap();
        let s = RecorderSummary::read(&p, Path::new("rec.log")).unwrap();
        assert_eq!(s.incomplete_units(&steps(9)), []);
        assert_eq!(s.incomplete_units(&steps(12)), [("/brake".to_string(), 3)]);
        let other: Expected = expected_of_plant("/car1/bogie1/disc1", 4).collect();
        assert_eq!(
            s.incomplete_units(&other),
            [("/car1/bogie1/disc1".to_string(), 4)],
            "a unit with nothing recorded lacks every step"
        );
        std::fs::write(&p, "").unwrap();
        let e = format!(
            "{:#}",
            RecorderSummary::read(&p, Path::new("rec.log")).unwrap_err()
        );
        assert!(
            e.contains("left no summary") && e.contains("rec.log"),
            "{e}"
        );
        std::fs::write(&p, r#"{"bag": 3}"#).unwrap();
        let e = format!(
            "{:#}",
            RecorderSummary::read(&p, Path::new("rec.log")).unwrap_err()
        );
        assert!(e.contains("summary.json"), "{e}");
    }

    #[test]
    fn a_lost_tail_is_outstanding_then_counted_as_missed() {
        let tmp = tempfile::tempdir().unwrap();
        let p = tmp.path().join("progress.json");
        let steps: Expected = expected_of_plant("/u1", 10)
            .chain(expected_of_plant("/u2", 10))
            .collect();
        assert_eq!(RecorderProgress::read(&p), None, "no file yet");
        std::fs::write(&p, r#"{"topics":{"/u1/supporting_force":{"recei"#).unwrap();
        assert_eq!(RecorderProgress::read(&p), None, "half a file");
        std::fs::write(
            &p,
            r#"{"topics":{
                "/u1/supporting_force":{"received":10,"missed":0},
                "/u1/pressure":{"received":7,"missed":3},
                "/u1/brake_state":{"received":10,"missed":0,"repeated":1},
                "/u2/supporting_force":{"received":6,"missed":1},
                "/u2/pressure":{"received":10,"missed":0}},"final":false}"#,
        )
        .unwrap();
        let pr = RecorderProgress::read(&p).unwrap();
        assert!(!pr.finished);
        // /u1/pressure: 7 received + 3 known gaps accounts for all 10; waiting longer will
        // not bring them. /u1/brake_state: one of its 10 was a resend, so one step is still
        // to come. /u2/brake_state was never seen at all.
        assert_eq!(
            pr.outstanding(&steps),
            [
                ("/u1/brake_state".to_string(), 9, 10),
                ("/u2/brake_state".to_string(), 0, 10),
                ("/u2/supporting_force".to_string(), 7, 10)
            ]
        );
        let mut s = RecorderSummary {
            bag: "b".into(),
            topics: BTreeMap::from([
                (
                    "/u2/supporting_force".to_string(),
                    TopicCounts {
                        received: 6,
                        written: 6,
                        missed: 1,
                        ..Default::default()
                    },
                ),
                (
                    "/u2/pressure".to_string(),
                    TopicCounts {
                        received: 10,
                        written: 10,
                        ..Default::default()
                    },
                ),
            ]),
            error: None,
        };
        let one: Expected = expected_of_plant("/u2", 10).collect();
        assert_eq!(
            s.count_missing_tails(&one),
            [
                ("/u2/brake_state".to_string(), 10),
                ("/u2/supporting_force".to_string(), 3)
            ]
        );
        assert_eq!(s.topics["/u2/supporting_force"].missed, 4);
        assert_eq!(s.totals(), (16, 0, 14), "tails count as lost in transport");
        assert_eq!(s.count_missing_tails(&one), [], "counted once");
    }

    #[test]
    fn plant_log_lines_give_steps_and_sim_time() {
        let log = "2026-01-01T00:00:00.1Z  INFO brake_plant_sim: waiting for readers wanted=[..]\n\
            2026-01-01T00:00:00.2Z  INFO brake_plant_sim: plant running mode=Lockstep step=5e-5 substeps=1\n\
            2026-01-01T00:00:02.0Z  INFO brake_plant_sim: plant finished steps=4000 accepted=8000 rejected=0 lockstep=true supporting_force_n=1570.2 pressure_bar=49.9\n";
        let r = plant_report(log);
        assert_eq!(r.step, Some(5e-5));
        assert_eq!(r.steps, Some(4000));
        assert!((r.sim_time().unwrap() - 0.2).abs() < 1e-12);
        assert!(r.finished.unwrap().starts_with("steps=4000 accepted=8000"));
        let r = plant_report("plant running mode=Lockstep step=5e-5\n");
        assert_eq!((r.steps, r.sim_time()), (None, None));
    }
}
