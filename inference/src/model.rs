//! The grasp model: encoder + denoiser + schedule + normalisation, and what is done with it —
//! prepare a cloud, encode it, sample K candidates (ancestral or DDIM), compute the training
//! loss.

use candle_core::{DType, Device, Tensor};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shm_schema::DOF;

use crate::clip::clip_to_joint_limits;
use crate::config::ModelConfig;
use crate::denoiser::Denoiser;
use crate::encoder::Encoder;
use crate::error::InferenceError;
use crate::index::CloudIndex;
use crate::layers::Params;
use crate::normalise::{resample, Normalisation, GEOMETRY_FEATURES};
use crate::schedule::NoiseSchedule;

/// Fewest points a served cloud may have: below it the object is barely seen and the
/// encoder would be fed one point repeated.
pub const MIN_CLOUD_POINTS: usize = 128;

/// A cloud ready for the encoder.
#[derive(Debug, Clone)]
pub struct PreparedCloud {
    /// The encoder's points, normalised, [N·3].
    pub points_unit: Vec<f32>,
    /// Its indices.
    pub index: CloudIndex,
    /// Centroid and half-extent, normalised.
    pub geometry: [f32; GEOMETRY_FEATURES],
}

/// How candidates are denoised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Sampler {
    /// Ancestral DDPM over every step (stochastic).
    Ancestral,
    /// Deterministic DDIM (η = 0) over this many evenly spaced steps.
    Ddim(usize),
}

impl std::str::FromStr for Sampler {
    type Err = InferenceError;
    fn from_str(text: &str) -> Result<Self, Self::Err> {
        if text == "ddpm" || text == "ancestral" {
            return Ok(Sampler::Ancestral);
        }
        text.strip_prefix("ddim")
            .and_then(|n| n.trim_start_matches(['-', ':']).parse::<usize>().ok())
            .filter(|&n| n > 0)
            .map(Sampler::Ddim)
            .ok_or_else(|| {
                InferenceError::Config(format!(
                    "sampler '{text}': use ddpm (ancestral, every step) or ddim-S (S ≥ 1 steps)"
                ))
            })
    }
}

impl std::fmt::Display for Sampler {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Sampler::Ancestral => write!(f, "ddpm"),
            Sampler::Ddim(steps) => write!(f, "ddim-{steps}"),
        }
    }
}

/// One sampled candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The joints, rad: clipped to the joint limits when `invalid` is None, as sampled
    /// otherwise.
    pub joints_rad: [f64; DOF],
    /// Values the clip changed.
    pub clipped: usize,
    /// Why the candidate is invalid (a non-finite value), if it is.
    pub invalid: Option<String>,
}

/// Independent standard normal values (Box–Muller on a seeded generator).
pub fn standard_normals(count: usize, rng: &mut impl Rng) -> Vec<f32> {
    let mut out = Vec::with_capacity(count + 1);
    while out.len() < count {
        let u1: f64 = rng.random_range(f64::MIN_POSITIVE..1.0);
        let u2: f64 = rng.random();
        let r = (-2.0 * u1.ln()).sqrt();
        let angle = std::f64::consts::TAU * u2;
        out.push((r * angle.cos()) as f32);
        out.push((r * angle.sin()) as f32);
    }
    out.truncate(count);
    out
}

/// The network and what it needs to run.
#[derive(Debug)]
pub struct GraspModel {
    config: ModelConfig,
    normalisation: Normalisation,
    schedule: NoiseSchedule,
    params: Params,
    encoder: Encoder,
    denoiser: Denoiser,
    device: Device,
}

impl GraspModel {
    /// A new network with weights drawn from `seed`.
    pub fn new(
        config: &ModelConfig,
        normalisation: Normalisation,
        seed: u64,
        device: &Device,
    ) -> Result<Self, InferenceError> {
        config.validate()?;
        normalisation.validate()?;
        let schedule = NoiseSchedule::linear(
            config.diffusion.steps,
            config.diffusion.beta_start,
            config.diffusion.beta_end,
        )
        .map_err(|error| InferenceError::Config(error.to_string()))?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut params = Params::default();
        let encoder = Encoder::new(
            &config.encoder,
            normalisation.cloud_scale_m,
            &mut params,
            &mut rng,
            device,
        )?;
        let denoiser = Denoiser::new(
            &config.denoiser,
            config.code_width() + GEOMETRY_FEATURES,
            config.diffusion.steps,
            &mut params,
            &mut rng,
            device,
        )?;
        Ok(GraspModel {
            config: config.clone(),
            normalisation,
            schedule,
            params,
            encoder,
            denoiser,
            device: device.clone(),
        })
    }

    /// Its shape.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// Its normalisation.
    pub fn normalisation(&self) -> &Normalisation {
        &self.normalisation
    }

    /// Its schedule.
    pub fn schedule(&self) -> &NoiseSchedule {
        &self.schedule
    }

    /// Its learned tensors.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Width of the condition the denoiser takes (code + geometry features).
    pub fn condition_width(&self) -> usize {
        self.config.code_width() + GEOMETRY_FEATURES
    }

    /// Its device.
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Check, resample and index a cloud (torso frame, m). `rng` picks the subset when the
    /// cloud has another number of points than the encoder takes.
    pub fn prepare(
        &self,
        points_in_torso: &[[f32; 3]],
        rng: &mut impl Rng,
    ) -> Result<PreparedCloud, InferenceError> {
        if points_in_torso.len() < MIN_CLOUD_POINTS {
            return Err(InferenceError::Cloud(format!(
                "{} points, fewer than the {MIN_CLOUD_POINTS} the encoder needs",
                points_in_torso.len()
            )));
        }
        if let Some(index) = points_in_torso
            .iter()
            .position(|p| !p.iter().all(|v| v.is_finite()))
        {
            return Err(InferenceError::Cloud(format!(
                "point {index} is not finite: {:?}",
                points_in_torso[index]
            )));
        }
        let points = resample(points_in_torso, self.config.encoder.points, rng);
        let index = CloudIndex::compute(&points, &self.config.encoder);
        let points_unit = points
            .iter()
            .flat_map(|p| self.normalisation.point(p))
            .collect();
        Ok(PreparedCloud {
            points_unit,
            index,
            geometry: self.normalisation.geometry(&points),
        })
    }

    /// Conditions [B, code + 6]: the codes beside the geometry features.
    pub fn condition(&self, clouds: &[&PreparedCloud]) -> Result<Tensor, InferenceError> {
        let n = self.config.encoder.points;
        let mut xyz = Vec::with_capacity(clouds.len() * n * 3);
        let mut geometry = Vec::with_capacity(clouds.len() * GEOMETRY_FEATURES);
        for cloud in clouds {
            xyz.extend_from_slice(&cloud.points_unit);
            geometry.extend_from_slice(&cloud.geometry);
        }
        let xyz = Tensor::from_vec(xyz, (clouds.len() * n, 3), &self.device)?;
        let geometry = Tensor::from_vec(geometry, (clouds.len(), GEOMETRY_FEATURES), &self.device)?;
        let indices: Vec<&CloudIndex> = clouds.iter().map(|c| &c.index).collect();
        let code = self.encoder.forward(&xyz, &indices)?;
        Ok(Tensor::cat(&[&code, &geometry], 1)?)
    }

    /// The ε-prediction loss of one batch: for each cloud, `draws` (t, ε) pairs on its clean
    /// joints `x0_unit` (normalised, one row per cloud).
    pub fn loss(
        &self,
        clouds: &[&PreparedCloud],
        x0_unit: &[[f32; DOF]],
        draws: usize,
        rng: &mut impl Rng,
    ) -> Result<Tensor, InferenceError> {
        let condition = self.condition(clouds)?;
        self.loss_conditioned(&condition, x0_unit, draws, rng)
    }

    /// The loss for given conditions [B, width] (the diffusion alone; [`GraspModel::loss`]
    /// puts the encoder in front).
    pub fn loss_conditioned(
        &self,
        condition: &Tensor,
        x0_unit: &[[f32; DOF]],
        draws: usize,
        rng: &mut impl Rng,
    ) -> Result<Tensor, InferenceError> {
        let rows = x0_unit.len() * draws;
        let condition_term = self.denoiser.condition_term(condition)?;
        let repeat: Vec<u32> = (0..rows).map(|r| (r / draws) as u32).collect();
        let condition_term =
            condition_term.index_select(&Tensor::from_vec(repeat, rows, &self.device)?, 0)?;
        let steps = self.schedule.steps();
        let t: Vec<u32> = (0..rows)
            .map(|_| rng.random_range(0..steps) as u32)
            .collect();
        let noise = standard_normals(rows * DOF, rng);
        let mut noisy = Vec::with_capacity(rows * DOF);
        for (row, &step) in t.iter().enumerate() {
            let alpha_bar = self.schedule.alpha_cumprod(step as usize);
            let (a, b) = (alpha_bar.sqrt() as f32, (1.0 - alpha_bar).sqrt() as f32);
            let clean = &x0_unit[row / draws];
            for j in 0..DOF {
                noisy.push(a * clean[j] + b * noise[row * DOF + j]);
            }
        }
        let noisy = Tensor::from_vec(noisy, (rows, DOF), &self.device)?;
        let noise = Tensor::from_vec(noise, (rows, DOF), &self.device)?;
        let time_term = self
            .denoiser
            .time_term(&Tensor::from_vec(t, rows, &self.device)?)?;
        let predicted = self.denoiser.forward(&noisy, &condition_term, &time_term)?;
        Ok(candle_nn::loss::mse(&predicted, &noise)?)
    }

    /// `k` candidates for one cloud, encoded once, denoised together; each clipped to the
    /// joint limits, or marked invalid when a value is not finite.
    pub fn sample(
        &self,
        cloud: &PreparedCloud,
        k: usize,
        sampler: Sampler,
        rng: &mut impl Rng,
    ) -> Result<Vec<Sample>, InferenceError> {
        let unit = self.sample_unit(cloud, k, sampler, rng)?;
        Ok(unit
            .chunks(DOF)
            .map(|row| {
                let mut joints = self.normalisation.joints_from_unit(row);
                match clip_to_joint_limits(&mut joints) {
                    Ok(clipped) => Sample {
                        joints_rad: joints,
                        clipped,
                        invalid: None,
                    },
                    Err(error) => Sample {
                        joints_rad: joints,
                        clipped: 0,
                        invalid: Some(error.to_string()),
                    },
                }
            })
            .collect())
    }

    /// Run the whole path once on a made-up cloud (a sphere at the training clouds' centre),
    /// so that the first real request does not pay for the heap's first growth and the
    /// compute threads' start: a served process calls it after loading. The result is
    /// discarded.
    pub fn warm_up(&self, k: usize, sampler: Sampler) -> Result<(), InferenceError> {
        let centre = self.normalisation.cloud_centre_m;
        let radius = 0.5 * self.normalisation.cloud_scale_m;
        let n = self.config.encoder.points.max(MIN_CLOUD_POINTS);
        let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
        let cloud: Vec<[f32; 3]> = (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
                let ring = (1.0 - z * z).sqrt();
                let angle = golden * i as f32;
                [
                    centre[0] + radius * ring * angle.cos(),
                    centre[1] + radius * ring * angle.sin(),
                    centre[2] + radius * z,
                ]
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let prepared = self.prepare(&cloud, &mut rng)?;
        self.sample(&prepared, k, sampler, &mut rng)?;
        Ok(())
    }

    /// `k` denoised vectors in normalised units, [k·26].
    pub fn sample_unit(
        &self,
        cloud: &PreparedCloud,
        k: usize,
        sampler: Sampler,
        rng: &mut impl Rng,
    ) -> Result<Vec<f32>, InferenceError> {
        let condition = self.condition(&[cloud])?;
        self.sample_conditioned(&condition, k, sampler, rng)
    }

    /// `k` denoised vectors for one condition [1, width] (the part of sampling after the
    /// encoder; tests of the diffusion alone call it with conditions of their own).
    pub fn sample_conditioned(
        &self,
        condition: &Tensor,
        k: usize,
        sampler: Sampler,
        rng: &mut impl Rng,
    ) -> Result<Vec<f32>, InferenceError> {
        if k == 0 {
            return Ok(Vec::new());
        }
        let condition_term = self.denoiser.condition_term(condition)?;
        let steps = self.schedule.steps();
        let mut x = Tensor::from_vec(standard_normals(k * DOF, rng), (k, DOF), &self.device)?;
        let timesteps: Vec<usize> = match sampler {
            Sampler::Ancestral => (0..steps).rev().collect(),
            Sampler::Ddim(count) => {
                let count = count.min(steps);
                (0..count)
                    .rev()
                    .map(|i| ((i + 1) * steps).div_ceil(count) - 1)
                    .collect()
            }
        };
        // Every step's condition + time + bias term in one matmul, before the loop.
        let rows: Vec<u32> = timesteps.iter().map(|&t| t as u32).collect();
        let terms = self.denoiser.fixed_terms(
            &condition_term,
            &self
                .denoiser
                .time_term(&Tensor::from_vec(rows, timesteps.len(), &self.device)?)?,
        )?;
        if let (Sampler::Ddim(_), Some(&first)) = (sampler, timesteps.first()) {
            // The paper's schedule ends at ᾱ_T ≈ 0.13, not at pure noise: x_T still holds
            // √ᾱ_T ≈ 0.37 of the clean sample. The ancestral sampler's injected noise
            // absorbs the mismatch of starting from N(0, I); the deterministic DDIM path keeps
            // it and pulls every sample toward the data mean. So the start is moved to
            // q(x_T | x̂_0) with the network's own first estimate: x_T ← √ᾱ_T x̂_0 + √(1−ᾱ_T) z,
            // the same z (one extra network evaluation, still deterministic).
            let eps = self
                .denoiser
                .forward_from_terms(&x, &terms.narrow(0, 0, 1)?)?;
            let alpha_bar = self.schedule.alpha_cumprod(first);
            let x0 = ((&x - (&eps * (1.0 - alpha_bar).sqrt())?)? * (1.0 / alpha_bar.sqrt()))?;
            x = ((x0 * alpha_bar.sqrt())? + (&x * (1.0 - alpha_bar).sqrt())?)?;
        }
        for (position, &t) in timesteps.iter().enumerate() {
            let eps = self
                .denoiser
                .forward_from_terms(&x, &terms.narrow(0, position, 1)?)?;
            let alpha_bar = self.schedule.alpha_cumprod(t);
            // Each update is x·a + ε̂·b with scalars a, b of the schedule.
            let (a, b) = match sampler {
                Sampler::Ancestral => {
                    let beta = self.schedule.beta(t);
                    let scale = 1.0 / (1.0 - beta).sqrt();
                    (scale, -scale * beta / (1.0 - alpha_bar).sqrt())
                }
                Sampler::Ddim(_) => {
                    // x̂_0 = (x − √(1−ᾱ) ε̂)/√ᾱ; x' = √ᾱ' x̂_0 + √(1−ᾱ') ε̂.
                    let previous = timesteps
                        .get(position + 1)
                        .map(|&p| self.schedule.alpha_cumprod(p))
                        .unwrap_or(1.0);
                    let ratio = (previous / alpha_bar).sqrt();
                    (
                        ratio,
                        (1.0 - previous).sqrt() - ratio * (1.0 - alpha_bar).sqrt(),
                    )
                }
            };
            x = (x.affine(a, 0.0)? + eps.affine(b, 0.0)?)?;
            if sampler == Sampler::Ancestral && t > 0 {
                let variance = self.schedule.posterior_variance(t);
                let z = Tensor::from_vec(standard_normals(k * DOF, rng), (k, DOF), &self.device)?;
                x = (x + z.affine(variance.sqrt(), 0.0)?)?;
            }
        }
        Ok(x.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?)
    }
}
