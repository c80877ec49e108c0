//! `bdg`: the stack's command line. `bdg demo --scripted` starts the simulator and the
//! real-time executor as separate, pinned processes over iceoryx2, gives the executor an
//! analytic bimanual grasp of the object on the table, and judges the lift from the
//! simulator's ground truth.

mod config;
mod demo;
mod supervisor;
mod trial;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Bimanual dexterous grasping stack for the Unitree H1-2 with Inspire RH56DFTP hands.
#[derive(Parser)]
#[command(name = "bdg", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Commands,
}

#[derive(Subcommand)]
enum Commands {
    /// Run one grasp trial on the built-in simulator and print the result.
    Demo(DemoArgs),
}

/// Options of `bdg demo`.
#[derive(clap::Args, Debug, Clone)]
pub struct DemoArgs {
    /// Use the analytic grasp (palms on opposite faces at the centroid) as the goal.
    #[arg(long)]
    pub scripted: bool,
    /// Stack configuration (launch, rt and executor sections).
    #[arg(long, default_value = "config/bdg.toml")]
    pub config: PathBuf,
    /// Scene for the simulator (default: its built-in box on a table).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Step simulator and executor in lock-step, faster than real time.
    #[arg(long)]
    pub lock_step: bool,
    /// Switch stages off (ablations): any of approach, hand_preshape, squeeze, finger_close,
    /// lift, hold.
    #[arg(long, value_delimiter = ',')]
    pub disable: Vec<String>,
    /// Service prefix (default: one unique to this run).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Give up after this much wall-clock time, s.
    #[arg(long, default_value_t = 120.0)]
    pub wall_timeout_s: f64,
    /// Vendor URDF for bdg-rt instead of the project's own model.
    #[arg(long)]
    pub urdf: Option<PathBuf>,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Commands::Demo(args) => demo::run(&args),
    };
    match result {
        Ok(code) => code,
        Err(error) => {
            eprintln!("bdg: error: {error:#}");
            ExitCode::from(2)
        }
    }
}
