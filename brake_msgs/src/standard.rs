//! Standard ROS 2 messages the suite uses, mirrored field for field (CDR order):
//! `sensor_msgs/msg/FluidPressure`, `rosgraph_msgs/msg/Clock`,
//! `diagnostic_msgs/msg/{DiagnosticArray, DiagnosticStatus, KeyValue}`.

use crate::{Header, Time};
use serde::{Deserialize, Serialize};

/// `sensor_msgs/msg/FluidPressure`: brake cylinder pressure.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FluidPressure {
    pub header: Header,
    /// Absolute pressure [Pa] (here: chamber pressure; tank is 0 Pa by default).
    pub fluid_pressure: f64,
    /// 0 is interpreted as variance unknown [Pa^2].
    pub variance: f64,
}

/// `rosgraph_msgs/msg/Clock`: simulated time published by the time master on `/clock`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Clock {
    pub clock: Time,
}

/// `diagnostic_msgs/msg/KeyValue`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct KeyValue {
    #[serde(deserialize_with = "crate::cdr_string::text")]
    pub key: String,
    #[serde(deserialize_with = "crate::cdr_string::text")]
    pub value: String,
}

/// `diagnostic_msgs/msg/DiagnosticStatus`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    /// OK = 0, WARN = 1, ERROR = 2, STALE = 3 (`byte`).
    pub level: u8,
    #[serde(deserialize_with = "crate::cdr_string::text")]
    pub name: String,
    #[serde(deserialize_with = "crate::cdr_string::text")]
    pub message: String,
    #[serde(deserialize_with = "crate::cdr_string::text")]
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}

impl DiagnosticStatus {
    pub const OK: u8 = 0;
    pub const WARN: u8 = 1;
    pub const ERROR: u8 = 2;
    pub const STALE: u8 = 3;
}

/// `diagnostic_msgs/msg/DiagnosticArray`.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}

/// Nanoseconds in one second.
const NANOS_PER_SEC: i64 = 1_000_000_000;

impl Time {
    /// Nanoseconds since the clock's epoch [ns], exact (negative before the epoch). Every
    /// stamp comparison and every bag time goes through this one conversion.
    pub const fn as_nanos(&self) -> i64 {
        self.sec as i64 * NANOS_PER_SEC + self.nanosec as i64
    }

    /// From nanoseconds since the clock's epoch [ns], exact within the range of `sec`
    /// (i32 seconds, about 68 years either side of the epoch); saturates outside it.
    pub fn from_nanos(ns: i64) -> Self {
        let sec = ns.div_euclid(NANOS_PER_SEC);
        if sec > i32::MAX as i64 {
            return Self {
                sec: i32::MAX,
                nanosec: 999_999_999,
            };
        }
        if sec < i32::MIN as i64 {
            return Self {
                sec: i32::MIN,
                nanosec: 0,
            };
        }
        Self {
            sec: sec as i32,
            nanosec: ns.rem_euclid(NANOS_PER_SEC) as u32,
        }
    }

    /// Seconds as a float [s].
    pub fn as_secs_f64(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }

    /// From seconds [s], rounded to the nanosecond; saturates outside the i32 range.
    pub fn from_secs_f64(t: f64) -> Self {
        if !t.is_finite() || t <= i32::MIN as f64 {
            return Self {
                sec: i32::MIN,
                nanosec: 0,
            };
        }
        let total = (t * 1e9).round();
        let sec = (total / 1e9).floor();
        if sec >= i32::MAX as f64 {
            return Self {
                sec: i32::MAX,
                nanosec: 999_999_999,
            };
        }
        let nanosec = (total - sec * 1e9) as u32;
        Self {
            sec: sec as i32,
            nanosec: nanosec.min(999_999_999),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_round_trips_through_nanoseconds_exactly() {
        for ns in [
            0,
            1,
            999_999_999,
            1_000_000_000,
            -1,
            -1_000_000_001,
            1_765_000_000_123_456_789,
        ] {
            let t = Time::from_nanos(ns);
            assert!(t.nanosec < 1_000_000_000, "{ns}: {t:?}");
            assert_eq!(t.as_nanos(), ns, "{ns}: {t:?}");
        }
        // Negative times keep nanosec in [0, 1e9): -1 ns is sec -1 plus 999 999 999 ns.
        assert_eq!(
            Time::from_nanos(-1),
            Time {
                sec: -1,
                nanosec: 999_999_999
            }
        );
        assert_eq!(Time::from_nanos(i64::MAX).sec, i32::MAX);
        assert_eq!(
            Time::from_nanos(i64::MIN),
            Time {
                sec: i32::MIN,
                nanosec: 0
            }
        );
    }

    #[test]
    fn time_round_trips_through_seconds() {
        for t in [0.0, 0.00005, 1.5, 123.000_000_001, 2_000_000_000.25] {
            let back = Time::from_secs_f64(t).as_secs_f64();
            assert!((back - t).abs() < 1e-9 * t.max(1.0), "{t} -> {back}");
        }
        assert_eq!(Time::from_secs_f64(f64::NAN).sec, i32::MIN);
        // Every 50 us step of a long lockstep run maps to a distinct, exact stamp.
        assert_eq!(
            Time::from_secs_f64(12345.0 * 50e-6),
            Time {
                sec: 0,
                nanosec: 617_250_000
            }
        );
    }
}
