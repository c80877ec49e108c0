//! The arm posture for a palm pose: an IK search over fixed, mirrored seeds, each solution
//! kept only if the executor can plan the approach from it, squeeze and lift — the pregrasp
//! solvable from the goal, the approach clear of the object ([`approach`]), the squeeze and
//! lift trackable — and the one nearest the hug posture chosen.

use nalgebra::{Isometry3, Translation3, Vector3};
use shm_schema::Side;

use super::approach::{self, ArmBody};
use super::{GraspError, GraspRules, ObjectGeometry};
use crate::{IkError, IkParams, RobotModel, ARM_JOINTS};

/// Seed of the IK: a configuration near the hug (found by IK on the default box).
pub(crate) fn hug_seed(side: Side) -> [f64; ARM_JOINTS] {
    let mirror = match side {
        Side::Left => 1.0,
        Side::Right => -1.0,
    };
    [
        -0.97,
        0.82 * mirror,
        -mirror,
        -0.26,
        -2.0 * mirror,
        0.4 * mirror,
        1.27 * mirror,
    ]
}

/// Pseudo-random IK seeds tried after [`hug_seed`].
const EXTRA_SEEDS: usize = 96;

/// Joints of the 7-joint arm whose sign flips between the left arm and its mirror image (the
/// shoulder roll and yaw, the wrist's three); pitch and elbow are the same on both sides.
const MIRRORED_JOINTS: [bool; ARM_JOINTS] = [false, true, true, false, true, true, true];

/// `left`, a left-arm configuration, for `side`.
fn mirrored(side: Side, left: &[f64; ARM_JOINTS]) -> [f64; ARM_JOINTS] {
    let mut q = *left;
    if side == Side::Right {
        for (value, flips) in q.iter_mut().zip(MIRRORED_JOINTS) {
            if flips {
                *value = -*value;
            }
        }
    }
    q
}

/// The IK seeds of `side`: [`hug_seed`], then [`EXTRA_SEEDS`] configurations drawn uniformly
/// within the left arm's limits by a fixed generator, mirrored for the right arm — so a
/// mirrored object gets the mirrored grasp, which the solver's own restarts do not promise.
fn seeds(model: &RobotModel, side: Side) -> Vec<[f64; ARM_JOINTS]> {
    let limits = model.arm(Side::Left).limits();
    let mut state: u64 = 0x6A09_E667_F3BC_C908;
    let mut next_unit = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut seeds = vec![hug_seed(side)];
    for _ in 0..EXTRA_SEEDS {
        let mut q = [0.0; ARM_JOINTS];
        for (joint, value) in q.iter_mut().enumerate() {
            let limit = limits[joint];
            *value = limit.lower_rad + (limit.upper_rad - limit.lower_rad) * next_unit();
        }
        seeds.push(mirrored(side, &q));
    }
    seeds
}

/// Joint values of `side`'s arm with its palm at `palm` nearest the hug posture: every seed
/// of [`seeds`] is solved without restarts, and among the solutions the executor can also
/// plan from ([`plannable`]) the one nearest [`hug_seed`] wins — the posture the arms hold
/// the default box in (elbow out, wrist natural), from which the executor's joint-space
/// approach is known to pass clear of the table and the object.
pub(crate) fn reach(
    model: &RobotModel,
    body: &ArmBody,
    geometry: &ObjectGeometry,
    side: Side,
    palm: &Isometry3<f64>,
    rules: &GraspRules,
    params: &IkParams,
) -> Result<[f64; ARM_JOINTS], GraspError> {
    let arm = model.arm(side);
    let hug = hug_seed(side);
    let single = IkParams {
        max_restarts: 0,
        max_iterations: params.iterations_per_seed,
        ..*params
    };
    let mut best: Option<(f64, [f64; ARM_JOINTS])> = None;
    let mut first_error = None;
    for seed in seeds(model, side) {
        let result = arm
            .ik(palm, &seed, &single)
            .and_then(|solution| runnable(model, body, geometry, side, palm, &solution.q, rules));
        match result {
            Ok(None) => continue,
            Ok(Some(q)) => {
                let distance: f64 = q.iter().zip(&hug).map(|(a, b)| (a - b).powi(2)).sum();
                if best.is_none_or(|(d, _)| distance < d) {
                    best = Some((distance, q));
                }
            }
            Err(error) => {
                first_error.get_or_insert(error);
            }
        }
    }
    let palm_in_torso_m = palm.translation.vector.into();
    match (best, first_error) {
        (Some((_, q)), _) => Ok(q),
        (None, None) => Err(GraspError::ApproachBlocked {
            side,
            palm_in_torso_m,
        }),
        (None, Some(source)) => Err(GraspError::Unreachable {
            side,
            palm_in_torso_m,
            source: Box::new(source),
        }),
    }
}

/// `q` (`side`'s arm with its palm at `palm`) if the executor can run it: plan its pregrasp,
/// track its squeeze and lift ([`plannable`]) and approach it clear of the object; None when
/// the approach is blocked.
pub(crate) fn runnable(
    model: &RobotModel,
    body: &ArmBody,
    geometry: &ObjectGeometry,
    side: Side,
    palm: &Isometry3<f64>,
    q: &[f64; ARM_JOINTS],
    rules: &GraspRules,
) -> Result<Option<[f64; ARM_JOINTS]>, IkError> {
    let q2 = plannable(model, side, palm, q, rules)?;
    let start = mirrored(side, &rules.approach_start_rad);
    let clear = approach::approach_is_clear(
        model,
        body,
        side,
        geometry,
        &start,
        &q2,
        rules.approach_margin_m,
    );
    Ok(clear.then_some(*q))
}

/// The pregrasp configuration the executor plans from `goal`, if it can: the pregrasp (the
/// palm backed off along its normal) solved from the goal as the executor solves it — its own
/// first seed, 1 mm and 0.01 rad — without restarts, so the insertion stays in the goal's
/// branch; and the squeeze and the lift, which its differential IK tracks from there: the
/// palm driven [`GraspRules::squeeze_depth_m`] past the clearance, then raised
/// [`GraspRules::lift_height_m`], followed by [`ArmChain::track_squeeze_and_lift`](crate::ArmChain::track_squeeze_and_lift).
fn plannable(
    model: &RobotModel,
    side: Side,
    palm: &Isometry3<f64>,
    goal: &[f64; ARM_JOINTS],
    rules: &GraspRules,
) -> Result<[f64; ARM_JOINTS], IkError> {
    let arm = model.arm(side);
    let normal = palm.rotation * Vector3::z();
    let shifted = |offset: Vector3<f64>| {
        Isometry3::from_parts(
            Translation3::from(palm.translation.vector + offset),
            palm.rotation,
        )
    };
    let executor_like = IkParams {
        position_tolerance_m: 1e-3,
        orientation_tolerance_rad: 1e-2,
        max_restarts: 0,
        max_iterations: IkParams::default().iterations_per_seed,
        ..IkParams::default()
    };
    let pregrasp = arm.ik(
        &shifted(-rules.pregrasp_backoff_m * normal),
        goal,
        &executor_like,
    )?;
    arm.track_squeeze_and_lift(
        goal,
        palm,
        &normal,
        rules.clearance_m + rules.squeeze_depth_m,
        rules.lift_height_m,
        &executor_like,
    )
    .map_err(|lost| lost.error)?;
    Ok(pregrasp.q)
}
