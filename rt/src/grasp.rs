//! The analytic bimanual grasp: palms on two opposite faces of an object, at the height and
//! depth of its centroid, fingers forward. It is the scripted goal of `bdg demo --scripted` and
//! the "no DDPM" baseline of the ablations (symmetric open palms at the centroid).

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use shm_schema::{Side, DOF};

use crate::model::{IkError, IkParams, RobotModel, ARM_JOINTS};

/// An object to hug, as far as the analytic grasp needs to know it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HugTarget {
    /// Centroid of the object in the torso frame, m.
    pub centroid_in_torso: Vector3<f64>,
    /// Half the object's extent along the torso y axis (between the palms), m.
    pub half_width_m: f64,
    /// Palms stop this far outside the faces; the squeeze closes the gap, m.
    pub clearance_m: f64,
}

/// Why no analytic grasp was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraspError {
    /// A target value was not finite or not positive.
    #[error("hug target {name} = {value} is invalid")]
    InvalidTarget {
        /// Field.
        name: &'static str,
        /// Value.
        value: f64,
    },
    /// A palm pose was out of reach.
    #[error("{side:?} palm at {palm_in_torso_m:?} m is out of reach: {source}")]
    Unreachable {
        /// Which arm.
        side: Side,
        /// Where the palm should have gone.
        palm_in_torso_m: [f64; 3],
        /// The IK failure.
        source: IkError,
    },
}

/// Palm pose for `side` on the face of the target: palm normal pointing into the object (toward
/// the torso's y = centroid plane), fingers along +x (away from the robot).
pub fn palm_on_face(side: Side, target: &HugTarget) -> Isometry3<f64> {
    let outward = match side {
        Side::Left => 1.0,
        Side::Right => -1.0,
    };
    let position = target.centroid_in_torso
        + Vector3::new(
            0.0,
            outward * (target.half_width_m + target.clearance_m),
            0.0,
        );
    let normal = Vector3::new(0.0, -outward, 0.0);
    let fingers = Vector3::x();
    let third = normal.cross(&fingers);
    let axes = Matrix3::from_columns(&[fingers, third, normal]);
    Isometry3::from_parts(
        Translation3::from(position),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes)),
    )
}

/// Seed of the IK: elbows bent, forearms forward, a pose near the hug.
fn hug_seed(side: Side) -> [f64; ARM_JOINTS] {
    let mirror = match side {
        Side::Left => 1.0,
        Side::Right => -1.0,
    };
    [-0.4, 0.2 * mirror, 0.0, 1.2, 0.0, 0.0, 0.0]
}

/// The 26 goal values for hugging `target`: both arms by IK, hands open.
pub fn analytic_grasp(model: &RobotModel, target: &HugTarget) -> Result<[f64; DOF], GraspError> {
    for (name, value) in [
        ("centroid x", target.centroid_in_torso.x),
        ("centroid y", target.centroid_in_torso.y),
        ("centroid z", target.centroid_in_torso.z),
        ("clearance_m", target.clearance_m),
    ] {
        if !value.is_finite() {
            return Err(GraspError::InvalidTarget { name, value });
        }
    }
    if !(target.half_width_m.is_finite() && target.half_width_m > 0.0) {
        return Err(GraspError::InvalidTarget {
            name: "half_width_m",
            value: target.half_width_m,
        });
    }
    let mut goal = [0.0; DOF];
    let params = IkParams {
        position_tolerance_m: 5e-4,
        orientation_tolerance_rad: 5e-3,
        ..IkParams::default()
    };
    for side in Side::BOTH {
        let palm = palm_on_face(side, target);
        let solution = model
            .arm(side)
            .ik(&palm, &hug_seed(side), &params)
            .map_err(|source| GraspError::Unreachable {
                side,
                palm_in_torso_m: [
                    palm.translation.vector.x,
                    palm.translation.vector.y,
                    palm.translation.vector.z,
                ],
                source,
            })?;
        goal[side.arm()].copy_from_slice(&solution.q);
    }
    Ok(goal)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn palms_face_each_other_on_opposite_faces() {
        let target = HugTarget {
            centroid_in_torso: Vector3::new(0.45, 0.0, 0.1),
            half_width_m: 0.2,
            clearance_m: 0.01,
        };
        let left = palm_on_face(Side::Left, &target);
        let right = palm_on_face(Side::Right, &target);
        assert!((left.translation.vector.y - 0.21).abs() < 1e-12);
        assert!((right.translation.vector.y + 0.21).abs() < 1e-12);
        let left_normal = left.rotation * Vector3::z();
        let right_normal = right.rotation * Vector3::z();
        assert!((left_normal + Vector3::y()).norm() < 1e-12);
        assert!((right_normal - Vector3::y()).norm() < 1e-12);
    }

    #[test]
    fn nan_centroid_is_rejected() {
        let model = RobotModel::own().expect("own model loads");
        let target = HugTarget {
            centroid_in_torso: Vector3::new(f64::NAN, 0.0, 0.1),
            half_width_m: 0.2,
            clearance_m: 0.01,
        };
        assert!(matches!(
            analytic_grasp(&model, &target),
            Err(GraspError::InvalidTarget { .. })
        ));
    }
}
