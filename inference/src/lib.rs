//! Grasp synthesis: a PointNet++ encoder of the object cloud and a DDPM that denoises a 26-d
//! joint vector conditioned on it (candle, CPU by default; CUDA behind the `cuda` feature),
//! its training, the ancestral and DDIM samplers, the ranking of candidates by what the
//! executor can do, and safetensors checkpoints.

pub mod checkpoint;
pub mod clip;
pub mod config;
pub mod denoiser;
pub mod encoder;
pub mod error;
pub mod index;
pub mod layers;
pub mod model;
pub mod normalise;
pub mod ops;
pub mod rank;
pub mod runtime;
pub mod schedule;
pub mod serve;
pub mod train;

pub use clip::clip_to_joint_limits;
pub use config::{ModelConfig, Preset, TrainConfig};
pub use error::InferenceError;
pub use model::{GraspModel, PreparedCloud, Sample, Sampler};
pub use rank::{rank, RankConfig, RankTerms, RankedCandidate, Ranker};
pub use schedule::{NoiseSchedule, ScheduleError};
pub use train::{Trainer, TrainingSet};
