//! Building the robot from its URDF: bodies (links on fixed joints merged), colliders with
//! their digit and pad tags, servo joints and command channels.

use std::collections::HashMap;

use nalgebra::{Isometry3, Matrix3, UnitQuaternion, Vector3};
use rapier3d::dynamics::{GenericJointBuilder, JointAxesMask, JointAxis, MotorModel};
use rapier3d::prelude::{
    ColliderBuilder, InteractionGroups, InteractionTestMode, MassProperties, PhysicsWorld,
    RigidBodyBuilder,
};
use shm_schema::{hand, Side, DOF, HAND_VELOCITY_RAD_S, JOINT_LIMITS, JOINT_NAMES, PADS};

use super::tree::{joint_values, lay_out, resolve_mimic, Layout, PendingJoint};
use super::{
    Channel, ColliderRole, Drive, JointLink, PadPlacement, Placement, Robot, RobotBody, ServoJoint,
    OBJECT_GROUP, ROBOT_GROUP, ROOT_LINK, TABLE_GROUP,
};
use crate::convert::{to_matrix, to_pose, to_vector, urdf_pose};
use crate::error::SimError;
use crate::scene::RobotConfig;

/// `<material>` without a name (valid inside a `<visual>`, as in Unitree's vendor URDF) makes
/// urdf-rs fail; give it an empty name.
fn name_anonymous_materials(text: &str) -> std::borrow::Cow<'_, str> {
    if text.contains("<material>") {
        std::borrow::Cow::Owned(text.replace("<material>", "<material name=\"\">"))
    } else {
        std::borrow::Cow::Borrowed(text)
    }
}

/// The hand side of a link, from its name prefix.
pub(super) fn link_side(name: &str) -> Option<Side> {
    Side::BOTH
        .into_iter()
        .find(|side| name.starts_with(&format!("{}_", side.prefix())))
}

/// Whether a link (named without its side prefix) belongs to a hand: the base and below.
pub(super) fn is_hand_link(bare: &str) -> bool {
    bare == "base_link"
        || bare == "palm_force_sensor"
        || ["thumb", "index", "middle", "ring", "little"]
            .iter()
            .any(|digit| bare.starts_with(digit))
}

/// The hand actuator (hardware order) whose digit a hand link (named without its side prefix)
/// is on; `None` for the palm.
fn link_actuator(bare: &str) -> Option<usize> {
    if bare == "thumb_1" {
        return Some(hand::THUMB_ROTATION);
    }
    let digits = [
        ("little", hand::LITTLE),
        ("ring", hand::RING),
        ("middle", hand::MIDDLE),
        ("index", hand::INDEX),
        ("thumb", hand::THUMB_BEND),
    ];
    digits
        .iter()
        .find(|(digit, _)| bare.starts_with(digit))
        .map(|(_, actuator)| *actuator)
}

/// Mass properties of a URDF inertial in its link's frame, scaled to `mass_override_kg` when given.
fn link_mass_properties(
    inertial: &urdf_rs::Inertial,
    mass_override_kg: Option<f64>,
) -> Option<MassProperties> {
    let mass = mass_override_kg.unwrap_or(inertial.mass.value);
    if !(mass.is_finite() && mass > 0.0) {
        return None;
    }
    let i = &inertial.inertia;
    let inertia_in_frame = Matrix3::new(
        i.ixx, i.ixy, i.ixz, //
        i.ixy, i.iyy, i.iyz, //
        i.ixz, i.iyz, i.izz,
    );
    let frame = urdf_pose(&inertial.origin);
    let rotation = frame.rotation.to_rotation_matrix();
    // With the mass overridden the vendor's inertia tensor is kept as it is: for the hand base it
    // already fits a sub-kilogram body (see `RobotConfig::hand_base_mass_kg`).
    let inertia_in_link = rotation.matrix() * inertia_in_frame * rotation.matrix().transpose();
    Some(MassProperties::with_inertia_matrix(
        to_vector(&frame.translation.vector),
        mass as f32,
        to_matrix(&inertia_in_link),
    ))
}

/// Rotation taking the joint frame's x axis onto the URDF joint axis (rapier's revolute DoF is
/// the x axis of the joint frames).
pub(super) fn axis_alignment(axis: &Vector3<f64>) -> Result<UnitQuaternion<f64>, SimError> {
    let norm = axis.norm();
    if !(norm.is_finite() && norm > 1e-9) {
        return Err(SimError::Model(format!(
            "joint axis {:?} has no direction",
            axis.as_slice()
        )));
    }
    let axis = axis / norm;
    Ok(
        UnitQuaternion::rotation_between(&Vector3::x(), &axis).unwrap_or_else(|| {
            // Antiparallel: half a turn about z.
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
        }),
    )
}

/// The collider for one URDF collision geometry, or an error for meshes.
fn collision_shape(link: &str, geometry: &urdf_rs::Geometry) -> Result<ColliderBuilder, SimError> {
    Ok(match geometry {
        urdf_rs::Geometry::Box { size } => ColliderBuilder::cuboid(
            (size.0[0] / 2.0) as f32,
            (size.0[1] / 2.0) as f32,
            (size.0[2] / 2.0) as f32,
        ),
        urdf_rs::Geometry::Sphere { radius } => ColliderBuilder::ball(*radius as f32),
        urdf_rs::Geometry::Capsule { radius, length } => {
            ColliderBuilder::capsule_z((*length / 2.0) as f32, *radius as f32)
        }
        urdf_rs::Geometry::Cylinder { .. } | urdf_rs::Geometry::Mesh { .. } => {
            return Err(SimError::Model(format!(
                "link {link}: only box, sphere and capsule collision shapes are supported \
                 (the project's model uses boxes)"
            )))
        }
    })
}

impl Robot {
    /// Parses `urdf_text` and builds the robot into `world` at joint positions `q26`.
    pub fn build(
        world: &mut PhysicsWorld,
        urdf_text: &str,
        config: &RobotConfig,
        q26: &[f64; DOF],
        colliders: &mut Vec<ColliderRole>,
    ) -> Result<Robot, SimError> {
        let urdf = urdf_rs::read_from_string(&name_anonymous_materials(urdf_text))?;
        let links: HashMap<&str, &urdf_rs::Link> =
            urdf.links.iter().map(|l| (l.name.as_str(), l)).collect();
        let joints_by_name: HashMap<&str, &urdf_rs::Joint> =
            urdf.joints.iter().map(|j| (j.name.as_str(), j)).collect();
        if !links.contains_key(ROOT_LINK) {
            return Err(SimError::Model(format!("no link named {ROOT_LINK}")));
        }
        for name in JOINT_NAMES {
            if !joints_by_name.contains_key(name) {
                return Err(SimError::Model(format!("no joint named {name}")));
            }
        }
        let values = joint_values(&urdf, q26)?;

        let Layout {
            mut bodies,
            body_pose,
            placements,
            order,
            pending_joints,
        } = lay_out(&urdf, &links, &values)?;
        let body_mass = body_masses(
            &order,
            &placements,
            &links,
            &pending_joints,
            bodies.len(),
            config,
        );

        // The torso and the arm mounts are fixed; everything below them moves.
        for (index, body) in bodies.iter_mut().enumerate() {
            body.handle = if body.fixed {
                world.insert_body(RigidBodyBuilder::fixed().pose(to_pose(&body_pose[index])))
            } else {
                let mass = body_mass[index].ok_or_else(|| {
                    SimError::Model(format!("moving link {} has no mass", body.link))
                })?;
                world.insert_body(
                    RigidBodyBuilder::dynamic()
                        .pose(to_pose(&body_pose[index]))
                        .additional_mass_properties(mass)
                        .gravity_scale(0.0)
                        .can_sleep(false),
                )
            };
        }

        let (pads, collider_count) = insert_colliders(
            world,
            &order,
            &placements,
            &links,
            &mut bodies,
            config,
            colliders,
        )?;

        // Joints with their servos.
        let joints = pending_joints
            .into_iter()
            .map(|pending| {
                insert_servo_joint(world, pending, &bodies, &joints_by_name, &values, config)
            })
            .collect::<Result<Vec<_>, _>>()?;

        let channels = command_channels(&joints, q26)?;

        let mut hand_base_body = [0; 2];
        let mut hand_base_in_body = [Isometry3::identity(); 2];
        for side in Side::BOTH {
            let name = bdg_model::hand_base_link(side);
            let place = placements
                .get(name)
                .ok_or_else(|| SimError::Model(format!("no link named {name}")))?;
            hand_base_body[side.index()] = place.body;
            hand_base_in_body[side.index()] = place.link_in_body;
        }

        let mut robot = Robot {
            bodies,
            joints,
            channels,
            hand_base_body,
            hand_base_in_body,
            pads,
            collider_count,
            placements,
        };
        robot.set_initial_coordinates(world);
        Ok(robot)
    }

    /// Puts every multibody coordinate at its set-point and the bodies where the joints say, and
    /// sets the armature of each DoF. (The finger bodies were created where their joints say.)
    fn set_initial_coordinates(&mut self, world: &mut PhysicsWorld) {
        let multibody = |joint: &ServoJoint| match joint.link {
            JointLink::Multibody(handle) => Some(handle),
            JointLink::Impulse { .. } => None,
        };
        // Settle each multibody's root type (and so its DoF numbering) first.
        for handle in self.joints.iter().filter_map(multibody) {
            if let Some((mb, _)) = world.multibody_joints.get_mut(handle) {
                mb.forward_kinematics(&world.bodies, false);
            }
        }
        for joint in &self.joints {
            let Some(handle) = multibody(joint) else {
                continue;
            };
            if let Some((mb, link_id)) = world.multibody_joints.get_mut(handle) {
                let Some(dof) = mb.link(link_id).map(|l| l.assembly_id()) else {
                    continue;
                };
                let mut disp = vec![0.0; mb.ndofs()];
                let current = mb.link(link_id).map_or(0.0, |l| l.joint().coords()[3]);
                disp[dof] = joint.setpoint_rad as f32 - current;
                mb.apply_displacements(&disp);
                mb.armature_mut()[dof] = joint.armature_kg_m2 as f32;
                mb.damping_mut()[dof] = 0.0;
            }
        }
        for handle in self.joints.iter().filter_map(multibody) {
            if let Some((mb, _)) = world.multibody_joints.get_mut(handle) {
                mb.forward_kinematics(&world.bodies, false);
                mb.update_rigid_bodies(&mut world.bodies, true);
            }
        }
    }
}

/// Mass properties of each body: the inertials of every link on it (the hand base's mass
/// replaced by `config.hand_base_mass_kg`), plus the finger actuators' reflected inertia.
fn body_masses(
    order: &[String],
    placements: &HashMap<String, Placement>,
    links: &HashMap<&str, &urdf_rs::Link>,
    pending_joints: &[PendingJoint],
    body_count: usize,
    config: &RobotConfig,
) -> Vec<Option<MassProperties>> {
    let mut body_mass: Vec<Option<MassProperties>> = vec![None; body_count];
    for name in order {
        let place = &placements[name];
        if place.body == 0 {
            continue;
        }
        let bare = link_side(name).map_or(name.as_str(), |s| &name[s.prefix().len() + 1..]);
        let mass_override = (bare == "base_link").then_some(config.hand_base_mass_kg);
        if let Some(mp) = link_mass_properties(&links[name.as_str()].inertial, mass_override) {
            let mp = mp.transform_by(&to_pose(&place.link_in_body));
            let slot = &mut body_mass[place.body];
            *slot = Some(match slot.take() {
                Some(sum) => sum + mp,
                None => mp,
            });
        }
    }

    // The finger joints are impulse joints, which have no armature: put the reflected
    // actuator inertia on the finger body instead. It goes on all three axes, not only the
    // joint's: a 7.5 g thumb base with 1e-6 kg·m² across its axis between the hand and the
    // rest of the thumb made the impulse solver fling the thumb about.
    for pending in pending_joints.iter().filter(|p| p.impulse) {
        let armature = if pending.joint.mimic.is_some() {
            config.finger_armature_kg_m2 * 0.5
        } else {
            config.finger_armature_kg_m2
        };
        if let Some(mp) = body_mass[pending.child_body] {
            let extra = MassProperties::with_inertia_matrix(
                mp.local_com,
                1e-6,
                to_matrix(&(Matrix3::identity() * armature)),
            );
            body_mass[pending.child_body] = Some(mp + extra);
        }
    }

    body_mass
}

/// Inserts every link's collision shapes on its body, tagged (in `roles`) with the body, hand
/// and digit they belong to; returns the tactile pads found and the number of colliders.
fn insert_colliders(
    world: &mut PhysicsWorld,
    order: &[String],
    placements: &HashMap<String, Placement>,
    links: &HashMap<&str, &urdf_rs::Link>,
    bodies: &mut [RobotBody],
    config: &RobotConfig,
    colliders: &mut Vec<ColliderRole>,
) -> Result<(Vec<PadPlacement>, usize), SimError> {
    let robot_groups = InteractionGroups::new(
        ROBOT_GROUP,
        OBJECT_GROUP | TABLE_GROUP,
        InteractionTestMode::And,
    );
    let mut pads = Vec::new();
    let mut collider_count = 0;
    for name in order {
        let place = &placements[name];
        let side = link_side(name);
        let bare = side.map_or(name.as_str(), |s| &name[s.prefix().len() + 1..]);
        let hand_link = side.is_some() && is_hand_link(bare);
        let actuator = if hand_link { link_actuator(bare) } else { None };
        let friction = if hand_link {
            config.hand_friction
        } else {
            config.arm_friction
        };
        let pad = if hand_link {
            PADS.iter().position(|p| p.link == bare)
        } else {
            None
        };
        for collision in &links[name.as_str()].collision {
            let shape_in_body = place.link_in_body * urdf_pose(&collision.origin);
            let builder = collision_shape(name, &collision.geometry)?;
            let role = ColliderRole::Robot {
                body: place.body,
                side: if hand_link { side } else { None },
                actuator,
            };
            colliders.push(role);
            world.insert_collider(
                builder
                    .position(to_pose(&shape_in_body))
                    .density(0.0)
                    .friction(friction as f32)
                    .collision_groups(robot_groups)
                    .user_data((colliders.len() - 1) as u128),
                Some(bodies[place.body].handle),
            );
            collider_count += 1;
            if let (Some(pad), Some(side), urdf_rs::Geometry::Box { size }) =
                (pad, side, &collision.geometry)
            {
                let spec = &PADS[pad];
                let (sx, sy) = (size.0[0], size.0[1]);
                let grid_long_is_cols = spec.cols >= spec.rows;
                bodies[place.body].pads.push(pads.len());
                pads.push(PadPlacement {
                    side,
                    pad,
                    pad_in_body: shape_in_body,
                    half_extent_m: [sx / 2.0, sy / 2.0],
                    cols_along_x: grid_long_is_cols == (sx >= sy),
                });
            }
        }
    }
    for side in Side::BOTH {
        for spec in PADS.iter() {
            if !pads
                .iter()
                .any(|p| p.side == side && PADS[p.pad].link == spec.link)
            {
                return Err(SimError::Model(format!(
                    "tactile pad {} needs a box collision on link {}_{}",
                    spec.name,
                    side.prefix(),
                    spec.link
                )));
            }
        }
    }

    Ok((pads, collider_count))
}

/// Inserts one movable joint (a multibody joint on an arm, an impulse joint on a hand) with its
/// torque-limited position servo at its initial set-point.
fn insert_servo_joint(
    world: &mut PhysicsWorld,
    pending: PendingJoint,
    bodies: &[RobotBody],
    joints_by_name: &HashMap<&str, &urdf_rs::Joint>,
    values: &HashMap<String, f64>,
    config: &RobotConfig,
) -> Result<ServoJoint, SimError> {
    let PendingJoint {
        parent_body,
        child_body,
        frame_in_parent: frame1,
        frame_in_child: frame2,
        joint,
        impulse,
        ..
    } = pending;
    let (master, multiplier, offset) = resolve_mimic(&joint.name, joints_by_name)?;
    let master_index = shm_schema::joint_index(&master).ok_or_else(|| {
        SimError::Model(format!(
            "joint {} is neither one of the 26 commanded joints nor a mimic of one",
            joint.name
        ))
    })?;
    let drive = if master == joint.name {
        Drive::Command(master_index)
    } else {
        Drive::Mimic {
            master: master_index,
            multiplier,
            offset,
        }
    };
    let (stiffness, damping, max_torque, armature) = match drive {
        Drive::Command(i) if i < 14 => {
            let a = i % 7;
            (
                config.arm_stiffness_nm_per_rad[a],
                config.arm_damping_nms_per_rad[a],
                JOINT_LIMITS[i].effort_nm,
                config.arm_armature_kg_m2[a],
            )
        }
        Drive::Command(_) => (
            config.finger_stiffness_nm_per_rad,
            config.finger_damping_nms_per_rad,
            config.finger_max_torque_nm,
            config.finger_armature_kg_m2,
        ),
        Drive::Mimic { .. } => (
            config.distal_stiffness_nm_per_rad,
            config.distal_damping_nms_per_rad,
            config.distal_max_torque_nm,
            config.finger_armature_kg_m2 * 0.5,
        ),
    };
    let (lower, upper) = match joint.joint_type {
        urdf_rs::JointType::Continuous => (-1e3, 1e3),
        _ => (joint.limit.lower, joint.limit.upper),
    };
    let initial = values.get(joint.name.as_str()).copied().unwrap_or(0.0);
    let data = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
        .local_frame1(to_pose(&frame1))
        .local_frame2(to_pose(&frame2))
        // The joint's mechanical stops: the servo alone would let a loaded joint pass them.
        .limits(JointAxis::AngX, [lower as f32, upper as f32])
        .motor_model(JointAxis::AngX, MotorModel::ForceBased)
        .motor_max_force(JointAxis::AngX, max_torque as f32)
        .motor_position(
            JointAxis::AngX,
            initial as f32,
            stiffness as f32,
            damping as f32,
        )
        .contacts_enabled(false)
        .build();
    let (parent, child) = (bodies[parent_body].handle, bodies[child_body].handle);
    let link = if impulse {
        JointLink::Impulse {
            handle: world.insert_impulse_joint(parent, child, data),
            parent,
            child,
        }
    } else {
        JointLink::Multibody(
            world
                .insert_multibody_joint(parent, child, data)
                .ok_or_else(|| {
                    SimError::Model(format!("joint {} would close a kinematic loop", joint.name))
                })?,
        )
    };
    Ok(ServoJoint {
        name: joint.name.clone(),
        link,
        drive,
        lower_rad: lower,
        upper_rad: upper,
        stiffness_nm_per_rad: stiffness,
        damping_nms_per_rad: damping,
        max_torque_nm: max_torque,
        armature_kg_m2: armature,
        setpoint_rad: initial,
        setpoint_rad_s: 0.0,
    })
}

/// The 26 command channels, each bound to the joint it drives, at rest on `q26`.
fn command_channels(joints: &[ServoJoint], q26: &[f64; DOF]) -> Result<[Channel; DOF], SimError> {
    let channels = std::array::from_fn(|i| {
        let joint = joints
            .iter()
            .position(|j| j.drive == Drive::Command(i))
            .unwrap_or(usize::MAX);
        let max_rate_rad_s = if i >= 14 {
            HAND_VELOCITY_RAD_S
        } else {
            JOINT_LIMITS[i].velocity_rad_s
        };
        Channel {
            target_rad: q26[i],
            setpoint_rad: q26[i],
            setpoint_rad_s: 0.0,
            rate_rad_s: 0.0,
            max_rate_rad_s,
            joint,
        }
    });
    if let Some(i) = channels.iter().position(|c| c.joint == usize::MAX) {
        return Err(SimError::Model(format!(
            "commanded joint {} is not revolute",
            JOINT_NAMES[i]
        )));
    }
    Ok(channels)
}
