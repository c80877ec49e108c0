//! Checkpoints: the learned tensors as safetensors (`NAME.safetensors`, tensor names as the
//! network names them, f32, weights [in, out]) and everything needed to rebuild and judge the
//! network beside it as JSON (`NAME.json`: architecture, schedule, normalisation, how it was
//! trained — dataset hash, git revision, step, losses). Both are written atomically.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use candle_core::{Device, Tensor};
use serde::{Deserialize, Serialize};

use crate::config::{ModelConfig, TrainConfig};
use crate::error::InferenceError;
use crate::model::GraspModel;
use crate::normalise::Normalisation;

/// The JSON's `format`.
pub const CHECKPOINT_FORMAT: &str = "bdg grasp model v1";

/// How a checkpoint was made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainingRecord {
    /// The preset's name.
    pub preset: String,
    /// Its training settings.
    pub train: TrainConfig,
    /// The seed.
    pub seed: u64,
    /// Optimiser steps taken.
    pub step: usize,
    /// SHA-256 of the pairs file trained on.
    pub dataset_sha256: String,
    /// Pairs in it (train, validation).
    pub dataset_pairs: [usize; 2],
    /// `git describe` of the code that trained it.
    pub git_revision: String,
    /// Mean training loss over the last validation interval.
    pub train_loss: Option<f64>,
    /// Validation loss (held-out objects) at this step.
    pub validation_loss: Option<f64>,
    /// Wall time spent training, s.
    pub elapsed_s: f64,
}

/// The JSON beside the tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CheckpointMeta {
    /// [`CHECKPOINT_FORMAT`].
    pub format: String,
    /// The network.
    pub model: ModelConfig,
    /// Its normalisation.
    pub normalisation: Normalisation,
    /// How it was trained.
    pub training: TrainingRecord,
}

/// `NAME.json` beside `NAME.safetensors`.
pub fn meta_path(tensors: &Path) -> PathBuf {
    tensors.with_extension("json")
}

fn error(file: &Path, why: impl std::fmt::Display) -> InferenceError {
    InferenceError::Checkpoint {
        file: file.display().to_string(),
        why: why.to_string(),
    }
}

fn temporary(path: &Path) -> PathBuf {
    let mut name = path.as_os_str().to_owned();
    name.push(format!(".tmp-{}", std::process::id()));
    PathBuf::from(name)
}

/// Write named tensors atomically.
pub fn save_tensors(tensors: &HashMap<String, Tensor>, path: &Path) -> Result<(), InferenceError> {
    let tmp = temporary(path);
    candle_core::safetensors::save(tensors, &tmp).map_err(|e| error(path, e))?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        error(path, format!("cannot write it: {e}"))
    })
}

/// Write bytes atomically.
pub fn save_bytes(bytes: &[u8], path: &Path) -> Result<(), InferenceError> {
    let tmp = temporary(path);
    std::fs::write(&tmp, bytes)
        .and_then(|_| std::fs::rename(&tmp, path))
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            error(path, format!("cannot write it: {e}"))
        })
}

/// Save `model` and `record` as `path` (.safetensors) and its JSON.
pub fn save(
    model: &GraspModel,
    record: &TrainingRecord,
    path: &Path,
) -> Result<(), InferenceError> {
    let tensors: HashMap<String, Tensor> = model
        .params()
        .vars()
        .iter()
        .map(|(name, var)| (name.clone(), var.as_tensor().clone()))
        .collect();
    let meta = CheckpointMeta {
        format: CHECKPOINT_FORMAT.into(),
        model: model.config().clone(),
        normalisation: model.normalisation().clone(),
        training: record.clone(),
    };
    let json = serde_json::to_vec_pretty(&meta).map_err(|e| error(path, e))?;
    save_tensors(&tensors, path)?;
    save_bytes(&json, &meta_path(path))
}

/// Read the JSON of a checkpoint.
pub fn load_meta(path: &Path) -> Result<CheckpointMeta, InferenceError> {
    let json_path = meta_path(path);
    let text =
        std::fs::read(&json_path).map_err(|e| error(&json_path, format!("cannot read it: {e}")))?;
    let meta: CheckpointMeta = serde_json::from_slice(&text).map_err(|e| error(&json_path, e))?;
    if meta.format != CHECKPOINT_FORMAT {
        return Err(error(
            &json_path,
            format!(
                "format '{}', this build reads '{CHECKPOINT_FORMAT}'",
                meta.format
            ),
        ));
    }
    meta.model
        .validate()
        .and_then(|_| meta.normalisation.validate())
        .map_err(|e| error(&json_path, e))?;
    Ok(meta)
}

/// Load a checkpoint: the network rebuilt from its JSON, every tensor from the file (the file
/// must hold exactly the network's tensors, each of the right shape and finite).
pub fn load(path: &Path, device: &Device) -> Result<(GraspModel, TrainingRecord), InferenceError> {
    let meta = load_meta(path)?;
    let model = GraspModel::new(&meta.model, meta.normalisation.clone(), 0, device)
        .map_err(|e| error(path, e))?;
    let mut tensors = candle_core::safetensors::load(path, device).map_err(|e| error(path, e))?;
    model
        .params()
        .assign(|name| tensors.remove(name))
        .map_err(|e| error(path, e))?;
    if let Some(extra) = tensors.keys().next() {
        return Err(error(
            path,
            format!("holds a tensor the network has not: {extra}"),
        ));
    }
    for (name, var) in model.params().vars() {
        let values = var
            .as_tensor()
            .flatten_all()
            .and_then(|t| t.to_vec1::<f32>())
            .map_err(|e| error(path, e))?;
        if values.iter().any(|v| !v.is_finite()) {
            return Err(error(
                path,
                format!("tensor {name} holds a non-finite value"),
            ));
        }
    }
    Ok((model, meta.training))
}
