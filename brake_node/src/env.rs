//! The ROS 2 environment variables that decide who a node can see, read the way ROS 2
//! (Iron and later) defines them. `ros2-client` always uses domain 0, so nodes read these
//! themselves. Plus the one DDS setting of ours, `BRAKE_PARTICIPANT_LEASE`.

use std::net::Ipv4Addr;
use std::time::Duration;

/// The participant lease [s] a node announces when `BRAKE_PARTICIPANT_LEASE` is not set.
/// Peers drop a participant that died without a goodbye (SIGKILL, a lost host) after its
/// lease; until then its reliable readers hold back every reliable writer they match.
/// RustDDS announces 50 s, Fast DDS 20 s, Cyclone DDS 10 s; a loop needs a few seconds
/// (docs/fail_safe.md, "A dead reader in lockstep"). The node announces itself every
/// fifth of it, so four announcements in a row may be lost or late before peers drop it.
pub const DEFAULT_PARTICIPANT_LEASE_S: f64 = 5.0;
/// The range `BRAKE_PARTICIPANT_LEASE` accepts [s]: from 0.5 s (an announcement every
/// 0.1 s) to an hour.
pub const PARTICIPANT_LEASE_RANGE_S: (f64, f64) = (0.5, 3600.0);

/// `ROS_AUTOMATIC_DISCOVERY_RANGE`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// Multicast discovery on every interface (the ROS default).
    Subnet,
    /// Discovery only over loopback.
    Localhost,
    /// No automatic discovery: only `ROS_STATIC_PEERS`.
    Off,
    /// Whatever the middleware does by default (treated as `Subnet`).
    SystemDefault,
}

#[derive(Debug, Clone, PartialEq)]
pub struct DiscoveryConfig {
    pub domain_id: u16,
    pub range: DiscoveryRange,
    /// Unicast peers from `ROS_STATIC_PEERS` (`;`-separated addresses).
    pub static_peers: Vec<Ipv4Addr>,
    /// The participant lease announced in discovery, from `BRAKE_PARTICIPANT_LEASE` [s].
    pub participant_lease: Duration,
    /// The checked enclave directory when the node runs secured (DDS Security with the
    /// enclave's files; `ROS_SECURITY_*` and `--enclave`, see `brake_security`).
    pub security: Option<std::path::PathBuf>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnvError {
    #[error("ROS_DOMAIN_ID=`{0}`: expected an integer from 0 to 232")]
    DomainId(String),
    #[error(
        "ROS_AUTOMATIC_DISCOVERY_RANGE=`{0}`: expected SUBNET, LOCALHOST, OFF or SYSTEM_DEFAULT"
    )]
    Range(String),
    #[error(
        "ROS_STATIC_PEERS entry `{0}`: expected an IPv4 address (host names are not resolved)"
    )]
    Peer(String),
    #[error(
        "BRAKE_PARTICIPANT_LEASE=`{0}`: expected a duration in seconds from {min} to {max}",
        min = PARTICIPANT_LEASE_RANGE_S.0,
        max = PARTICIPANT_LEASE_RANGE_S.1
    )]
    Lease(String),
}

impl DiscoveryConfig {
    /// Domain `domain_id`, loopback only, no static peers, the default lease: what tests
    /// and benches open inside their private namespaces.
    pub fn localhost(domain_id: u16) -> Self {
        Self {
            domain_id,
            range: DiscoveryRange::Localhost,
            static_peers: Vec::new(),
            participant_lease: Duration::from_secs_f64(DEFAULT_PARTICIPANT_LEASE_S),
            security: None,
        }
    }

    /// Reads the variables through `get` (so tests need not touch the process environment).
    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> Result<Self, EnvError> {
        let domain_id = match get("ROS_DOMAIN_ID").map(|s| s.trim().to_string()) {
            None => 0,
            Some(s) if s.is_empty() => 0,
            Some(s) => s
                .parse::<u16>()
                .ok()
                .filter(|d| *d <= 232)
                .ok_or(EnvError::DomainId(s))?,
        };
        let localhost_only = get("ROS_LOCALHOST_ONLY").is_some_and(|v| v.trim() == "1");
        let range = match get("ROS_AUTOMATIC_DISCOVERY_RANGE").map(|s| s.trim().to_uppercase()) {
            None if localhost_only => DiscoveryRange::Localhost,
            None => DiscoveryRange::Subnet,
            Some(s) => match s.as_str() {
                "" | "SUBNET" => DiscoveryRange::Subnet,
                "LOCALHOST" => DiscoveryRange::Localhost,
                "OFF" => DiscoveryRange::Off,
                "SYSTEM_DEFAULT" => DiscoveryRange::SystemDefault,
                _ => return Err(EnvError::Range(s)),
            },
        };
        let static_peers = get("ROS_STATIC_PEERS")
            .map(|s| {
                s.split(';')
                    .map(str::trim)
                    .filter(|p| !p.is_empty())
                    .map(|p| {
                        p.parse::<Ipv4Addr>()
                            .map_err(|_| EnvError::Peer(p.to_string()))
                    })
                    .collect::<Result<Vec<_>, _>>()
            })
            .transpose()?
            .unwrap_or_default();
        let participant_lease = match get("BRAKE_PARTICIPANT_LEASE").map(|s| s.trim().to_string()) {
            None => DEFAULT_PARTICIPANT_LEASE_S,
            Some(s) if s.is_empty() => DEFAULT_PARTICIPANT_LEASE_S,
            Some(s) => s
                .parse::<f64>()
                .ok()
                .filter(|v| (PARTICIPANT_LEASE_RANGE_S.0..=PARTICIPANT_LEASE_RANGE_S.1).contains(v))
                .ok_or(EnvError::Lease(s))?,
        };
        Ok(Self {
            domain_id,
            range,
            static_peers,
            participant_lease: Duration::from_secs_f64(participant_lease),
            security: None,
        })
    }

    pub fn from_env() -> Result<Self, EnvError> {
        Self::from_lookup(|k| std::env::var(k).ok())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn cfg(vars: &[(&str, &str)]) -> Result<DiscoveryConfig, EnvError> {
        let m: HashMap<String, String> = vars
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect();
        DiscoveryConfig::from_lookup(|k| m.get(k).cloned())
    }

    #[test]
    fn reads_the_ros_variables() {
        let c = cfg(&[]).unwrap();
        assert_eq!((c.domain_id, c.range), (0, DiscoveryRange::Subnet));
        let c = cfg(&[
            ("ROS_DOMAIN_ID", "42"),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "localhost"),
            ("ROS_STATIC_PEERS", "10.0.0.2; 10.0.0.3"),
        ])
        .unwrap();
        assert_eq!(c.domain_id, 42);
        assert_eq!(c.range, DiscoveryRange::Localhost);
        assert_eq!(c.static_peers.len(), 2);
        assert_eq!(
            cfg(&[("ROS_LOCALHOST_ONLY", "1")]).unwrap().range,
            DiscoveryRange::Localhost
        );
        assert_eq!(c.participant_lease, Duration::from_secs(5));
        let c = cfg(&[("BRAKE_PARTICIPANT_LEASE", " 2.5 ")]).unwrap();
        assert_eq!(c.participant_lease, Duration::from_millis(2500));
    }

    #[test]
    fn rejects_bad_values() {
        assert_eq!(
            cfg(&[("ROS_DOMAIN_ID", "233")]),
            Err(EnvError::DomainId("233".into()))
        );
        assert_eq!(
            cfg(&[("ROS_DOMAIN_ID", "x")]),
            Err(EnvError::DomainId("x".into()))
        );
        assert!(matches!(
            cfg(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "MOON")]),
            Err(EnvError::Range(_))
        ));
        assert!(matches!(
            cfg(&[("ROS_STATIC_PEERS", "host.example")]),
            Err(EnvError::Peer(_))
        ));
        for bad in ["0.4", "0", "-1", "NaN", "inf", "5s", "3601"] {
            let e = cfg(&[("BRAKE_PARTICIPANT_LEASE", bad)]).unwrap_err();
            assert_eq!(e, EnvError::Lease(bad.into()));
            assert!(e.to_string().contains("from 0.5 to 3600"), "{e}");
        }
    }
}
