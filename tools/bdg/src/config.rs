//! The launch configuration: one TOML for the whole stack. `[launch]` is the launcher's
//! (core pinning of each process, and whether perception runs inside `bdg-inference`); `[rt]`
//! and `[executor]` are handed to `bdg-rt` unchanged; `[perception]` to `bdg-perception`;
//! `[inference]` to `bdg-inference`; `[hand_bridge]`, `[arm_bridge]` and `[camera]` belong to
//! the bridges and `bdg-camera`, which only `bdg up` (the stack on the robot, `[up]`) starts,
//! handing them those tables; `bdg up` checks them first. The shipped `config/bdg.toml`
//! is built into the binary, so `bdg` runs from any directory; the children get the effective
//! configuration as files in the run's own directory, never a path relative to where `bdg` was
//! started.
//!
//! Every input the launcher reads (this file, a scene) is checked before any process starts,
//! and a bad one is reported in one line naming the file, the field and the rule.

use std::ops::Range;
use std::path::Path;

use anyhow::{anyhow, Context, Result};
use bdg_inference::serve::Synthesis;
use bdg_rt::driver::RtConfig;
use bdg_rt::executor::{ExecutorConfig, HandsInUse};
use bdg_sim::{SceneConfig, SimError};
use serde::{Deserialize, Serialize};
use shm_schema::Side;

/// `config/bdg.toml` as shipped, the configuration when no `--config` is given.
pub const SHIPPED_CONFIG_TOML: &str = include_str!("../../../config/bdg.toml");

/// How the launcher names the built-in configuration in its messages.
pub const SHIPPED_CONFIG_NAME: &str = "built-in (config/bdg.toml as shipped)";

/// Where each process runs.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct LaunchSection {
    /// Core the simulator is pinned to.
    pub sim_core: Option<usize>,
    /// Core the simulator's camera render thread (SCHED_OTHER) is pinned to.
    pub camera_core: Option<usize>,
    /// Core the executor is pinned to.
    pub rt_core: Option<usize>,
    /// Core the perception process (or, in one process with inference, its thread) is
    /// pinned to.
    pub perception_core: Option<usize>,
    /// Core `bdg-inference` is pinned to.
    pub inference_core: Option<usize>,
    /// Perception runs inside `bdg-inference` (`--perception`, one process, each on its own
    /// thread) instead of as `bdg-perception` beside it; the cloud is published on its service
    /// either way.
    pub inference_with_perception: bool,
    /// Core `bdg-record` is pinned to (absent: core 0), off bdg-rt's: compression there never
    /// competes with the real-time loop.
    pub record_core: Option<usize>,
    /// bdg-sim's SCHED_FIFO priority on the wall clock (0: SCHED_OTHER; absent: bdg-sim's
    /// own default, 70); must stay below bdg-rt's `[rt] fifo_priority`.
    pub sim_fifo_priority: Option<i32>,
    /// Core `bdg-hand-bridge` is pinned to (`bdg up`).
    pub hand_bridge_core: Option<usize>,
    /// Core `bdg-arm-bridge` is pinned to (`bdg up`).
    pub arm_bridge_core: Option<usize>,
    /// Core `bdg-camera` is pinned to (`bdg up`).
    pub camera_source_core: Option<usize>,
}

/// Where `bdg up`'s head camera frames come from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraChoice {
    /// The D435i on the robot (`bdg-camera --realsense`, a build with the `realsense` feature).
    #[default]
    Realsense,
    /// A recording played back as if live (`bdg-camera --from [up] camera_replay --loop`):
    /// a dry run of the robot-side stack on a bench.
    Replay,
}

/// `[up]`: how `bdg up` (the stack on the robot: both bridges, the camera, bdg-rt, perception
/// and inference) gets its camera frames and treats a process that exits.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct UpSection {
    /// The head camera's source.
    pub camera: CameraChoice,
    /// The recording `camera = "replay"` plays (looped).
    pub camera_replay: Option<std::path::PathBuf>,
    /// A soft-real-time process (camera, perception, inference) that exits is started again
    /// at most this many times; one more exit stops the stack.
    pub max_restarts: u32,
    /// Pause before such a restart, ms.
    pub restart_delay_ms: u64,
}

impl Default for UpSection {
    fn default() -> Self {
        UpSection {
            camera: CameraChoice::Realsense,
            camera_replay: None,
            max_restarts: 5,
            restart_delay_ms: 1000,
        }
    }
}

impl UpSection {
    /// The rules `bdg up` needs before it starts anything.
    pub fn validate(&self) -> Result<()> {
        match (self.camera, &self.camera_replay) {
            (CameraChoice::Replay, None) => {
                anyhow::bail!("[up] camera = \"replay\" needs camera_replay = \"FILE.mcap\"")
            }
            (CameraChoice::Realsense, Some(path)) => anyhow::bail!(
                "[up] camera_replay = {} is only read with camera = \"replay\"",
                path.display()
            ),
            _ => Ok(()),
        }
    }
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
    /// Perception parameters, checked here and handed to bdg-perception.
    pub perception: bdg_perception::PerceptionConfig,
    /// Synthesis parameters (sampler, candidates, seed, ranking), checked here and handed to
    /// bdg-inference; the ranking's pregrasp back-off is always the executor's.
    pub inference: bdg_inference::serve::ServeConfig,
    /// `bdg-hand-bridge`'s settings (the hands on the robot), passed through: `bdg up` checks
    /// them with the bridge's own rules before it starts anything.
    pub hand_bridge: toml::Table,
    /// `bdg-camera`'s intrinsics and mount (bdg_camera::CameraConfig), passed through; in the
    /// simulator the scene's camera renders instead.
    pub camera: toml::Table,
    /// `bdg-arm-bridge`'s settings (the arms on the robot), passed through like the hand
    /// bridge's.
    pub arm_bridge: toml::Table,
    /// `bdg up`'s processes on the robot.
    pub up: UpSection,
}

impl StackConfig {
    /// Read and check `path`, or the shipped configuration when `path` is None. Returns the
    /// configuration and the name to report it by.
    pub fn load(path: Option<&Path>) -> Result<(Self, String)> {
        let Some(path) = path else {
            let config = Self::parse_named(SHIPPED_CONFIG_TOML, SHIPPED_CONFIG_NAME)?;
            return Ok((config, SHIPPED_CONFIG_NAME.to_string()));
        };
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|error| anyhow!("config {name}: cannot read it: {error}"))?;
        Ok((Self::parse_named(&text, &name)?, name))
    }

    /// Parse and check config text; errors are one line naming `name`, the field and the rule.
    pub fn parse_named(text: &str, name: &str) -> Result<Self> {
        let config: StackConfig = toml::from_str(text)
            .map_err(|error| anyhow!("config {name}: {}", toml_error_line(text, &error)))?;
        config
            .executor
            .validate()
            .map_err(|error| anyhow!("config {name}: {error}"))?;
        config
            .perception
            .validate()
            .map_err(|error| anyhow!("config {name}: [perception] {error}"))?;
        config
            .inference
            .validate()
            .map_err(|error| anyhow!("config {name}: [inference] {error}"))?;
        config
            .check_hands()
            .map_err(|error| anyhow!("config {name}: {error:#}"))?;
        config
            .check_priorities()
            .map_err(|error| anyhow!("config {name}: {error:#}"))?;
        config
            .up
            .validate()
            .map_err(|error| anyhow!("config {name}: {error:#}"))?;
        Ok(config)
    }

    /// The single-hand baseline with `side`'s hand (`bdg demo --single-hand`, the eval's
    /// `single_hand` variant): the executor grasps with that hand alone, without the squeeze and
    /// the slip recoveries (they press two palms together), and bdg-inference makes that hand's
    /// pinch.
    pub fn use_single_hand(&mut self, side: Side) {
        let executor = &mut self.executor;
        (executor.hands, self.inference.synthesis) = match side {
            Side::Left => (HandsInUse::Left, Synthesis::SingleHandLeft),
            Side::Right => (HandsInUse::Right, Synthesis::SingleHandRight),
        };
        executor.stages.squeeze = false;
        executor.slip_recovery = false;
        executor.lift_slip_recovery = false;
    }

    /// One hand grasping is one setting of two processes: the executor's `hands` and the
    /// synthesis that makes one hand's goals. Either without the other is refused — the
    /// executor would drop half of a bimanual goal, or run a one-hand goal with both arms.
    pub fn check_hands(&self) -> Result<()> {
        let executor = self.executor.hands.single();
        let synthesis = self.inference.synthesis.single_hand();
        anyhow::ensure!(
            executor == synthesis,
            "[executor] hands = \"{}\" and [inference] synthesis = \"{}\" disagree: one hand \
             grasps only with hands = \"left\" / \"right\" and synthesis = \
             \"single_hand_left\" / \"single_hand_right\" together (`bdg demo --single-hand \
             right` sets both)",
            self.executor.hands.name(),
            self.inference.synthesis
        );
        Ok(())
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

    /// The whole effective configuration as TOML (`--disable` applied), for a recording's
    /// metadata: a replay runs the executor with exactly this.
    pub fn stack_toml(&self) -> Result<String> {
        let mut table = toml::Table::new();
        let launch =
            toml::Value::try_from(&self.launch).context("cannot write the launch config")?;
        table.insert("launch".into(), launch);
        table.insert("rt".into(), toml::Value::Table(self.rt.clone()));
        let executor =
            toml::Value::try_from(self.executor).context("cannot write the executor config")?;
        table.insert("executor".into(), executor);
        let perception = toml::Value::try_from(&self.perception)
            .context("cannot write the perception config")?;
        table.insert("perception".into(), perception);
        table.insert("inference".into(), self.inference_value()?);
        toml::to_string(&table).context("cannot write the stack config")
    }

    /// `[inference]` as bdg-inference gets it: the ranking (and the analytic synthesis)
    /// predicts the executor's planning, so its pregrasp back-off, squeeze travel, lift height
    /// and approach start are the executor's.
    fn inference_value(&self) -> Result<toml::Value> {
        let mut inference = self.inference.clone();
        inference.rank.lateral_shoulder_roll_rad = self.executor.lateral_shoulder_roll_rad;
        inference.rank.pregrasp_backoff_m = self.executor.pregrasp_backoff_m;
        inference.rank.squeeze_max_travel_m = self.executor.squeeze_max_travel_m;
        inference.rank.lift_height_m = self.executor.lift_height_m;
        toml::Value::try_from(&inference).context("cannot write the inference config")
    }

    /// The TOML handed to bdg-inference: `[inference]`, and `[perception]` for the one-process
    /// shape.
    pub fn inference_toml(&self) -> Result<String> {
        let mut table = toml::Table::new();
        table.insert("inference".into(), self.inference_value()?);
        let perception = toml::Value::try_from(&self.perception)
            .context("cannot write the perception config")?;
        table.insert("perception".into(), perception);
        toml::to_string(&table).context("cannot write the bdg-inference config")
    }

    /// The TOML handed to bdg-perception: `[perception]`.
    pub fn perception_toml(&self) -> Result<String> {
        let mut table = toml::Table::new();
        let perception = toml::Value::try_from(&self.perception)
            .context("cannot write the perception config")?;
        table.insert("perception".into(), perception);
        toml::to_string(&table).context("cannot write the bdg-perception config")
    }
}

/// Read and check a scene file before the simulator is started with it (bdg-sim would check it
/// too, but only after the stack is up, and with a backtrace instead of one line).
pub fn check_scene(path: &Path) -> Result<SceneConfig> {
    let name = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|error| anyhow!("scene {name}: cannot read it: {error}"))?;
    SceneConfig::from_toml_str(&text).map_err(|error| match error {
        SimError::ParseScene { source, .. } => {
            anyhow!("scene {name}: {}", toml_error_line(&text, &source))
        }
        other => anyhow!("scene {name}: {other}"),
    })
}

/// A TOML error as one line: the key (with its table) or table header where it happened, its
/// line and column, and what is wrong, e.g. `executor.hold_s (line 3, column 10): invalid type:
/// string "two", expected f64`.
pub fn toml_error_line(text: &str, error: &toml::de::Error) -> String {
    let what = one_line(error.message());
    match error.span() {
        Some(span) => format!("{}: {what}", locate(text, span)),
        None => what,
    }
}

/// The message's lines joined with "; ", whitespace collapsed.
fn one_line(message: &str) -> String {
    message
        .lines()
        .map(|line| line.split_whitespace().collect::<Vec<_>>().join(" "))
        .filter(|line| !line.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}

/// `table.key (line L, column C)` for the start of `span`.
fn locate(text: &str, span: Range<usize>) -> String {
    let at = span.start.min(text.len());
    let at = (0..=at)
        .rev()
        .find(|&i| text.is_char_boundary(i))
        .unwrap_or(0);
    let line_start = text[..at].rfind('\n').map_or(0, |i| i + 1);
    let line_number = text[..at].matches('\n').count() + 1;
    let column = text[line_start..at].chars().count() + 1;
    let line = text[line_start..].lines().next().unwrap_or("").trim();
    // The innermost table header above the error (or on its line).
    let table = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('['))
        .map(|header| header.trim_matches(|c| c == '[' || c == ']').trim());
    let field = if line.starts_with('[') {
        format!("table {line}")
    } else {
        let key = line
            .split_once('=')
            .map_or(line, |(key, _)| key)
            .trim()
            .trim_matches('"');
        match table {
            Some(table) if !key.is_empty() => format!("{table}.{key}"),
            Some(table) => format!("[{table}]"),
            None if key.is_empty() => "top level".to_string(),
            None => key.to_string(),
        }
    };
    format!("{field} (line {line_number}, column {column})")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_hand_needs_the_executor_and_the_synthesis_to_agree() {
        let shipped =
            "[executor]\nhands = \"right\"\nslip_recovery = false\nlift_slip_recovery = false\n\
                       [executor.stages]\nsqueeze = false\n";
        let error = StackConfig::parse_named(shipped, "t.toml").expect_err("no one-hand synthesis");
        let text = format!("{error:#}");
        assert!(
            text.contains("t.toml") && text.contains("single_hand_right"),
            "{text}"
        );
        let agreed = format!("{shipped}[inference]\nsynthesis = \"single_hand_right\"\n");
        let config = StackConfig::parse_named(&agreed, "t.toml").expect("agrees");
        assert_eq!(config.executor.hands, bdg_rt::executor::HandsInUse::Right);
        // The written [inference] table carries the synthesis to bdg-inference.
        assert!(config
            .inference_toml()
            .expect("toml")
            .contains("single_hand_right"));
        // The one switch sets what the file above sets by hand, and passes the same checks.
        let (mut switched, _) = StackConfig::load(None).expect("shipped");
        switched.use_single_hand(Side::Right);
        switched.executor.validate().expect("valid executor");
        switched.check_hands().expect("agrees");
        assert_eq!(switched.executor.hands, config.executor.hands);
        assert_eq!(switched.executor.stages, config.executor.stages);
        assert_eq!(switched.inference.synthesis, config.inference.synthesis);
        switched.use_single_hand(Side::Left);
        assert_eq!(switched.executor.hands, HandsInUse::Left);
        switched.check_hands().expect("agrees");
        let wrong_hand = format!("{shipped}[inference]\nsynthesis = \"single_hand_left\"\n");
        assert!(StackConfig::parse_named(&wrong_hand, "t.toml").is_err());
        let bimanual = "[inference]\nsynthesis = \"single_hand_left\"\n";
        assert!(StackConfig::parse_named(bimanual, "t.toml").is_err());
    }

    #[test]
    fn the_shipped_config_is_the_default_and_parses() {
        let (config, name) = StackConfig::load(None).expect("shipped config is valid");
        assert_eq!(name, SHIPPED_CONFIG_NAME);
        assert_eq!(config.executor.contact_force_n, 2.9);
        assert_eq!(config.launch.rt_core, Some(1));
    }

    #[test]
    fn toml_errors_are_one_line_naming_the_field_line_and_rule() {
        let text = "[launch]\nsim_core = 0\n\n[executor]\nhold_s = \"two\"\n";
        let error = StackConfig::parse_named(text, "my.toml").expect_err("bad type");
        let line = error.to_string();
        assert!(!line.contains('\n'), "{line}");
        assert!(
            line.starts_with("config my.toml: executor.hold_s (line 5, column 10): "),
            "{line}"
        );
        assert!(line.contains("expected f64"), "{line}");

        let error =
            StackConfig::parse_named("[executor\nhold_s = 2.0\n", "x.toml").expect_err("syntax");
        let line = error.to_string();
        assert!(!line.contains('\n'), "{line}");
        assert!(
            line.starts_with("config x.toml: table [executor (line 1, column "),
            "{line}"
        );
        // toml's two-line message ("invalid table header" / "expected ...") kept on one line.
        assert!(line.contains("invalid table header; expected"), "{line}");

        let error = StackConfig::parse_named("[launch]\nsim_cores = 1\n", "y.toml")
            .expect_err("unknown field");
        let line = error.to_string();
        assert!(
            line.starts_with("config y.toml: launch.sim_cores (line 2, column 1): "),
            "{line}"
        );
        assert!(line.contains("unknown field"), "{line}");
    }

    #[test]
    fn executor_config_survives_the_round_trip_to_bdg_rt() {
        let mut config = StackConfig::default();
        config.executor.stages.squeeze = false;
        config.executor.hold_s = 3.0;
        let text = config.rt_toml().expect("writes");
        let back = StackConfig::parse_named(&text, "round trip").expect("reads back");
        assert_eq!(back.executor, config.executor);
    }

    #[test]
    fn the_whole_effective_config_survives_the_round_trip_to_a_recording() {
        let (mut config, _) = StackConfig::load(None).expect("shipped config");
        config.executor.squeeze_speed_mps = 0.03;
        config.launch.record_core = Some(0);
        let text = config.stack_toml().expect("writes");
        let back = StackConfig::parse_named(&text, "round trip").expect("reads back");
        assert_eq!(back.executor, config.executor);
        assert_eq!(back.launch, config.launch);
        let rt = bdg_rt::driver::RtFileConfig::from_toml_str(&text, "round trip")
            .expect("bdg-rt reads it too");
        assert_eq!(rt.executor, config.executor);
    }

    #[test]
    fn inference_gets_its_table_with_the_executors_pregrasp_and_perception_beside_it() {
        let text = "[launch]\ninference_with_perception = true\ninference_core = 0\n\
                    [executor]\npregrasp_backoff_m = 0.06\n\
                    [inference]\nsampler = \"ddim-8\"\ncandidates = 4\n\
                    [inference.rank]\npregrasp_backoff_m = 0.2\n";
        let config = StackConfig::parse_named(text, "t.toml").expect("valid");
        assert!(config.launch.inference_with_perception);
        assert_eq!(config.launch.inference_core, Some(0));
        let handed: toml::Table =
            toml::from_str(&config.inference_toml().expect("writes")).expect("reads back");
        let inference: bdg_inference::serve::ServeConfig = handed["inference"]
            .clone()
            .try_into()
            .expect("an [inference] table");
        assert_eq!(inference.sampler, "ddim-8");
        assert_eq!(inference.candidates, 4);
        assert_eq!(inference.rank.pregrasp_backoff_m, 0.06);
        assert!(handed.contains_key("perception"));
        assert_eq!(inference.synthesis, bdg_inference::serve::Synthesis::Ddpm);
        // The shipped configuration runs them as two processes.
        let (shipped, _) = StackConfig::load(None).expect("shipped");
        assert!(!shipped.launch.inference_with_perception);
        let error = StackConfig::parse_named("[inference]\ncandidates = 65\n", "t.toml")
            .expect_err("too many");
        assert!(format!("{error:#}").contains("[inference] configuration: candidates = 65"));
    }

    #[test]
    fn malformed_config_is_a_clear_error() {
        let error = StackConfig::parse_named("[executor]\nhold_s = \"two\"\n", "t.toml")
            .expect_err("bad type");
        assert!(format!("{error:#}").contains("hold_s"), "{error:#}");
        let error = StackConfig::parse_named("[executor]\nhold_s = -1.0\n", "t.toml")
            .expect_err("negative");
        assert!(
            format!("{error:#}").contains("executor config hold_s"),
            "{error:#}"
        );
        assert!(format!("{error:#}").contains("hold_s"), "{error:#}");
        assert!(StackConfig::parse_named("[launch]\nsim_cores = 1\n", "t.toml").is_err());
    }

    #[test]
    fn the_simulator_priority_must_stay_below_the_executors() {
        let text = include_str!("../../../config/bdg.toml");
        let shipped = StackConfig::parse_named(text, "t.toml").expect("shipped config is valid");
        assert_eq!(shipped.launch.sim_fifo_priority, Some(70));
        let ok = StackConfig::parse_named(
            "[launch]\nsim_fifo_priority = 79\n[rt]\nfifo_priority = 80\n",
            "t.toml",
        );
        assert!(ok.is_ok(), "{ok:?}");
        for bad in [
            "[launch]\nsim_fifo_priority = 80\n[rt]\nfifo_priority = 80\n",
            // bdg-rt's default priority (80) when [rt] does not name one.
            "[launch]\nsim_fifo_priority = 85\n",
            "[launch]\nsim_fifo_priority = 100\n",
            "[launch]\nsim_fifo_priority = -1\n",
        ] {
            let error = StackConfig::parse_named(bad, "t.toml").expect_err(bad);
            assert!(
                format!("{error:#}").contains("sim_fifo_priority"),
                "{error:#}"
            );
        }
        // SCHED_OTHER for the simulator, or for the executor, needs no ordering.
        assert!(StackConfig::parse_named("[launch]\nsim_fifo_priority = 0\n", "t.toml").is_ok());
        assert!(StackConfig::parse_named(
            "[launch]\nsim_fifo_priority = 90\n[rt]\nfifo_priority = 0\n",
            "t.toml"
        )
        .is_ok());
    }
}
