//! `bdg bench`: the latency and jitter report (`bdg_benches::run`), and the hidden
//! `bdg bench-peer` the harness re-executes as the other process of a measurement.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{Context, Result};
use bdg_benches::{BenchConfig, PeerLauncher};

use crate::bench_stack::DemoStacks;
use crate::supervisor::binary_dir;

/// Options of `bdg bench`.
#[derive(clap::Args, Debug, Clone)]
pub struct BenchArgs {
    /// Few samples (seconds, for CI): checks the harness works, the numbers mean nothing.
    #[arg(long)]
    pub quick: bool,
    /// Folder for report.md, latency.png, lateness.png and raw/.
    #[arg(long, value_name = "DIR", default_value = "target/bench-report")]
    pub out: PathBuf,
    /// Wall-clock period of the bdg-rt / cyclictest lateness runs, µs (the stack runs 20000;
    /// 1000 gets 10⁴ cycles in 10 s with the same driver).
    #[arg(long, value_name = "US")]
    pub period_us: Option<u64>,
    /// Lateness cycles per tool and load condition (default 10000; quick 300).
    #[arg(long, value_name = "N")]
    pub cycles: Option<u64>,
    /// Alternating bdg-rt / cyclictest rounds the lateness cycles are split over (default 4;
    /// quick 1): more rounds spread a slow stretch of the machine over both tools.
    #[arg(long, value_name = "N")]
    pub lateness_rounds: Option<usize>,
    /// Measured messages per IPC variant (default 10000; quick 200).
    #[arg(long, value_name = "N")]
    pub samples: Option<usize>,
    /// Measured lock-step steps through bdg-rt (default 10000; quick 300).
    #[arg(long, value_name = "N")]
    pub steps: Option<usize>,
    /// Core of the measured side (default: the last core).
    #[arg(long, value_name = "N")]
    pub rt_core: Option<usize>,
    /// Core of the peers and the load (default: the first core).
    #[arg(long, value_name = "N")]
    pub other_core: Option<usize>,
    /// SCHED_FIFO priority of the real-time sides, when permitted.
    #[arg(long, value_name = "P", default_value_t = 80)]
    pub priority: i32,
    /// Leave out the cyclictest column even when it is installed.
    #[arg(long)]
    pub no_cyclictest: bool,
    /// Runs of the real-time `bdg demo --scripted` under CPU and disk load (default 20; quick
    /// 0). Uses config/bdg.toml: run from the repository root.
    #[arg(long, value_name = "N")]
    pub demo_runs: Option<usize>,
    /// 20 ms cycles per condition of the lateness rows without / with bdg-record (default
    /// 1500; quick 150).
    #[arg(long, value_name = "N")]
    pub record_cycles: Option<u64>,
    /// Run those demos through every scene (`*.toml`) in this folder in turn, e.g.
    /// `tools/sim/scenes` with `--demo-runs 14`: each scene once under load.
    #[arg(long, value_name = "DIR")]
    pub demo_scenes: Option<PathBuf>,
    /// Frame → first arm command requests per pipeline shape (two processes, and bdg-inference
    /// --perception), each after a warm-up one: fresh frame, new grasp set, new plan (default
    /// 20; quick 2; 0 skips the section).
    #[arg(long, value_name = "N")]
    pub grasp_runs: Option<usize>,
    /// The learned pipeline's checkpoint for those requests (default: as `bdg demo`).
    #[arg(long, value_name = "FILE.safetensors")]
    pub grasp_model: Option<PathBuf>,
    /// Their sampler, ddim-S or ddpm (default: `[inference] sampler`, DDIM-20).
    #[arg(long, value_name = "S")]
    pub grasp_sampler: Option<String>,
    /// Their stack configuration (default: config/bdg.toml as shipped, built into bdg).
    #[arg(long, value_name = "FILE")]
    pub grasp_config: Option<PathBuf>,
}

/// Options of the hidden `bdg bench-peer`: a role and its key=value arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct BenchPeerArgs {
    /// Role and arguments, as the harness passes them.
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub words: Vec<String>,
}

/// Run the bench; exit 1 when a measurement failed (the report still says which).
pub fn run(args: &BenchArgs) -> Result<ExitCode> {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let exe = std::env::current_exe().context("cannot locate the bdg executable")?;
    let launcher = PeerLauncher {
        program: exe,
        leading_args: vec!["bench-peer".to_string()],
    };
    let mut config = BenchConfig::new(args.quick, args.out.clone(), launcher);
    if let Some(period_us) = args.period_us {
        anyhow::ensure!(period_us >= 100, "--period-us must be at least 100");
        config.period_us = period_us;
    }
    if let Some(cycles) = args.cycles {
        config.lateness_cycles = cycles.max(1);
    }
    if let Some(rounds) = args.lateness_rounds {
        config.lateness_rounds = rounds.max(1);
    }
    if let Some(samples) = args.samples {
        config.ipc_samples = samples.max(1);
    }
    if let Some(steps) = args.steps {
        config.e2e_steps = steps.max(1);
    }
    if args.rt_core.is_some() {
        config.rt_core = args.rt_core;
    }
    if args.other_core.is_some() {
        config.other_core = args.other_core;
    }
    anyhow::ensure!(
        (1..=99).contains(&args.priority),
        "--priority must be 1..=99"
    );
    config.fifo_priority = args.priority;
    if let Some(runs) = args.demo_runs {
        config.demo_runs = runs;
    }
    if let Some(dir) = &args.demo_scenes {
        let entries = std::fs::read_dir(dir)
            .with_context(|| format!("--demo-scenes {}: cannot list it", dir.display()))?;
        let mut scenes: Vec<PathBuf> = entries
            .filter_map(|entry| entry.ok().map(|entry| entry.path()))
            .filter(|path| path.extension().is_some_and(|ext| ext == "toml"))
            .collect();
        scenes.sort();
        anyhow::ensure!(
            !scenes.is_empty(),
            "--demo-scenes {}: no .toml scene in it",
            dir.display()
        );
        config.demo_scenes = scenes;
    }
    if args.no_cyclictest {
        config.cyclictest = None;
    }
    if let Some(cycles) = args.record_cycles {
        config.record_cycles = cycles.max(1);
    }
    if let Some(runs) = args.grasp_runs {
        config.grasp_runs = runs;
    }
    if config.grasp_runs > 0 {
        // Checked before anything is measured: a missing model is one line, not a late failure.
        let stacks = DemoStacks::new(
            args.grasp_config.as_deref(),
            args.grasp_model.as_deref(),
            args.grasp_sampler.clone(),
        )?;
        config.grasp_stacks = Some(Arc::new(stacks));
    }
    let found = |name: &str| -> Result<Option<std::path::PathBuf>> {
        let path = binary_dir()?.join(name);
        Ok(path.is_file().then_some(path))
    };
    config.bdg_rt = found("bdg-rt")?;
    config.bdg_sim = found("bdg-sim")?;
    config.bdg_record = found("bdg-record")?;
    config.command_line = std::iter::once("bdg".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ");

    let outputs = bdg_benches::run(&config).context("the bench could not run")?;
    if let Some(table) = &outputs.grasp_table {
        println!(
            "bdg bench: frame → first arm command (target ≤ {:.0} ms):\n{table}",
            bdg_benches::grasp_latency::TARGET_MS
        );
    }
    println!("bdg bench: wrote {}", outputs.report.display());
    for figure in &outputs.figures {
        println!("bdg bench: wrote {}", figure.display());
    }
    if outputs.failures.is_empty() {
        Ok(ExitCode::SUCCESS)
    } else {
        for failure in &outputs.failures {
            eprintln!("bdg bench: failed: {failure}");
        }
        Ok(ExitCode::from(1))
    }
}

/// The peer side of a measurement.
pub fn peer(args: &BenchPeerArgs) -> Result<ExitCode> {
    // iceoryx2 warnings would land in the middle of a measurement's output.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    bdg_benches::peer_main(&args.words).context("bench peer")?;
    Ok(ExitCode::SUCCESS)
}
