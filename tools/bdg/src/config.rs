//! The launch configuration: one TOML for the whole stack. `[launch]` is the launcher's
//! (core pinning of each process); `[rt]` and `[executor]` are handed to `bdg-rt` unchanged.

use std::path::Path;

use anyhow::{Context, Result};
use bdg_rt::driver::RtConfig;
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
    /// bdg-sim's SCHED_FIFO priority on the wall clock (0: SCHED_OTHER; absent: bdg-sim's
    /// own default, 70); must stay below bdg-rt's `[rt] fifo_priority`.
    pub sim_fifo_priority: Option<i32>,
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
        config.check_priorities()?;
        Ok(config)
    }

    /// The simulated robot runs below the executor: a SCHED_FIFO simulator at or above bdg-rt's
    /// priority could delay the executor's cycle wherever the two share a core.
    fn check_priorities(&self) -> Result<()> {
        let Some(sim) = self.launch.sim_fifo_priority else {
            return Ok(());
        };
        anyhow::ensure!(
            (0..=99).contains(&sim),
            "[launch] sim_fifo_priority = {sim} is outside 0..=99"
        );
        let rt: RtConfig = self
            .rt
            .clone()
            .try_into()
            .context("malformed [rt] section")?;
        anyhow::ensure!(
            sim == 0 || rt.fifo_priority <= 0 || sim < rt.fifo_priority,
            "[launch] sim_fifo_priority = {sim} must be below [rt] fifo_priority = {}",
            rt.fifo_priority
        );
        Ok(())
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

    #[test]
    fn the_simulator_priority_must_stay_below_the_executors() {
        let text = include_str!("../../../config/bdg.toml");
        let shipped = StackConfig::parse(text).expect("shipped config is valid");
        assert_eq!(shipped.launch.sim_fifo_priority, Some(70));
        let ok = StackConfig::parse("[launch]\nsim_fifo_priority = 79\n[rt]\nfifo_priority = 80\n");
        assert!(ok.is_ok(), "{ok:?}");
        for bad in [
            "[launch]\nsim_fifo_priority = 80\n[rt]\nfifo_priority = 80\n",
            // bdg-rt's default priority (80) when [rt] does not name one.
            "[launch]\nsim_fifo_priority = 85\n",
            "[launch]\nsim_fifo_priority = 100\n",
            "[launch]\nsim_fifo_priority = -1\n",
        ] {
            let error = StackConfig::parse(bad).expect_err(bad);
            assert!(
                format!("{error:#}").contains("sim_fifo_priority"),
                "{error:#}"
            );
        }
        // SCHED_OTHER for the simulator, or for the executor, needs no ordering.
        assert!(StackConfig::parse("[launch]\nsim_fifo_priority = 0\n").is_ok());
        assert!(
            StackConfig::parse("[launch]\nsim_fifo_priority = 90\n[rt]\nfifo_priority = 0\n")
                .is_ok()
        );
    }
}
