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
            let grouped =
                points
                    .index_select(&group_rows, 0)?
                    .reshape((batch * centres, neighbours, 3))?;
            let relative = grouped
                .broadcast_sub(&centre_xyz.reshape((batch * centres, 1, 3))?)?
                .affine(1.0 / *radius as f64, 0.0)?
                .reshape((batch * centres * neighbours, 3))?;
            let input = match &features {
                Some(f) => Tensor::cat(&[&relative, &f.index_select(&group_rows, 0)?], 1)?,
                None => relative,
            };
            let out = mlp.forward(&input)?;
            let width = out.dim(1)?;
            let pooled = out.reshape((batch * centres, neighbours, width))?.max(1)?;
            points = centre_xyz;
            features = Some(pooled);
            per_cloud = centres;
        }
        let last = match features {
            Some(f) => Tensor::cat(&[&points, &f], 1)?,
            None => points,
        };
        let out = self.global.forward(&last)?;
        let width = out.dim(1)?;
        Ok(out.reshape((batch, per_cloud, width))?.max(1)?)
    }
}
