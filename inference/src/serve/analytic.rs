//! The "without DDPM" baseline's one candidate: the analytic bimanual grasp of the geometry the
//! cloud shows (`ObjectGeometry::from_cloud`, then `analytic_grasp`: palms symmetric about the
//! object's centre), with both hands fully open. It reads the cloud only, never the
//! simulator's truth, and needs no checkpoint.

use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use bdg_model::RobotModel;
use shm_schema::{hand_rad_from_normalised, Side, DOF};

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
    let mut joints_rad = with_hands_open(grasp.joints_rad);
    Ok(match clip_to_joint_limits(&mut joints_rad) {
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
    })
}
