//! Whether the executor's approach to a goal passes clear of the object and the table.
//!
//! The executor moves each arm from its rest posture, shoulders abducted (its q1), to the
//! pregrasp (q2: the goal's palm backed off along its normal) in a straight line in joint
//! space. One palm pose has several arm postures (a 7-joint arm; wrist roll ±2.2 rad are both
//! within the limits), and the line from q1 to some of them sweeps the hand through the object
//! (for a palm on a face that looks back at the torso, most do) or under the table top. This
//! predicts that line — the same q1, the same straight segment — and samples the arm's
//! collision boxes along it (from the upper arm to the open hand, as the robot model gives
//! them) against the object's geometry and its support plane, so the grasp can pick a posture
//! whose approach is clear.

use std::collections::HashMap;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use shm_schema::{Side, DOF};

use super::geometry::{ObjectGeometry, Profile};
use crate::{hand_base_link, RobotModel, ARM_JOINTS};

/// Samples along the approach segment.
const SAMPLES: usize = 32;

/// Collision boxes are sampled on a grid this fine, m.
const GRID_M: f64 = 0.04;

/// The geometry knows the support's height, not its edges. It is taken to reach this far to
/// either side of the torso's centre line — as wide as the arms' start beside it allows (the
/// hands start 0.78 m out; the simulator's table is 1.2 m wide) — and this far around the
/// object, m.
pub(crate) const SUPPORT_HALF_WIDTH_M: f64 = 0.6;

/// ... and to start in front of the torso, beyond this x, m.
const SUPPORT_FROM_X_M: f64 = 0.15;

/// A point this little under the support plane only grazes it (a fingertip brushing the
/// table's edge, or resting on it beside a low basin), m.
const SUPPORT_GRAZE_M: f64 = 0.01;

/// The arm's collision geometry as points fixed to its chain links: index 0–6 the seven joint
/// links (shoulder pitch … wrist yaw), 7 the hand base, which carries the whole open hand.
#[derive(Clone, Debug)]
pub(crate) struct ArmBody {
    points: Vec<(usize, Point3<f64>)>,
}

/// Chain links whose geometry is checked: the upper arm (shoulder yaw link) onward.
const FIRST_CHECKED_LINK: usize = 2;

impl ArmBody {
    /// The collision boxes of `side`'s arm from the upper arm to the fingertips, the hand open,
    /// each sampled on a [`GRID_M`] grid, as points in the frame of the chain link that carries
    /// them. Links without a box (a mesh-only vendor URDF) contribute nothing.
    pub fn of(model: &RobotModel, side: Side) -> ArmBody {
        let arm = model.arm(side);
        let urdf = model.urdf();
        let zero_pose = model.all_link_poses(&RobotModel::joint_map_26(&[0.0; DOF]));
        let chain_pose = arm.link_poses(&[0.0; ARM_JOINTS]);
        // The link each chain frame is: the child of each chain joint, and the hand base.
        let mut carrier: HashMap<&str, usize> = HashMap::new();
        for (index, joint) in arm.joints().iter().enumerate() {
            if let Some(urdf_joint) = urdf.joints.iter().find(|j| j.name == joint.name) {
                carrier.insert(urdf_joint.child.link.as_str(), index);
            }
        }
        carrier.insert(hand_base_link(side), ARM_JOINTS);
        let parent: HashMap<&str, &str> = urdf
            .joints
            .iter()
            .map(|j| (j.child.link.as_str(), j.parent.link.as_str()))
            .collect();
        let mut points = Vec::new();
        for link in &urdf.links {
            // Walk up fixed and finger joints to the chain link that carries this one.
            let mut name = link.name.as_str();
            let index = loop {
                if let Some(index) = carrier.get(name) {
                    break Some(*index);
                }
                match parent.get(name) {
                    Some(up) => name = up,
                    None => break None,
                }
            };
            let (Some(index), Some(link_pose)) = (index, zero_pose.get(&link.name)) else {
                continue;
            };
            if index < FIRST_CHECKED_LINK {
                continue;
            }
            let frame = if index == ARM_JOINTS {
                arm.hand_base_pose(&[0.0; ARM_JOINTS])
            } else {
                chain_pose[index]
            };
            let link_in_carrier = frame.inverse() * link_pose;
            for collision in &link.collision {
                let urdf_rs::Geometry::Box { size } = &collision.geometry else {
                    continue;
                };
                let [x, y, z] = collision.origin.xyz.0;
                let [roll, pitch, yaw] = collision.origin.rpy.0;
                let box_in_carrier = link_in_carrier
                    * Isometry3::from_parts(
                        Translation3::new(x, y, z),
                        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
                    );
                let steps = size.map(|extent| (extent / GRID_M).ceil().max(1.0) as usize);
                for i in 0..=steps[0] {
                    for j in 0..=steps[1] {
                        for k in 0..=steps[2] {
                            let at = |n: usize, of: usize, extent: f64| {
                                extent * (n as f64 / of as f64 - 0.5)
                            };
                            let local = Point3::new(
                                at(i, steps[0], size[0]),
                                at(j, steps[1], size[1]),
                                at(k, steps[2], size[2]),
                            );
                            points.push((index, box_in_carrier * local));
                        }
                    }
                }
            }
        }
        ArmBody { points }
    }
}

/// Whether `point` (torso frame) lies within `margin_m` of the object, or under its support
/// plane where the support is taken to be.
fn collides(geometry: &ObjectGeometry, point: &Vector3<f64>, margin_m: f64) -> bool {
    let near_object = (point.xy() - geometry.centroid_in_torso.xy()).norm() < SUPPORT_HALF_WIDTH_M;
    let over_support =
        point.x > SUPPORT_FROM_X_M && (point.y.abs() < SUPPORT_HALF_WIDTH_M || near_object);
    if over_support && point.z < geometry.support_z_m - SUPPORT_GRAZE_M {
        return true;
    }
    if point.z < geometry.support_z_m - margin_m || point.z > geometry.top_z_m + margin_m {
        return false;
    }
    let offset = point - geometry.centroid_in_torso;
    match geometry.profile {
        Profile::BoxLike => {
            let u = offset.dot(&geometry.axis(0)).abs();
            let v = offset.dot(&geometry.axis(1)).abs();
            u < geometry.half_extent_m[0] + margin_m && v < geometry.half_extent_m[1] + margin_m
        }
        Profile::RoundWalled { .. } => {
            offset.xy().norm() < geometry.half_width_at(0, point.z) + margin_m
        }
        Profile::Ball { radius_m } => offset.norm() < radius_m + margin_m,
    }
}

/// Whether the straight joint-space segment from `start` to `pregrasp` keeps `side`'s arm
/// `margin_m` clear of the object and above its support plane.
pub(crate) fn approach_is_clear(
    model: &RobotModel,
    body: &ArmBody,
    side: Side,
    geometry: &ObjectGeometry,
    start: &[f64; ARM_JOINTS],
    pregrasp: &[f64; ARM_JOINTS],
    margin_m: f64,
) -> bool {
    let arm = model.arm(side);
    for sample in 0..=SAMPLES {
        let t = sample as f64 / SAMPLES as f64;
        let mut q = [0.0; ARM_JOINTS];
        for (joint, value) in q.iter_mut().enumerate() {
            *value = start[joint] + t * (pregrasp[joint] - start[joint]);
        }
        let frames = arm.link_poses(&q);
        let hit = body
            .points
            .iter()
            .any(|(index, point)| collides(geometry, &(frames[*index] * point).coords, margin_m));
        if hit {
            return false;
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arm_body_covers_upper_arm_to_fingertips() {
        let model = RobotModel::own().expect("own model loads");
        for side in Side::BOTH {
            let body = ArmBody::of(&model, side);
            let carried: std::collections::BTreeSet<usize> =
                body.points.iter().map(|(index, _)| *index).collect();
            assert_eq!(
                carried.into_iter().collect::<Vec<_>>(),
                vec![2, 3, 4, 5, 6, 7],
                "{side:?}"
            );
            // The open fingers reach about 15 cm past the palm origin.
            let arm = model.arm(side);
            let palm = arm.palm_pose(&[0.0; ARM_JOINTS]);
            let hand_base = arm.hand_base_pose(&[0.0; ARM_JOINTS]);
            let reach_m = body
                .points
                .iter()
                .filter(|(index, _)| *index == ARM_JOINTS)
                .map(|(_, p)| (palm.inverse() * (hand_base * p)).x)
                .fold(f64::NEG_INFINITY, f64::max);
            assert!((0.13..0.17).contains(&reach_m), "{side:?}: {reach_m}");
        }
    }
}
