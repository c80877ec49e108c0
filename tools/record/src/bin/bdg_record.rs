//! `bdg-record`: records every service of a running stack to one MCAP file until SIGINT or
//! SIGTERM, then finishes the file (summary, final counts). Runs SCHED_OTHER, pinned to its own
//! core (`--core`, off the real-time one), so compression never competes with bdg-rt.

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Parser;

use bdg_model::sched::RtSetup;
use bdg_model::signal::install_stop_handler;
use bdg_record::recorder::record;

/// Record a running bimanual grasp stack to MCAP (Foxglove opens it).
#[derive(Debug, Parser)]
#[command(name = "bdg-record", version, about)]
struct Args {
    /// Service prefix of the stack (else $BDG_SERVICE_PREFIX, else "bdg").
    #[arg(long, value_name = "P")]
    prefix: Option<String>,
    /// The MCAP file to write (replaced if it exists).
    #[arg(long, value_name = "FILE.mcap")]
    out: PathBuf,
    /// Pin the recorder to this core (keep it off bdg-rt's).
    #[arg(long, value_name = "N")]
    core: Option<usize>,
    /// The scene the simulator runs, kept in the recording's metadata and drawn in 3D.
    #[arg(long, value_name = "FILE.toml")]
    scene: Option<PathBuf>,
    /// The stack configuration, kept in the metadata (replay runs the executor with it).
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// A seed the run used, kept in the metadata.
    #[arg(long, value_name = "S")]
    seed: Option<String>,
    /// The URDF bdg-rt plans with (default: the project's own model), for the link frames.
    #[arg(long, value_name = "PATH")]
    urdf: Option<PathBuf>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let options = bdg_record::cli::recorder_options(&bdg_record::cli::RecordArgs {
        prefix: args.prefix.clone(),
        out: args.out.clone(),
        scene: args.scene.clone(),
        config: args.config.clone(),
        seed: args.seed.clone(),
        urdf: args.urdf.clone(),
    })?;
    let stop = install_stop_handler().context("cannot install the SIGINT/SIGTERM handler")?;
    // Before any thread starts, so the writer inherits the placement.
    let placement = RtSetup {
        core: args.core,
        ..RtSetup::NONE
    }
    .apply();
    for warning in &placement.warnings {
        eprintln!("bdg-record: warning: {warning}");
    }
    let prefix = options.names.prefix().to_string();
    let out = options.out.display().to_string();
    let report = record(options, stop, || {
        // The launcher waits for this line before it starts the stack.
        let _ = writeln!(
            std::io::stdout().lock(),
            "bdg-record: ready: recording '{prefix}' to {out} ({})",
            placement.placement()
        );
        let _ = std::io::stdout().flush();
    })?;
    let lost = report.stats.total_lost();
    let _ = writeln!(
        std::io::stdout().lock(),
        "bdg-record: wrote {out}: {} messages, {:.1} MB, {lost} lost or dropped",
        report.written_messages,
        report.file_bytes as f64 / 1e6
    );
    for channel in report
        .stats
        .channels
        .iter()
        .filter(|c| c.lost + c.dropped > 0)
    {
        let _ = writeln!(
            std::io::stdout().lock(),
            "bdg-record: {}: {} lost (seq gaps), {} dropped (writer behind) of {} received",
            channel.topic,
            channel.lost,
            channel.dropped,
            channel.received
        );
    }
    Ok(())
}
