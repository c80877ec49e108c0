//! One cloud → one answer → one `GraspSet`: check the cloud, sample K candidates, rank them,
//! and write the set. Every failure is an answer flagged invalid with its reason; no pose that
//! is non-finite or outside the joint limits is ever written into a set.

use std::time::{Duration, Instant};

use rand_chacha::ChaCha8Rng;
use shm_schema::{
    grasp_flags, validate_goal, CloudStatus, GraspCandidate, GraspSet, GraspSetReason, Header,
    ObjectCloud, DOF, MAX_CLOUD_POINTS, MAX_GRASPS,
};

use crate::model::{GraspModel, Sampler, MIN_CLOUD_POINTS};
use crate::rank::Ranker;

/// A candidate as it goes into the set: finite and inside the joint limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Offered {
    /// The goal, rad.
    pub joints_rad: [f64; DOF],
    /// Its ranking score (finite).
    pub score: f64,
    /// Whether the ranking accepted it (flagged VALID).
    pub valid: bool,
    /// Whether the sampler clipped it (flagged CLIPPED).
    pub clipped: bool,
    /// Why the ranking rejected it.
    pub rejection: Option<String>,
}

/// The answer to one cloud.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer {
    /// Why there is no candidate to execute, and the details for the log.
    pub flagged: Option<(GraspSetReason, String)>,
    /// What goes into the set, best first (at most [`MAX_GRASPS`]).
    pub offered: Vec<Offered>,
    /// Candidates sampled.
    pub sampled: usize,
    /// Time spent encoding and sampling.
    pub sample_time: Duration,
    /// Time spent ranking.
    pub rank_time: Duration,
}

impl Answer {
    fn flagged(reason: GraspSetReason, detail: String) -> Self {
        Answer {
            flagged: Some((reason, detail)),
            offered: Vec::new(),
            sampled: 0,
            sample_time: Duration::ZERO,
            rank_time: Duration::ZERO,
        }
    }

    /// Candidates the ranking accepted.
    pub fn accepted(&self) -> usize {
        self.offered.iter().filter(|o| o.valid).count()
    }

    /// Write it into `set` (zeroed beforehand, e.g. a loaned sample): header, `cloud_seq`,
    /// the flag, and the offered candidates best first.
    pub fn fill(&self, header: Header, cloud_seq: u64, set: &mut GraspSet) {
        set.header = header;
        set.cloud_seq = cloud_seq;
        set.invalid_reason =
            self.flagged
                .as_ref()
                .map_or(GraspSetReason::None, |(reason, _)| *reason) as u32;
        let count = self.offered.len().min(MAX_GRASPS);
        set.count = count as u32;
        for (slot, offered) in set.candidates.iter_mut().zip(&self.offered[..count]) {
            let mut flags = 0;
            if offered.valid && self.flagged.is_none() {
                flags |= grasp_flags::VALID;
            }
            if offered.clipped {
                flags |= grasp_flags::CLIPPED;
            }
            *slot = GraspCandidate {
                joints_rad: offered.joints_rad,
                score: offered.score,
                flags,
                reserved: 0,
            };
        }
    }
}

/// The model (or why there is none), the ranking, the sampler and its generator.
pub struct Synthesiser<'a> {
    model: Result<GraspModel, String>,
    ranker: Ranker<'a>,
    sampler: Sampler,
    candidates: usize,
    rng: ChaCha8Rng,
}

impl std::fmt::Debug for Synthesiser<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Synthesiser")
            .field("model", &self.model.as_ref().map(|_| "loaded"))
            .field("sampler", &self.sampler)
            .field("candidates", &self.candidates)
            .finish_non_exhaustive()
    }
}

impl<'a> Synthesiser<'a> {
    /// `model` is the loaded network, or why it could not be loaded (every answer is then
    /// flagged [`GraspSetReason::ModelUnavailable`]). `candidates` is capped at
    /// [`MAX_GRASPS`].
    pub fn new(
        model: Result<GraspModel, String>,
        ranker: Ranker<'a>,
        sampler: Sampler,
        candidates: usize,
        rng: ChaCha8Rng,
    ) -> Self {
        Synthesiser {
            model,
            ranker,
            sampler,
            candidates: candidates.clamp(1, MAX_GRASPS),
            rng,
        }
    }

    /// Whether a model is loaded.
    pub fn has_model(&self) -> bool {
        self.model.is_ok()
    }

    /// The answer to `cloud`.
    pub fn answer(&mut self, cloud: &ObjectCloud) -> Answer {
        let model = match &self.model {
            Ok(model) => model,
            Err(why) => {
                return Answer::flagged(
                    GraspSetReason::ModelUnavailable,
                    format!("no model: {why}"),
                )
            }
        };
        if cloud.status != CloudStatus::Valid as u32 {
            let status = CloudStatus::from_u32(cloud.status)
                .map_or(format!("unknown status {}", cloud.status), |s| {
                    format!("{s:?}")
                });
            return Answer::flagged(
                GraspSetReason::CloudFlagged,
                format!("perception flagged the cloud: {status}"),
            );
        }
        let count = (cloud.count as usize).min(MAX_CLOUD_POINTS);
        let points = &cloud.points_in_torso[..count];
        if count < MIN_CLOUD_POINTS {
            return Answer::flagged(
                GraspSetReason::CloudTooSmall,
                format!("{count} points, fewer than the {MIN_CLOUD_POINTS} the model needs"),
            );
        }
        if let Some(index) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
            return Answer::flagged(
                GraspSetReason::CloudNonFinite,
                format!("point {index} = {:?} m is not finite", points[index]),
            );
        }
        let started = Instant::now();
        let samples = model.prepare(points, &mut self.rng).and_then(|prepared| {
            model.sample(&prepared, self.candidates, self.sampler, &mut self.rng)
        });
        let sample_time = started.elapsed();
        let samples = match samples {
            Ok(samples) => samples,
            Err(error) => {
                return Answer {
                    sample_time,
                    ..Answer::flagged(GraspSetReason::SynthesisFailed, error.to_string())
                }
            }
        };
        let started = Instant::now();
        let ranked = self.ranker.rank(points, &samples);
        let rank_time = started.elapsed();
        let offered: Vec<Offered> = ranked
            .iter()
            .filter_map(|candidate| {
                let sample = &samples[candidate.sample];
                // Only what the executor's own goal check passes leaves the process: a
                // non-finite or unclipped vector is dropped, never published.
                let publishable = sample.invalid.is_none()
                    && candidate.score.is_finite()
                    && validate_goal(&sample.joints_rad).is_ok();
                publishable.then(|| Offered {
                    joints_rad: sample.joints_rad,
                    score: candidate.score,
                    valid: candidate.accepted(),
                    clipped: sample.clipped > 0,
                    rejection: candidate.rejection.clone(),
                })
            })
            .take(MAX_GRASPS)
            .collect();
        let non_finite = samples.iter().filter(|s| s.invalid.is_some()).count();
        let flagged = if offered.iter().any(|o| o.valid) {
            None
        } else if non_finite == samples.len() {
            let why = samples
                .iter()
                .find_map(|s| s.invalid.clone())
                .unwrap_or_default();
            Some((
                GraspSetReason::NonFiniteOutput,
                format!("all {non_finite} samples are not finite, the first: {why}"),
            ))
        } else {
            let why = ranked
                .iter()
                .find_map(|c| c.rejection.clone())
                .unwrap_or_default();
            Some((
                GraspSetReason::NoFeasibleCandidate,
                format!(
                    "the ranking rejected all {} candidates ({non_finite} not finite); the best: \
                     {why}",
                    samples.len()
                ),
            ))
        };
        Answer {
            flagged,
            offered,
            sampled: samples.len(),
            sample_time,
            rank_time,
        }
    }
}

#[cfg(test)]
#[path = "synthesis_tests.rs"]
mod tests;
