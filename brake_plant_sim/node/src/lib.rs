//! Node shells of the plant side: `plant` (the brake simulator) and `disturbance` (the
//! scenario player). Each has a pure-ish `run(config, io)` driven through channels, so tests
//! exercise the node logic without DDS, and a thin DDS shell in its binary.

pub mod disturbance;
pub mod disturbance_shell;
pub mod plant;
pub mod plant_shell;

/// Integer nanoseconds of a time in seconds: lockstep matches stamps exactly on these.
pub fn nanos(t: f64) -> i64 {
    (t * 1e9).round() as i64
}

pub fn stamp_nanos(s: &brake_msgs::Time) -> i64 {
    s.sec as i64 * 1_000_000_000 + s.nanosec as i64
}

pub fn stamp_of_nanos(n: i64) -> brake_msgs::Time {
    brake_msgs::Time {
        sec: n.div_euclid(1_000_000_000) as i32,
        nanosec: n.rem_euclid(1_000_000_000) as u32,
    }
}
