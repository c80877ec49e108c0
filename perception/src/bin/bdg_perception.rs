//! `bdg-perception`: subscribes the head camera's `RgbdFrame`s and publishes one `ObjectCloud`
//! per frame processed (newest frame first; frames that arrive while one is processed are
//! skipped), built in place in shared memory — the loop of `bdg_perception::serve`. A bad frame
//! is reported in the cloud's status and counted, never fatal. Runs until SIGINT/SIGTERM (or
//! `--max-frames`) and prints a one-line summary.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Parser;
use serde::Deserialize;

use bdg_perception::serve::{serve, ServeOptions};
use bdg_perception::{Perception, PerceptionConfig};
use shm_schema::ServiceNames;

/// The perception process of the bimanual grasp stack.
#[derive(Debug, Parser)]
#[command(name = "bdg-perception", version, about)]
struct Args {
    /// TOML with a `[perception]` table (bdg_perception::PerceptionConfig); other tables are
    /// ignored.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Service prefix (else $BDG_SERVICE_PREFIX, else "bdg").
    #[arg(long, value_name = "P")]
    prefix: Option<String>,
    /// Pin the process to this CPU core.
    #[arg(long, value_name = "N")]
    core: Option<usize>,
    /// Exit after this many frames (tests).
    #[arg(long, value_name = "N")]
    max_frames: Option<u64>,
    /// Frames older than this (CLOCK_MONOTONIC stamp) are answered with StaleFrame.
    #[arg(long, value_name = "MS")]
    max_frame_age_ms: Option<f64>,
    /// How often to look for a new frame, ms.
    #[arg(long, value_name = "MS", default_value_t = 1.0)]
    poll_ms: f64,
}

/// The part of the stack's TOML this process reads.
#[derive(Debug, Default, Deserialize)]
struct FileConfig {
    #[serde(default)]
    perception: PerceptionConfig,
}

fn load_config(path: Option<&PathBuf>) -> Result<PerceptionConfig> {
    let Some(path) = path else {
        return Ok(PerceptionConfig::default());
    };
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the config {}", path.display()))?;
    let file: FileConfig = toml::from_str(&text)
        .with_context(|| format!("cannot parse [perception] in {}", path.display()))?;
    Ok(file.perception)
}

fn pin_to_core(core: usize) -> Result<()> {
    let ids = core_affinity::get_core_ids().context("cannot list the CPU cores")?;
    let Some(id) = ids.into_iter().find(|id| id.id == core) else {
        bail!("core {core} does not exist");
    };
    if !core_affinity::set_for_current(id) {
        bail!("cannot pin to core {core}");
    }
    Ok(())
}

fn main() -> Result<()> {
    let args = Args::parse();
    let config = load_config(args.config.as_ref())?;
    let perception = Perception::new(config).context("invalid [perception] config")?;
    let names = match &args.prefix {
        Some(prefix) => ServiceNames::new(prefix),
        None => ServiceNames::from_env(),
    }
    .context("invalid service prefix (letters, digits, '_', '-', '/'; at most 64)")?;
    if !(args.poll_ms > 0.0 && args.poll_ms <= 1000.0) {
        bail!("--poll-ms {} is outside (0, 1000]", args.poll_ms);
    }
    let poll = Duration::from_secs_f64(args.poll_ms * 1e-3);
    if let Some(core) = args.core {
        if let Err(error) = pin_to_core(core) {
            eprintln!("bdg-perception: warning: {error:#}; running unpinned");
        }
    }

    let options = ServeOptions {
        max_frames: args.max_frames,
        max_frame_age_ms: args.max_frame_age_ms,
        poll,
        core: args.core,
    };
    let never = AtomicBool::new(false);
    let (stopped, stats) = serve(&perception, &names, &options, &never)?;
    println!("bdg-perception: {}: {}", stopped.name(), stats.summary());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stack_toml_is_read_for_its_perception_table_only() {
        let text = "[launch]\nrt_core = 1\n[executor]\nhold_s = 2.0\n\
                    [perception.downsample]\ntarget_points = 1024\n";
        let file: FileConfig = toml::from_str(text).expect("parses");
        assert_eq!(file.perception.downsample.target_points, 1024);
        let file: FileConfig = toml::from_str("[rt]\nlock_memory = true\n").expect("parses");
        assert_eq!(file.perception, PerceptionConfig::default());
    }
}
