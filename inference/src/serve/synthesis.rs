//! One cloud → one answer → one `GraspSet`: check the cloud, sample K candidates (or make the
//! analytic baseline's one), rank them, and write the set. Every failure is an answer flagged invalid with its reason; no pose that
//! is non-finite or outside the joint limits is ever written into a set.

use std::time::{Duration, Instant};

use bdg_model::grasp::GraspRules;
use rand_chacha::ChaCha8Rng;
use shm_schema::{
    grasp_flags, validate_goal, CloudStatus, GraspCandidate, GraspSet, GraspSetReason, Header,
    ObjectCloud, Side, DOF, MAX_CLOUD_POINTS, MAX_GRASPS,
};

use super::analytic::{analytic_sample, single_hand_sample};
use super::config::MAX_SAMPLES;
use crate::model::{GraspModel, Sample, Sampler, MIN_CLOUD_POINTS};
use crate::rank::{refined_samples, RankedCandidate, Ranker, RefineConfig, RefinedSample};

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
    /// Whether it is a sample's refined copy ([`crate::rank::refine_sample`]).
    pub refined: bool,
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
    /// Refined copies ranked beside them.
    pub refined: usize,
    /// Time spent encoding and sampling.
    pub sample_time: Duration,
    /// Time spent refining and ranking.
    pub rank_time: Duration,
}

impl Answer {
    fn flagged(reason: GraspSetReason, detail: String) -> Self {
        Answer {
            flagged: Some((reason, detail)),
            offered: Vec::new(),
            sampled: 0,
            refined: 0,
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

/// What makes the candidates of one cloud ([`super::config::Synthesis`]). One per process:
/// the network variant's size does not matter.
#[allow(clippy::large_enum_variant)]
enum Method {
    /// The network (or why there is none), its sampler, candidates per cloud and generator.
    Ddpm {
        model: Result<GraspModel, String>,
        sampler: Sampler,
        candidates: usize,
        rng: ChaCha8Rng,
    },
    /// The model-free baseline: one analytic grasp of the cloud's geometry, hands open.
    Analytic { rules: GraspRules },
    /// The single-hand baseline: one pinch of the cloud's top edge by `side`'s hand.
    SingleHand { rules: GraspRules, side: Side },
}

/// The synthesis (the network, or the analytic baseline) and the ranking its candidates go
/// through.
pub struct Synthesiser<'a> {
    method: Method,
    ranker: Ranker<'a>,
    /// How the network's samples are refined before the ranking (None: not refined).
    refine: Option<RefineConfig>,
}

impl std::fmt::Debug for Synthesiser<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mut out = f.debug_struct("Synthesiser");
        match &self.method {
            Method::Ddpm {
                model,
                sampler,
                candidates,
                ..
            } => out
                .field("model", &model.as_ref().map(|_| "loaded"))
                .field("sampler", sampler)
                .field("candidates", candidates),
            Method::Analytic { rules } => out.field("analytic", rules),
            Method::SingleHand { rules, side } => {
                out.field("single_hand", side).field("rules", rules)
            }
        };
        out.finish_non_exhaustive()
    }
}

impl<'a> Synthesiser<'a> {
    /// The learned synthesis. `model` is the loaded network, or why it could not be loaded
    /// (every answer is then flagged [`GraspSetReason::ModelUnavailable`]). `candidates` (drawn
    /// per cloud) is capped at [`MAX_SAMPLES`]; the best [`MAX_GRASPS`] are offered.
    pub fn new(
        model: Result<GraspModel, String>,
        ranker: Ranker<'a>,
        sampler: Sampler,
        candidates: usize,
        rng: ChaCha8Rng,
    ) -> Self {
        Synthesiser {
            method: Method::Ddpm {
                model,
                sampler,
                candidates: candidates.clamp(1, MAX_SAMPLES),
                rng,
            },
            ranker,
            refine: None,
        }
    }

    /// The same, with every sample's refined copy ranked beside it when `config.enabled`
    /// ([`crate::rank::refine_sample`]): a copy the ranking accepts takes its sample's place.
    /// The baselines' candidates are not refined (they are the analytic rule's own poses).
    pub fn with_refinement(mut self, config: RefineConfig) -> Self {
        let learned = matches!(self.method, Method::Ddpm { .. });
        self.refine = (config.enabled && learned).then_some(config);
        self
    }

    /// The "without DDPM" baseline: for each cloud one candidate, the analytic grasp of its
    /// geometry with the ranking's executor rules ([`crate::rank::RankConfig::grasp_rules`])
    /// and both hands open, then ranked like a sample. No model.
    pub fn analytic(ranker: Ranker<'a>) -> Self {
        Synthesiser {
            method: Method::Analytic {
                rules: ranker.config().grasp_rules(),
            },
            ranker,
            refine: None,
        }
    }

    /// The single-hand baseline: for each cloud one candidate, `side`'s hand pinching the top
    /// edge on its own side with the ranking's executor rules, published without the
    /// bimanual ranking (which scores two palms facing each other) but through the same goal
    /// check. No model.
    pub fn single_hand(ranker: Ranker<'a>, side: Side) -> Self {
        Synthesiser {
            method: Method::SingleHand {
                rules: ranker.config().grasp_rules(),
                side,
            },
            ranker,
            refine: None,
        }
    }

    /// Whether a model is loaded (the analytic baseline needs none: false).
    pub fn has_model(&self) -> bool {
        matches!(&self.method, Method::Ddpm { model: Ok(_), .. })
    }

    /// The answer to `cloud`.
    pub fn answer(&mut self, cloud: &ObjectCloud) -> Answer {
        if let Method::Ddpm {
            model: Err(why), ..
        } = &self.method
        {
            return Answer::flagged(GraspSetReason::ModelUnavailable, format!("no model: {why}"));
        }
        let points = match checked_points(cloud) {
            Ok(points) => points,
            Err(flagged) => return flagged,
        };
        let started = Instant::now();
        let samples = match &mut self.method {
            Method::Ddpm {
                model: Ok(model),
                sampler,
                candidates,
                rng,
            } => model
                .prepare(points, rng)
                .and_then(|prepared| model.sample(&prepared, *candidates, *sampler, rng))
                .map_err(|error| error.to_string()),
            // Answered above.
            Method::Ddpm {
                model: Err(why), ..
            } => Err(format!("no model: {why}")),
            Method::Analytic { rules } => {
                analytic_sample(self.ranker.robot(), points, rules).map(|sample| vec![sample])
            }
            Method::SingleHand { rules, side } => {
                let sample = single_hand_sample(self.ranker.robot(), points, rules, *side);
                let sample_time = started.elapsed();
                return match sample {
                    Ok(sample) => Self::offer_unranked(sample, sample_time),
                    Err(error) => Answer {
                        sample_time,
                        ..Answer::flagged(GraspSetReason::SynthesisFailed, error)
                    },
                };
            }
        };
        let sample_time = started.elapsed();
        match samples {
            Ok(samples) => self.rank(points, &samples, sample_time),
            Err(error) => Answer {
                sample_time,
                ..Answer::flagged(GraspSetReason::SynthesisFailed, error)
            },
        }
    }

    /// A single-hand candidate as it goes out: accepted when it passes the executor's own goal
    /// check (finite, inside the limits), with no score to rank it by; else flagged.
    fn offer_unranked(sample: Sample, sample_time: Duration) -> Answer {
        let why = match (&sample.invalid, validate_goal(&sample.joints_rad)) {
            (Some(why), _) => Some(why.clone()),
            (None, Err(error)) => Some(error.to_string()),
            (None, Ok(())) => None,
        };
        if let Some(why) = why {
            return Answer {
                sampled: 1,
                sample_time,
                ..Answer::flagged(
                    GraspSetReason::NonFiniteOutput,
                    format!("the single-hand goal is invalid: {why}"),
                )
            };
        }
        Answer {
            flagged: None,
            offered: vec![Offered {
                joints_rad: sample.joints_rad,
                score: 0.0,
                valid: true,
                clipped: sample.clipped > 0,
                rejection: None,
                refined: false,
            }],
            sampled: 1,
            refined: 0,
            sample_time,
            rank_time: Duration::ZERO,
        }
    }

    /// Refine `samples` (when configured), rank them with their refined copies, and keep what
    /// may be published, best first, flagging the set when none was accepted.
    fn rank(&self, points: &[[f32; 3]], samples: &[Sample], sample_time: Duration) -> Answer {
        let started = Instant::now();
        let refined = match &self.refine {
            Some(config) => refined_samples(self.ranker.robot(), points, config, samples),
            None => Vec::new(),
        };
        let all: Vec<Sample> = samples
            .iter()
            .cloned()
            .chain(refined.iter().map(|r| r.sample.clone()))
            .collect();
        let ranked = without_superseded(self.ranker.rank(points, &all), samples.len(), &refined);
        let rank_time = started.elapsed();
        let offered: Vec<Offered> = ranked
            .iter()
            .filter_map(|candidate| {
                let sample = &all[candidate.sample];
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
                    refined: candidate.sample >= samples.len(),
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
            refined: refined.len(),
            sample_time,
            rank_time,
        }
    }
}

/// `ranked` (over the samples, `sampled` of them, then their refined copies `refined`) less
/// every sample whose refined copy the ranking accepted: the refined pose replaces it, and the
/// sample stays only where its refinement cannot be run (a lowered hand in the table beside a
/// flat box, say).
fn without_superseded(
    ranked: Vec<RankedCandidate>,
    sampled: usize,
    refined: &[RefinedSample],
) -> Vec<RankedCandidate> {
    let mut superseded = vec![false; sampled];
    for candidate in &ranked {
        if candidate.accepted() && candidate.sample >= sampled {
            if let Some(copy) = refined.get(candidate.sample - sampled) {
                superseded[copy.from] = true;
            }
        }
    }
    ranked
        .into_iter()
        .filter(|c| c.sample >= sampled || !superseded[c.sample])
        .collect()
}

/// The cloud's points, or the flagged answer when it cannot be grasped from: flagged by
/// perception, fewer than [`MIN_CLOUD_POINTS`] (the network's minimum, kept for the baseline
/// too so both answer the same clouds), or a non-finite point.
fn checked_points(cloud: &ObjectCloud) -> Result<&[[f32; 3]], Answer> {
    if cloud.status != CloudStatus::Valid as u32 {
        let status = CloudStatus::from_u32(cloud.status)
            .map_or(format!("unknown status {}", cloud.status), |s| {
                format!("{s:?}")
            });
        return Err(Answer::flagged(
            GraspSetReason::CloudFlagged,
            format!("perception flagged the cloud: {status}"),
        ));
    }
    let count = (cloud.count as usize).min(MAX_CLOUD_POINTS);
    let points = &cloud.points_in_torso[..count];
    if count < MIN_CLOUD_POINTS {
        return Err(Answer::flagged(
            GraspSetReason::CloudTooSmall,
            format!("{count} points, fewer than the {MIN_CLOUD_POINTS} the model needs"),
        ));
    }
    if let Some(index) = points.iter().position(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(Answer::flagged(
            GraspSetReason::CloudNonFinite,
            format!("point {index} = {:?} m is not finite", points[index]),
        ));
    }
    Ok(points)
}

#[cfg(test)]
#[path = "synthesis_tests.rs"]
mod tests;
