//! `bdg dataset merge`: shards generated apart (`--shard I/N`, e.g. by a Slurm array or a
//! Kubernetes indexed Job) joined into one dataset folder, identical to an unsharded run: the
//! same manifest (sorted by trial id) and the same trial files.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::error::DatasetError;
use crate::generate::UNITS_DONE_FILE;
use crate::manifest::Manifest;

/// What a merge did.
#[derive(Clone, Debug, PartialEq)]
pub struct MergeReport {
    /// The merged manifest.
    pub manifest: PathBuf,
    /// Trials in it.
    pub trials: usize,
    /// Trial files copied.
    pub files: usize,
}

/// Join the dataset folders `parts` into `out` (created; it must not hold a manifest yet).
/// The parts must come from the same generation (seed, objects, plan) and hold disjoint units.
pub fn merge(parts: &[PathBuf], out: &Path) -> Result<MergeReport, DatasetError> {
    let Some(first_part) = parts.first() else {
        return Err(DatasetError::at(
            out.display(),
            "nothing to merge: no part given",
        ));
    };
    let out_manifest = Manifest::path_in(out);
    if out_manifest.exists() {
        return Err(DatasetError::at(
            out_manifest.display(),
            "already exists: merge into a new folder",
        ));
    }
    let first = Manifest::load(&Manifest::path_in(first_part))?;
    let mut merged = Manifest::new(first.seed, &first.objects_file, &first.generator);
    let mut ids = BTreeSet::new();
    let mut units = BTreeSet::new();
    let mut copies = Vec::new();
    for part in parts {
        let path = Manifest::path_in(part);
        let manifest = Manifest::load(&path)?;
        if (manifest.seed, &manifest.objects_file, &manifest.generator)
            != (first.seed, &first.objects_file, &first.generator)
        {
            return Err(DatasetError::at(
                path.display(),
                format!(
                    "is from another generation (seed {}, {}, {}) than {} (seed {}, {}, {})",
                    manifest.seed,
                    manifest.objects_file,
                    manifest.generator,
                    Manifest::path_in(first_part).display(),
                    first.seed,
                    first.objects_file,
                    first.generator
                ),
            ));
        }
        let done = part.join(UNITS_DONE_FILE);
        if let Ok(text) = std::fs::read_to_string(&done) {
            units.extend(text.lines().map(str::to_string));
        }
        for trial in manifest.trials {
            if !ids.insert(trial.id.clone()) {
                return Err(DatasetError::at(
                    path.display(),
                    format!("trial {} is in another part too: shards overlap", trial.id),
                ));
            }
            if let Some(file) = &trial.file {
                copies.push((part.join(file), out.join(file)));
            }
            merged.trials.push(trial);
        }
    }
    merged.trials.sort_by(|a, b| a.id.cmp(&b.id));
    for (from, to) in &copies {
        if let Some(folder) = to.parent() {
            std::fs::create_dir_all(folder).map_err(|error| {
                DatasetError::at(folder.display(), format!("cannot create it: {error}"))
            })?;
        }
        std::fs::copy(from, to).map_err(|error| {
            DatasetError::at(from.display(), format!("cannot copy it: {error}"))
        })?;
    }
    let done: String = units.iter().map(|unit| format!("{unit}\n")).collect();
    let done_path = out.join(UNITS_DONE_FILE);
    std::fs::write(&done_path, done).map_err(|error| {
        DatasetError::at(done_path.display(), format!("cannot write it: {error}"))
    })?;
    merged.save(&out_manifest)?;
    Ok(MergeReport {
        manifest: out_manifest,
        trials: merged.trials.len(),
        files: copies.len(),
    })
}
