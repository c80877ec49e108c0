//! The training pairs on disk: `pairs.safetensors` with `clouds` f32 [N, 2048, 3] (torso
//! frame, m), `joints` f32 [N, 26] and `joints_f64` f64 [N, 26] (the measured joints exactly;
//! rad, 26-DoF layout), `object_index` i64 [N] (into the objects list); and `pairs.json` beside
//! it (same stem): the objects (name, kind, split) and per pair the trial, object, split and
//! annotated cycle, and the trials skipped with why. Both are written atomically.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};
use serde::{Deserialize, Serialize};
use shm_schema::DOF;

use crate::error::DatasetError;
use crate::manifest::Split;

/// Points per cloud.
pub const CLOUD_POINTS: usize = 2048;
/// The index format this crate writes.
pub const PAIRS_VERSION: u64 = 1;

/// An object of the dataset.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ObjectEntry {
    /// Its name.
    pub name: String,
    /// Its kind.
    pub kind: String,
    /// Its split.
    pub split: Split,
}

/// One pair's description.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PairEntry {
    /// The trial it comes from.
    pub trial: String,
    /// The object.
    pub object: String,
    /// Index into the objects list (= `object_index` in the tensors).
    pub object_index: usize,
    /// The object's split.
    pub split: Split,
    /// The executor cycle its joints are from.
    pub annotation_cycle: u64,
    /// The trial's recording, relative to the manifest.
    pub file: String,
}

/// A kept trial that gave no pair, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SkippedTrial {
    /// The trial.
    pub trial: String,
    /// Why (the perception status and its message).
    pub reason: String,
}

/// `pairs.json`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PairsIndex {
    /// [`PAIRS_VERSION`].
    pub version: u64,
    /// Points per cloud.
    pub cloud_points: usize,
    /// Objects, train and test (the object-level split).
    pub objects: Vec<ObjectEntry>,
    /// Pairs in tensor order.
    pub pairs: Vec<PairEntry>,
    /// Kept trials without a pair.
    pub skipped: Vec<SkippedTrial>,
}

/// The pairs in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Pairs {
    /// The index.
    pub index: PairsIndex,
    /// [N · 2048 · 3], torso frame, m.
    pub clouds: Vec<f32>,
    /// [N · 26], rad.
    pub joints_rad: Vec<f64>,
}

/// `pairs.json` beside `tensors` (its stem, `.json`).
pub fn index_path(tensors: &Path) -> PathBuf {
    tensors.with_extension("json")
}

fn bytes_of<T: Copy, const N: usize>(values: &[T], to_le: impl Fn(T) -> [u8; N]) -> Vec<u8> {
    values.iter().flat_map(|v| to_le(*v)).collect()
}

fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), DatasetError> {
    let mut temporary = path.as_os_str().to_owned();
    temporary.push(format!(".tmp-{}", std::process::id()));
    let temporary = PathBuf::from(temporary);
    let written = (|| {
        use std::io::Write;
        let mut file = std::fs::File::create(&temporary)?;
        file.write_all(bytes)?;
        file.sync_all()?;
        std::fs::rename(&temporary, path)
    })();
    written.map_err(|error| {
        let _ = std::fs::remove_file(&temporary);
        DatasetError::at(path.display(), format!("cannot write it: {error}"))
    })
}

impl Pairs {
    /// Number of pairs.
    pub fn len(&self) -> usize {
        self.index.pairs.len()
    }

    /// No pairs.
    pub fn is_empty(&self) -> bool {
        self.index.pairs.is_empty()
    }

    /// Pair `n`'s cloud.
    pub fn cloud(&self, n: usize) -> &[f32] {
        let size = CLOUD_POINTS * 3;
        &self.clouds[n * size..(n + 1) * size]
    }

    /// Pair `n`'s joints.
    pub fn joints(&self, n: usize) -> &[f64] {
        &self.joints_rad[n * DOF..(n + 1) * DOF]
    }

    /// Write `tensors` and its index.
    pub fn save(&self, tensors: &Path) -> Result<(), DatasetError> {
        let name = tensors.display().to_string();
        let n = self.len();
        if self.clouds.len() != n * CLOUD_POINTS * 3 || self.joints_rad.len() != n * DOF {
            return Err(DatasetError::at(
                &name,
                "not saved: tensor sizes do not match the pairs",
            ));
        }
        let joints_f32: Vec<f32> = self.joints_rad.iter().map(|&q| q as f32).collect();
        let object_index: Vec<i64> = self
            .index
            .pairs
            .iter()
            .map(|p| p.object_index as i64)
            .collect();
        let clouds = bytes_of(&self.clouds, f32::to_le_bytes);
        let joints = bytes_of(&joints_f32, f32::to_le_bytes);
        let joints_f64 = bytes_of(&self.joints_rad, f64::to_le_bytes);
        let objects = bytes_of(&object_index, i64::to_le_bytes);
        let view = |dtype, shape: Vec<usize>, data| {
            TensorView::new(dtype, shape, data)
                .map_err(|error| DatasetError::at(&name, format!("cannot build a tensor: {error}")))
        };
        let tensors_list = vec![
            (
                "clouds",
                view(Dtype::F32, vec![n, CLOUD_POINTS, 3], &clouds[..])?,
            ),
            ("joints", view(Dtype::F32, vec![n, DOF], &joints[..])?),
            (
                "joints_f64",
                view(Dtype::F64, vec![n, DOF], &joints_f64[..])?,
            ),
            ("object_index", view(Dtype::I64, vec![n], &objects[..])?),
        ];
        let metadata: HashMap<String, String> = [
            ("format".to_string(), "bdg pairs v1".to_string()),
            ("frame".to_string(), "torso_link".to_string()),
        ]
        .into_iter()
        .collect();
        let bytes = safetensors::serialize(tensors_list, Some(metadata))
            .map_err(|error| DatasetError::at(&name, format!("cannot encode it: {error}")))?;
        let index = serde_json::to_vec_pretty(&self.index).map_err(|error| {
            DatasetError::at(&name, format!("cannot encode the index: {error}"))
        })?;
        write_atomically(tensors, &bytes)?;
        write_atomically(&index_path(tensors), &index)
    }

    /// Read `tensors` and its index, checking that they agree.
    pub fn load(tensors: &Path) -> Result<Self, DatasetError> {
        let name = tensors.display().to_string();
        let index_file = index_path(tensors);
        let index_name = index_file.display().to_string();
        let index_text = std::fs::read(&index_file)
            .map_err(|error| DatasetError::at(&index_name, format!("cannot read it: {error}")))?;
        let index: PairsIndex = serde_json::from_slice(&index_text)
            .map_err(|error| DatasetError::at(&index_name, format!("{error}")))?;
        let bytes = std::fs::read(tensors)
            .map_err(|error| DatasetError::at(&name, format!("cannot read it: {error}")))?;
        let file = SafeTensors::deserialize(&bytes).map_err(|error| {
            DatasetError::at(&name, format!("is not a safetensors file: {error}"))
        })?;
        let n = index.pairs.len();
        let tensor = |key: &str, dtype: Dtype, shape: &[usize]| {
            let view = file
                .tensor(key)
                .map_err(|error| DatasetError::at(&name, format!("tensor {key}: {error}")))?;
            if view.dtype() != dtype || view.shape() != shape {
                return Err(DatasetError::at(
                    &name,
                    format!(
                        "tensor {key} is {:?} {:?}, expected {dtype:?} {shape:?} ({n} pairs in {index_name})",
                        view.dtype(),
                        view.shape()
                    ),
                ));
            }
            Ok(view.data().to_vec())
        };
        let clouds = tensor("clouds", Dtype::F32, &[n, CLOUD_POINTS, 3])?
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        let joints_rad = tensor("joints_f64", Dtype::F64, &[n, DOF])?
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
            .collect();
        let objects: Vec<i64> = tensor("object_index", Dtype::I64, &[n])?
            .chunks_exact(8)
            .map(|b| i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]))
            .collect();
        tensor("joints", Dtype::F32, &[n, DOF])?;
        for (k, (pair, object)) in index.pairs.iter().zip(&objects).enumerate() {
            if pair.object_index as i64 != *object || pair.object_index >= index.objects.len() {
                return Err(DatasetError::at(
                    &name,
                    format!("pair {k}: object_index {object} does not match {index_name}"),
                ));
            }
        }
        Ok(Pairs {
            index,
            clouds,
            joints_rad,
        })
    }
}
