//! The ROS 2 environment a node is expected to honour: `ROS_DOMAIN_ID`,
//! `ROS_LOCALHOST_ONLY` (deprecated since Jazzy, still honoured) and
//! `ROS_AUTOMATIC_DISCOVERY_RANGE`, mapped onto a RustDDS participant.
//!
//! The rules follow rcl (`rcl/src/rcl/domain_id.c`, `discovery_options.c`):
//! - `ROS_DOMAIN_ID` unset or empty: domain 0.
//! - `ROS_LOCALHOST_ONLY=1` forces the LOCALHOST range and overrides
//!   `ROS_AUTOMATIC_DISCOVERY_RANGE` (with a warning); other values are ignored.
//! - `ROS_AUTOMATIC_DISCOVERY_RANGE` unset or empty: SUBNET.
//!
//! Unlike rcl, which warns and falls back on a bad value, this node refuses to
//! start on a bad value (a car node should not guess its network scope).
//! `ROS_STATIC_PEERS` is not supported by the RustDDS backend: it is reported
//! as a warning.

use rustdds::DomainParticipantBuilder;
use std::net::{IpAddr, Ipv4Addr};

/// Largest domain id whose RTPS ports fit in 16 bits (7400 + 250 * id + ...).
pub const MAX_DOMAIN_ID: u16 = 232;

/// `ROS_AUTOMATIC_DISCOVERY_RANGE`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DiscoveryRange {
    /// Only this host: RustDDS restricted to 127.0.0.1 (multicast on `lo`
    /// plus the SPDP localhost peers).
    Localhost,
    /// All interfaces (the ROS 2 default).
    Subnet,
    /// No automatic discovery: no interface, no localhost peers. Nothing
    /// will be discovered.
    Off,
    /// Whatever the middleware does by default (RustDDS: all interfaces).
    SystemDefault,
}

impl DiscoveryRange {
    /// The environment value naming this range.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Localhost => "LOCALHOST",
            Self::Subnet => "SUBNET",
            Self::Off => "OFF",
            Self::SystemDefault => "SYSTEM_DEFAULT",
        }
    }
}

/// Why the ROS 2 environment could not be used.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum RosEnvError {
    #[error("ROS_DOMAIN_ID='{value}' is not an integer in 0..={max}")]
    BadDomainId { value: String, max: u16 },
    #[error(
        "ROS_AUTOMATIC_DISCOVERY_RANGE='{value}' is not one of LOCALHOST, SUBNET, OFF, SYSTEM_DEFAULT"
    )]
    BadDiscoveryRange { value: String },
}

/// The DDS settings derived from the ROS 2 environment.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RosEnv {
    pub domain_id: u16,
    pub range: DiscoveryRange,
    /// Things a ROS user should be told (deprecated or unsupported settings).
    pub warnings: Vec<String>,
}

impl Default for RosEnv {
    fn default() -> Self {
        Self {
            domain_id: 0,
            range: DiscoveryRange::Subnet,
            warnings: Vec::new(),
        }
    }
}

impl RosEnv {
    /// Loopback only on `domain_id` (tests, benches, demos).
    pub fn localhost(domain_id: u16) -> Self {
        Self {
            domain_id,
            range: DiscoveryRange::Localhost,
            warnings: Vec::new(),
        }
    }

    /// Keeps discovery on this computer (`io.dds_discovery: localhost`,
    /// the default): a SUBNET or SYSTEM_DEFAULT range becomes LOCALHOST,
    /// with a warning; LOCALHOST and OFF stay.
    pub fn restricted_to_localhost(mut self) -> Self {
        if matches!(
            self.range,
            DiscoveryRange::Subnet | DiscoveryRange::SystemDefault
        ) {
            self.warnings.push(format!(
                "DDS discovery range {} narrowed to LOCALHOST by io.dds_discovery: localhost \
                 (set io.dds_discovery: environment for peers on other computers)",
                self.range.as_str()
            ));
            self.range = DiscoveryRange::Localhost;
        }
        self
    }

    /// Reads the process environment.
    pub fn from_env() -> Result<Self, RosEnvError> {
        Self::from_lookup(|k| std::env::var(k).ok())
    }

    /// Reads the settings through `get` (a test seam for the environment).
    pub fn from_lookup(get: impl Fn(&str) -> Option<String>) -> Result<Self, RosEnvError> {
        let mut warnings = Vec::new();
        let domain_id = match get("ROS_DOMAIN_ID").as_deref().map(str::trim) {
            None | Some("") => 0,
            Some(v) => match v.parse::<u16>() {
                Ok(d) if d <= MAX_DOMAIN_ID => d,
                _ => {
                    return Err(RosEnvError::BadDomainId {
                        value: v.to_string(),
                        max: MAX_DOMAIN_ID,
                    })
                }
            },
        };
        let range_var = get("ROS_AUTOMATIC_DISCOVERY_RANGE");
        let parsed = match range_var.as_deref().map(str::trim) {
            None | Some("") => None,
            Some("LOCALHOST") => Some(DiscoveryRange::Localhost),
            Some("SUBNET") => Some(DiscoveryRange::Subnet),
            Some("OFF") => Some(DiscoveryRange::Off),
            Some("SYSTEM_DEFAULT") => Some(DiscoveryRange::SystemDefault),
            Some(v) => {
                return Err(RosEnvError::BadDiscoveryRange {
                    value: v.to_string(),
                })
            }
        };
        let localhost_only = get("ROS_LOCALHOST_ONLY").as_deref().map(str::trim) == Some("1");
        let range = if localhost_only {
            warnings.push(
                "ROS_LOCALHOST_ONLY is deprecated but still honored; use ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST"
                    .to_string(),
            );
            if parsed.is_some() {
                warnings.push(
                    "ROS_LOCALHOST_ONLY=1 is set: ROS_AUTOMATIC_DISCOVERY_RANGE is ignored"
                        .to_string(),
                );
            }
            DiscoveryRange::Localhost
        } else {
            parsed.unwrap_or(DiscoveryRange::Subnet)
        };
        if get("ROS_STATIC_PEERS").is_some_and(|v| !v.trim().is_empty()) {
            warnings.push(
                "ROS_STATIC_PEERS is not supported by the RustDDS backend and is ignored"
                    .to_string(),
            );
        }
        Ok(Self {
            domain_id,
            range,
            warnings,
        })
    }

    /// The RustDDS participant builder for these settings.
    pub fn participant_builder(&self) -> DomainParticipantBuilder {
        let b = DomainParticipantBuilder::new(self.domain_id);
        match self.range {
            DiscoveryRange::Localhost => b
                .with_only_networks([IpAddr::V4(Ipv4Addr::LOCALHOST)])
                .same_host_loopback(true),
            DiscoveryRange::Off => b
                .with_only_networks(Vec::<IpAddr>::new())
                .same_host_loopback(false),
            DiscoveryRange::Subnet | DiscoveryRange::SystemDefault => b,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    #[test]
    fn the_default_keeps_discovery_on_this_computer() {
        for (range, want) in [
            (DiscoveryRange::Subnet, DiscoveryRange::Localhost),
            (DiscoveryRange::SystemDefault, DiscoveryRange::Localhost),
            (DiscoveryRange::Localhost, DiscoveryRange::Localhost),
            (DiscoveryRange::Off, DiscoveryRange::Off),
        ] {
            let env = RosEnv {
                range,
                ..RosEnv::default()
            }
            .restricted_to_localhost();
            assert_eq!(env.range, want);
            assert_eq!(env.warnings.len(), usize::from(range != want), "{range:?}");
        }
    }

    fn env(pairs: &[(&str, &str)]) -> Result<RosEnv, RosEnvError> {
        let m: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        RosEnv::from_lookup(|k| m.get(k).cloned())
    }

    #[test]
    fn defaults_are_domain_0_subnet() {
        let e = env(&[]).unwrap();
        assert_eq!((e.domain_id, e.range), (0, DiscoveryRange::Subnet));
        assert!(e.warnings.is_empty());
        assert_eq!(env(&[("ROS_DOMAIN_ID", "")]).unwrap().domain_id, 0);
    }

    #[test]
    fn domain_id_parsed_and_range_checked() {
        assert_eq!(env(&[("ROS_DOMAIN_ID", "42")]).unwrap().domain_id, 42);
        assert_eq!(env(&[("ROS_DOMAIN_ID", "232")]).unwrap().domain_id, 232);
        for bad in ["233", "-1", "abc", "1.5"] {
            assert_eq!(
                env(&[("ROS_DOMAIN_ID", bad)]),
                Err(RosEnvError::BadDomainId {
                    value: bad.into(),
                    max: 232
                })
            );
        }
        let msg = env(&[("ROS_DOMAIN_ID", "x")]).unwrap_err().to_string();
        assert!(
            msg.contains("ROS_DOMAIN_ID") && msg.contains("0..=232"),
            "{msg}"
        );
    }

    #[test]
    fn discovery_range_values() {
        for (v, r) in [
            ("LOCALHOST", DiscoveryRange::Localhost),
            ("SUBNET", DiscoveryRange::Subnet),
            ("OFF", DiscoveryRange::Off),
            ("SYSTEM_DEFAULT", DiscoveryRange::SystemDefault),
        ] {
            assert_eq!(
                env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", v)]).unwrap().range,
                r
            );
            assert_eq!(r.as_str(), v);
        }
        let err = env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "localhost")]).unwrap_err();
        assert!(err
            .to_string()
            .contains("ROS_AUTOMATIC_DISCOVERY_RANGE='localhost'"));
    }

    #[test]
    fn localhost_only_overrides_range() {
        let e = env(&[
            ("ROS_LOCALHOST_ONLY", "1"),
            ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"),
        ])
        .unwrap();
        assert_eq!(e.range, DiscoveryRange::Localhost);
        assert_eq!(e.warnings.len(), 2);
        assert_eq!(
            env(&[("ROS_LOCALHOST_ONLY", "0")]).unwrap().range,
            DiscoveryRange::Subnet
        );
        assert_eq!(
            env(&[
                ("ROS_LOCALHOST_ONLY", "0"),
                ("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")
            ])
            .unwrap()
            .range,
            DiscoveryRange::Off
        );
    }

    #[test]
    fn static_peers_warned() {
        let e = env(&[("ROS_STATIC_PEERS", "10.0.0.2")]).unwrap();
        assert!(e.warnings[0].contains("ROS_STATIC_PEERS"));
    }
}
