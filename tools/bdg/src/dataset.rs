//! `bdg dataset`: the grasp dataset (crate `bdg_dataset`). `generate` and `merge` make one
//! (`crate::dataset_generate`), `build` turns a dataset folder's
//! kept trials into training pairs, `import-avp` brings Unitree teleoperation episodes into a
//! dataset folder in the same trial format, `show` counts and draws what is there.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Result};
use bdg_dataset::avp::{import, ImportOptions};
use bdg_dataset::build::build;
use bdg_dataset::manifest::{Manifest, Split};
use bdg_dataset::pairs::Pairs;
use bdg_dataset::show::{contact_sheet, counts, counts_table};
use clap::Subcommand;
use shm_schema::Intrinsics;

/// `bdg dataset …`.
#[derive(Subcommand, Debug, Clone)]
pub enum DatasetCommand {
    /// Demonstrations over the object catalogue (the scripted demonstrator, in lock-step in
    /// this process): every kept trial recorded, a manifest of every trial, a report per object.
    Generate(crate::dataset_generate::GenerateArgs),
    /// Join shards generated with `--shard I/N` into one dataset folder.
    Merge(crate::dataset_generate::MergeArgs),
    /// Every kept trial of DIR/manifest.json → one pair (object cloud of its first frame, 26
    /// joints at the annotated cycle): pairs.safetensors and pairs.json.
    Build(BuildArgs),
    /// Import Unitree avp_teleoperate / xr_teleoperate episodes (episode_NNNN/ folders with
    /// data.json, colors/, depths/) into a dataset folder as trials.
    ImportAvp(ImportAvpArgs),
    /// Trials, kept trials and pairs per object and split; a contact sheet of first frames,
    /// masks and annotated palms.
    Show(ShowArgs),
}

/// Options of `bdg dataset build`.
#[derive(clap::Args, Debug, Clone)]
pub struct BuildArgs {
    /// The dataset folder (holds manifest.json).
    pub dir: PathBuf,
    /// The pairs file (default DIR/pairs.safetensors); its index goes beside it as .json.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

/// Options of `bdg dataset import-avp`.
#[derive(clap::Args, Debug, Clone)]
pub struct ImportAvpArgs {
    /// An episode folder, or a folder of episode_NNNN folders.
    pub dir: PathBuf,
    /// The dataset folder to add the trials to (created if needed).
    #[arg(long, value_name = "DATASET")]
    pub out: PathBuf,
    /// The object the episodes handle.
    #[arg(long, default_value = "teleop_object")]
    pub object: String,
    /// Its kind (box, ball, …).
    #[arg(long, default_value = "unknown")]
    pub kind: String,
    /// Its split: train or test.
    #[arg(long, default_value = "train")]
    pub split: String,
    /// Camera intrinsics fx,fy,cx,cy in px (default: the simulator's D435i, 615,615,320,240).
    #[arg(long, value_delimiter = ',', num_args = 4, value_name = "FX,FY,CX,CY")]
    pub intrinsics: Option<Vec<f64>>,
    /// The item (`idx`) that is the grasp (default: the first with the hands most closed).
    #[arg(long, value_name = "IDX")]
    pub grasp_idx: Option<u64>,
}

/// Options of `bdg dataset show`.
#[derive(clap::Args, Debug, Clone)]
pub struct ShowArgs {
    /// The dataset folder.
    pub dir: PathBuf,
    /// Write the contact sheet of the pairs here.
    #[arg(long, value_name = "FILE.png")]
    pub png: Option<PathBuf>,
}

/// Run one `bdg dataset` command.
pub fn run(command: &DatasetCommand) -> Result<ExitCode> {
    match command {
        DatasetCommand::Generate(args) => crate::dataset_generate::run_generate(args),
        DatasetCommand::Merge(args) => crate::dataset_generate::run_merge(args),
        DatasetCommand::Build(args) => {
            let out = args
                .out
                .clone()
                .unwrap_or_else(|| args.dir.join("pairs.safetensors"));
            let show_progress = std::io::IsTerminal::is_terminal(&std::io::stderr());
            let report = build(&args.dir, &out, show_progress)?;
            println!("bdg dataset build: {report}; wrote {}", out.display());
            Ok(ExitCode::SUCCESS)
        }
        DatasetCommand::ImportAvp(args) => {
            let split = match args.split.as_str() {
                "train" => Split::Train,
                "test" => Split::Test,
                other => bail!("--split {other:?}: expected train or test"),
            };
            let intrinsics = match args.intrinsics.as_deref() {
                None => None,
                Some(&[fx, fy, cx, cy]) => {
                    if ![fx, fy, cx, cy].iter().all(|v| v.is_finite()) || fx <= 0.0 || fy <= 0.0 {
                        bail!("--intrinsics: fx, fy must be positive and all four finite");
                    }
                    Some(Intrinsics { fx, fy, cx, cy })
                }
                Some(other) => bail!("--intrinsics has {} values, expected 4", other.len()),
            };
            let options = ImportOptions {
                object: args.object.clone(),
                kind: args.kind.clone(),
                split,
                intrinsics,
                grasp_idx: args.grasp_idx,
            };
            let report = import(&args.dir, &args.out, &options)?;
            println!(
                "bdg dataset import-avp: {} episodes → {} ({})",
                report.trials.len(),
                Manifest::path_in(&args.out).display(),
                report.trials.join(", ")
            );
            Ok(ExitCode::SUCCESS)
        }
        DatasetCommand::Show(args) => {
            let manifest = Manifest::load(&Manifest::path_in(&args.dir))?;
            let pairs_path = args.dir.join("pairs.safetensors");
            let pairs = if pairs_path.exists() {
                Some(Pairs::load(&pairs_path)?)
            } else {
                None
            };
            println!(
                "bdg dataset {}: {} trials, generator {:?}, seed {}{}",
                args.dir.display(),
                manifest.trials.len(),
                manifest.generator,
                manifest.seed,
                if pairs.is_none() {
                    " (no pairs.safetensors: run bdg dataset build)"
                } else {
                    ""
                }
            );
            print!("{}", counts_table(&counts(&manifest, pairs.as_ref())));
            if let Some(png) = &args.png {
                let Some(pairs) = &pairs else {
                    bail!(
                        "{}: no pairs.safetensors to draw: run bdg dataset build first",
                        args.dir.display()
                    );
                };
                let order = contact_sheet(&args.dir, pairs, png)?;
                println!(
                    "wrote {} ({} tiles, row by row: {})",
                    png.display(),
                    order.len(),
                    order.join(", ")
                );
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
