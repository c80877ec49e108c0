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

use nalgebra::Isometry3;
use rapier3d::dynamics::{ImpulseJointHandle, JointAxis, MultibodyJointHandle};
use rapier3d::math::Vector;
use rapier3d::prelude::{Group, PhysicsWorld, RigidBodyHandle};
use shm_schema::{Side, DOF, HAND_DOF, LEFT_HAND, RIGHT_HAND};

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

mod build;
mod tree;

impl Robot {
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
