//! The robot built from its URDF: rigid bodies, reduced-coordinate (multibody) joints with
//! torque-limited position servos, colliders tagged with the digit and pad they belong to.
//!
//! Links joined by fixed joints share one rigid body (the tactile pads and the hand base ride on
//! their parent's body as extra colliders), so the physics sees only the moving parts: a fixed
//! torso; per arm a 7-DoF multibody rooted on its own fixed mount, ending in the hand base; and
//! the 12 finger joints of each hand as impulse joints on the hand base. (Fingers inside the
//! arm multibody made it 19 DoF, and rapier rebuilds a multibody's mass matrix every substep:
//! that was 3–4 times slower for the same tracking and grasp results.)
//!
//! Gravity on every robot body is scaled to zero: the real robot's servos carry the arms' and
//! fingers' weight, and ideal gravity compensation is what they achieve in steady state. The
//! servos then only push against contacts and inertia.

use std::collections::HashMap;

use nalgebra::{Isometry3, Matrix3, UnitQuaternion, Vector3};
use rapier3d::dynamics::{
    GenericJointBuilder, ImpulseJointHandle, JointAxesMask, JointAxis, MotorModel,
    MultibodyJointHandle,
};
use rapier3d::math::Vector;
use rapier3d::prelude::{
    ColliderBuilder, Group, InteractionGroups, InteractionTestMode, MassProperties, PhysicsWorld,
    RigidBodyBuilder, RigidBodyHandle,
};
use shm_schema::{
    hand, Side, DOF, HAND_DOF, HAND_VELOCITY_RAD_S, JOINT_LIMITS, JOINT_NAMES, LEFT_HAND, PADS,
    RIGHT_HAND,
};

use crate::convert::{to_matrix, to_pose, to_vector, urdf_pose};
use crate::error::SimError;
use crate::scene::RobotConfig;

/// The project's own robot model, embedded at build time.
pub use bdg_model::OWN_URDF;

/// The root link: the torso frame is the world frame.
pub const ROOT_LINK: &str = "torso_link";

/// Collision group of every robot collider.
pub(crate) const ROBOT_GROUP: Group = Group::GROUP_1;
/// Collision group of the object's colliders.
pub(crate) const OBJECT_GROUP: Group = Group::GROUP_2;
/// Collision group of the table.
pub(crate) const TABLE_GROUP: Group = Group::GROUP_3;

/// What a collider is, looked up by its `user_data` (an index into [`ColliderInfo`]s).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ColliderRole {
    /// A robot collider: which body, which hand (if any), which actuator's digit (if any).
    Robot {
        /// Index into [`Robot::bodies`].
        body: usize,
        /// Hand side, for hand links.
        side: Option<Side>,
        /// Hand actuator (0..6, hardware order) whose digit this collider is on.
        actuator: Option<usize>,
    },
    /// Part of the object.
    Object,
    /// The table.
    Table,
}

/// One tactile pad: where its grid lies on its body.
#[derive(Clone, Debug)]
pub(crate) struct PadPlacement {
    /// Which hand.
    pub side: Side,
    /// Index into [`shm_schema::PADS`].
    pub pad: usize,
    /// The pad's collision box frame in its body's frame.
    pub pad_in_body: Isometry3<f64>,
    /// Half extents of the pad box along its x and y, m.
    pub half_extent_m: [f64; 2],
    /// Whether the grid's columns run along the pad's x (else along y); see [`crate::sensing`].
    pub cols_along_x: bool,
}

/// One rigid body of the robot.
#[derive(Clone, Debug)]
pub(crate) struct RobotBody {
    /// Rapier handle.
    pub handle: RigidBodyHandle,
    /// The link whose frame is the body frame.
    pub link: String,
    /// The pads carried by this body.
    pub pads: Vec<usize>,
    /// Whether the body is fixed (the torso, the arm mounts).
    pub fixed: bool,
}

/// What drives a servo's target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Drive {
    /// Entry of the 26-vector command.
    Command(usize),
    /// A `<mimic>` joint: `multiplier · target(master) + offset`, master a 26-vector entry.
    Mimic {
        /// 26-vector index of the (ultimate) master joint.
        master: usize,
        /// Multiplier, chained through mimic-of-mimic joints.
        multiplier: f64,
        /// Offset, chained likewise, rad.
        offset: f64,
    },
}

/// How a joint sits in the physics world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum JointLink {
    /// A reduced-coordinate joint of an arm multibody (the child body's handle).
    Multibody(MultibodyJointHandle),
    /// An impulse joint between two bodies (the finger joints).
    Impulse {
        /// The joint.
        handle: ImpulseJointHandle,
        /// Parent body.
        parent: RigidBodyHandle,
        /// Child body.
        child: RigidBodyHandle,
    },
}

/// One revolute joint with its torque-limited position servo.
#[derive(Clone, Debug)]
pub(crate) struct ServoJoint {
    /// URDF name, for error messages and debugging.
    #[allow(dead_code)]
    pub name: String,
    /// Where the joint is in the physics world.
    pub link: JointLink,
    /// What sets its target.
    pub drive: Drive,
    /// Lower position limit, rad.
    pub lower_rad: f64,
    /// Upper position limit, rad.
    pub upper_rad: f64,
    /// Servo stiffness, N·m/rad.
    pub stiffness_nm_per_rad: f64,
    /// Servo damping, N·m·s/rad.
    pub damping_nms_per_rad: f64,
    /// Servo torque limit, N·m.
    pub max_torque_nm: f64,
    /// Reflected actuator inertia added to the joint, kg·m².
    pub armature_kg_m2: f64,
    /// Current servo set-point, rad.
    pub setpoint_rad: f64,
    /// Current set-point speed (feed-forward), rad/s.
    pub setpoint_rad_s: f64,
}

impl ServoJoint {
    /// The torque this servo applies at joint state (`q`, `dq`): the implicit spring-damper the
    /// solver integrates, evaluated after the step and clamped to the torque limit.
    pub fn torque_nm(&self, q_rad: f64, dq_rad_s: f64) -> f64 {
        let tau = self.stiffness_nm_per_rad * (self.setpoint_rad - q_rad)
            + self.damping_nms_per_rad * (self.setpoint_rad_s - dq_rad_s);
        tau.clamp(-self.max_torque_nm, self.max_torque_nm)
    }
}

/// Set-point generator of one of the 26 command channels.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Channel {
    /// Commanded target, rad.
    pub target_rad: f64,
    /// Set-point the servo tracks, moving towards the target, rad.
    pub setpoint_rad: f64,
    /// Set-point speed during the current substep, rad/s.
    pub setpoint_rad_s: f64,
    /// Speed at which the set-point moves this period, rad/s.
    pub rate_rad_s: f64,
    /// Largest set-point speed: the joint's velocity limit, rad/s.
    pub max_rate_rad_s: f64,
    /// Index into [`Robot::joints`] of the joint this channel drives.
    pub joint: usize,
}

/// The robot in the physics world.
#[derive(Clone, Debug)]
pub(crate) struct Robot {
    /// Rigid bodies; index 0 is the torso.
    pub bodies: Vec<RobotBody>,
    /// Every revolute joint (arms, actuated hand joints, mimic phalanges).
    pub joints: Vec<ServoJoint>,
    /// The 26 command channels.
    pub channels: [Channel; DOF],
    /// Body of each hand's base link, `[left, right]`.
    pub hand_base_body: [usize; 2],
    /// `{side}_base_link` in its body's frame, `[left, right]`.
    pub hand_base_in_body: [Isometry3<f64>; 2],
    /// Every pad of both hands.
    pub pads: Vec<PadPlacement>,
    /// Number of robot colliders.
    pub collider_count: usize,
    /// Where every URDF link ended up (sensor frames such as `camera_link` included).
    placements: HashMap<String, Placement>,
}

/// Where a URDF link ended up.
#[derive(Clone, Debug)]
struct Placement {
    body: usize,
    link_in_body: Isometry3<f64>,
}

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
fn link_side(name: &str) -> Option<Side> {
    Side::BOTH
        .into_iter()
        .find(|side| name.starts_with(&format!("{}_", side.prefix())))
}

/// Whether a link (named without its side prefix) belongs to a hand: the base and below.
fn is_hand_link(bare: &str) -> bool {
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
fn axis_alignment(axis: &Vector3<f64>) -> Result<UnitQuaternion<f64>, SimError> {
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

/// Finds the (ultimate) master of a mimic chain and the chained multiplier and offset.
fn resolve_mimic(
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

    /// The body link `name` rides on (index into [`Self::bodies`]) and the link's frame in that
    /// body's frame; None for a link the URDF does not have.
    pub fn link_in_body(&self, name: &str) -> Option<(usize, Isometry3<f64>)> {
        self.placements
            .get(name)
            .map(|place| (place.body, place.link_in_body))
    }

    /// Measured position (rad) and velocity (rad/s) of joint `index` of [`Self::joints`].
    pub fn joint_state(&self, world: &PhysicsWorld, index: usize) -> (f64, f64) {
        match self.joints[index].link {
            JointLink::Multibody(handle) => {
                let Some((mb, link_id)) = world.multibody_joints.get(handle) else {
                    return (0.0, 0.0);
                };
                let Some(link) = mb.link(link_id) else {
                    return (0.0, 0.0);
                };
                let q = link.joint().coords()[3];
                let dq = mb.joint_velocity(link).get(0).copied().unwrap_or(0.0);
                (f64::from(q), f64::from(dq))
            }
            JointLink::Impulse {
                handle,
                parent,
                child,
            } => {
                let (Some(joint), Some(b1), Some(b2)) = (
                    world.impulse_joints.get(handle),
                    world.bodies.get(parent),
                    world.bodies.get(child),
                ) else {
                    return (0.0, 0.0);
                };
                let Some(revolute) = joint.data.as_revolute() else {
                    return (0.0, 0.0);
                };
                let q = revolute.angle(b1.rotation(), b2.rotation());
                let axis = *b1.rotation() * joint.data.local_frame1.rotation * Vector::X;
                let dq = (b2.angvel() - b1.angvel()).dot(axis);
                (f64::from(q), f64::from(dq))
            }
        }
    }

    /// Torque each hand actuator applies right now, `[hand][actuator]`, N·m: its own joint's
    /// servo torque plus, through the linkage, each mimic phalanx's servo torque times its
    /// ratio (virtual work). Positive when the actuator pushes its digit closed.
    pub fn hand_actuator_torques_nm(&self, world: &PhysicsWorld) -> [[f64; HAND_DOF]; 2] {
        let mut torques = [[0.0; HAND_DOF]; 2];
        for (index, joint) in self.joints.iter().enumerate() {
            let (channel, weight) = match joint.drive {
                Drive::Command(channel) => (channel, 1.0),
                Drive::Mimic {
                    master, multiplier, ..
                } => (master, multiplier),
            };
            if channel < LEFT_HAND.start {
                continue;
            }
            let (q, dq) = self.joint_state(world, index);
            let hand = usize::from(channel >= RIGHT_HAND.start);
            let actuator = (channel - LEFT_HAND.start) % HAND_DOF;
            torques[hand][actuator] += weight * joint.torque_nm(q, dq);
        }
        torques
    }

    /// Writes every servo's set-point into its motor.
    pub fn write_motors(&self, world: &mut PhysicsWorld) {
        for joint in &self.joints {
            let data = match joint.link {
                JointLink::Multibody(handle) => world
                    .multibody_joints
                    .get_mut(handle)
                    .and_then(|(mb, link_id)| mb.link_mut(link_id))
                    .map(|link| &mut link.joint.data),
                JointLink::Impulse { handle, .. } => world
                    .impulse_joints
                    .get_mut(handle, false)
                    .map(|joint| &mut joint.data),
            };
            if let Some(data) = data {
                data.set_motor(
                    JointAxis::AngX,
                    joint.setpoint_rad as f32,
                    joint.setpoint_rad_s as f32,
                    joint.stiffness_nm_per_rad as f32,
                    joint.damping_nms_per_rad as f32,
                );
            }
        }
    }

    /// Advances the 26 set-points by one physics step of `dt_s` and derives every joint's
    /// set-point (mimic joints from their masters).
    pub fn advance_setpoints(&mut self, dt_s: f64) {
        for channel in &mut self.channels {
            let error = channel.target_rad - channel.setpoint_rad;
            let max_step = channel.rate_rad_s * dt_s;
            let step = error.clamp(-max_step, max_step);
            // Land exactly on the target when within a rounding error of it.
            let step = if (error - step).abs() < 1e-12 {
                error
            } else {
                step
            };
            channel.setpoint_rad += step;
            channel.setpoint_rad_s = if dt_s > 0.0 { step / dt_s } else { 0.0 };
        }
        for joint in &mut self.joints {
            let (setpoint, speed) = match joint.drive {
                Drive::Command(i) => (
                    self.channels[i].setpoint_rad,
                    self.channels[i].setpoint_rad_s,
                ),
                Drive::Mimic {
                    master,
                    multiplier,
                    offset,
                } => (
                    multiplier * self.channels[master].setpoint_rad + offset,
                    multiplier * self.channels[master].setpoint_rad_s,
                ),
            };
            let clamped = setpoint.clamp(joint.lower_rad, joint.upper_rad);
            joint.setpoint_rad = clamped;
            joint.setpoint_rad_s = if clamped == setpoint { speed } else { 0.0 };
        }
    }

    /// Sets the speed at which each channel's set-point moves during a period of `period_s`:
    /// the arms spread the step to the new target evenly over the period (as a first-order hold
    /// on the 50 Hz stream), within the joint's velocity limit; the hand actuators always run at
    /// their rated speed, like the RH56DFTP at SPEED_SET 1000.
    pub fn plan_period(&mut self, period_s: f64) {
        for (i, channel) in self.channels.iter_mut().enumerate() {
            channel.rate_rad_s = if i >= 14 {
                channel.max_rate_rad_s
            } else {
                let needed = (channel.target_rad - channel.setpoint_rad).abs() / period_s;
                needed.min(channel.max_rate_rad_s)
            };
        }
    }
}

/// A movable joint found while walking the tree, created once all bodies exist.
struct PendingJoint<'a> {
    parent_body: usize,
    child_body: usize,
    frame_in_parent: Isometry3<f64>,
    frame_in_child: Isometry3<f64>,
    impulse: bool,
    joint: &'a urdf_rs::Joint,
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

/// The robot's bodies before they exist in the world: which links share a body, each body's
/// pose, and the movable joints between them.
struct Layout<'a> {
    bodies: Vec<RobotBody>,
    body_pose: Vec<Isometry3<f64>>,
    placements: HashMap<String, Placement>,
    order: Vec<String>,
    pending_joints: Vec<PendingJoint<'a>>,
}

/// Walks the URDF tree breadth-first from the torso, merging links joined by fixed joints into
/// one body and giving each chain that hangs off the torso its own fixed mount (so each arm is
/// a separate multibody).
fn lay_out<'a>(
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
