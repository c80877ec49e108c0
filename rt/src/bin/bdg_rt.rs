//! `bdg-rt`: the real-time executor process. Opens the executor's ports, applies the real-time
//! setup, then runs the 50 Hz loop on the wall clock or in lock-step with the simulator until
//! SIGINT/SIGTERM (or `--max-cycles`), and prints a one-line summary.

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::Parser;

use bdg_model::signal::install_stop_handler;
use bdg_model::RobotModel;
use bdg_rt::driver::{
    drive, pool_stats, use_pool_on_this_thread, CycleRunner, LockStepWait, LoopExit, Pacing,
    RtAllocator, RtFileConfig, RtPorts,
};
use bdg_rt::executor::Executor;
use shm_schema::ports::{open_node_with, SignalHandlingMode};
use shm_schema::{ExecutorState, ServiceNames};

/// Small blocks iceoryx2 allocates per publish come from a static pool on the loop's thread, so
/// the loop never enters malloc (see `bdg_rt::driver::alloc`).
#[global_allocator]
static ALLOCATOR: RtAllocator = RtAllocator::new(std::alloc::System);

/// The real-time executor of the bimanual grasp stack.
#[derive(Debug, Parser)]
#[command(name = "bdg-rt", version, about)]
struct Args {
    /// TOML with `[executor]` (bdg_rt::executor::ExecutorConfig) and `[rt]` (core,
    /// fifo_priority, lock_memory, prefault_stack_kib, lock_step_timeout_ms); other tables are
    /// ignored.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Run one cycle per robot-state event (simulator lock-step) instead of the wall clock.
    #[arg(long)]
    lock_step: bool,
    /// Pin the loop to this CPU core (overrides `[rt] core`).
    #[arg(long, value_name = "N")]
    core: Option<usize>,
    /// Service prefix (else $BDG_SERVICE_PREFIX, else "bdg").
    #[arg(long, value_name = "P")]
    prefix: Option<String>,
    /// Load the vendor URDF from this path instead of the project's own model.
    #[arg(long, value_name = "PATH")]
    urdf: Option<PathBuf>,
    /// Exit after this many cycles (tests).
    #[arg(long, value_name = "N")]
    max_cycles: Option<u64>,
}

fn main() -> Result<()> {
    let args = Args::parse();
    // iceoryx2 warnings are formatted and printed where they happen, possibly inside a cycle:
    // keep only errors unless IOX2_LOG_LEVEL asks for more.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);

    let config = match &args.config {
        Some(path) => RtFileConfig::load(path)?,
        None => RtFileConfig::default(),
    };
    let names = match &args.prefix {
        Some(prefix) => ServiceNames::new(prefix),
        None => ServiceNames::from_env(),
    }
    .context("invalid service prefix (letters, digits, '_', '-', '/'; at most 64)")?;
    let model = match &args.urdf {
        Some(path) => RobotModel::from_urdf_path(path)
            .with_context(|| format!("cannot load the URDF {}", path.display()))?,
        None => RobotModel::own().context("cannot build the robot model")?,
    };
    let executor = Executor::new(&model, config.executor).context("invalid executor config")?;

    // Our handler, not iceoryx2's: the loop checks one flag, and no library call swallows it.
    let stop = install_stop_handler().context("cannot install the SIGINT/SIGTERM handler")?;
    let node = open_node_with("bdg-rt", SignalHandlingMode::Disabled)?;
    let ports = RtPorts::open(&node, &names, args.lock_step)?;
    let period = Duration::try_from_secs_f64(config.executor.period_s)
        .context("executor period_s is not a valid duration")?;
    let lock_step = if args.lock_step {
        let timeout = Duration::from_millis(config.rt.lock_step_timeout_ms.max(1));
        // Not drained: a fresh listener holds only events sent after it existed, i.e. the
        // simulator's first state, which must be answered.
        Some(LockStepWait::open(&node, &names, timeout)?)
    } else {
        None
    };

    let mut setup = config.rt.setup();
    if args.core.is_some() {
        setup.core = args.core;
    }
    let report = setup.apply();
    for warning in &report.warnings {
        eprintln!("bdg-rt: warning: {warning}");
    }
    eprintln!(
        "bdg-rt: services under '{}', {}, {}",
        names.prefix(),
        if args.lock_step {
            "lock-step".to_string()
        } else {
            format!("wall clock {:.1} ms", config.executor.period_s * 1e3)
        },
        report.placement(),
    );

    let mut runner = CycleRunner::new(ports, executor, report.status_fields());
    // Created last, so the first deadline counts from now, not from before the setup.
    let mut pacing = match lock_step {
        Some(wait) => Pacing::LockStep(Box::new(wait)),
        None => Pacing::wall_clock(period),
    };
    runner.ports().update_connections()?;
    use_pool_on_this_thread(true);
    let exit = drive(&mut runner, &mut pacing, stop, args.max_cycles);
    use_pool_on_this_thread(false);

    for transition in runner.transitions() {
        let why = match transition.to {
            ExecutorState::Fault | ExecutorState::Failed => format!(" ({})", transition.reason),
            _ => String::new(),
        };
        eprintln!(
            "bdg-rt: cycle {}: {} -> {}{why}",
            transition.cycle,
            transition.from.name(),
            transition.to.name()
        );
    }
    let reason = match exit {
        LoopExit::Stopped => "stopped",
        LoopExit::MaxCycles => "max cycles",
    };
    let pool = pool_stats();
    // A closed stdout (the launcher gone) must not turn a clean stop into a panic.
    let _ = writeln!(
        std::io::stdout().lock(),
        "bdg-rt: {reason}: {}, {} small allocations from the pool ({} fell back to malloc)",
        runner.summary(),
        pool.served,
        pool.exhausted
    );
    Ok(())
}
