//! Grasp synthesis: a PointNet++ encoder of the object cloud and a DDPM that denoises a 26-d
//! joint vector conditioned on it (candle, CPU by default).
//!
//! This crate so far holds the parts of the sampler that do not depend on learned weights:
//! the noise schedule and the final clipping of a sample to the joint limits (a non-finite
//! sample is an invalid candidate, never clipped). The encoder, the denoiser and training
//! arrive with the inference issue.

pub mod clip;
pub mod schedule;

pub use clip::clip_to_joint_limits;
pub use schedule::{NoiseSchedule, ScheduleError};
