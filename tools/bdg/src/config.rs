//! The launch configuration: one TOML for the whole stack. `[launch]` is the launcher's
//! (core pinning of each process); `[rt]` and `[executor]` are handed to `bdg-rt` unchanged.

use std::path::Path;

use anyhow::{Context, Result};
use bdg_rt::executor::ExecutorConfig;
use serde::{Deserialize, Serialize};

/// Where each process runs.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct LaunchSection {
    /// Core the simulator is pinned to.
    pub sim_core: Option<usize>,
    /// Core the executor is pinned to.
    pub rt_core: Option<usize>,
    /// Core the perception process is pinned to.
    pub perception_core: Option<usize>,
}

/// The whole file.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StackConfig {
    /// Process placement.
    pub launch: LaunchSection,
    /// Real-time settings of bdg-rt, passed through.
    pub rt: toml::Table,
    /// Executor parameters, checked here and passed through.
    pub executor: ExecutorConfig,
    /// Perception parameters, checked here; bdg-perception reads the same file.
    pub perception: bdg_perception::PerceptionConfig,
}

impl StackConfig {
    /// Read and check a config file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("in config {}", path.display()))
    }

    /// Parse and check config text.
    pub fn parse(text: &str) -> Result<Self> {
        let config: StackConfig = toml::from_str(text).context("malformed config")?;
        config.executor.validate()?;
        config.perception.validate()?;
        Ok(config)
    }

    /// The TOML handed to bdg-rt: `[rt]` and `[executor]`.
    pub fn rt_toml(&self) -> Result<String> {
        let mut table = toml::Table::new();
        table.insert("rt".into(), toml::Value::Table(self.rt.clone()));
        let executor =
            toml::Value::try_from(self.executor).context("cannot write the executor config")?;
        table.insert("executor".into(), executor);
        toml::to_string(&table).context("cannot write the bdg-rt config")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_config_parses() {
        let text = include_str!("../../../config/bdg.toml");
        let config = StackConfig::parse(text).expect("shipped config is valid");
        assert_eq!(config.executor.contact_force_n, 2.9);
    }

    #[test]
    fn executor_config_survives_the_round_trip_to_bdg_rt() {
        let mut config = StackConfig::default();
        config.executor.stages.squeeze = false;
        config.executor.hold_s = 3.0;
        let text = config.rt_toml().expect("writes");
        let back = StackConfig::parse(&text).expect("reads back");
        assert_eq!(back.executor, config.executor);
    }

    #[test]
    fn malformed_config_is_a_clear_error() {
        let error = StackConfig::parse("[executor]\nhold_s = \"two\"\n").expect_err("bad type");
        assert!(format!("{error:#}").contains("hold_s"), "{error:#}");
        let error = StackConfig::parse("[executor]\nhold_s = -1.0\n").expect_err("negative");
        assert!(format!("{error:#}").contains("hold_s"), "{error:#}");
        assert!(StackConfig::parse("[launch]\nsim_cores = 1\n").is_err());
    }
}
