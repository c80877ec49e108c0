//! PointNet++ (single-scale grouping): each set-abstraction level gathers, for every
//! farthest-point centre, the points of its ball (a gather, so gradients reach the shared
//! MLP), expresses them relative to the centre in units of the ball radius, runs the shared
//! MLP and max-pools per centre; a global layer over the last centres (with their absolute
//! positions) max-pools to the code.

use candle_core::{Device, Tensor};
use rand_chacha::ChaCha8Rng;

use crate::config::EncoderConfig;
use crate::error::InferenceError;
use crate::index::CloudIndex;
use crate::layers::{Params, ReluMlp};
use crate::ops::gather_sub_relu;

/// The encoder's layers.
#[derive(Debug, Clone)]
pub struct Encoder {
    config: EncoderConfig,
    /// Ball radii in normalised units.
    radii: Vec<f32>,
    levels: Vec<ReluMlp>,
    global: ReluMlp,
}

impl Encoder {
    /// New layers for `config`; `cloud_scale_m` converts radii to the encoder's units.
    pub fn new(
        config: &EncoderConfig,
        cloud_scale_m: f32,
        params: &mut Params,
        rng: &mut ChaCha8Rng,
        device: &Device,
    ) -> Result<Self, InferenceError> {
        let mut levels = Vec::with_capacity(config.levels.len());
        let mut features = 0;
        for (index, level) in config.levels.iter().enumerate() {
            levels.push(ReluMlp::new(
                params,
                &format!("encoder.sa{index}"),
                3 + features,
                &level.mlp,
                rng,
                device,
            )?);
            features = *level.mlp.last().unwrap_or(&0);
        }
        let global = ReluMlp::new(
            params,
            "encoder.global",
            3 + features,
            &config.global_mlp,
            rng,
            device,
        )?;
        Ok(Encoder {
            config: config.clone(),
            radii: config
                .levels
                .iter()
                .map(|l| l.radius_m / cloud_scale_m)
                .collect(),
            levels,
            global,
        })
    }

    /// Codes [B, code] of `B` clouds: `xyz` [B·N, 3] in normalised units, each cloud's
    /// indices computed on the same points (in metres: the radii are in metres there).
    pub fn forward(&self, xyz: &Tensor, indices: &[&CloudIndex]) -> Result<Tensor, InferenceError> {
        let batch = indices.len();
        let device = xyz.device();
        let mut points = xyz.clone();
        let mut features: Option<Tensor> = None;
        let mut per_cloud = self.config.points;
        for (level, ((mlp, cfg), radius)) in self
            .levels
            .iter()
            .zip(&self.config.levels)
            .zip(&self.radii)
            .enumerate()
        {
            let (centres, neighbours) = (cfg.centres, cfg.neighbours);
            let mut centre_rows = Vec::with_capacity(batch * centres);
            let mut group_rows = Vec::with_capacity(batch * centres * neighbours);
            for (b, index) in indices.iter().enumerate() {
                let offset = (b * per_cloud) as u32;
                let level_index = &index.levels[level];
                centre_rows.extend(level_index.centres.iter().map(|&i| i + offset));
                group_rows.extend(level_index.groups.iter().map(|&i| i + offset));
            }
            let centre_rows = Tensor::from_vec(centre_rows, batch * centres, device)?;
            let group_rows = Tensor::from_vec(group_rows, batch * centres * neighbours, device)?;
            let centre_xyz = points.index_select(&centre_rows, 0)?;
            // The first layer over [(p − c)/r, f] is W_x·p/r + W_f·f + b − W_x·c/r: its
            // matmuls run once per point and once per centre, and the gather picks rows of
            // their result (same weights, the same function as gathering first).
            let first = mlp.first().ok_or_else(|| {
                InferenceError::Config(format!("set abstraction {level} has no layer"))
            })?;
            let scale = 1.0 / *radius as f64;
            let weight_xyz = first.weight.narrow(0, 0, 3)?;
            let mut point_term = points.affine(scale, 0.0)?.matmul(&weight_xyz)?;
            if let Some(f) = &features {
                let weight_features = first.weight.narrow(0, 3, f.dim(1)?)?;
                point_term = (point_term + f.matmul(&weight_features)?)?;
            }
            if let Some(bias) = &first.bias {
                point_term = point_term.broadcast_add(bias)?;
            }
            let centre_term = centre_xyz.affine(scale, 0.0)?.matmul(&weight_xyz)?;
            let first_out = gather_sub_relu(&point_term, &centre_term, &group_rows)?;
            let pooled = mlp.forward_after_first_pooled(&first_out, batch * centres)?;
            points = centre_xyz;
            features = Some(pooled);
            per_cloud = centres;
        }
        let last = match features {
            Some(f) => Tensor::cat(&[&points, &f], 1)?,
            None => points,
        };
        self.global.forward_pooled(&last, batch)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ModelConfig;
    use rand::{Rng, SeedableRng};

    /// The set abstraction as written in the paper — gather, subtract the centre, concatenate
    /// the features, the whole shared MLP, max-pool — to check the first layer applied before
    /// the gather computes the same function.
    fn gather_first(encoder: &Encoder, xyz: &Tensor, indices: &[&CloudIndex]) -> Tensor {
        let batch = indices.len();
        let mut points = xyz.clone();
        let mut features: Option<Tensor> = None;
        let mut per_cloud = encoder.config.points;
        for (level, cfg) in encoder.config.levels.iter().enumerate() {
            let (mut centre_rows, mut group_rows) = (Vec::new(), Vec::new());
            for (b, index) in indices.iter().enumerate() {
                let offset = (b * per_cloud) as u32;
                centre_rows.extend(index.levels[level].centres.iter().map(|&i| i + offset));
                group_rows.extend(index.levels[level].groups.iter().map(|&i| i + offset));
            }
            let rows = batch * cfg.centres;
            let centre_rows = Tensor::new(centre_rows, xyz.device()).expect("rows");
            let group_rows = Tensor::new(group_rows, xyz.device()).expect("rows");
            let centre_xyz = points.index_select(&centre_rows, 0).expect("centres");
            let relative = points
                .index_select(&group_rows, 0)
                .and_then(|g| g.reshape((rows, cfg.neighbours, 3)))
                .and_then(|g| g.broadcast_sub(&centre_xyz.reshape((rows, 1, 3))?))
                .and_then(|g| g.affine(1.0 / encoder.radii[level] as f64, 0.0))
                .and_then(|g| g.reshape((rows * cfg.neighbours, 3)))
                .expect("relative");
            let input = match &features {
                Some(f) => {
                    Tensor::cat(&[&relative, &f.index_select(&group_rows, 0).expect("f")], 1)
                        .expect("cat")
                }
                None => relative,
            };
            let out = encoder.levels[level].forward(&input).expect("mlp");
            let width = out.dim(1).expect("width");
            features = Some(
                out.reshape((rows, cfg.neighbours, width))
                    .and_then(|o| o.max(1))
                    .expect("pool"),
            );
            points = centre_xyz;
            per_cloud = cfg.centres;
        }
        let last = Tensor::cat(&[&points, &features.expect("features")], 1).expect("cat");
        let out = encoder.global.forward(&last).expect("global");
        let width = out.dim(1).expect("width");
        out.reshape((batch, per_cloud, width))
            .and_then(|o| o.max(1))
            .expect("pool")
    }

    #[test]
    fn the_first_layer_before_the_gather_is_the_same_function() {
        let config = ModelConfig::tiny().encoder;
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let mut params = Params::default();
        let encoder =
            Encoder::new(&config, 1.0, &mut params, &mut rng, &Device::Cpu).expect("encoder");
        // Two clouds, so that the per-cloud row offsets are exercised too.
        let clouds: Vec<Vec<[f32; 3]>> = (0..2)
            .map(|c| {
                (0..config.points)
                    .map(|_| {
                        [
                            0.3 * c as f32 + rng.random_range(-0.2..0.2),
                            rng.random_range(-0.2..0.2),
                            rng.random_range(0.0..0.3),
                        ]
                    })
                    .collect()
            })
            .collect();
        let indices: Vec<CloudIndex> = clouds
            .iter()
            .map(|c| CloudIndex::compute(c, &config))
            .collect();
        let flat: Vec<f32> = clouds.iter().flatten().flatten().copied().collect();
        let xyz = Tensor::from_vec(flat, (2 * config.points, 3), &Device::Cpu).expect("xyz");
        let refs: Vec<&CloudIndex> = indices.iter().collect();
        let fused = encoder.forward(&xyz, &refs).expect("forward");
        let reference = gather_first(&encoder, &xyz, &refs);
        let difference = (&fused - &reference)
            .and_then(|d| d.abs())
            .and_then(|d| d.flatten_all())
            .and_then(|d| d.max(0))
            .and_then(|d| d.to_scalar::<f32>())
            .expect("difference");
        let scale = reference
            .abs()
            .and_then(|d| d.flatten_all())
            .and_then(|d| d.max(0))
            .and_then(|d| d.to_scalar::<f32>())
            .expect("scale");
        assert!(scale > 1e-3, "a code of zeros checks nothing");
        assert!(
            difference <= 1e-5 * scale.max(1.0),
            "{difference} of {scale}"
        );
    }
}
