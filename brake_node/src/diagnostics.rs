//! One status for `/diagnostics` (diagnostic_msgs/DiagnosticStatus), as every node core
//! reports it: a level, a message and key/value pairs.

use crate::input_guard::Rejection;

/// `diagnostic_msgs/DiagnosticStatus` levels (the message's `byte level`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    Ok,
    Warn,
    Error,
    Stale,
}

impl Level {
    /// The value on the wire: OK = 0, WARN = 1, ERROR = 2, STALE = 3.
    pub const fn as_byte(self) -> u8 {
        match self {
            Level::Ok => brake_msgs::standard::DiagnosticStatus::OK,
            Level::Warn => brake_msgs::standard::DiagnosticStatus::WARN,
            Level::Error => brake_msgs::standard::DiagnosticStatus::ERROR,
            Level::Stale => brake_msgs::standard::DiagnosticStatus::STALE,
        }
    }
}

/// A status a node core wants published on `/diagnostics`.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    pub level: Level,
    pub message: String,
    pub values: Vec<(String, String)>,
}

impl Diagnostic {
    pub fn new(level: Level, message: impl Into<String>) -> Self {
        Self {
            level,
            message: message.into(),
            values: Vec::new(),
        }
    }

    /// A rejected input sample (WARN), with the node's running accepted/rejected counts;
    /// also logged, with the rejection's kind as a structured field.
    pub fn rejected(e: &Rejection, accepted: u64, rejected: u64) -> Self {
        tracing::warn!(
            reason = e.kind(),
            accepted,
            rejected,
            "rejected sample: {e}"
        );
        Self::rejected_quiet(e, accepted, rejected)
    }

    /// [`Self::rejected`] without the log line (the caller aggregates them, see
    /// [`crate::ingress::RejectionLog`]).
    pub fn rejected_quiet(e: &Rejection, accepted: u64, rejected: u64) -> Self {
        Self {
            level: Level::Warn,
            message: e.to_string(),
            values: vec![
                ("accepted".into(), accepted.to_string()),
                ("rejected".into(), rejected.to_string()),
            ],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn levels_are_the_message_bytes_in_order() {
        let bytes: Vec<u8> = [Level::Ok, Level::Warn, Level::Error, Level::Stale]
            .iter()
            .map(|l| l.as_byte())
            .collect();
        assert_eq!(bytes, [0, 1, 2, 3]);
        assert!(Level::Warn < Level::Error);
    }

    #[test]
    fn a_rejection_carries_its_counts() {
        let d = Diagnostic::rejected(
            &Rejection::NotFinite {
                topic: "friction".into(),
                field: "friction_coefficient",
                value: f64::NAN,
            },
            7,
            2,
        );
        assert_eq!(d.level, Level::Warn);
        assert!(d.message.contains("friction"), "{}", d.message);
        assert_eq!(
            d.values,
            [
                ("accepted".into(), "7".into()),
                ("rejected".into(), "2".into())
            ]
        );
    }
}
