//! How a node's time advances, shared by every node so no node crate depends on another.

use serde::{Deserialize, Serialize};

/// The two timing modes of the loop (`node.mode` parameter).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimingMode {
    /// Sim time: the plant is the time master and advances one step per controller command,
    /// so results are identical run to run.
    Lockstep,
    /// Wall clock (or `/clock` with `use_sim_time`): one exchange period per timer tick.
    RealTime,
}

/// Integer nanoseconds [ns] of a duration or time given in seconds [s], rounded to the
/// nearest nanosecond (saturating outside i64): lockstep matches stamps exactly on these.
pub fn nanos_of_secs(t: f64) -> i64 {
    (t * 1e9).round() as i64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_round_to_the_nearest_nanosecond() {
        assert_eq!(nanos_of_secs(50e-6), 50_000);
        // 12345 steps of 50 us is not exactly representable; rounding makes it exact.
        assert_eq!(nanos_of_secs(12345.0 * 50e-6), 617_250_000);
        assert_eq!(nanos_of_secs(-1.5e-9), -2);
        assert_eq!(nanos_of_secs(f64::INFINITY), i64::MAX);
    }

    #[test]
    fn mode_names_are_the_parameter_values() {
        let m: TimingMode = serde_yaml_ng::from_str("real_time").unwrap();
        assert_eq!(m, TimingMode::RealTime);
        assert_eq!(
            serde_yaml_ng::to_string(&TimingMode::Lockstep)
                .unwrap()
                .trim(),
            "lockstep"
        );
    }
}
