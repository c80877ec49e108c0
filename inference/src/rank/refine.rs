//! Refining a sample's palms onto the object seen before it is ranked.
//!
//! A diffusion sample puts the palms about where they belong, but often tilted off the face,
//! short of it or over its top: on the training split the learned grasps that slid in the lift
//! had palms tilted down ~20° whose squeeze was stopped by a fingertip before the palm pad met
//! the face. This step keeps what the sample chose — which faces, where along them, the fingers'
//! direction on the face, the hand preshape, the arm's posture — and puts each palm where the
//! analytic grasp would: its normal onto the face it presses (a box's face normal, a wall's
//! direction to the axis, level; a ball's toward the centre), its height
//! [`RefineConfig::below_top_m`] under the top of a box or a wall (a ball's equator), and
//! [`RefineConfig::clearance_m`]
//! outside the object's solid fitted to the cloud (`ObjectGeometry::from_cloud`, hidden faces
//! included). The arm reaches that palm pose by IK seeded at the sample's own joints, without
//! restarts, so it stays next to the sample in joint space; an arm whose palm would have to
//! move or turn farther than the bounds (the sample did not mean that face), or whose IK does
//! not converge, keeps the sample's joints. Nothing here reads the simulator's truth: the cloud,
//! the robot model and the sample only.

use bdg_model::grasp::{ObjectGeometry, Profile};
use bdg_model::{arm_q, IkParams, RobotModel};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use shm_schema::Side;

use super::contact::{distance_bound_m, travel_to_surface_m};
use crate::clip::clip_to_joint_limits;
use crate::error::InferenceError;
use crate::model::Sample;

/// The `[inference.refine]` table: whether samples are refined, and its bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RefineConfig {
    /// Refine every sample before the ranking.
    pub enabled: bool,
    /// How far outside the object's solid each refined palm stops, m (the analytic grasp's
    /// `GraspRules::clearance_m`: the squeeze closes it).
    pub clearance_m: f64,
    /// Farthest a palm may be moved, m; a palm farther off keeps the sample's joints.
    pub max_shift_m: f64,
    /// Most a palm normal may be turned, rad; likewise.
    pub max_turn_rad: f64,
    /// How far under the top of a box or a wall each palm origin stands, m (the analytic
    /// grasp's first tilt, `PalmTilt::THUMB_OVER_TOP`: 1.2 cm).
    pub below_top_m: f64,
}

impl Default for RefineConfig {
    fn default() -> Self {
        RefineConfig {
            enabled: true,
            clearance_m: 0.01,
            max_shift_m: 0.08,
            max_turn_rad: 0.6,
            below_top_m: 0.012,
        }
    }
}

impl RefineConfig {
    /// Every bound finite and in its range.
    pub fn validate(&self) -> Result<(), InferenceError> {
        for (name, value, low, high) in [
            ("clearance_m", self.clearance_m, 0.0, 0.2),
            ("max_shift_m", self.max_shift_m, 0.0, 0.5),
            ("max_turn_rad", self.max_turn_rad, 0.0, std::f64::consts::PI),
            ("below_top_m", self.below_top_m, 0.0, 0.5),
        ] {
            // NaN fails both comparisons.
            if !(value >= low && value <= high) {
                return Err(InferenceError::Config(format!(
                    "refine {name} = {value} is outside [{low}, {high}]"
                )));
            }
        }
        Ok(())
    }
}

/// IK iterations for one arm's refinement (the pregrasp's budget: the target is near the
/// seed, so a few tens suffice; an arm that needs more keeps the sample's joints).
const REFINE_IK_ITERATIONS: usize = 150;

/// What the refinement did to one candidate, per arm `[left, right]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Refinement {
    /// Whether the arm was moved onto the refined palm pose.
    pub moved: [bool; 2],
    /// How far its palm moved, m (0 when not moved).
    pub shift_m: [f64; 2],
    /// How far its palm normal turned, rad (0 when not moved).
    pub turn_rad: [f64; 2],
    /// Why an arm kept the sample's joints (None: moved, or the sample is invalid).
    pub kept_because: [Option<Kept>; 2],
}

/// Why an arm kept the sample's joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kept {
    /// The palm normal is within ~6° of vertical: no level direction to turn it to.
    NormalVertical,
    /// Turning it onto the face would take more than [`RefineConfig::max_turn_rad`].
    TurnTooLarge,
    /// The face is farther than [`RefineConfig::max_shift_m`] from the palm (or its normal's
    /// line meets the solid nowhere within it).
    FaceOutOfReach,
    /// The arm's IK from the sample's joints did not converge on the refined palm pose.
    IkUnsolved,
}

impl Refinement {
    const NONE: Refinement = Refinement {
        moved: [false; 2],
        shift_m: [0.0; 2],
        turn_rad: [0.0; 2],
        kept_because: [None; 2],
    };
}

/// The normal a palm at `position` with normal `normal` should have on the object: a box's
/// inward face normal nearest the palm's level normal, a wall's level direction to the axis, a
/// ball's direction to the centre; None when the palm normal is too near vertical to say which
/// face it means.
fn target_normal(
    geometry: &ObjectGeometry,
    position: &Vector3<f64>,
    normal: &Vector3<f64>,
) -> Option<Vector3<f64>> {
    let level = Vector3::new(normal.x, normal.y, 0.0).try_normalize(0.1);
    match geometry.profile {
        Profile::Ball { .. } => (geometry.centroid_in_torso - position).try_normalize(1e-6),
        Profile::BoxLike => {
            let level = level?;
            [0, 1]
                .iter()
                .flat_map(|&axis| [geometry.axis(axis), -geometry.axis(axis)])
                .max_by(|a, b| a.dot(&level).total_cmp(&b.dot(&level)))
        }
        Profile::RoundWalled { .. } => {
            level?;
            let inward = geometry.centroid_in_torso - position;
            Vector3::new(inward.x, inward.y, 0.0).try_normalize(1e-6)
        }
    }
}

/// Where along `normal` from `position` the palm stands `clearance_m` outside the solid: the
/// signed distance to move, m (positive: toward the object); None when the line misses it
/// within `reach_m` either way.
fn shift_to_clearance_m(
    geometry: &ObjectGeometry,
    position: &Vector3<f64>,
    normal: &Vector3<f64>,
    clearance_m: f64,
    reach_m: f64,
) -> Option<f64> {
    if distance_bound_m(geometry, position) > 0.0 {
        let travel = travel_to_surface_m(geometry, position, normal, reach_m)?;
        return Some(travel - clearance_m);
    }
    // Inside the solid: back out along the normal to where the bound turns positive.
    let mut back = 0.0;
    while back <= reach_m {
        let distance = distance_bound_m(geometry, &(position - back * normal));
        if distance >= 0.0 {
            return Some(-(back + clearance_m));
        }
        back += (-distance).max(5e-4);
    }
    None
}

/// The sample with its palms moved onto the object as the module describes, and what moved.
/// A sample that is invalid (non-finite) is returned as it is.
pub fn refine_sample(
    model: &RobotModel,
    geometry: &ObjectGeometry,
    config: &RefineConfig,
    sample: &Sample,
) -> (Sample, Refinement) {
    if sample.invalid.is_some() {
        return (sample.clone(), Refinement::NONE);
    }
    let params = IkParams {
        max_iterations: REFINE_IK_ITERATIONS,
        iterations_per_seed: REFINE_IK_ITERATIONS,
        ..IkParams::pregrasp()
    };
    let mut refined = sample.clone();
    let mut report = Refinement::NONE;
    for side in Side::BOTH {
        let s = side.index();
        let arm = model.arm(side);
        let q_arm = arm_q(side, &sample.joints_rad);
        let palm = arm.palm_pose(&q_arm);
        let normal = palm.rotation * Vector3::z();
        let mut position = palm.translation.vector;
        position.z = match geometry.profile {
            Profile::Ball { .. } => geometry.centroid_in_torso.z,
            Profile::BoxLike | Profile::RoundWalled { .. } => geometry.top_z_m - config.below_top_m,
        };
        let Some(onto_face) = target_normal(geometry, &position, &normal) else {
            report.kept_because[s] = Some(Kept::NormalVertical);
            continue;
        };
        let turn = normal.angle(&onto_face);
        if turn > config.max_turn_rad {
            report.kept_because[s] = Some(Kept::TurnTooLarge);
            continue;
        }
        let Some(shift) = shift_to_clearance_m(
            geometry,
            &position,
            &onto_face,
            config.clearance_m,
            config.max_shift_m,
        ) else {
            report.kept_because[s] = Some(Kept::FaceOutOfReach);
            continue;
        };
        let target_position = position + shift * onto_face;
        let moved_by = (target_position - palm.translation.vector).norm();
        if moved_by > config.max_shift_m {
            report.kept_because[s] = Some(Kept::FaceOutOfReach);
            continue;
        }
        let rotation = UnitQuaternion::rotation_between(&normal, &onto_face)
            .unwrap_or_else(UnitQuaternion::identity)
            * palm.rotation;
        let target = Isometry3::from_parts(Translation3::from(target_position), rotation);
        let Ok(solution) = arm.ik(&target, &q_arm, &params) else {
            report.kept_because[s] = Some(Kept::IkUnsolved);
            continue;
        };
        refined.joints_rad[side.arm()].copy_from_slice(&solution.q);
        report.moved[s] = true;
        report.shift_m[s] = moved_by;
        report.turn_rad[s] = turn;
    }
    // IK keeps every joint inside its limits; the clip is the one rule every goal passes.
    match clip_to_joint_limits(&mut refined.joints_rad) {
        Ok(clipped) => refined.clipped += clipped,
        Err(_) => return (sample.clone(), Refinement::NONE),
    }
    (refined, report)
}

/// A refined copy of a sample whose palms moved.
#[derive(Debug, Clone, PartialEq)]
pub struct RefinedSample {
    /// The index of the sample it was made from.
    pub from: usize,
    /// The refined goal.
    pub sample: Sample,
    /// What moved.
    pub refinement: Refinement,
}

/// The refined copy of every sample of `samples` whose palms moved onto the object `cloud`
/// (torso frame, m) shows: ranked beside the samples they came from, so that a refinement
/// the executor cannot run (a lowered hand in the table beside a flat box) leaves the sample
/// as it was. None when the cloud gives no solid (too few or degenerate points).
pub fn refined_samples(
    model: &RobotModel,
    cloud: &[[f32; 3]],
    config: &RefineConfig,
    samples: &[Sample],
) -> Vec<RefinedSample> {
    let Ok(geometry) = ObjectGeometry::from_cloud(cloud) else {
        return Vec::new();
    };
    samples
        .iter()
        .enumerate()
        .filter_map(|(from, sample)| {
            let (refined, refinement) = refine_sample(model, &geometry, config, sample);
            refinement
                .moved
                .iter()
                .any(|&m| m)
                .then_some(RefinedSample {
                    from,
                    sample: refined,
                    refinement,
                })
        })
        .collect()
}
