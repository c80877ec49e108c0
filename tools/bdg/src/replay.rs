//! `bdg replay` (a recording's inputs through `Executor::step`, every command compared) and
//! `bdg recover` (a killed recorder's file made whole up to its last complete chunk).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use bdg_record::reader::Recording;
use bdg_record::recover::recover as recover_file;
use bdg_record::replay::{reconstruct, recorded_config, recorded_model, replay, ReplayOutcome};
use bdg_rt::executor::Executor;

use crate::config::StackConfig;

/// Options of `bdg replay`.
#[derive(clap::Args, Debug, Clone)]
pub struct ReplayArgs {
    /// The recording (`bdg demo --record`, `bdg record`).
    pub file: PathBuf,
    /// Replay under this stack configuration's `[executor]` instead of the recorded one (to see
    /// what a change would have done); the file is the whole configuration, as for `bdg demo`.
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
}

/// Options of `bdg recover`.
#[derive(clap::Args, Debug, Clone)]
pub struct RecoverArgs {
    /// The file a killed recorder left.
    pub file: PathBuf,
    /// Where to write the valid MCAP.
    #[arg(short = 'o', long = "out", value_name = "FIXED.mcap")]
    pub out: PathBuf,
}

/// Exit 0 when every command is identical, 1 at the first difference, 2 when the recording
/// cannot be replayed.
pub fn run(args: &ReplayArgs) -> Result<ExitCode> {
    let recording = Recording::open_ours(&args.file)?;
    let model = recorded_model(&recording)?;
    let (config, source) = match &args.config {
        Some(path) => (
            StackConfig::load(Some(path))?.0.executor,
            path.display().to_string(),
        ),
        None => match recorded_config(&recording)? {
            Some(config) => (config, "the recorded one".to_string()),
            None => (
                StackConfig::load(None)?.0.executor,
                "built-in config/bdg.toml (the recording names none)".to_string(),
            ),
        },
    };
    let input = reconstruct(&recording)?;
    for note in &input.notes {
        println!("bdg replay: note: {note}");
    }
    let executor = Executor::new(&model, config)
        .map_err(|error| anyhow::anyhow!("{}: executor config: {error}", args.file.display()))?;
    let mode = if input.lock_step {
        "lock-step"
    } else {
        "wall clock"
    };
    match replay(&input, executor) {
        ReplayOutcome::Identical { commands, cycles } => {
            println!(
                "bdg replay: identical, {commands} commands ({cycles} cycles, {mode}, \
                 configuration: {source})"
            );
            Ok(ExitCode::SUCCESS)
        }
        ReplayOutcome::Diverged(divergence) => {
            println!("bdg replay: {divergence} (configuration: {source})");
            Ok(ExitCode::from(1))
        }
    }
}

/// Write the recovered file and say what it holds.
pub fn recover(args: &RecoverArgs) -> Result<ExitCode> {
    let report = recover_file(&args.file, &args.out)?;
    let last = report.last_log_time.map_or("no message".to_string(), |ns| {
        format!("last message at {:.3} s", ns as f64 / 1e9)
    });
    let chunks = report.chunks.map_or("every chunk".to_string(), |n| {
        format!("{n} complete chunks")
    });
    println!(
        "bdg recover: wrote {}: {} messages from {chunks}, {last} (CLOCK_MONOTONIC)",
        args.out.display(),
        report.total(),
    );
    match (&report.stopped, report.was_complete) {
        (_, true) => println!(
            "bdg recover: {} was already complete; its data copied",
            args.file.display()
        ),
        (Some(stopped), false) => println!("bdg recover: dropped the rest: {stopped}"),
        (None, false) => println!("bdg recover: the file ended after its last complete record"),
    }
    Ok(ExitCode::SUCCESS)
}
