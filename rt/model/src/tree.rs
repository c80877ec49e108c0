//! Forward kinematics of the whole tree below the root link, fingers included.
//!
//! For tests and tools (the simulator, the FK cross-check): it takes and returns maps keyed by
//! name and allocates. The 50 Hz cycle uses [`ArmChain`](crate::ArmChain) instead.

use std::collections::HashMap;

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

/// How a joint moves its child.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Motion {
    /// Rotation about the axis (revolute, continuous).
    Rotation(Unit<Vector3<f64>>),
    /// Translation along the axis (prismatic).
    Translation(Unit<Vector3<f64>>),
    /// No motion (fixed; floating, planar and spherical joints have no single coordinate and
    /// are held at their origin too).
    None,
}

/// Where a joint's value comes from.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Source {
    /// Its own entry in the joint map.
    Own,
    /// `multiplier · q[master] + offset`, with chains of mimics already composed.
    Mimic {
        master: String,
        multiplier: f64,
        offset: f64,
    },
}

/// One joint of the tree, in an order where every parent link comes before its children.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct TreeJoint {
    pub name: String,
    pub parent_link: usize,
    pub child_link: usize,
    pub origin_in_parent: Isometry3<f64>,
    pub motion: Motion,
    pub source: Source,
}

/// The links reachable from the root and the joints between them.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct KinematicTree {
    /// Link names; index 0 is the root.
    pub link_names: Vec<String>,
    /// Joints in parent-before-child order.
    pub joints: Vec<TreeJoint>,
}

impl KinematicTree {
    /// Pose of every link in the root frame. Joints missing from `joint_positions` are at 0;
    /// mimic joints follow their master whatever the map says about them.
    pub fn link_poses(
        &self,
        joint_positions: &HashMap<String, f64>,
    ) -> HashMap<String, Isometry3<f64>> {
        let mut poses = vec![Isometry3::identity(); self.link_names.len()];
        for joint in &self.joints {
            let value = match &joint.source {
                Source::Own => joint_positions.get(&joint.name).copied().unwrap_or(0.0),
                Source::Mimic {
                    master,
                    multiplier,
                    offset,
                } => multiplier * joint_positions.get(master).copied().unwrap_or(0.0) + offset,
            };
            let motion = match joint.motion {
                Motion::Rotation(axis) => Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_axis_angle(&axis, value),
                ),
                Motion::Translation(axis) => {
                    Isometry3::translation(axis.x * value, axis.y * value, axis.z * value)
                }
                Motion::None => Isometry3::identity(),
            };
            poses[joint.child_link] = poses[joint.parent_link] * joint.origin_in_parent * motion;
        }
        self.link_names.iter().cloned().zip(poses).collect()
    }
}
