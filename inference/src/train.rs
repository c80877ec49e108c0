//! Training: AdamW on the ε-prediction loss, with what makes a CPU efficient — each training
//! cloud resampled into a few cached views whose farthest-point and ball-query indices are
//! computed once, and several (t, ε) draws per encoded cloud in a step, so that the encoder
//! (the costly part) runs once for many denoiser rows. Every random choice comes from a
//! generator seeded by (seed, step), so a resumed run takes the same steps as an unbroken one.

use std::collections::HashMap;
use std::path::Path;

use candle_core::{Device, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shm_schema::DOF;

use crate::checkpoint::{save_tensors, TrainingRecord};
use crate::config::{Preset, TrainConfig};
use crate::error::InferenceError;
use crate::model::{GraspModel, PreparedCloud};
use crate::normalise::Normalisation;

/// Pairs to train and validate on (clouds in the torso frame, m; joints, rad).
#[derive(Debug, Clone, Default)]
pub struct TrainingSet {
    /// One cloud per pair.
    pub clouds: Vec<Vec<[f32; 3]>>,
    /// One joint vector per pair.
    pub joints: Vec<[f64; DOF]>,
    /// Whether the pair's object is in the training split (else validation: held out).
    pub train: Vec<bool>,
}

impl TrainingSet {
    /// Check the lengths agree, values are finite and both splits are non-empty.
    pub fn validate(&self) -> Result<(), InferenceError> {
        let n = self.clouds.len();
        if self.joints.len() != n || self.train.len() != n {
            return Err(InferenceError::Data(format!(
                "{n} clouds, {} joint vectors, {} split flags: need one of each per pair",
                self.joints.len(),
                self.train.len()
            )));
        }
        if !self.train.iter().any(|&t| t) {
            return Err(InferenceError::Data("no pair of a training object".into()));
        }
        for (pair, (cloud, joints)) in self.clouds.iter().zip(&self.joints).enumerate() {
            if cloud.is_empty() || cloud.iter().flatten().any(|v| !v.is_finite()) {
                return Err(InferenceError::Data(format!(
                    "pair {pair}: empty cloud or a non-finite point"
                )));
            }
            if joints.iter().any(|v| !v.is_finite()) {
                return Err(InferenceError::Data(format!(
                    "pair {pair}: a non-finite joint"
                )));
            }
        }
        Ok(())
    }
}

/// AdamW with its moments, so they can be saved and a run resumed.
pub struct AdamW {
    m: Vec<Tensor>,
    v: Vec<Tensor>,
}

const BETA1: f64 = 0.9;
const BETA2: f64 = 0.999;
const EPSILON: f64 = 1e-8;

impl AdamW {
    /// Zero moments for `vars`.
    pub fn new(vars: &[(String, Var)]) -> Result<Self, InferenceError> {
        let zeros = |var: &Var| var.as_tensor().zeros_like();
        Ok(AdamW {
            m: vars
                .iter()
                .map(|(_, v)| zeros(v))
                .collect::<Result<_, _>>()?,
            v: vars
                .iter()
                .map(|(_, v)| zeros(v))
                .collect::<Result<_, _>>()?,
        })
    }

    /// One update at step `step` (1-based) with learning rate `lr`.
    pub fn update(
        &mut self,
        vars: &[(String, Var)],
        grads: &candle_core::backprop::GradStore,
        step: usize,
        lr: f64,
        config: &TrainConfig,
    ) -> Result<(), InferenceError> {
        let mut gradients = Vec::with_capacity(vars.len());
        let mut norm2 = 0.0f64;
        for (_, var) in vars {
            // Detached: a gradient (and every moment made from it) would otherwise keep the
            // whole forward graph of its step alive, and each step's moments the last's.
            let g = match grads.get(var.as_tensor()) {
                Some(g) => g.detach(),
                None => var.as_tensor().zeros_like()?,
            };
            norm2 += g.sqr()?.sum_all()?.to_scalar::<f32>()? as f64;
            gradients.push(g);
        }
        if !norm2.is_finite() {
            return Err(InferenceError::Data(format!(
                "step {step}: the gradient is not finite (learning rate {lr} too high?)"
            )));
        }
        let scale = if config.clip_grad_norm > 0.0 && norm2.sqrt() > config.clip_grad_norm {
            config.clip_grad_norm / norm2.sqrt()
        } else {
            1.0
        };
        let correction1 = 1.0 - BETA1.powi(step as i32);
        let correction2 = 1.0 - BETA2.powi(step as i32);
        for (index, ((_, var), g)) in vars.iter().zip(gradients).enumerate() {
            let g = (g * scale)?;
            self.m[index] = ((&self.m[index] * BETA1)? + (&g * (1.0 - BETA1))?)?.detach();
            self.v[index] = ((&self.v[index] * BETA2)? + (g.sqr()? * (1.0 - BETA2))?)?.detach();
            let m_hat = (&self.m[index] * (1.0 / correction1))?;
            let v_hat = (&self.v[index] * (1.0 / correction2))?;
            let update = (m_hat / (v_hat.sqrt()? + EPSILON)?)?;
            let decayed = (var.as_tensor() * (1.0 - lr * config.weight_decay))?;
            var.set(&(decayed - (update * lr)?)?)?;
        }
        Ok(())
    }
}

/// A training run in progress.
pub struct Trainer {
    model: GraspModel,
    preset: Preset,
    seed: u64,
    step: usize,
    optimiser: AdamW,
    train_views: Vec<(PreparedCloud, [f32; DOF])>,
    views_per_cloud: usize,
    validation: Vec<(PreparedCloud, [f32; DOF])>,
}

/// The learning rate at `step` (0-based).
pub fn learning_rate(config: &TrainConfig, step: usize) -> f64 {
    if !config.cosine_decay {
        return config.learning_rate;
    }
    let warmup = (config.steps / 20).clamp(1, 200);
    if step < warmup {
        return config.learning_rate * (step + 1) as f64 / warmup as f64;
    }
    let progress = (step - warmup) as f64 / (config.steps - warmup).max(1) as f64;
    let cosine = 0.5 * (1.0 + (std::f64::consts::PI * progress.min(1.0)).cos());
    config.learning_rate * (0.1 + 0.9 * cosine)
}

fn step_rng(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(stream);
    rng
}

/// The stream of the generator that prepares views (steps use streams 0…).
const VIEWS_STREAM: u64 = u64::MAX;
/// The stream of the validation loss (the same draws every time).
const VALIDATION_STREAM: u64 = u64::MAX - 1;

impl Trainer {
    /// A fresh run: normalisation from the training split, weights from `seed`.
    pub fn new(
        preset: &Preset,
        set: &TrainingSet,
        seed: u64,
        device: &Device,
    ) -> Result<Self, InferenceError> {
        set.validate()?;
        preset.model.validate()?;
        preset.train.validate()?;
        let (train_clouds, train_joints): (Vec<_>, Vec<_>) = set
            .clouds
            .iter()
            .zip(&set.joints)
            .zip(&set.train)
            .filter(|(_, &train)| train)
            .map(|((c, j), _)| (c.clone(), *j))
            .unzip();
        let normalisation = Normalisation::fit(&train_clouds, &train_joints)?;
        let model = GraspModel::new(&preset.model, normalisation, seed, device)?;
        Self::around(model, preset, set, seed, 0)
    }

    /// Continue from a checkpoint's model, its step and its saved optimiser state.
    pub fn resume(
        model: GraspModel,
        record: &TrainingRecord,
        preset: &Preset,
        set: &TrainingSet,
        state: &Path,
    ) -> Result<Self, InferenceError> {
        set.validate()?;
        if model.config() != &preset.model {
            return Err(InferenceError::Config(
                "the checkpoint's network is not the preset's: train into a new folder".into(),
            ));
        }
        let mut trainer = Self::around(model, preset, set, record.seed, record.step)?;
        let device = trainer.model.device().clone();
        let mut tensors = candle_core::safetensors::load(state, &device).map_err(|e| {
            InferenceError::Checkpoint {
                file: state.display().to_string(),
                why: e.to_string(),
            }
        })?;
        for (index, (name, var)) in trainer.model.params().vars().iter().enumerate() {
            for (prefix, slot) in [
                ("m.", &mut trainer.optimiser.m),
                ("v.", &mut trainer.optimiser.v),
            ] {
                let tensor = tensors.remove(&format!("{prefix}{name}")).ok_or_else(|| {
                    InferenceError::Checkpoint {
                        file: state.display().to_string(),
                        why: format!("no optimiser moment {prefix}{name}"),
                    }
                })?;
                if tensor.dims() != var.dims() {
                    return Err(InferenceError::Checkpoint {
                        file: state.display().to_string(),
                        why: format!("moment {prefix}{name} has the wrong shape"),
                    });
                }
                slot[index] = tensor;
            }
        }
        Ok(trainer)
    }

    fn around(
        model: GraspModel,
        preset: &Preset,
        set: &TrainingSet,
        seed: u64,
        step: usize,
    ) -> Result<Self, InferenceError> {
        let mut rng = step_rng(seed, VIEWS_STREAM);
        let mut train_views = Vec::new();
        let mut validation = Vec::new();
        let views = preset.train.views_per_cloud;
        for ((cloud, joints), &train) in set.clouds.iter().zip(&set.joints).zip(&set.train) {
            let unit = model.normalisation().joints_to_unit(joints);
            if train {
                for _ in 0..views {
                    train_views.push((model.prepare(cloud, &mut rng)?, unit));
                }
            } else {
                validation.push((model.prepare(cloud, &mut rng)?, unit));
            }
        }
        let optimiser = AdamW::new(model.params().vars())?;
        Ok(Trainer {
            model,
            preset: preset.clone(),
            seed,
            step,
            optimiser,
            train_views,
            views_per_cloud: views,
            validation,
        })
    }

    /// The model being trained.
    pub fn model(&self) -> &GraspModel {
        &self.model
    }

    /// Steps taken.
    pub fn step(&self) -> usize {
        self.step
    }

    /// Pairs trained on and validated on.
    pub fn pairs(&self) -> [usize; 2] {
        [
            self.train_views.len() / self.views_per_cloud,
            self.validation.len(),
        ]
    }

    /// Whether every configured step has been taken.
    pub fn finished(&self) -> bool {
        self.step >= self.preset.train.steps
    }

    /// One optimiser step; its loss.
    pub fn train_step(&mut self) -> Result<f64, InferenceError> {
        let config = self.preset.train.clone();
        let mut rng = step_rng(self.seed, self.step as u64);
        let pairs = self.train_views.len() / self.views_per_cloud;
        let mut clouds = Vec::with_capacity(config.batch);
        let mut x0 = Vec::with_capacity(config.batch);
        for _ in 0..config.batch {
            let pair = rng.random_range(0..pairs);
            let view = rng.random_range(0..self.views_per_cloud);
            let (cloud, joints) = &self.train_views[pair * self.views_per_cloud + view];
            clouds.push(cloud);
            x0.push(*joints);
        }
        let loss = self
            .model
            .loss(&clouds, &x0, config.draws_per_cloud, &mut rng)?;
        let value = loss.to_scalar::<f32>()? as f64;
        if !value.is_finite() {
            return Err(InferenceError::Data(format!(
                "step {}: the loss is not finite",
                self.step
            )));
        }
        let grads = loss.backward()?;
        let lr = learning_rate(&config, self.step);
        self.optimiser.update(
            self.model.params().vars(),
            &grads,
            self.step + 1,
            lr,
            &config,
        )?;
        self.step += 1;
        Ok(value)
    }

    /// Mean loss over the validation pairs (held-out objects), the same draws every call;
    /// None when there are none.
    pub fn validation_loss(&self) -> Result<Option<f64>, InferenceError> {
        if self.validation.is_empty() {
            return Ok(None);
        }
        let mut rng = step_rng(self.seed, VALIDATION_STREAM);
        let mut total = 0.0;
        let mut count = 0usize;
        for chunk in self.validation.chunks(self.preset.train.batch.max(1)) {
            let clouds: Vec<&PreparedCloud> = chunk.iter().map(|(c, _)| c).collect();
            let x0: Vec<[f32; DOF]> = chunk.iter().map(|(_, j)| *j).collect();
            let loss = self.model.loss(&clouds, &x0, 8, &mut rng)?;
            total += loss.to_scalar::<f32>()? as f64 * chunk.len() as f64;
            count += chunk.len();
        }
        Ok(Some(total / count as f64))
    }

    /// Save the optimiser's moments (with the model's checkpoint they resume the run).
    pub fn save_state(&self, path: &Path) -> Result<(), InferenceError> {
        let mut tensors = HashMap::new();
        for (index, (name, _)) in self.model.params().vars().iter().enumerate() {
            tensors.insert(format!("m.{name}"), self.optimiser.m[index].clone());
            tensors.insert(format!("v.{name}"), self.optimiser.v[index].clone());
        }
        save_tensors(&tensors, path)
    }
}
