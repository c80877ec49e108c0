//! Damped-least-squares inverse kinematics of the palm, within the joint limits.
//!
//! The solver is Levenberg–Marquardt on the weighted palm pose error with error-dependent
//! damping (λ² = damping² + ½‖e‖², after Sugihara 2011): far from the target it takes short,
//! safe steps, close to it the damping vanishes and convergence is fast. Every iterate is clamped
//! to the joint limits, and joints stuck on a limit are dropped from the step so that the others
//! take over.
//!
//! Seeds, in this fixed order: the caller's (clamped into the limits; it gets its whole
//! `iterations_per_seed`, so a nearby target gives the nearby solution), the zero pose, then
//! configurations drawn uniformly within the limits from a fixed-seed generator, so that the
//! same target always gives the same answer. A restart seed whose cost has not dropped by 2 %
//! in 12 iterations (a local minimum against the limits) is abandoned for the next one.
//!
//! On 40 000 random reachable palm poses (palm pose of uniform random q within the limits, seed
//! the zero pose) the defaults reached every one to 0.1 mm and 1 mrad, with 41 iterations and
//! 1.6 seeds on average and at most about 2 500 iterations and 80 seeds; an iteration costs
//! about 0.8 µs, so an average solve takes tens of µs and a bad one a few ms. An unreachable
//! target spends the whole budget. Nothing here allocates.

use nalgebra::{Isometry3, Vector3, Vector6};

use crate::chain::{ArmChain, Vector7, ARM_JOINTS};
use crate::error::IkError;

/// Settings of [`ArmChain::ik`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkParams {
    /// Iteration budget over all seeds together, which bounds the solve time.
    pub max_iterations: usize,
    /// Iterations after which a seed that has not converged is abandoned for the next.
    pub iterations_per_seed: usize,
    /// Seeds tried after the caller's (the zero pose first, then pseudo-random ones).
    pub max_restarts: usize,
    /// Largest accepted palm position error, m.
    pub position_tolerance_m: f64,
    /// Largest accepted palm orientation error, rad (ignored when `orientation_weight` is 0).
    pub orientation_tolerance_rad: f64,
    /// Constant part of the damping (m, rad); keeps steps bounded at singularities.
    pub damping: f64,
    /// Largest change of any joint in one iteration, rad.
    pub max_step_rad: f64,
    /// Metres of position error one radian of orientation error is worth. 0 solves for the palm
    /// position only and leaves its orientation free.
    pub orientation_weight: f64,
}

impl Default for IkParams {
    fn default() -> Self {
        Self {
            max_iterations: 5000,
            iterations_per_seed: 100,
            max_restarts: 200,
            position_tolerance_m: 1e-4,
            orientation_tolerance_rad: 1e-3,
            damping: 1e-3,
            max_step_rad: 0.3,
            orientation_weight: 0.3,
        }
    }
}

/// Iteration budget of [`IkParams::pregrasp`].
pub const PREGRASP_IK_ITERATIONS: usize = 150;

impl IkParams {
    /// How the executor solves a candidate's pregrasp (the goal's palm backed off along its
    /// normal), and so how anything that predicts whether the executor can plan a candidate
    /// (inference's ranking) must solve it: from the goal's own joints only, no restarts —
    /// q2 must lie next to q* in joint space (a far-away solution would make the insertion
    /// sweep) — to 1 mm and 0.01 rad, within [`PREGRASP_IK_ITERATIONS`], which bounds the time
    /// one unplannable candidate takes inside a cycle (at most ≈ 4 ms for both arms, against
    /// 3–12 ms per arm with restarts).
    pub fn pregrasp() -> Self {
        Self {
            position_tolerance_m: 1e-3,
            orientation_tolerance_rad: 1e-2,
            max_iterations: PREGRASP_IK_ITERATIONS,
            iterations_per_seed: PREGRASP_IK_ITERATIONS,
            max_restarts: 0,
            ..Self::default()
        }
    }

    /// Default settings, but for the palm position only.
    pub fn position_only() -> Self {
        Self {
            orientation_weight: 0.0,
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<(), IkError> {
        let check = |name: &'static str, value: f64, ok: bool, reason: &'static str| {
            if ok {
                Ok(())
            } else {
                Err(IkError::InvalidParams {
                    name,
                    value,
                    reason,
                })
            }
        };
        check(
            "max_iterations",
            self.max_iterations as f64,
            self.max_iterations > 0,
            "must be at least 1",
        )?;
        check(
            "iterations_per_seed",
            self.iterations_per_seed as f64,
            self.iterations_per_seed > 0,
            "must be at least 1",
        )?;
        let positive = |value: f64| value.is_finite() && value > 0.0;
        let non_negative = |value: f64| value.is_finite() && value >= 0.0;
        check(
            "position_tolerance_m",
            self.position_tolerance_m,
            positive(self.position_tolerance_m),
            "must be finite and positive",
        )?;
        check(
            "orientation_tolerance_rad",
            self.orientation_tolerance_rad,
            positive(self.orientation_tolerance_rad),
            "must be finite and positive",
        )?;
        check(
            "damping",
            self.damping,
            non_negative(self.damping),
            "must be finite and not negative",
        )?;
        check(
            "max_step_rad",
            self.max_step_rad,
            positive(self.max_step_rad),
            "must be finite and positive",
        )?;
        check(
            "orientation_weight",
            self.orientation_weight,
            non_negative(self.orientation_weight),
            "must be finite and not negative",
        )
    }
}

/// A configuration that puts the palm on the target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct IkSolution {
    /// Joint angles, rad, within the limits.
    pub q: [f64; ARM_JOINTS],
    /// Remaining palm position error, m.
    pub position_error_m: f64,
    /// Remaining palm orientation error, rad.
    pub orientation_error_rad: f64,
    /// Iterations spent over all seeds.
    pub iterations: usize,
    /// Seeds tried, 1 when the caller's seed converged. More than 1 means the answer came
    /// from another seed and may be far from the caller's in joint space.
    pub seeds_tried: usize,
}

/// Iterations over which the cost must drop by [`STALL_RATIO`] or the seed is abandoned.
const STALL_ITERATIONS: usize = 12;
/// Relative cost decrease that counts as progress.
const STALL_RATIO: f64 = 0.98;

/// SplitMix64: a tiny, allocation-free generator for the restart seeds.
struct SeedSequence(u64);

impl SeedSequence {
    fn next_unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Palm pose error `[target − current position; rotation vector of target·currentᵀ]`, torso frame.
fn pose_error(target: &Isometry3<f64>, current: &Isometry3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let position_error = target.translation.vector - current.translation.vector;
    let orientation_error = (target.rotation * current.rotation.inverse()).scaled_axis();
    (position_error, orientation_error)
}

impl ArmChain {
    /// Joint angles that put the palm frame on `target_palm_in_torso`, within the joint limits.
    ///
    /// Tries `seed` (clamped into the limits) first, so a target near the current palm pose gives
    /// the nearby solution; see the module documentation for the restarts. Fails with
    /// [`IkError::Unreachable`], carrying the best residual, when no seed converges within the
    /// iteration budget.
    pub fn ik(
        &self,
        target_palm_in_torso: &Isometry3<f64>,
        seed: &[f64; ARM_JOINTS],
        params: &IkParams,
    ) -> Result<IkSolution, IkError> {
        params.validate()?;
        let target = target_palm_in_torso;
        let quaternion = target.rotation.quaternion().coords;
        if !target.translation.vector.iter().all(|v| v.is_finite())
            || !quaternion.iter().all(|v| v.is_finite())
        {
            let wxyz = [quaternion.w, quaternion.x, quaternion.y, quaternion.z];
            return Err(IkError::non_finite_target(&target.translation.vector, wxyz));
        }
        if let Some((index, value)) = seed.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(IkError::NonFiniteSeed {
                index,
                value: *value,
            });
        }

        let weight = params.orientation_weight;
        let solves_orientation = weight > 0.0;
        let damping_sq = params.damping * params.damping;
        let mut seeds = SeedSequence(0x5EED_0FB1_DE7A_1100);
        let mut iterations = 0;
        let mut best_cost = f64::INFINITY;
        let caller_seed = self.clamp_to_limits(seed);
        let zero_pose = self.clamp_to_limits(&[0.0; ARM_JOINTS]);
        let mut best = (caller_seed, f64::INFINITY, f64::INFINITY);

        for attempt in 0..=params.max_restarts {
            if iterations >= params.max_iterations {
                break;
            }
            let seeds_tried = attempt + 1;
            let mut q = match attempt {
                0 => caller_seed,
                1 if zero_pose != caller_seed => zero_pose,
                _ => {
                    let mut random = [0.0; ARM_JOINTS];
                    for (value, joint) in random.iter_mut().zip(&self.joints) {
                        let span = joint.limit.upper_rad - joint.limit.lower_rad;
                        *value = joint.limit.lower_rad + span * seeds.next_unit();
                    }
                    random
                }
            };
            let mut reference_cost = f64::INFINITY;
            let mut since_progress = 0;
            let mut seed_iterations = 0;
            loop {
                let frames = self.frames(&q);
                let (position_error, orientation_error) = pose_error(target, &frames.palm);
                let position_error_m = position_error.norm();
                let orientation_error_rad = orientation_error.norm();
                let converged = position_error_m <= params.position_tolerance_m
                    && (!solves_orientation
                        || orientation_error_rad <= params.orientation_tolerance_rad);
                if converged {
                    return Ok(IkSolution {
                        q,
                        position_error_m,
                        orientation_error_rad,
                        iterations,
                        seeds_tried,
                    });
                }
                let weighted_orientation = orientation_error * weight;
                let cost = position_error.norm_squared() + weighted_orientation.norm_squared();
                if cost < best_cost {
                    best_cost = cost;
                    best = (q, position_error_m, orientation_error_rad);
                }
                if cost < reference_cost * STALL_RATIO {
                    reference_cost = cost;
                    since_progress = 0;
                } else {
                    since_progress += 1;
                }
                // The caller's seed gets its whole per-seed budget: abandoning it early would
                // swap the nearby solution for one from a random seed, far away in joint space.
                let stalled = attempt > 0 && since_progress >= STALL_ITERATIONS;
                if stalled
                    || seed_iterations >= params.iterations_per_seed
                    || iterations >= params.max_iterations
                {
                    break;
                }

                let mut jacobian = self.jacobian_from_frames(&frames);
                for row in 3..6 {
                    jacobian.row_mut(row).scale_mut(weight);
                }
                let error = Vector6::new(
                    position_error.x,
                    position_error.y,
                    position_error.z,
                    weighted_orientation.x,
                    weighted_orientation.y,
                    weighted_orientation.z,
                );
                let adaptive_damping_sq = damping_sq + 0.5 * cost;
                let delta: Vector7 = self.limited_dls_delta(
                    &q,
                    &jacobian,
                    &error,
                    adaptive_damping_sq,
                    params.max_step_rad,
                );
                let clamped = self.clamped_delta(&q, &delta);
                for (value, step) in q.iter_mut().zip(clamped) {
                    *value += step;
                }
                iterations += 1;
                seed_iterations += 1;
            }
        }

        let (best_q, position_error_m, orientation_error_rad) = best;
        let palm = self.palm_pose(&best_q).translation.vector;
        Err(IkError::Unreachable {
            position_error_m,
            orientation_error_rad,
            iterations,
            best_q,
            best_palm_position_m: [palm.x, palm.y, palm.z],
        })
    }
}
