//! The analytic bimanual grasp: palms flat on two opposite faces of the object, centred on them
//! in depth, fingers forward. It is the scripted goal of `bdg demo --scripted` and the
//! "no DDPM" baseline of the ablations (symmetric open palms on the object).
//!
//! Height: not at the centroid but just below the top edge, fingers tilted down. The H1-2
//! wrist stands about 1.5 cm proud of the palm plane behind the palm, and the RH56DFTP thumb
//! 2–4 cm proud on its side: with the fingers horizontal at the centroid's height the palm
//! never reaches a flat face (measured in the simulator: it stops 4.9 cm off the face and only
//! the thumbs press). With the palm a centimetre below the top edge and the fingers 45° down,
//! the thumb and the wrist pass over the top edge — the way a person carries a box from the
//! sides, thumbs on top.

use nalgebra::{Isometry3, Matrix3, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};
use shm_schema::{ObjectTruth, Side, DOF};

use crate::{IkError, IkParams, RobotModel, ARM_JOINTS};

/// An object to hug, as far as the analytic grasp needs to know it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HugTarget {
    /// Centroid of the object in the torso frame, m.
    pub centroid_in_torso: Vector3<f64>,
    /// Half the object's extent along the torso y axis (between the palms), m.
    pub half_width_m: f64,
    /// Half the object's height (torso z), m.
    pub half_height_m: f64,
}

impl HugTarget {
    /// The target of the object in a simulator (or motion-capture) report: its centroid, and
    /// half its bounding box's extent along the torso's y and z axes, whatever its orientation.
    pub fn from_object_truth(truth: &ObjectTruth) -> Self {
        let [x, y, z] = truth.object_in_torso.translation_m;
        let [qx, qy, qz, qw] = truth.object_in_torso.rotation_xyzw;
        let rotation = UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz));
        let extent = Vector3::from(truth.object_extent_m);
        let half_extent_along = |torso_axis: usize| {
            0.5 * (0..3)
                .map(|axis| {
                    let mut edge = Vector3::zeros();
                    edge[axis] = extent[axis];
                    (rotation * edge)[torso_axis].abs()
                })
                .sum::<f64>()
        };
        HugTarget {
            centroid_in_torso: Vector3::new(x, y, z),
            half_width_m: half_extent_along(1),
            half_height_m: half_extent_along(2),
        }
    }
}

/// How the palms meet the faces.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HugShape {
    /// Palms stop this far outside the faces; the squeeze closes the gap, m.
    pub clearance_m: f64,
    /// Palm origin this far below the top edge, m (see the module doc).
    pub palm_below_top_m: f64,
    /// Fingers this far below horizontal, rad.
    pub fingers_down_rad: f64,
}

impl Default for HugShape {
    fn default() -> Self {
        HugShape {
            clearance_m: 0.01,
            palm_below_top_m: 0.012,
            fingers_down_rad: std::f64::consts::FRAC_PI_4,
        }
    }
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
        source: Box<IkError>,
    },
}

/// Palm pose for `side` on the face of the target: palm normal pointing into the object,
/// fingers forward and tilted down by the shape's angle.
pub fn palm_on_face(side: Side, target: &HugTarget, shape: &HugShape) -> Isometry3<f64> {
    let outward = match side {
        Side::Left => 1.0,
        Side::Right => -1.0,
    };
    let centroid = target.centroid_in_torso;
    let position = Vector3::new(
        centroid.x,
        centroid.y + outward * (target.half_width_m + shape.clearance_m),
        centroid.z + target.half_height_m - shape.palm_below_top_m,
    );
    let normal = Vector3::new(0.0, -outward, 0.0);
    let fingers = Vector3::new(
        shape.fingers_down_rad.cos(),
        0.0,
        -shape.fingers_down_rad.sin(),
    );
    let third = normal.cross(&fingers);
    let axes = Matrix3::from_columns(&[fingers, third, normal]);
    Isometry3::from_parts(
        Translation3::from(position),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes)),
    )
}

/// Seed of the IK: a configuration near the hug (found by IK on the default box).
fn hug_seed(side: Side) -> [f64; ARM_JOINTS] {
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

/// The 26 goal values for hugging `target`: both arms by IK, hands open.
pub fn analytic_grasp(
    model: &RobotModel,
    target: &HugTarget,
    shape: &HugShape,
) -> Result<[f64; DOF], GraspError> {
    for (name, value) in [
        ("centroid x", target.centroid_in_torso.x),
        ("centroid y", target.centroid_in_torso.y),
        ("centroid z", target.centroid_in_torso.z),
        ("clearance_m", shape.clearance_m),
        ("palm_below_top_m", shape.palm_below_top_m),
        ("fingers_down_rad", shape.fingers_down_rad),
    ] {
        if !value.is_finite() {
            return Err(GraspError::InvalidTarget { name, value });
        }
    }
    for (name, value) in [
        ("half_width_m", target.half_width_m),
        ("half_height_m", target.half_height_m),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(GraspError::InvalidTarget { name, value });
        }
    }
    let mut goal = [0.0; DOF];
    let params = IkParams {
        position_tolerance_m: 5e-4,
        orientation_tolerance_rad: 5e-3,
        ..IkParams::default()
    };
    for side in Side::BOTH {
        let palm = palm_on_face(side, target, shape);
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
                source: Box::new(source),
            })?;
        goal[side.arm()].copy_from_slice(&solution.q);
    }
    Ok(goal)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_box() -> HugTarget {
        HugTarget {
            centroid_in_torso: Vector3::new(0.45, 0.0, 0.125),
            half_width_m: 0.2,
            half_height_m: 0.125,
        }
    }

    #[test]
    fn palms_face_each_other_on_opposite_faces_below_the_top_edge() {
        let shape = HugShape::default();
        let left = palm_on_face(Side::Left, &default_box(), &shape);
        let right = palm_on_face(Side::Right, &default_box(), &shape);
        assert!((left.translation.vector.y - 0.21).abs() < 1e-12);
        assert!((right.translation.vector.y + 0.21).abs() < 1e-12);
        assert!((left.translation.vector.z - 0.238).abs() < 1e-12);
        let left_normal = left.rotation * Vector3::z();
        let right_normal = right.rotation * Vector3::z();
        assert!((left_normal + Vector3::y()).norm() < 1e-12);
        assert!((right_normal - Vector3::y()).norm() < 1e-12);
        let fingers = left.rotation * Vector3::x();
        assert!(fingers.x > 0.7 && fingers.z < -0.7);
    }

    #[test]
    fn the_default_box_is_reachable_and_palms_land_where_asked() {
        let model = RobotModel::own().expect("own model loads");
        let shape = HugShape::default();
        let goal = analytic_grasp(&model, &default_box(), &shape).expect("reachable");
        for side in Side::BOTH {
            let reached = model.arm(side).palm_pose(&crate::arm_q(side, &goal));
            let wanted = palm_on_face(side, &default_box(), &shape);
            assert!((reached.translation.vector - wanted.translation.vector).norm() < 1e-3);
        }
    }

    #[test]
    fn a_yawed_object_is_measured_along_the_torso_axes() {
        use shm_schema::Zeroable;
        let mut truth = ObjectTruth::zeroed();
        truth.object_in_torso.translation_m = [0.45, 0.0, 0.125];
        // 90° about z: the object's x extent now lies along the torso's y.
        let half = std::f64::consts::FRAC_1_SQRT_2;
        truth.object_in_torso.rotation_xyzw = [0.0, 0.0, half, half];
        truth.object_extent_m = [0.40, 0.30, 0.25];
        let target = HugTarget::from_object_truth(&truth);
        assert!((target.half_width_m - 0.20).abs() < 1e-9);
        assert!((target.half_height_m - 0.125).abs() < 1e-9);
        assert!((target.centroid_in_torso.x - 0.45).abs() < 1e-12);
    }

    #[test]
    fn nan_centroid_is_rejected() {
        let model = RobotModel::own().expect("own model loads");
        let mut target = default_box();
        target.centroid_in_torso.x = f64::NAN;
        assert!(matches!(
            analytic_grasp(&model, &target, &HugShape::default()),
            Err(GraspError::InvalidTarget { .. })
        ));
    }
}
