//! The network's shape, the diffusion schedule and the training settings, as data: the same
//! values build the network, go into every checkpoint's JSON, and come from a preset
//! (`paper`, `cpu`) or a TOML file.

use serde::{Deserialize, Serialize};

use crate::error::InferenceError;

/// One PointNet++ set-abstraction level: farthest-point-sampled centres, a ball query of
/// fixed size around each, a shared MLP over the grouped points, max-pooled per centre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SetAbstraction {
    /// Centres kept (farthest-point sampling).
    pub centres: usize,
    /// Points grouped per centre (ball query; padded with the first found).
    pub neighbours: usize,
    /// Ball radius, m (in the torso frame, before normalisation).
    pub radius_m: f32,
    /// Widths of the shared MLP's layers.
    pub mlp: Vec<usize>,
}

/// The encoder: a cloud of `points` points → a `code`-wide vector.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EncoderConfig {
    /// Points the network takes (a served cloud is resampled to this count).
    pub points: usize,
    /// The set-abstraction levels, finest first.
    pub levels: Vec<SetAbstraction>,
    /// The global layer's MLP over every last-level centre (its last width is the code).
    pub global_mlp: Vec<usize>,
}

/// The ε-predicting denoiser: an MLP over [x_t, condition, time embedding].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DenoiserConfig {
    /// Hidden width.
    pub hidden: usize,
    /// Linear layers in all (the last one maps to the 26 joints).
    pub layers: usize,
    /// Width of the sinusoidal time embedding (even).
    pub time_embedding: usize,
}

/// The DDPM schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DiffusionConfig {
    /// T.
    pub steps: usize,
    /// β_0.
    pub beta_start: f64,
    /// β_{T−1}.
    pub beta_end: f64,
}

/// Everything that fixes the network and its schedule.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelConfig {
    /// The encoder.
    pub encoder: EncoderConfig,
    /// The denoiser.
    pub denoiser: DenoiserConfig,
    /// The schedule.
    pub diffusion: DiffusionConfig,
}

/// How a model is trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrainConfig {
    /// AdamW learning rate.
    pub learning_rate: f64,
    /// AdamW decoupled weight decay.
    pub weight_decay: f64,
    /// Clouds per optimiser step.
    pub batch: usize,
    /// (t, ε) draws per encoded cloud in a step: the denoiser sees `batch × draws` rows for
    /// one encoder pass, which is where a CPU spends its time.
    pub draws_per_cloud: usize,
    /// Optimiser steps in all.
    pub steps: usize,
    /// Resampled views cached per training cloud (random subsets of the stored cloud, each
    /// with its farthest-point and ball-query indices computed once).
    pub views_per_cloud: usize,
    /// Validation loss every this many steps (and at the end).
    pub validate_every: usize,
    /// Checkpoint every this many steps (and at the end).
    pub checkpoint_every: usize,
    /// Learning rate: constant, or a short warm-up then cosine decay to a tenth.
    pub cosine_decay: bool,
    /// Gradients rescaled to at most this global norm (0 = off).
    pub clip_grad_norm: f64,
}

/// A named preset: model and training together.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Preset {
    /// Its name (`paper`, `cpu`, or the file's).
    pub name: String,
    /// The network.
    pub model: ModelConfig,
    /// The training.
    pub train: TrainConfig,
}

impl ModelConfig {
    /// The paper's network: 2048 points, SA 512×32 (r 4 cm) and 128×64 (r 10 cm), a
    /// 1024-d code; denoiser 4 layers of 512; T = 200, β 1e-4…0.02.
    pub fn paper() -> Self {
        ModelConfig {
            encoder: EncoderConfig {
                points: 2048,
                levels: vec![
                    SetAbstraction {
                        centres: 512,
                        neighbours: 32,
                        radius_m: 0.04,
                        mlp: vec![64, 64, 128],
                    },
                    SetAbstraction {
                        centres: 128,
                        neighbours: 64,
                        radius_m: 0.10,
                        mlp: vec![128, 128, 256],
                    },
                ],
                global_mlp: vec![256, 512, 1024],
            },
            denoiser: DenoiserConfig {
                hidden: 512,
                layers: 4,
                time_embedding: 128,
            },
            diffusion: DiffusionConfig {
                steps: 200,
                beta_start: 1e-4,
                beta_end: 0.02,
            },
        }
    }

    /// The CPU network: the paper's widths, schedule and 1024-d code on 512 points with SA
    /// 128×32 (r 6 cm) and 32×32 (r 15 cm) — an eighth of the encoder's work per cloud, what
    /// lets this 2-core machine train within the hour.
    pub fn cpu() -> Self {
        let mut config = ModelConfig::paper();
        config.encoder.points = 512;
        config.encoder.levels[0].centres = 128;
        config.encoder.levels[0].radius_m = 0.06;
        config.encoder.levels[1].centres = 32;
        config.encoder.levels[1].neighbours = 32;
        config.encoder.levels[1].radius_m = 0.15;
        config
    }

    /// A tiny network of the same shape for tests: 128 points, two set abstractions, a
    /// 32-d code, T = 50 — milliseconds to run on a shared CPU.
    pub fn tiny() -> Self {
        ModelConfig {
            encoder: EncoderConfig {
                points: 128,
                levels: vec![
                    SetAbstraction {
                        centres: 32,
                        neighbours: 8,
                        radius_m: 0.1,
                        mlp: vec![16, 16],
                    },
                    SetAbstraction {
                        centres: 8,
                        neighbours: 8,
                        radius_m: 0.2,
                        mlp: vec![32],
                    },
                ],
                global_mlp: vec![32],
            },
            denoiser: DenoiserConfig {
                hidden: 64,
                layers: 3,
                time_embedding: 16,
            },
            diffusion: DiffusionConfig {
                steps: 50,
                beta_start: 1e-4,
                beta_end: 0.02,
            },
        }
    }

    /// Width of the code.
    pub fn code_width(&self) -> usize {
        self.encoder.global_mlp.last().copied().unwrap_or(0)
    }

    /// Check the shape makes a network.
    pub fn validate(&self) -> Result<(), InferenceError> {
        let bad = |why: String| Err(InferenceError::Config(why));
        let encoder = &self.encoder;
        if encoder.levels.is_empty() {
            return bad("the encoder needs at least one set-abstraction level".into());
        }
        let mut available = encoder.points;
        for (index, level) in encoder.levels.iter().enumerate() {
            if level.centres == 0 || level.centres > available {
                return bad(format!(
                    "level {index}: {} centres from {available} points",
                    level.centres
                ));
            }
            if level.neighbours == 0 || level.mlp.is_empty() || level.mlp.contains(&0) {
                return bad(format!("level {index}: empty group or MLP"));
            }
            if !(level.radius_m.is_finite() && level.radius_m > 0.0) {
                return bad(format!(
                    "level {index}: radius {} m must be > 0",
                    level.radius_m
                ));
            }
            available = level.centres;
        }
        if encoder.global_mlp.is_empty() || encoder.global_mlp.contains(&0) {
            return bad("the global MLP is empty".into());
        }
        let denoiser = &self.denoiser;
        if denoiser.layers < 2 || denoiser.hidden == 0 {
            return bad("the denoiser needs ≥ 2 layers and a hidden width".into());
        }
        if denoiser.time_embedding < 2 || !denoiser.time_embedding.is_multiple_of(2) {
            return bad("the time embedding width must be even and ≥ 2".into());
        }
        crate::schedule::NoiseSchedule::linear(
            self.diffusion.steps,
            self.diffusion.beta_start,
            self.diffusion.beta_end,
        )
        .map_err(|error| InferenceError::Config(error.to_string()))?;
        Ok(())
    }
}

impl TrainConfig {
    /// The paper's settings: AdamW, lr 2e-4, batch 16 (for a GPU build).
    pub fn paper() -> Self {
        TrainConfig {
            learning_rate: 2e-4,
            weight_decay: 1e-4,
            batch: 16,
            draws_per_cloud: 1,
            steps: 60_000,
            views_per_cloud: 1,
            validate_every: 500,
            checkpoint_every: 2000,
            cosine_decay: false,
            clip_grad_norm: 0.0,
        }
    }

    /// Settings for this 2-core machine, within the hour: 8 clouds × 32 (t, ε) draws per
    /// step (the encoder, the costly part, runs for 8 clouds; the denoiser sees 256 rows),
    /// 8 cached 512-point views of each 2048-point training cloud, a higher learning rate
    /// with warm-up and cosine decay, gradients clipped to norm 1.
    pub fn cpu() -> Self {
        TrainConfig {
            learning_rate: 1e-3,
            weight_decay: 1e-4,
            batch: 8,
            draws_per_cloud: 32,
            steps: 3000,
            views_per_cloud: 8,
            validate_every: 100,
            checkpoint_every: 250,
            cosine_decay: true,
            clip_grad_norm: 1.0,
        }
    }

    /// Check the settings.
    pub fn validate(&self) -> Result<(), InferenceError> {
        let positive = self.learning_rate.is_finite()
            && self.learning_rate > 0.0
            && self.weight_decay.is_finite()
            && self.weight_decay >= 0.0
            && self.clip_grad_norm.is_finite()
            && self.clip_grad_norm >= 0.0;
        if !positive
            || self.batch == 0
            || self.draws_per_cloud == 0
            || self.steps == 0
            || self.views_per_cloud == 0
            || self.validate_every == 0
            || self.checkpoint_every == 0
        {
            return Err(InferenceError::Config(
                "training: learning rate > 0, weight decay ≥ 0 and every count ≥ 1".into(),
            ));
        }
        Ok(())
    }
}

impl Preset {
    /// `paper`, `cpu`, or a TOML file holding a whole preset.
    pub fn named_or_file(name: &str) -> Result<Self, InferenceError> {
        let preset = match name {
            "paper" => Preset {
                name: "paper".into(),
                model: ModelConfig::paper(),
                train: TrainConfig::paper(),
            },
            "cpu" => Preset {
                name: "cpu".into(),
                model: ModelConfig::cpu(),
                train: TrainConfig::cpu(),
            },
            path => {
                let text = std::fs::read_to_string(path).map_err(|error| {
                    InferenceError::Config(format!(
                        "{path}: not `paper`, `cpu`, or a readable file ({error})"
                    ))
                })?;
                toml::from_str(&text)
                    .map_err(|error| InferenceError::Config(format!("{path}: {error}")))?
            }
        };
        preset.model.validate()?;
        preset.train.validate()?;
        Ok(preset)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_a_toml_preset_round_trips() {
        for name in ["paper", "cpu"] {
            let preset = Preset::named_or_file(name).expect(name);
            assert_eq!(preset.model.code_width(), 1024);
            let text = toml::to_string(&preset).expect("encode");
            let back: Preset = toml::from_str(&text).expect("decode");
            assert_eq!(back, preset);
        }
    }

    #[test]
    fn impossible_shapes_are_refused() {
        let mut config = ModelConfig::cpu();
        config.encoder.levels[1].centres = 5000;
        assert!(config.validate().is_err());
        let mut config = ModelConfig::cpu();
        config.denoiser.time_embedding = 7;
        assert!(config.validate().is_err());
        let mut config = ModelConfig::cpu();
        config.encoder.levels[0].radius_m = f32::NAN;
        assert!(config.validate().is_err());
        let mut train = TrainConfig::cpu();
        train.learning_rate = f64::NAN;
        assert!(train.validate().is_err());
        assert!(Preset::named_or_file("/nonexistent.toml").is_err());
    }
}
