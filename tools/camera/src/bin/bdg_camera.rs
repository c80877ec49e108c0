//! `bdg-camera`: the head camera's frames onto the stack's `RgbdFrame` service. Today its one
//! source is a recording (`--from FILE.mcap`): every camera frame replayed in order at the
//! recorded cadence (or `--rate`), stamped when sent, with the recording's intrinsics and mount
//! or the `[camera]` table's (see `bdg_camera::replay`). The whole file is checked before the
//! first frame goes out: a bad one is one line on stderr, exit code 1, nothing published.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use anyhow::{anyhow, Context, Result};
use clap::Parser;

use bdg_camera::publish::{check_rate, publish_frames, Pacing, PublishOptions};
use bdg_camera::replay::{McapReplay, Overrides};
use bdg_camera::CameraConfig;
use shm_schema::ServiceNames;

/// The head camera of the bimanual grasp stack (replay of a recording).
#[derive(Debug, Parser)]
#[command(name = "bdg-camera", version, about)]
struct Args {
    /// The recording (bdg-record's MCAP) whose camera frames are published.
    #[arg(long, value_name = "FILE.mcap")]
    from: PathBuf,
    /// Service prefix (else $BDG_SERVICE_PREFIX, else "bdg").
    #[arg(long, value_name = "P")]
    prefix: Option<String>,
    /// Publish at this fixed rate instead of the recorded cadence.
    #[arg(long, value_name = "HZ", conflicts_with = "as_recorded")]
    rate: Option<f64>,
    /// Publish at the recorded cadence (the default).
    #[arg(long)]
    as_recorded: bool,
    /// Start again from the first frame after the last, until stopped.
    #[arg(long = "loop")]
    looping: bool,
    /// TOML with a `[camera]` table (intrinsics, camera_in_torso); other tables are ignored.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Publish `[camera] intrinsics` instead of the recorded ones.
    #[arg(long, requires = "config")]
    intrinsics_from_config: bool,
    /// Publish `[camera] camera_in_torso` instead of the recorded mount.
    #[arg(long, requires = "config")]
    mount_from_config: bool,
    /// Wait for this many subscribers of the frame service before the first frame.
    #[arg(long, value_name = "N", default_value_t = 1)]
    subscribers: usize,
}

fn load_config(path: Option<&PathBuf>) -> Result<CameraConfig> {
    let Some(path) = path else {
        return Ok(CameraConfig::default());
    };
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the config {}", path.display()))?;
    CameraConfig::from_stack_toml(&text, &path.display().to_string())
        .map_err(|error| anyhow!(error))
}

fn run(args: &Args) -> Result<()> {
    let names = match &args.prefix {
        Some(prefix) => ServiceNames::new(prefix),
        None => ServiceNames::from_env(),
    }
    .context("invalid service prefix (letters, digits, '_', '-', '/'; at most 64)")?;
    let pacing = match args.rate {
        Some(rate) => {
            check_rate(rate)?;
            Pacing::RateHz(rate)
        }
        None => Pacing::AsRecorded,
    };
    let config = load_config(args.config.as_ref())?;
    let overrides = Overrides {
        intrinsics: args.intrinsics_from_config,
        camera_in_torso: args.mount_from_config,
    };
    if overrides.intrinsics && config.intrinsics.is_none() {
        return Err(anyhow!(
            "--intrinsics-from-config: [camera] intrinsics is not set in the config"
        ));
    }
    if overrides.camera_in_torso && config.camera_in_torso.is_none() {
        return Err(anyhow!(
            "--mount-from-config: [camera] camera_in_torso is not set in the config"
        ));
    }
    let mut replay = McapReplay::open(&args.from, &config, overrides, args.looping)?;
    let options = PublishOptions {
        pacing,
        subscribers: args.subscribers,
    };
    let never = AtomicBool::new(false);
    let report = publish_frames(&mut replay, &names, &options, &never)?;
    println!(
        "bdg-camera: {}: {} frames published (passes: {}), {} late",
        if report.stopped { "stopped" } else { "done" },
        report.frames,
        replay.passes() + u64::from(report.frames > 0),
        report.late
    );
    Ok(())
}

fn main() {
    let args = Args::parse();
    if let Err(error) = run(&args) {
        eprintln!("bdg-camera: {error:#}");
        std::process::exit(1);
    }
}
