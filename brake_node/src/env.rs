//! The ROS 2 environment variables that decide who a node can see, read the way ROS 2
//! (Iron and later) defines them. `ros2-client` always uses domain 0, so nodes read these
//! themselves.

use std::net::Ipv4Addr;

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
}

impl DiscoveryConfig {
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
        Ok(Self {
            domain_id,
            range,
            static_peers,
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
    }
}
