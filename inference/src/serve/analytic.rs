//! The analytic baselines' one candidate, from the geometry the cloud shows
//! (`ObjectGeometry::from_cloud`): "without DDPM", the analytic bimanual grasp
//! (`analytic_grasp`: palms symmetric about the object's centre) with both hands fully open;
//! "single hand", one hand pinching the top edge on its own side (`one_hand_grasp`). They
//! read the cloud only, never the simulator's truth, and need no checkpoint.

use bdg_model::grasp::{analytic_grasp, one_hand_grasp, GraspRules, ObjectGeometry};
use bdg_model::RobotModel;
use shm_schema::{hand_rad_from_normalised, Side, DOF, JOINT_LIMITS};

use crate::clip::clip_to_joint_limits;
use crate::model::Sample;

/// A goal with both hands at the open end of their range: the Inspire's normalised 1 (open)
/// through the one map to radians, so "open" is decided where the hand's convention is.
pub fn with_hands_open(mut joints_rad: [f64; DOF]) -> [f64; DOF] {
    for side in Side::BOTH {
        for (joint, value) in joints_rad[side.hand()].iter_mut().enumerate() {
            *value = hand_rad_from_normalised(1.0, joint);
        }
    }
    joints_rad
}

/// The baseline's candidate for `points` (torso frame, m), clipped to the joint limits like a
/// sample (a non-finite value leaves it invalid, never clipped into a pose); or why the cloud
/// gives no geometry or no reachable grasp.
pub fn analytic_sample(
    robot: &RobotModel,
    points: &[[f32; 3]],
    rules: &GraspRules,
) -> Result<Sample, String> {
    let geometry = ObjectGeometry::from_cloud(points)
        .map_err(|error| format!("no object geometry in the cloud: {error}"))?;
    let grasp = analytic_grasp(robot, &geometry, rules).map_err(|error| {
        format!(
            "no analytic grasp of the {:?} seen: {error}",
            geometry.profile
        )
    })?;
    Ok(clipped_sample(with_hands_open(grasp.joints_rad)))
}

/// The resting arm's values in a single-hand goal: every joint at 0 moved inside its limits,
/// the hand open. The executor in one-hand mode holds that arm where it is and never reads
/// them; they are there so the goal passes the same limit check as any other.
pub fn resting_goal_rad() -> [f64; DOF] {
    let mut joints_rad = with_hands_open([0.0; DOF]);
    for (value, limit) in joints_rad.iter_mut().zip(JOINT_LIMITS.iter()) {
        *value = value.clamp(limit.lower_rad, limit.upper_rad);
    }
    joints_rad
}

/// The single-hand baseline's candidate for `points` (torso frame, m): `side`'s hand pinching
/// the top edge on its own side, the other arm at [`resting_goal_rad`]; or why the cloud
/// gives no geometry or no reachable pinch.
pub fn single_hand_sample(
    robot: &RobotModel,
    points: &[[f32; 3]],
    rules: &GraspRules,
    side: Side,
) -> Result<Sample, String> {
    let geometry = ObjectGeometry::from_cloud(points)
        .map_err(|error| format!("no object geometry in the cloud: {error}"))?;
    let grasp =
        one_hand_grasp(robot, &geometry, rules, side, &resting_goal_rad()).map_err(|error| {
            format!(
                "no {side:?}-hand pinch of the {} seen: {error}",
                geometry.profile.name()
            )
        })?;
    Ok(clipped_sample(grasp.joints_rad))
}

/// A baseline's goal as a sample: clipped to the joint limits like a network's (a non-finite
/// value leaves it invalid, never clipped into a pose).
fn clipped_sample(mut joints_rad: [f64; DOF]) -> Sample {
    match clip_to_joint_limits(&mut joints_rad) {
        Ok(clipped) => Sample {
            joints_rad,
            clipped,
            invalid: None,
        },
        Err(error) => Sample {
            joints_rad,
            clipped: 0,
            invalid: Some(error.to_string()),
        },
    }
}
