//! `bdg train`: train the grasp model (`bdg_inference`) on a dataset's pairs — a progress bar,
//! train and validation (held-out objects) loss, a loss curve (CSV and PNG), resumable
//! checkpoints (safetensors + JSON) in one folder.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use bdg_dataset::manifest::Split;
use bdg_dataset::pairs::Pairs;
use bdg_inference::checkpoint::{self, TrainingRecord};
use bdg_inference::{Preset, Trainer, TrainingSet};
use candle_core::Device;
use sha2::{Digest, Sha256};
use shm_schema::DOF;

use crate::train_plot::plot_losses;

/// Options of `bdg train`.
#[derive(clap::Args, Debug, Clone)]
pub struct TrainArgs {
    /// `cpu` (this machine, within the hour), `paper` (the paper's settings, for a GPU build
    /// with `--features cuda`), or a TOML file holding a whole preset.
    #[arg(long, default_value = "cpu")]
    pub config: String,
    /// The pairs (`bdg dataset build`).
    #[arg(long, default_value = "dataset/pairs.safetensors")]
    pub pairs: PathBuf,
    /// The run folder: model.safetensors + model.json, train-state.safetensors, loss.csv,
    /// loss.png. A folder holding a run of the same preset and dataset is resumed.
    #[arg(long, default_value = "runs/train")]
    pub out: PathBuf,
    /// Seed of the weights and of every draw.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Override the preset's step count.
    #[arg(long)]
    pub steps: Option<usize>,
    /// Stop (with a checkpoint) after this much wall time, even before the last step.
    #[arg(long)]
    pub max_minutes: Option<f64>,
    /// `cpu`, or `cuda` (a build with `--features cuda`).
    #[arg(long, default_value = "cpu")]
    pub device: String,
    /// candle's CPU threads (default: the cores this process may run on). Its workers wait by
    /// spinning, so on a machine busy with other work 1 is faster.
    #[arg(long)]
    pub threads: Option<usize>,
}

fn training_set(pairs: &Pairs) -> TrainingSet {
    let mut set = TrainingSet::default();
    for n in 0..pairs.len() {
        set.clouds.push(
            pairs
                .cloud(n)
                .chunks_exact(3)
                .map(|p| [p[0], p[1], p[2]])
                .collect(),
        );
        let mut joints = [0.0; DOF];
        joints.copy_from_slice(pairs.joints(n));
        set.joints.push(joints);
        set.train.push(pairs.index.pairs[n].split == Split::Train);
    }
    set
}

/// `git describe` of the working directory (where a user runs `bdg train`), else of the
/// executable's folder, else "unknown".
fn git_revision() -> String {
    let exe_dir = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(Path::to_path_buf));
    let describe = |dir: &Path| {
        std::process::Command::new("git")
            .arg("-C")
            .arg(dir)
            .args(["describe", "--always", "--dirty"])
            .output()
            .ok()
            .filter(|out| out.status.success())
            .map(|out| String::from_utf8_lossy(&out.stdout).trim().to_string())
    };
    std::iter::once(PathBuf::from("."))
        .chain(exe_dir)
        .find_map(|dir| describe(&dir))
        .unwrap_or_else(|| "unknown".into())
}

fn device(name: &str) -> Result<Device> {
    match name {
        "cpu" => Ok(Device::Cpu),
        "cuda" => Device::new_cuda(0)
            .context("--device cuda needs a build with --features cuda and a GPU"),
        other => bail!("--device {other}: use cpu or cuda"),
    }
}

/// One line of loss.csv.
struct LossRow {
    step: usize,
    train: f64,
    validation: Option<f64>,
    elapsed_s: f64,
}

fn read_losses(path: &Path) -> Vec<LossRow> {
    let Ok(text) = std::fs::read_to_string(path) else {
        return Vec::new();
    };
    text.lines()
        .skip(1)
        .filter_map(|line| {
            let fields: Vec<&str> = line.split(',').collect();
            Some(LossRow {
                step: fields.first()?.parse().ok()?,
                train: fields.get(1)?.parse().ok()?,
                validation: fields.get(2).and_then(|v| v.parse().ok()),
                elapsed_s: fields.get(3)?.parse().ok()?,
            })
        })
        .collect()
}

fn write_losses(path: &Path, rows: &[LossRow]) -> Result<()> {
    let mut text = String::from("step,train_loss,validation_loss,elapsed_s\n");
    for row in rows {
        let validation = row
            .validation
            .map(|v| format!("{v:.6}"))
            .unwrap_or_default();
        text.push_str(&format!(
            "{},{:.6},{},{:.1}\n",
            row.step, row.train, validation, row.elapsed_s
        ));
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Run `bdg train`.
pub fn run(args: &TrainArgs) -> Result<ExitCode> {
    bdg_inference::runtime::keep_freed_memory();
    let threads = args.threads.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    if threads == 0 {
        bail!("--threads must be at least 1");
    }
    bdg_inference::runtime::set_compute_threads(threads);
    let mut preset = Preset::named_or_file(&args.config)?;
    if let Some(steps) = args.steps {
        if steps == 0 {
            bail!("--steps must be at least 1");
        }
        preset.train.steps = steps;
    }
    let device = device(&args.device)?;
    let bytes = std::fs::read(&args.pairs).with_context(|| {
        format!(
            "cannot read {} (run `bdg dataset build`)",
            args.pairs.display()
        )
    })?;
    let dataset_sha256 = format!("{:x}", Sha256::digest(&bytes));
    drop(bytes);
    let pairs = Pairs::load(&args.pairs)?;
    let set = training_set(&pairs);
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let model_path = args.out.join("model.safetensors");
    let state_path = args.out.join("train-state.safetensors");
    let csv_path = args.out.join("loss.csv");
    let png_path = args.out.join("loss.png");

    let (mut trainer, mut losses, elapsed_before) = if checkpoint::meta_path(&model_path).exists() {
        let (model, record) = checkpoint::load(&model_path, &device)?;
        if record.dataset_sha256 != dataset_sha256
            || record.preset != preset.name
            || record.seed != args.seed
        {
            bail!(
                "{} holds a run of preset {}, seed {}, dataset {}…: train into a new --out folder",
                args.out.display(),
                record.preset,
                record.seed,
                &record.dataset_sha256[..12.min(record.dataset_sha256.len())]
            );
        }
        let trainer = Trainer::resume(model, &record, &preset, &set, &state_path)?;
        eprintln!(
            "bdg train: resuming {} at step {}",
            args.out.display(),
            record.step
        );
        (trainer, read_losses(&csv_path), record.elapsed_s)
    } else {
        (
            Trainer::new(&preset, &set, args.seed, &device)?,
            Vec::new(),
            0.0,
        )
    };
    let [train_pairs, validation_pairs] = trainer.pairs();
    eprintln!(
        "bdg train: preset {} — {} learned values; {} training pairs ({} views each), {} \
         validation pairs (held-out objects); batch {} × {} draws, {} steps, lr {}, {threads} \
         thread(s)",
        preset.name,
        trainer.model().params().count(),
        train_pairs,
        preset.train.views_per_cloud,
        validation_pairs,
        preset.train.batch,
        preset.train.draws_per_cloud,
        preset.train.steps,
        preset.train.learning_rate
    );
    let started = Instant::now();
    let deadline_s = args.max_minutes.map(|m| m * 60.0);
    let bar = indicatif::ProgressBar::new(preset.train.steps as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} steps {msg} [{elapsed_precise} < {eta_precise}]",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar.set_position(trainer.step() as u64);
    let mut interval_sum = 0.0;
    let mut interval_count = 0usize;
    let mut last_train = losses.last().map(|r| r.train);
    let mut last_validation = losses.last().and_then(|r| r.validation);
    let save = |trainer: &Trainer,
                train: Option<f64>,
                validation: Option<f64>,
                elapsed: f64|
     -> Result<()> {
        let record = TrainingRecord {
            preset: preset.name.clone(),
            train: preset.train.clone(),
            seed: args.seed,
            step: trainer.step(),
            dataset_sha256: dataset_sha256.clone(),
            dataset_pairs: trainer.pairs(),
            git_revision: git_revision(),
            train_loss: train,
            validation_loss: validation,
            elapsed_s: elapsed,
        };
        trainer.save_state(&state_path)?;
        checkpoint::save(trainer.model(), &record, &model_path)?;
        Ok(())
    };
    let mut stopped_early = false;
    while !trainer.finished() {
        let loss = trainer.train_step()?;
        interval_sum += loss;
        interval_count += 1;
        let step = trainer.step();
        bar.set_position(step as u64);
        bar.set_message(format!("loss {loss:.4}"));
        let elapsed = elapsed_before + started.elapsed().as_secs_f64();
        let out_of_time = deadline_s.is_some_and(|d| started.elapsed().as_secs_f64() >= d);
        let last = trainer.finished() || out_of_time;
        if step % preset.train.validate_every == 0 || last {
            let validation = trainer.validation_loss()?;
            let train = interval_sum / interval_count.max(1) as f64;
            interval_sum = 0.0;
            interval_count = 0;
            last_train = Some(train);
            last_validation = validation;
            losses.push(LossRow {
                step,
                train,
                validation,
                elapsed_s: elapsed,
            });
            let line = format!(
                "step {step}: train loss {train:.4}, validation loss {} ({elapsed:.0} s)",
                validation
                    .map(|v| format!("{v:.4}"))
                    .unwrap_or_else(|| "—".into())
            );
            // A hidden bar (stderr not a terminal: a log file) prints nothing itself.
            if bar.is_hidden() {
                eprintln!("{line}");
            } else {
                bar.println(line);
            }
            write_losses(&csv_path, &losses)?;
        }
        if step % preset.train.checkpoint_every == 0 || last {
            save(&trainer, last_train, last_validation, elapsed)?;
            let points: Vec<(usize, f64, Option<f64>)> = losses
                .iter()
                .map(|r| (r.step, r.train, r.validation))
                .collect();
            plot_losses(
                &png_path,
                &format!("bdg train --config {}", preset.name),
                &points,
            )?;
        }
        if out_of_time && !trainer.finished() {
            stopped_early = true;
            break;
        }
    }
    bar.finish_and_clear();
    let total = elapsed_before + started.elapsed().as_secs_f64();
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "bdg train: {} at step {}/{} after {:.1} min: train loss {}, validation loss {}{}",
        model_path.display(),
        trainer.step(),
        preset.train.steps,
        total / 60.0,
        last_train
            .map(|v| format!("{v:.4}"))
            .unwrap_or_else(|| "—".into()),
        last_validation
            .map(|v| format!("{v:.4}"))
            .unwrap_or_else(|| "—".into()),
        if stopped_early {
            " (stopped by --max-minutes; run again to resume)"
        } else {
            ""
        }
    )?;
    Ok(ExitCode::SUCCESS)
}
