//! The `bdg-rt` configuration file: `[executor]` (the state machine) and `[rt]` (scheduling).
//! Other tables are ignored, so the whole stack can share one TOML.

use std::path::Path;

use serde::Deserialize;

use crate::executor::ExecutorConfig;
use bdg_model::sched::RtSetup;

/// `[rt]`: how the loop is scheduled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RtConfig {
    /// CPU core to pin the loop to (`--core` overrides).
    pub core: Option<usize>,
    /// SCHED_FIFO priority 1..=99; 0 keeps SCHED_OTHER.
    pub fifo_priority: i32,
    /// Lock all memory (mlockall).
    pub lock_memory: bool,
    /// Stack to pre-fault before the loop, KiB.
    pub prefault_stack_kib: usize,
    /// Lock-step only: longest wait for the robot's state event before the loop checks its stop
    /// flag again, ms. No cycle runs on a timeout (the simulator sets the pace).
    pub lock_step_timeout_ms: u64,
}

impl Default for RtConfig {
    fn default() -> Self {
        let setup = RtSetup::default();
        RtConfig {
            core: setup.core,
            fifo_priority: setup.fifo_priority.unwrap_or(0),
            lock_memory: setup.lock_memory,
            prefault_stack_kib: setup.prefault_stack_bytes / 1024,
            lock_step_timeout_ms: 100,
        }
    }
}

impl RtConfig {
    /// The setup to apply.
    pub fn setup(&self) -> RtSetup {
        RtSetup {
            core: self.core,
            fifo_priority: (self.fifo_priority > 0).then_some(self.fifo_priority),
            lock_memory: self.lock_memory,
            prefault_stack_bytes: self.prefault_stack_kib.saturating_mul(1024),
        }
    }
}

/// The whole file as `bdg-rt` reads it.
#[derive(Debug, Clone, Copy, PartialEq, Default, Deserialize)]
#[serde(default)]
pub struct RtFileConfig {
    /// `[executor]`.
    pub executor: ExecutorConfig,
    /// `[rt]`.
    pub rt: RtConfig,
}

/// Why the configuration file could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigFileError {
    /// The file could not be read.
    #[error("cannot read config {path}: {source}")]
    Read {
        /// The file.
        path: String,
        /// The reason.
        source: std::io::Error,
    },
    /// The file is not valid TOML for these tables.
    #[error("config {path} is invalid: {source}")]
    Parse {
        /// The file.
        path: String,
        /// The reason.
        source: toml::de::Error,
    },
    /// A value is out of range.
    #[error("config {path}: {source}")]
    Invalid {
        /// The file.
        path: String,
        /// The reason.
        source: crate::executor::ConfigError,
    },
}

impl RtFileConfig {
    /// Parse TOML text (`origin` names it in errors).
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, ConfigFileError> {
        let config: RtFileConfig =
            toml::from_str(text).map_err(|source| ConfigFileError::Parse {
                path: origin.to_string(),
                source,
            })?;
        config
            .executor
            .validate()
            .map_err(|source| ConfigFileError::Invalid {
                path: origin.to_string(),
                source,
            })?;
        Ok(config)
    }

    /// Read and parse a file.
    pub fn load(path: &Path) -> Result<Self, ConfigFileError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| ConfigFileError::Read {
            path: origin.clone(),
            source,
        })?;
        Self::from_toml_str(&text, &origin)
    }
}
