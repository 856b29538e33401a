//! Reading one brake unit out of a bag with `brake_bag`'s reader.

use super::{DemandSource, RecordedError, RecordedRun};
use brake_bag::{decode_cdr, BagReader};
use brake_msgs::{BrakeState, ForceDemand, Time, ValveCommand};
use std::collections::BTreeSet;
use std::path::Path;

const BRAKE_STATE: &str = "brake_msgs/msg/BrakeState";
const FORCE_DEMAND: &str = "brake_msgs/msg/ForceDemand";
const VALVE_COMMAND: &str = "brake_msgs/msg/ValveCommand";

fn stamp_ns(t: &Time) -> i64 {
    t.as_nanos()
}

/// `/brake`, `brake`, `/brake/` -> `/brake`; `/` or empty -> `` (the root namespace, whose
/// topics are `/brake_state` ...).
fn normalise(ns: &str) -> String {
    let trimmed = ns.trim().trim_matches('/');
    if trimmed.is_empty() {
        String::new()
    } else {
        format!("/{trimmed}")
    }
}

fn shown(ns: &str) -> String {
    if ns.is_empty() {
        "/".into()
    } else {
        ns.into()
    }
}

/// Topic names in the bag (one pass without decoding).
fn topics(reader: &BagReader) -> Result<BTreeSet<String>, RecordedError> {
    let mut out = BTreeSet::new();
    for m in reader.messages() {
        out.insert(m?.topic);
    }
    Ok(out)
}

/// Namespaces that have a `brake_state` topic, sorted.
fn units(topics: &BTreeSet<String>) -> Vec<String> {
    topics
        .iter()
        .filter_map(|t| t.strip_suffix("/brake_state"))
        .map(normalise)
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect()
}

fn list(v: impl IntoIterator<Item = String>) -> String {
    let v: Vec<String> = v.into_iter().collect();
    if v.is_empty() {
        "(none)".into()
    } else {
        v.join(", ")
    }
}

/// Sorts stamped samples by stamp (stable) and keeps one per stamp: the first for
/// `brake_state` (a lockstep plant repeats its sample unchanged when it asks again), the
/// last for commands (the newest answer).
fn by_stamp<T>(mut v: Vec<(i64, T)>, keep_last: bool) -> Vec<(i64, T)> {
    v.sort_by_key(|(s, _)| *s);
    let mut out: Vec<(i64, T)> = Vec::with_capacity(v.len());
    for (s, x) in v {
        match out.last_mut() {
            Some(last) if last.0 == s => {
                if keep_last {
                    last.1 = x;
                }
            }
            _ => out.push((s, x)),
        }
    }
    out
}

pub(super) fn read(path: &Path, namespace: Option<&str>) -> Result<RecordedRun, RecordedError> {
    let shown_path = path.display().to_string();
    let reader = BagReader::open(path)?;
    let ns = match namespace {
        Some(ns) => normalise(ns),
        None => {
            let all = topics(&reader)?;
            match units(&all).into_iter().next() {
                Some(ns) => ns,
                None => {
                    return Err(RecordedError::NoBrakeState {
                        path: shown_path,
                        topics: list(all),
                    })
                }
            }
        }
    };
    let (state_topic, demand_topic, valve_topic) = (
        format!("{ns}/brake_state"),
        format!("{ns}/force_demand"),
        format!("{ns}/valve_command"),
    );
    let mut states: Vec<(i64, BrakeState)> = Vec::new();
    let mut demands: Vec<(i64, f64)> = Vec::new();
    let mut valves: Vec<(i64, f64)> = Vec::new();
    let mut index = [0u64; 3];
    for m in reader.messages() {
        let m = m?;
        let slot = if m.topic == state_topic {
            0
        } else if m.topic == demand_topic {
            1
        } else if m.topic == valve_topic {
            2
        } else {
            continue;
        };
        let expected = [BRAKE_STATE, FORCE_DEMAND, VALVE_COMMAND][slot];
        let i = index[slot];
        index[slot] += 1;
        let bad = |message: String| RecordedError::Decode {
            path: shown_path.clone(),
            topic: m.topic.clone(),
            type_name: expected.into(),
            index: i,
            message,
        };
        if !m.type_name.is_empty() && m.type_name != expected {
            return Err(bad(format!("the topic has type {}", m.type_name)));
        }
        let e = |e: brake_bag::BagError| bad(e.to_string());
        match slot {
            0 => {
                let s: BrakeState = decode_cdr(&m.data).map_err(e)?;
                states.push((stamp_ns(&s.header.stamp), s));
            }
            1 => {
                let d: ForceDemand = decode_cdr(&m.data).map_err(e)?;
                demands.push((stamp_ns(&d.header.stamp), d.force));
            }
            _ => {
                let v: ValveCommand = decode_cdr(&m.data).map_err(e)?;
                valves.push((stamp_ns(&v.header.stamp), v.set_force));
            }
        }
    }
    if states.is_empty() {
        let all = topics(&reader)?;
        let available = units(&all);
        return Err(if available.is_empty() {
            RecordedError::NoBrakeState {
                path: shown_path,
                topics: list(all),
            }
        } else if !all.contains(&state_topic) {
            RecordedError::UnknownNamespace {
                path: shown_path,
                requested: shown(&ns),
                available: list(available.iter().map(|s| shown(s))),
            }
        } else {
            RecordedError::TooFewSamples {
                path: shown_path,
                topic: state_topic,
                count: 0,
            }
        });
    }
    let states = by_stamp(states, false);
    if states.len() < 2 {
        return Err(RecordedError::TooFewSamples {
            path: shown_path,
            topic: state_topic,
            count: states.len(),
        });
    }
    let (source, commands) = if !demands.is_empty() {
        (DemandSource::ForceDemand, by_stamp(demands, true))
    } else if !valves.is_empty() {
        (DemandSource::ValveCommandSetForce, by_stamp(valves, true))
    } else {
        return Err(RecordedError::NoDemand {
            path: shown_path,
            namespace: shown(&ns),
        });
    };
    let t0 = states[0].0;
    let n = states.len();
    let mut run = RecordedRun {
        label: shown_path,
        namespace: shown(&ns),
        start_stamp_ns: t0,
        demand_source: source,
        t: Vec::with_capacity(n),
        demand: Vec::with_capacity(n),
        supporting_force: Vec::with_capacity(n),
        pressure: Vec::with_capacity(n),
        friction_coefficient: Vec::with_capacity(n),
        brake_torque: Vec::with_capacity(n),
        spool_position: Vec::with_capacity(n),
    };
    let mut k = 0;
    for (stamp, s) in &states {
        // Newest command stamped at or before the sample; before the first: the first.
        while k + 1 < commands.len() && commands[k + 1].0 <= *stamp {
            k += 1;
        }
        run.t.push((stamp - t0) as f64 * 1e-9);
        run.demand.push(commands[k].1);
        run.supporting_force.push(s.supporting_force);
        run.pressure.push(s.pressure);
        run.friction_coefficient.push(s.friction_coefficient);
        run.brake_torque.push(s.brake_torque);
        run.spool_position.push(s.spool_position);
    }
    run.validate()?;
    Ok(run)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn namespaces_normalise() {
        assert_eq!(normalise("/brake"), "/brake");
        assert_eq!(normalise("car1/bogie1/disc1/"), "/car1/bogie1/disc1");
        assert_eq!(normalise("/"), "");
    }

    #[test]
    fn repeated_stamps_keep_the_first_state_and_the_last_command() {
        let v = vec![(2, 'a'), (1, 'b'), (2, 'c'), (3, 'd')];
        assert_eq!(
            by_stamp(v.clone(), false),
            vec![(1, 'b'), (2, 'a'), (3, 'd')]
        );
        assert_eq!(by_stamp(v, true), vec![(1, 'b'), (2, 'c'), (3, 'd')]);
    }
}
