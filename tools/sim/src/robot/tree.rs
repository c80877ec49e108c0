//! The URDF tree walked from the torso: which links share a body, where each body starts,
//! the movable joints between bodies, and every joint's value for a 26-vector (mimic chains
//! resolved).

use std::collections::HashMap;

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use rapier3d::prelude::RigidBodyHandle;
use shm_schema::DOF;

use super::build::{axis_alignment, is_hand_link, link_side};
use super::{Placement, RobotBody, ROOT_LINK};
use crate::convert::urdf_pose;
use crate::error::SimError;

/// Finds the (ultimate) master of a mimic chain and the chained multiplier and offset.
pub(super) fn resolve_mimic(
    joint: &str,
    joints: &HashMap<&str, &urdf_rs::Joint>,
) -> Result<(String, f64, f64), SimError> {
    let mut name = joint.to_owned();
    let (mut multiplier, mut offset) = (1.0, 0.0);
    for _ in 0..16 {
        let Some(j) = joints.get(name.as_str()) else {
            return Err(SimError::Model(format!(
                "mimic chain of {joint} names unknown joint {name}"
            )));
        };
        match &j.mimic {
            None => return Ok((name, multiplier, offset)),
            Some(mimic) => {
                let m = mimic.multiplier.unwrap_or(1.0);
                let o = mimic.offset.unwrap_or(0.0);
                // q = m·q_master + o, and q_master itself may mimic another joint.
                offset += multiplier * o;
                multiplier *= m;
                name = mimic.joint.clone();
            }
        }
    }
    Err(SimError::Model(format!(
        "mimic chain of {joint} is longer than 16 joints (a cycle?)"
    )))
}

/// Value of every URDF revolute joint for a 26-vector (mimic joints from their masters).
pub(crate) fn joint_values(
    robot: &urdf_rs::Robot,
    q26: &[f64; DOF],
) -> Result<HashMap<String, f64>, SimError> {
    let by_name: HashMap<&str, &urdf_rs::Joint> =
        robot.joints.iter().map(|j| (j.name.as_str(), j)).collect();
    let mut values = HashMap::new();
    for joint in &robot.joints {
        if !matches!(
            joint.joint_type,
            urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous
        ) {
            continue;
        }
        let (master, multiplier, offset) = resolve_mimic(&joint.name, &by_name)?;
        let value = match shm_schema::joint_index(&master) {
            Some(i) => multiplier * q26[i] + offset,
            None => offset,
        };
        values.insert(joint.name.clone(), value);
    }
    Ok(values)
}

/// A movable joint found while walking the tree, created once all bodies exist.
pub(super) struct PendingJoint<'a> {
    pub(super) parent_body: usize,
    pub(super) child_body: usize,
    pub(super) frame_in_parent: Isometry3<f64>,
    pub(super) frame_in_child: Isometry3<f64>,
    pub(super) impulse: bool,
    pub(super) joint: &'a urdf_rs::Joint,
}

/// The robot's bodies before they exist in the world: which links share a body, each body's
/// pose, and the movable joints between them.
pub(super) struct Layout<'a> {
    pub(super) bodies: Vec<RobotBody>,
    pub(super) body_pose: Vec<Isometry3<f64>>,
    pub(super) placements: HashMap<String, Placement>,
    pub(super) order: Vec<String>,
    pub(super) pending_joints: Vec<PendingJoint<'a>>,
}

/// Walks the URDF tree breadth-first from the torso, merging links joined by fixed joints into
/// one body and giving each chain that hangs off the torso its own fixed mount (so each arm is
/// a separate multibody).
pub(super) fn lay_out<'a>(
    urdf: &'a urdf_rs::Robot,
    links: &HashMap<&str, &urdf_rs::Link>,
    values: &HashMap<String, f64>,
) -> Result<Layout<'a>, SimError> {
    // Children of each link, in file order (deterministic).
    let mut children: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
    for joint in &urdf.joints {
        children
            .entry(joint.parent.link.as_str())
            .or_default()
            .push(joint);
    }

    let mut bodies = vec![RobotBody {
        handle: RigidBodyHandle::invalid(),
        link: ROOT_LINK.to_owned(),
        pads: Vec::new(),
        fixed: true,
    }];
    // Pose in the torso frame of each body.
    let mut body_pose = vec![Isometry3::identity()];
    let mut placements: HashMap<String, Placement> = HashMap::new();
    placements.insert(
        ROOT_LINK.to_owned(),
        Placement {
            body: 0,
            link_in_body: Isometry3::identity(),
        },
    );
    let mut pending_joints: Vec<PendingJoint> = Vec::new();

    // Breadth-first over the tree from the torso.
    let mut queue = std::collections::VecDeque::from([ROOT_LINK.to_owned()]);
    let mut order = Vec::new();
    while let Some(link_name) = queue.pop_front() {
        order.push(link_name.clone());
        let parent = placements[&link_name].clone();
        for joint in children.get(link_name.as_str()).into_iter().flatten() {
            let child = joint.child.link.as_str();
            if !links.contains_key(child) {
                return Err(SimError::Model(format!(
                    "joint {} names unknown child link {child}",
                    joint.name
                )));
            }
            if placements.contains_key(child) {
                return Err(SimError::Model(format!(
                    "link {child} has two parents (the model must be a tree)"
                )));
            }
            let origin = urdf_pose(&joint.origin);
            let placement = match joint.joint_type {
                urdf_rs::JointType::Fixed => Placement {
                    body: parent.body,
                    link_in_body: parent.link_in_body * origin,
                },
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    let angle = values.get(joint.name.as_str()).copied().unwrap_or(0.0);
                    let axis = Vector3::from(joint.axis.xyz.0);
                    let align = axis_alignment(&axis)?;
                    let rotation = UnitQuaternion::from_axis_angle(
                        &nalgebra::Unit::new_normalize(axis),
                        angle,
                    );
                    let child_pose =
                        body_pose[parent.body] * parent.link_in_body * origin * rotation;
                    // A chain hanging off the torso gets its own fixed mount, so that each
                    // arm is a separate multibody.
                    let parent_body = if parent.body == 0 {
                        bodies.push(RobotBody {
                            handle: RigidBodyHandle::invalid(),
                            link: format!("{}_mount", joint.name),
                            pads: Vec::new(),
                            fixed: true,
                        });
                        body_pose.push(Isometry3::identity());
                        bodies.len() - 1
                    } else {
                        parent.body
                    };
                    let frame_in_parent = parent.link_in_body * origin * align;
                    let frame_in_child = Isometry3::from_parts(Default::default(), align);
                    let finger = link_side(child).is_some_and(|s| {
                        let bare = &child[s.prefix().len() + 1..];
                        is_hand_link(bare) && bare != "base_link"
                    });
                    bodies.push(RobotBody {
                        handle: RigidBodyHandle::invalid(),
                        link: child.to_owned(),
                        pads: Vec::new(),
                        fixed: false,
                    });
                    body_pose.push(child_pose);
                    let child_body = bodies.len() - 1;
                    pending_joints.push(PendingJoint {
                        parent_body,
                        child_body,
                        frame_in_parent,
                        frame_in_child,
                        impulse: finger,
                        joint,
                    });
                    Placement {
                        body: child_body,
                        link_in_body: Isometry3::identity(),
                    }
                }
                _ => {
                    return Err(SimError::Model(format!(
                        "joint {} is {:?}; only fixed, revolute and continuous joints are \
                         supported",
                        joint.name, joint.joint_type
                    )))
                }
            };
            placements.insert(child.to_owned(), placement);
            queue.push_back(child.to_owned());
        }
    }
    Ok(Layout {
        bodies,
        body_pose,
        placements,
        order,
        pending_joints,
    })
}
