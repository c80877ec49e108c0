//! `bdg dataset generate` and `bdg dataset merge`: the scripted demonstrator over the object
//! catalogue into a dataset folder, and shards joined into one.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{bail, Context, Result};
use bdg_dataset::generate::{generate, GenerateSettings, Plan};
use bdg_dataset::merge::merge;
use bdg_model::signal::install_stop_handler;
use bdg_sim::catalogue::Catalogue;
use indicatif::{ProgressBar, ProgressStyle};

use crate::config::{StackConfig, SHIPPED_CONFIG_TOML};

/// The shipped catalogue, built into `bdg` so that it runs from any directory.
const SHIPPED_CATALOGUE_TOML: &str = include_str!("../../../objects/catalogue.toml");
/// How the manifest names the shipped catalogue.
const SHIPPED_CATALOGUE_NAME: &str = "objects/catalogue.toml (built in)";

/// Options of `bdg dataset generate`.
#[derive(clap::Args, Debug, Clone)]
pub struct GenerateArgs {
    /// The dataset folder (created; a run into a folder that already holds one resumes it).
    #[arg(long, value_name = "DIR", default_value = "dataset")]
    pub out: PathBuf,
    /// The object catalogue (default: objects/catalogue.toml as shipped, built in).
    #[arg(long, value_name = "FILE")]
    pub objects: Option<PathBuf>,
    /// Plan for up to this many kept grasps: objects × placements × --per-placement ≥ N
    /// (at least 6 placements per object). Fewer are kept where a placement has fewer
    /// distinct successful grasps (1.5 per placement on average at 2): the default (7
    /// placements per object, 462 at most) keeps about the paper's 353; `--grasps 2700`
    /// keeps about 2000.
    #[arg(long, default_value_t = 440)]
    pub grasps: usize,
    /// Distinct grasps kept per placement at most.
    #[arg(long, default_value_t = 2)]
    pub per_placement: usize,
    /// Worker threads (default: the cores available).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Seed of the placements.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Three objects of different kinds, two placements each, one grasp per placement.
    #[arg(long)]
    pub quick: bool,
    /// Generate only part I of N (0-based), e.g. `--shard 3/8` in a batch array; join the parts
    /// with `bdg dataset merge`.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// Stack configuration whose `[executor]` runs the trials (default: config/bdg.toml as
    /// shipped).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

/// Options of `bdg dataset merge`.
#[derive(clap::Args, Debug, Clone)]
pub struct MergeArgs {
    /// The shards' dataset folders.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// The merged dataset folder (must not hold a manifest yet).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// `I/N` → (I, N) with I < N.
pub(crate) fn parse_shard(text: &str) -> Result<(usize, usize)> {
    let parsed = text
        .split_once('/')
        .and_then(|(i, n)| Some((i.trim().parse().ok()?, n.trim().parse().ok()?)));
    match parsed {
        Some((index, count)) if count > 0 && index < count => Ok((index, count)),
        _ => bail!("--shard {text:?}: expected I/N with 0 <= I < N, e.g. 0/4"),
    }
}

/// The catalogue in `path`, or the shipped one (built in), with the name to report it by.
pub(crate) fn load_catalogue(path: Option<&Path>) -> Result<(Catalogue, String)> {
    match path {
        Some(path) => Ok((Catalogue::load(path)?, path.display().to_string())),
        None => {
            let base = std::env::current_dir().context("no working directory")?;
            let catalogue =
                Catalogue::from_toml_str(SHIPPED_CATALOGUE_TOML, SHIPPED_CATALOGUE_NAME, &base)?;
            Ok((catalogue, SHIPPED_CATALOGUE_NAME.to_string()))
        }
    }
}

/// Run `bdg dataset generate`.
pub fn run_generate(args: &GenerateArgs) -> Result<ExitCode> {
    let (catalogue, objects_file) = load_catalogue(args.objects.as_deref())?;
    let (config, _) = StackConfig::load(args.config.as_deref())?;
    let config_toml = match &args.config {
        Some(path) => std::fs::read_to_string(path)
            .with_context(|| format!("cannot read {}", path.display()))?,
        None => SHIPPED_CONFIG_TOML.to_string(),
    };
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    let jobs = args.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if jobs == 0 {
        bail!("--jobs 0: at least one worker is needed");
    }
    let settings = GenerateSettings {
        catalogue,
        objects_file,
        target_grasps: args.grasps,
        grasps_per_placement: args.per_placement,
        seed: args.seed,
        jobs,
        shard,
        quick: args.quick,
        executor: config.executor,
        config_toml: Some(config_toml),
        out_dir: args.out.clone(),
    };
    let plan = Plan::new(&settings)?;
    println!(
        "bdg dataset generate: {} → {} ({} workers{})",
        plan.generator(args.quick),
        args.out.display(),
        jobs,
        shard.map_or(String::new(), |(i, n)| format!(", shard {i}/{n}"))
    );
    let stop = install_stop_handler().context("cannot install the SIGINT/SIGTERM handler")?;
    let bar = ProgressBar::new(0);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} placements, ETA {eta} — {msg}",
        )
        .context("progress bar template")?
        .progress_chars("=> "),
    );
    let started = std::time::Instant::now();
    let report = generate(&settings, stop, |done, total, object, kept, tried| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
        bar.set_message(format!("{object}: {kept} kept of {tried} tried"));
    })?;
    bar.finish_and_clear();
    let table = report.markdown();
    let report_path = args.out.join("report.md");
    std::fs::write(&report_path, &table)
        .with_context(|| format!("cannot write {}", report_path.display()))?;
    print!("{table}");
    let kept: usize = report.per_object.values().map(|y| y.grasps).sum();
    let trials: usize = report.per_object.values().map(|y| y.trials).sum();
    println!(
        "bdg dataset generate: {kept} grasps kept of {trials} trials ({} placements run now, {} resumed, {} proposals unreachable, {} not run as too like a kept grasp) in {:.0} s; {} and {}",
        report.units_run,
        report.units_resumed,
        report.unreachable,
        report.similar,
        started.elapsed().as_secs_f64(),
        report.manifest.display(),
        report_path.display()
    );
    if stop.load(std::sync::atomic::Ordering::Relaxed) {
        println!("bdg dataset generate: stopped; run the same command again to resume");
        return Ok(ExitCode::from(130));
    }
    Ok(ExitCode::SUCCESS)
}

/// Run `bdg dataset merge`.
pub fn run_merge(args: &MergeArgs) -> Result<ExitCode> {
    let report = merge(&args.parts, &args.out)?;
    println!(
        "bdg dataset merge: {} trials ({} recordings) from {} parts → {}",
        report.trials,
        report.files,
        args.parts.len(),
        report.manifest.display()
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_are_i_of_n() {
        assert_eq!(parse_shard("0/4").ok(), Some((0, 4)));
        assert_eq!(parse_shard("3/4").ok(), Some((3, 4)));
        for bad in ["4/4", "1/0", "x/2", "2", "-1/3"] {
            assert!(parse_shard(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_built_in_catalogue_loads() {
        let (catalogue, name) = load_catalogue(None).expect("loads");
        assert_eq!(name, SHIPPED_CATALOGUE_NAME);
        assert_eq!(catalogue.objects().len(), 33);
    }
}
