//! The `[hand_bridge]` table of the stack's TOML (`config/bdg.toml`); other tables are ignored,
//! so the whole stack shares one file. Every key has a default; a missing table gives the
//! vendor's address for the left hand (192.168.11.210, port 6000, unit 1) and .211 for the
//! right (both hands leave the factory at .210: one must be re-addressed).

use std::net::{IpAddr, Ipv4Addr, SocketAddr};
use std::path::Path;
use std::time::Duration;

use serde::Deserialize;
use shm_schema::HAND_DOF;

use crate::registers::{
    FORCE_SET_MAX_GF, SPEED_SET_MAX, VENDOR_DEFAULT_PORT, VENDOR_DEFAULT_UNIT_ID,
};

/// Where one hand answers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HandAddress {
    /// IPv4 or IPv6 address of the hand.
    pub address: IpAddr,
    /// Modbus TCP port (vendor default 6000).
    #[serde(default = "default_port")]
    pub port: u16,
    /// Modbus unit id, the hand's HAND_ID (vendor default 1).
    #[serde(default = "default_unit_id")]
    pub unit_id: u8,
}

fn default_port() -> u16 {
    VENDOR_DEFAULT_PORT
}

fn default_unit_id() -> u8 {
    VENDOR_DEFAULT_UNIT_ID
}

impl HandAddress {
    /// The socket address.
    pub fn socket(&self) -> SocketAddr {
        SocketAddr::new(self.address, self.port)
    }
}

/// The bridge's settings.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HandBridgeConfig {
    /// Set to true only on the robot: without it (or `--i-know-the-robot-is-live`) the bridge
    /// refuses to start, so a stray run never drives real fingers.
    pub robot_is_live: bool,
    /// The left hand.
    pub left: HandAddress,
    /// The right hand.
    pub right: HandAddress,
    /// Publication period of HandSense and HandState, and of each hand's read cycle, ms.
    pub period_ms: f64,
    /// A hand's reading older than this is stale: HandSense is withheld (the executor then
    /// faults on stale robot state within its 2 cycles), ms.
    pub stale_after_ms: f64,
    /// Longest wait for one Modbus answer before the link is dropped and reconnected, ms.
    pub request_timeout_ms: f64,
    /// Longest wait for the TCP connect, ms.
    pub connect_timeout_ms: f64,
    /// First pause before a reconnect, ms; doubles per failed try up to `backoff_max_ms`.
    pub backoff_initial_ms: f64,
    /// Longest pause between reconnects, ms.
    pub backoff_max_ms: f64,
    /// Periods without a new JointCommand after which the hands are held where they are.
    pub command_timeout_periods: u32,
    /// FORCE_SET written on every connect, gram-force per actuator (0..3000); absent: not written.
    pub force_set_gf: Option<[u16; HAND_DOF]>,
    /// SPEED_SET written on every connect (0..1000); absent: not written.
    pub speed_set: Option<[u16; HAND_DOF]>,
}

impl Default for HandBridgeConfig {
    fn default() -> Self {
        let hand = |last: u8| HandAddress {
            address: IpAddr::V4(Ipv4Addr::new(192, 168, 11, last)),
            port: VENDOR_DEFAULT_PORT,
            unit_id: VENDOR_DEFAULT_UNIT_ID,
        };
        HandBridgeConfig {
            robot_is_live: false,
            left: hand(210),
            right: hand(211),
            period_ms: 20.0,
            stale_after_ms: 40.0,
            request_timeout_ms: 30.0,
            connect_timeout_ms: 500.0,
            backoff_initial_ms: 100.0,
            backoff_max_ms: 2000.0,
            command_timeout_periods: 2,
            force_set_gf: None,
            speed_set: None,
        }
    }
}

/// A configuration that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("cannot read config {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML did not parse or named an unknown key.
    #[error("config {path} is invalid: {source}")]
    Parse {
        /// The file.
        path: String,
        /// Why.
        source: toml::de::Error,
    },
    /// A value outside its range.
    #[error("config {path}: hand_bridge.{field} = {value} is invalid: {rule}")]
    Value {
        /// The file.
        path: String,
        /// The key.
        field: &'static str,
        /// The value as written.
        value: String,
        /// The rule it breaks.
        rule: &'static str,
    },
}

#[derive(Deserialize, Default)]
struct File {
    #[serde(default)]
    hand_bridge: HandBridgeConfig,
}

fn ms(value: f64) -> Duration {
    Duration::from_secs_f64(value * 1e-3)
}

impl HandBridgeConfig {
    /// Parse the `[hand_bridge]` table of `text`; `origin` names the file in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigError> {
        let file: File = toml::from_str(text).map_err(|source| ConfigError::Parse {
            path: origin.to_string(),
            source,
        })?;
        file.hand_bridge.validate(origin)?;
        Ok(file.hand_bridge)
    }

    /// Read `path`.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: origin.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &origin)
    }

    /// Check every range; the error names the key, the value with its unit and the rule.
    pub fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let bad = |field: &'static str, value: String, rule: &'static str| ConfigError::Value {
            path: origin.to_string(),
            field,
            value,
            rule,
        };
        let positive_ms = [
            ("period_ms", self.period_ms),
            ("stale_after_ms", self.stale_after_ms),
            ("request_timeout_ms", self.request_timeout_ms),
            ("connect_timeout_ms", self.connect_timeout_ms),
            ("backoff_initial_ms", self.backoff_initial_ms),
            ("backoff_max_ms", self.backoff_max_ms),
        ];
        for (field, value) in positive_ms {
            if !(value.is_finite() && value > 0.0 && value <= 60_000.0) {
                return Err(bad(
                    field,
                    format!("{value} ms"),
                    "must be in (0, 60000] ms",
                ));
            }
        }
        if self.stale_after_ms < self.period_ms {
            return Err(bad(
                "stale_after_ms",
                format!("{} ms", self.stale_after_ms),
                "must be at least period_ms (a reading is at least one period old)",
            ));
        }
        if self.backoff_max_ms < self.backoff_initial_ms {
            return Err(bad(
                "backoff_max_ms",
                format!("{} ms", self.backoff_max_ms),
                "must be at least backoff_initial_ms",
            ));
        }
        if self.command_timeout_periods == 0 {
            return Err(bad(
                "command_timeout_periods",
                "0".into(),
                "must be at least 1",
            ));
        }
        if self.left.socket() == self.right.socket() {
            return Err(bad(
                "right",
                self.right.socket().to_string(),
                "must differ from left (both hands leave the factory at 192.168.11.210: \
                 re-address one through IP_PART1_4)",
            ));
        }
        if let Some(forces) = self.force_set_gf {
            if forces.iter().any(|&f| f > FORCE_SET_MAX_GF) {
                return Err(bad(
                    "force_set_gf",
                    format!("{forces:?} gf"),
                    "each must be in 0..=3000 gf",
                ));
            }
        }
        if let Some(speeds) = self.speed_set {
            if speeds.iter().any(|&s| s > SPEED_SET_MAX) {
                return Err(bad(
                    "speed_set",
                    format!("{speeds:?}"),
                    "each must be in 0..=1000",
                ));
            }
        }
        Ok(())
    }

    /// The period.
    pub fn period(&self) -> Duration {
        ms(self.period_ms)
    }

    /// The staleness limit.
    pub fn stale_after(&self) -> Duration {
        ms(self.stale_after_ms)
    }

    /// The request timeout.
    pub fn request_timeout(&self) -> Duration {
        ms(self.request_timeout_ms)
    }

    /// The connect timeout.
    pub fn connect_timeout(&self) -> Duration {
        ms(self.connect_timeout_ms)
    }

    /// The back-off bounds (first, longest).
    pub fn backoff(&self) -> (Duration, Duration) {
        (ms(self.backoff_initial_ms), ms(self.backoff_max_ms))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_config_parses_and_other_tables_are_ignored() {
        let shipped = include_str!("../../../config/bdg.toml");
        let config = HandBridgeConfig::from_toml_str(shipped, "config/bdg.toml").expect("valid");
        assert!(
            !config.robot_is_live,
            "the shipped config must not drive hardware"
        );
        assert_eq!(config.left.port, 6000);
        assert_eq!(config.left.unit_id, 1);
    }

    #[test]
    fn an_unknown_key_and_a_bad_value_are_named() {
        let unknown = HandBridgeConfig::from_toml_str("[hand_bridge]\nperiod = 20\n", "x.toml")
            .expect_err("unknown key");
        assert!(unknown.to_string().contains("period"), "{unknown}");
        let stale =
            HandBridgeConfig::from_toml_str("[hand_bridge]\nstale_after_ms = 5\n", "x.toml")
                .expect_err("stale limit below the period");
        assert_eq!(
            stale.to_string(),
            "config x.toml: hand_bridge.stale_after_ms = 5 ms is invalid: must be at least \
             period_ms (a reading is at least one period old)"
        );
        let same = HandBridgeConfig::from_toml_str(
            "[hand_bridge]\nleft = { address = \"127.0.0.1\" }\nright = { address = \"127.0.0.1\" }\n",
            "x.toml",
        )
        .expect_err("same socket twice");
        assert!(same.to_string().contains("must differ from left"), "{same}");
        let force = HandBridgeConfig::from_toml_str(
            "[hand_bridge]\nforce_set_gf = [100, 100, 100, 100, 100, 3001]\n",
            "x.toml",
        )
        .expect_err("force above 3000 gf");
        assert!(force.to_string().contains("0..=3000 gf"), "{force}");
    }
}
