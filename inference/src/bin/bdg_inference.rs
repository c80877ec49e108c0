//! `bdg-inference`: the grasp synthesis process. Subscribes `ObjectCloud` and
//! `ExecutorStatus`; when the executor is Idle and a new cloud arrives, publishes one ranked
//! `GraspSet` in place in shared memory (`bdg_inference::serve`). A model that fails to load is
//! not fatal: every request is then answered with a set flagged invalid, so the executor and
//! the operator see why nothing moves. `--synthesis analytic` (or `[inference] synthesis`)
//! serves the baseline without DDPM instead, loading no model. Restarted after a crash it
//! re-attaches to its services and serves the next request.
//!
//! `--perception` runs `bdg-perception`'s loop (`bdg_perception::serve`) on a thread of its own
//! in the same process: the cloud is still published on its service, for the recorder and
//! replay, and read back by synthesis from there.
//!
//! Runs until SIGINT/SIGTERM and prints a one-line summary per loop.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use bdg_inference::checkpoint;
use bdg_inference::rank::Ranker;
use bdg_inference::serve::{run, shipped_model_path, Gate, ServeConfig, Synthesis, Synthesiser};
use bdg_model::sched::RtSetup;
use bdg_model::RobotModel;
use bdg_perception::serve::{serve as serve_perception, ServeOptions};
use bdg_perception::{Perception, PerceptionConfig};
use candle_core::Device;
use clap::Parser;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use shm_schema::ServiceNames;

/// The grasp synthesis process of the bimanual grasp stack.
#[derive(Debug, Parser)]
#[command(name = "bdg-inference", version, about)]
struct Args {
    /// TOML with an `[inference]` table (bdg_inference::serve::ServeConfig) and, for
    /// `--perception`, a `[perception]` table; other tables are ignored.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Service prefix (else $BDG_SERVICE_PREFIX, else "bdg").
    #[arg(long, value_name = "P")]
    prefix: Option<String>,
    /// Pin the process (synthesis, and perception unless --perception-core) to this core.
    #[arg(long, value_name = "N")]
    core: Option<usize>,
    /// What makes the candidates: ddpm (the learned model) or analytic (the baseline without
    /// DDPM: the analytic grasp of the cloud's geometry, hands open; no checkpoint is loaded);
    /// default: [inference] synthesis, else ddpm.
    #[arg(long, value_name = "ddpm|analytic")]
    synthesis: Option<Synthesis>,
    /// Checkpoint (NAME.safetensors with NAME.json beside it); default: [inference] model,
    /// else inference/models/cpu.safetensors of the checkout this binary was built in.
    #[arg(long, value_name = "FILE.safetensors")]
    model: Option<PathBuf>,
    /// Sampler: ddim-S (deterministic, S steps) or ddpm (ancestral); default ddim-20.
    #[arg(long, value_name = "S")]
    sampler: Option<String>,
    /// Candidates sampled and ranked per cloud, 1..=64 (the best 16 go into the set); default
    /// 16.
    #[arg(long, value_name = "K")]
    candidates: Option<usize>,
    /// Seed of the sampler's noise; default 0.
    #[arg(long, value_name = "N")]
    seed: Option<u64>,
    /// The robot model the ranking predicts the executor with: the vendor URDF, as bdg-rt
    /// --urdf (default: the project's own).
    #[arg(long, value_name = "PATH")]
    urdf: Option<PathBuf>,
    /// Run perception in this process too, on a thread of its own.
    #[arg(long)]
    perception: bool,
    /// candle's compute threads for synthesis. One: the process is pinned to one core, where a
    /// second worker would only spin waiting for the first.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(usize))]
    threads: usize,
    /// Pin the perception thread to this core (with --perception).
    #[arg(long, value_name = "N", requires = "perception")]
    perception_core: Option<usize>,
    /// How often to look for a new status, cloud or frame, ms.
    #[arg(long, value_name = "MS", default_value_t = 1.0)]
    poll_ms: f64,
}

/// The part of the stack's TOML this process reads.
#[derive(Debug, Default, Deserialize)]
struct FileConfig {
    #[serde(default)]
    inference: ServeConfig,
    #[serde(default)]
    perception: PerceptionConfig,
}

fn load_config(path: Option<&PathBuf>) -> Result<FileConfig> {
    let Some(path) = path else {
        return Ok(FileConfig::default());
    };
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the config {}", path.display()))?;
    toml::from_str(&text).with_context(|| {
        format!(
            "cannot parse [inference] / [perception] in {}",
            path.display()
        )
    })
}

/// Pin the calling thread, warning (not failing) when it cannot be.
fn pin(core: Option<usize>, what: &str) {
    let report = RtSetup {
        core,
        ..RtSetup::NONE
    }
    .apply();
    for warning in report.warnings {
        eprintln!("bdg-inference: warning: {what}: {warning}; running unpinned");
    }
}

/// The checkpoint of `config` (else the shipped one), warmed up; or why it did not load (not
/// fatal: every request is then answered flagged ModelUnavailable).
fn load_model(
    config: &ServeConfig,
    sampler: bdg_inference::Sampler,
    core: Option<usize>,
) -> std::result::Result<bdg_inference::GraspModel, String> {
    let model_path = config.model.clone().unwrap_or_else(shipped_model_path);
    match checkpoint::load(&model_path, &Device::Cpu) {
        Ok((model, record)) => {
            eprintln!(
                "bdg-inference: model {} (preset {}, step {}, {} points), sampler {sampler}, {} \
                 candidates, seed {}, core {}",
                model_path.display(),
                record.preset,
                record.step,
                model.config().encoder.points,
                config.candidates,
                config.seed,
                core.map_or("unpinned".to_string(), |core| core.to_string())
            );
            let started = Instant::now();
            match model.warm_up(config.candidates, sampler) {
                Ok(()) => eprintln!(
                    "bdg-inference: warmed up in {:.0} ms (one made-up cloud)",
                    started.elapsed().as_secs_f64() * 1e3
                ),
                Err(error) => eprintln!("bdg-inference: warning: warm-up failed: {error}"),
            }
            Ok(model)
        }
        Err(error) => {
            eprintln!(
                "bdg-inference: warning: no model ({error}); every request is answered with a \
                 grasp set flagged ModelUnavailable"
            );
            Err(error.to_string())
        }
    }
}

fn main() -> Result<()> {
    bdg_inference::runtime::keep_freed_memory();
    let args = Args::parse();
    bdg_inference::runtime::set_compute_threads(args.threads);
    let file = load_config(args.config.as_ref())?;
    let mut config = file.inference;
    if let Some(synthesis) = args.synthesis {
        config.synthesis = synthesis;
    }
    if let Some(model) = &args.model {
        config.model = Some(model.clone());
    }
    if let Some(sampler) = &args.sampler {
        config.sampler = sampler.clone();
    }
    if let Some(candidates) = args.candidates {
        config.candidates = candidates;
    }
    if let Some(seed) = args.seed {
        config.seed = seed;
    }
    config.validate().context("invalid [inference] config")?;
    let sampler = config.sampler()?;
    let names = match &args.prefix {
        Some(prefix) => ServiceNames::new(prefix),
        None => ServiceNames::from_env(),
    }
    .context("invalid service prefix (letters, digits, '_', '-', '/'; at most 64)")?;
    if !(args.poll_ms > 0.0 && args.poll_ms <= 1000.0) {
        bail!("--poll-ms {} is outside (0, 1000]", args.poll_ms);
    }
    let poll = Duration::from_secs_f64(args.poll_ms * 1e-3);
    let perception = if args.perception {
        Some(Perception::new(file.perception).context("invalid [perception] config")?)
    } else {
        None
    };
    let robot = match &args.urdf {
        Some(path) => RobotModel::from_urdf_path(path)?,
        None => RobotModel::own()?,
    };
    let ranker = Ranker::new(&robot, config.rank.clone()).context("invalid [inference.rank]")?;
    pin(args.core, "synthesis");

    let mut synthesiser = match config.synthesis {
        Synthesis::Ddpm => Synthesiser::new(
            load_model(&config, sampler, args.core),
            ranker,
            sampler,
            config.candidates,
            ChaCha8Rng::seed_from_u64(config.seed),
        )
        .with_refinement(config.refine.clone()),
        Synthesis::Analytic => {
            if config.model.is_some() {
                eprintln!(
                    "bdg-inference: warning: synthesis analytic loads no model: the checkpoint \
                     given is not used"
                );
            }
            eprintln!(
                "bdg-inference: synthesis analytic (without DDPM): one candidate per cloud, the \
                 analytic grasp of its geometry with both hands open; no model loaded; core {}",
                args.core
                    .map_or("unpinned".to_string(), |core| core.to_string())
            );
            Synthesiser::analytic(ranker)
        }
        Synthesis::SingleHandLeft | Synthesis::SingleHandRight => {
            let side = match config.synthesis.single_hand() {
                Some(side) => side,
                None => bail!("synthesis {} names no hand", config.synthesis),
            };
            if config.model.is_some() {
                eprintln!(
                    "bdg-inference: warning: synthesis {} loads no model: the checkpoint given \
                     is not used",
                    config.synthesis
                );
            }
            eprintln!(
                "bdg-inference: synthesis {} (the single-hand baseline): one candidate per \
                 cloud, the {side:?} hand pinching the top edge on its own side, thumb \
                 opposed; no model loaded, no bimanual ranking; core {}",
                config.synthesis,
                args.core
                    .map_or("unpinned".to_string(), |core| core.to_string())
            );
            Synthesiser::single_hand(ranker, side)
        }
    };
    let mut gate = Gate::new(config.max_status_age_ms, config.response_cycles);

    // Either loop ending (a signal, or an error) ends the other.
    let stop = Arc::new(AtomicBool::new(false));
    let perception_thread = match perception {
        Some(perception) => {
            let stop = stop.clone();
            let names = names.clone();
            let options = ServeOptions {
                poll,
                core: args.perception_core.or(args.core),
                ..ServeOptions::default()
            };
            let core = args.perception_core;
            let thread = std::thread::Builder::new()
                .name("perception".into())
                .spawn(move || {
                    if core.is_some() {
                        pin(core, "perception");
                    }
                    let result = serve_perception(&perception, &names, &options, &stop);
                    stop.store(true, Ordering::Relaxed);
                    result
                })
                .context("cannot start the perception thread")?;
            Some(thread)
        }
        None => None,
    };
    let served = run(&names, &mut synthesiser, &mut gate, poll, &stop);
    stop.store(true, Ordering::Relaxed);
    if let Some(thread) = perception_thread {
        match thread.join() {
            Ok(Ok((stopped, stats))) => {
                println!("bdg-perception: {}: {}", stopped.name(), stats.summary());
            }
            Ok(Err(error)) => eprintln!("bdg-inference: error: perception: {error}"),
            Err(_) => eprintln!("bdg-inference: error: the perception thread panicked"),
        }
    }
    let stats = served?;
    println!("bdg-inference: stopped: {}", stats.summary());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stack_toml_is_read_for_its_inference_and_perception_tables_only() {
        let text = "[launch]\nrt_core = 1\n[executor]\nhold_s = 2.0\n[inference]\n\
                    sampler = \"ddim-8\"\n[inference.rank]\npregrasp_backoff_m = 0.06\n\
                    [perception.downsample]\ntarget_points = 1024\n";
        let file: FileConfig = toml::from_str(text).expect("parses");
        assert_eq!(file.inference.sampler, "ddim-8");
        assert_eq!(file.inference.rank.pregrasp_backoff_m, 0.06);
        assert_eq!(file.perception.downsample.target_points, 1024);
        let file: FileConfig = toml::from_str("[rt]\nlock_memory = true\n").expect("parses");
        assert_eq!(file.inference, ServeConfig::default());
        assert!(toml::from_str::<FileConfig>("[inference]\nsampler_steps = 3\n").is_err());
    }
}
