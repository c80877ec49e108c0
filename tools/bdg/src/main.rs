//! `bdg`: the stack's command line. `bdg demo` starts the simulator, perception, inference and
//! the real-time executor as separate, pinned processes over iceoryx2; the executor grasps
//! what bdg-inference synthesises from the camera's cloud (`--scripted`: the launcher's
//! analytic bimanual grasp of the object on the table instead), and the lift is judged from
//! the simulator's ground truth.

mod bench;
mod bench_stack;
mod config;
mod dataset;
mod dataset_generate;
mod demo;
mod eval;
mod modbus_hands;
mod operator;
mod outcome;
mod perceive;
mod record;
mod replay;
mod show;
mod show_png;
mod stack;
mod supervisor;
mod train;
mod train_plot;
mod trial;
mod trial_run;
mod up;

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
    /// Render one head-camera frame of a scene, segment it, and write the mask (PNG) and the
    /// object cloud (PLY) for a person to look at.
    Perceive(perceive::PerceiveArgs),
    /// Measure IPC latency, loop lateness and cycle cost; write a Markdown report and PNGs.
    Bench(bench::BenchArgs),
    /// The other process of a bench measurement (started by `bdg bench` itself).
    #[command(hide = true)]
    BenchPeer(bench::BenchPeerArgs),
    /// Record a running stack (every service under a prefix) to an MCAP file until Ctrl-C.
    Record(record::RecordArgs),
    /// Make a valid MCAP of every complete chunk of a recording whose recorder was killed.
    Recover(replay::RecoverArgs),
    /// Feed a recording's inputs to the executor cycle by cycle and compare every command.
    Replay(replay::ReplayArgs),
    /// Summarise a recording: channels, lost messages, executor states, the trial's result.
    Show(show::ShowArgs),
    /// The grasp dataset: build training pairs from recorded trials, import teleoperation
    /// episodes, show counts and a contact sheet.
    #[command(subcommand)]
    Dataset(dataset::DatasetCommand),
    /// Train the grasp model (PointNet++ + DDPM) on a dataset's pairs: loss curve,
    /// resumable checkpoints.
    Train(train::TrainArgs),
    /// The paper's evaluation in simulation through the real processes: held-out objects ×
    /// placements × trials, one row per variant (ablations, baselines, robustness), the
    /// failure taxonomy; `bdg eval merge` joins shards.
    Eval(eval::EvalArgs),
    /// The stack on the robot: both bridges, the head camera, bdg-rt, perception and inference,
    /// pinned and supervised (`--print-systemd DIR`: systemd units for the same instead).
    Up(up::UpArgs),
    /// Send the running executor an operator command (abort, rearm) and report whether it
    /// took it: the console of a stack that systemd started.
    Operator(operator::OperatorArgs),
}

/// A hand, on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum HandArg {
    /// The left hand.
    Left,
    /// The right hand.
    Right,
}

impl HandArg {
    /// The side it names.
    pub fn side(self) -> shm_schema::Side {
        match self {
            HandArg::Left => shm_schema::Side::Left,
            HandArg::Right => shm_schema::Side::Right,
        }
    }
}

/// Options of `bdg demo`.
#[derive(clap::Args, Debug, Clone)]
pub struct DemoArgs {
    /// Use the analytic grasp (palms flat on two opposite faces, `bdg_model::grasp`) as the goal,
    /// sent by the launcher from the simulator's object; default: the learned pipeline
    /// (bdg-perception and bdg-inference grasp from the camera).
    #[arg(long)]
    pub scripted: bool,
    /// The learned pipeline's checkpoint (NAME.safetensors, NAME.json beside it); default:
    /// `[inference] model`, else inference/models/cpu.safetensors of this checkout.
    #[arg(long, value_name = "FILE.safetensors")]
    pub model: Option<PathBuf>,
    /// The learned pipeline's sampler: ddim-S or ddpm (default: `[inference] sampler`).
    #[arg(long, value_name = "S")]
    pub sampler: Option<String>,
    /// What bdg-inference synthesises with: ddpm (the model), analytic (the baseline without
    /// DDPM, from the camera's cloud alone, no checkpoint) or single_hand_right /
    /// single_hand_left (the one-hand pinch, which `[executor] hands` must match: use
    /// --single-hand for both); sets `[inference] synthesis`.
    #[arg(
        long,
        value_name = "ddpm|analytic|single_hand_right|single_hand_left",
        conflicts_with = "scripted"
    )]
    pub synthesis: Option<bdg_inference::serve::Synthesis>,
    /// The single-hand baseline: that hand alone pinches the top edge of the object the camera
    /// sees, thumb opposing the fingers, the other arm at rest; no squeeze, no slip recovery,
    /// the load checked by its weight (sets `[executor] hands` and `[inference] synthesis`).
    #[arg(long, value_enum, conflicts_with_all = ["scripted", "synthesis"])]
    pub single_hand: Option<HandArg>,
    /// Stack configuration (launch, rt, executor and perception sections); default: the
    /// repository's config/bdg.toml as shipped, built into bdg (no working directory needed).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Scene for the simulator (default: its built-in box on a table); checked before any
    /// process starts.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Step simulator and executor in lock-step, faster than real time.
    #[arg(long)]
    pub lock_step: bool,
    /// Switch stages off (ablations): any of approach, hand_preshape, squeeze, finger_close,
    /// lift, hold, slip_recovery (the hold's re-squeeze on a slip) and lift_slip_recovery
    /// (the lift's).
    #[arg(long, value_delimiter = ',')]
    pub disable: Vec<String>,
    /// Switch on what a configuration file left off, by the same names (every one is on as
    /// shipped). `--disable` wins over it.
    #[arg(long, value_delimiter = ',')]
    pub enable: Vec<String>,
    /// Service prefix (default: one unique to this run).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Give up after this much wall-clock time, s.
    #[arg(long, default_value_t = 120.0)]
    pub wall_timeout_s: f64,
    /// With --scripted: do not start bdg-perception (by default it runs and the demo reports
    /// the object cloud it sees, though the scripted grasp does not use it).
    #[arg(long)]
    pub no_perception: bool,
    /// Vendor URDF for bdg-rt instead of the project's own model.
    #[arg(long)]
    pub urdf: Option<PathBuf>,
    /// Record the trial to this MCAP file (bdg-record starts first, finishes after the stack).
    #[arg(long, value_name = "FILE.mcap")]
    pub record: Option<PathBuf>,
    /// How the hands reach the stack: shm (the simulator publishes HandSense) or modbus
    /// (bdg-sim serves the RH56DFTP registers on loopback and bdg-hand-bridge drives them
    /// through the real protocol, as on the robot; wall clock only).
    #[arg(long, value_enum, default_value_t = modbus_hands::HandsMode::Shm)]
    pub hands: modbus_hands::HandsMode,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Commands::Demo(args) => demo::run(&args),
        Commands::Perceive(args) => perceive::run(&args),
        Commands::Bench(args) => bench::run(&args),
        Commands::BenchPeer(args) => bench::peer(&args),
        Commands::Record(args) => record::run(&args),
        Commands::Recover(args) => replay::recover(&args),
        Commands::Replay(args) => replay::run(&args),
        Commands::Show(args) => show::run(&args),
        Commands::Dataset(command) => dataset::run(&command),
        Commands::Train(args) => train::run(&args),
        Commands::Eval(args) => eval::run(&args),
        Commands::Up(args) => up::run(&args),
        Commands::Operator(args) => operator::run(&args),
    };
    match result {
        Ok(code) => code,
        Err(error) => {
            eprintln!("bdg: error: {error:#}");
            ExitCode::from(2)
        }
    }
}
