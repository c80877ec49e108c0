//! A kinematic stand-in for the robot and its object, for the executor's tests, the soak, the
//! no-allocation test and the benches (one implementation, used by all of them). The physics
//! lives in the simulator; this stand-in only has to make every stage of the executor happen,
//! from what the real robot would sense:
//!
//! - joints go where they are commanded, except an arm whose commanded palm would enter the
//!   object's slab (|y| < half width, below its top): the object blocks that palm, so the
//!   squeeze ends; a blocked palm still follows its command's rise and fall (it slides along
//!   the object or carries it up) — unless [`FakeRobot::jammed`];
//! - a blocked palm's pad reads contact ([`PALM_CONTACT_RAW`]); a finger closed past
//!   `contact_angle_rad` feels a force growing with the overshoot (so the finger stage ends);
//! - once both palms press and rise, the object comes along ([`FakeObject::anchored`] keeps it on
//!   the table instead) and its weight hangs from the palms: the arm joint torques become
//!   `-Jᵀ w` for `w` = half the weight down at each palm, as a real arm's torque sensing reads;
//! - with [`FakeRobot::pinched_by`] set, one hand carries it alone (the single-hand baseline):
//!   once all five of that hand's closing fingers touch, it rises with that palm and its whole
//!   weight hangs there;
//! - with [`FakeRobot::jammed`] set, blocked palms are caught on something that stays down: they
//!   do not rise, nor does the object, and the arms' torques read a large pull down on them, as
//!   palms wedged under a table edge do;
//! - [`FakeRobot::rise_lag_fraction`] makes a blocked palm rise only part of what its command
//!   does, as the lower palm under an object that turned in the grip;
//!   [`FakeRobot::rise_follow_fraction`] makes it catch up with its command's rise slowly, as
//!   a palm lagging a harder squeeze's lift does;
//! - [`FakeRobot::drop_object`] lets it fall out; [`FakeRobot::finger_drag_n`] adds a force to
//!   every closing finger, as an object sliding down through the fingers drags them (a slip).

use bdg_model::grasp::{analytic_grasp, GraspError, ObjectGeometry};
use bdg_model::{arm_q, RobotModel, ARM_JOINTS};
use nalgebra::{Isometry3, SVector, Vector3, Vector6};
use shm_schema::{
    Digit, GraspSet, HandSense, Header, JointState, Side, Zeroable, DOF, JOINT_LIMITS, PADS,
};

use crate::executor::{CommandOut, ExecutorConfig};

/// What a pressing palm pad reads, raw.
pub const PALM_CONTACT_RAW: u16 = 2000;
/// Gravity, m/s².
const GRAVITY_MPS2: f64 = 9.81;
/// The pull down on each palm of a jammed arm, N (palms wedged in the simulator, arms driven
/// straight to the goal: 512 N on the two).
const JAMMED_PULL_N: f64 = 250.0;

/// The object between the palms: a slab across the torso's y axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FakeObject {
    /// Half its width between the palms, m.
    pub half_width_m: f64,
    /// Height of its top face, m (a palm above it touches nothing).
    pub top_z_m: f64,
    /// Mass, kg.
    pub mass_kg: f64,
    /// Too heavy or stuck: it never leaves the table; rising palms slide off its top.
    pub anchored: bool,
}

impl FakeObject {
    /// The 40 cm wide, 25 cm tall, 2 kg box of the tests, on a table at z = 0.
    pub const DEFAULT_BOX: FakeObject = FakeObject {
        half_width_m: 0.2,
        top_z_m: 0.25,
        mass_kg: 2.0,
        anchored: false,
    };
}

/// The stand-in robot (see the module doc).
#[derive(Clone, Debug)]
pub struct FakeRobot {
    /// The robot model it moves.
    pub model: RobotModel,
    /// Joint positions, rad.
    pub position_rad: [f64; DOF],
    /// Seq of the last state handed out.
    pub seq: u64,
    /// The object, if any.
    pub object: Option<FakeObject>,
    /// Finger angle at which a digit touches, rad.
    pub contact_angle_rad: f64,
    /// A channel of the 26-vector that does not move.
    pub stuck_finger: Option<usize>,
    /// Every taxel reads 0 (dead pads).
    pub dead_pads: bool,
    /// Added to every closing finger's force, N (a slipping object drags the fingers).
    pub finger_drag_n: f64,
    /// The hand that carries the object alone once its fingers close on it (None: both palms
    /// must press it).
    pub pinched_by: Option<Side>,
    /// Blocked palms are caught on something that stays down (see the module doc).
    pub jammed: bool,
    /// Per hand, the part of its command's rise a blocked palm falls short by (0: none).
    pub rise_lag_fraction: [f64; 2],
    /// The part of the gap to its command's rise a blocked palm closes each cycle (1: at once).
    pub rise_follow_fraction: f64,
    /// How far each blocked palm has followed its command's rise, m.
    followed_rise_m: [f64; 2],
    blocked: [bool; 2],
    /// Per blocked palm: its measured pose when it was blocked and its command's height then,
    /// m (it follows the command's rise from there).
    block_reference: [Option<(Isometry3<f64>, f64)>; 2],
    /// Commanded palm height when both palms first pressed the object, m.
    grip_z_m: Option<f64>,
    /// How far the object has been lifted off the table, m.
    object_lift_m: f64,
    dropped: bool,
}

impl FakeRobot {
    /// At the zero pose, with no object.
    pub fn new(model: &RobotModel) -> Self {
        FakeRobot {
            model: model.clone(),
            position_rad: [0.0; DOF],
            seq: 0,
            object: None,
            contact_angle_rad: 0.6,
            stuck_finger: None,
            dead_pads: false,
            finger_drag_n: 0.0,
            pinched_by: None,
            jammed: false,
            rise_lag_fraction: [0.0; 2],
            rise_follow_fraction: 1.0,
            followed_rise_m: [0.0; 2],
            blocked: [false; 2],
            block_reference: [None; 2],
            grip_z_m: None,
            object_lift_m: 0.0,
            dropped: false,
        }
    }

    /// With `object` between the palms.
    pub fn with_object(model: &RobotModel, object: FakeObject) -> Self {
        let mut robot = FakeRobot::new(model);
        robot.object = Some(object);
        robot
    }

    /// The object falls out of the palms (and is gone).
    pub fn drop_object(&mut self) {
        self.dropped = true;
    }

    /// A new object where the dropped one was (the next grasp finds it again).
    pub fn restore_object(&mut self) {
        self.dropped = false;
    }

    /// How far the object is off the table, m.
    pub fn object_lift_m(&self) -> f64 {
        self.object_lift_m
    }

    /// Move toward `command_rad` (see the module doc for what blocks). A blocked arm keeps its
    /// joints; the object, once gripped by both palms, rises with the commanded palms.
    pub fn follow_rad(&mut self, command_rad: &[f64; DOF]) {
        let object = self.object.filter(|_| !self.dropped);
        let mut commanded_z = [0.0; 2];
        for side in Side::BOTH {
            let palm = self
                .model
                .arm(side)
                .palm_pose(&arm_q(side, command_rad))
                .translation
                .vector;
            commanded_z[side.index()] = palm.z;
            // A wedged palm stays caught wherever its command goes.
            let blocked = (self.jammed && self.blocked[side.index()])
                || object.is_some_and(|object| {
                    palm.y.abs() < object.half_width_m
                        && palm.z < object.top_z_m + self.object_lift_m
                });
            self.blocked[side.index()] = blocked;
            if !blocked {
                self.block_reference[side.index()] = None;
                for index in side.arm() {
                    self.position_rad[index] = command_rad[index];
                }
            } else if !self.jammed {
                let measured = self
                    .model
                    .arm(side)
                    .palm_pose(&arm_q(side, &self.position_rad));
                let reference = &mut self.block_reference[side.index()];
                if reference.is_none() {
                    self.followed_rise_m[side.index()] = 0.0;
                }
                let (at_block, z_at_block) = *reference.get_or_insert((measured, palm.z));
                let rise_m = (palm.z - z_at_block) * (1.0 - self.rise_lag_fraction[side.index()]);
                let followed_m = &mut self.followed_rise_m[side.index()];
                *followed_m += self.rise_follow_fraction * (rise_m - *followed_m);
                let mut target = at_block;
                target.translation.vector.z += *followed_m;
                self.track_palm(side, &target);
            }
            for index in side.hand() {
                if Some(index) != self.stuck_finger {
                    self.position_rad[index] = command_rad[index];
                }
            }
        }
        let (palm_z, gripped) = match self.pinched_by {
            Some(side) => (
                commanded_z[side.index()],
                object.is_some() && self.fingers_touch(side),
            ),
            None => (
                0.5 * (commanded_z[0] + commanded_z[1]),
                self.blocked == [true, true],
            ),
        };
        match (object, gripped, self.grip_z_m) {
            (Some(object), true, Some(grip_z)) if !object.anchored && !self.jammed => {
                self.object_lift_m = (palm_z - grip_z).max(0.0);
            }
            (Some(_), true, None) => self.grip_z_m = Some(palm_z),
            (_, false, _) => {
                self.grip_z_m = None;
                self.object_lift_m = 0.0;
            }
            _ => {}
        }
    }

    /// Move `side`'s measured arm so its palm reaches `target`: a few least-norm steps through
    /// the palm Jacobian's pseudo-inverse, the joints at a limit held there (as the real ones
    /// stop) and left out of the next step.
    fn track_palm(&mut self, side: Side, target: &Isometry3<f64>) {
        let arm = self.model.arm(side);
        for _ in 0..3 {
            let q = arm_q(side, &self.position_rad);
            let pose = arm.palm_pose(&q);
            let position_error = target.translation.vector - pose.translation.vector;
            let rotation_error = (target.rotation * pose.rotation.inverse()).scaled_axis();
            let twist = Vector6::new(
                position_error.x,
                position_error.y,
                position_error.z,
                rotation_error.x,
                rotation_error.y,
                rotation_error.z,
            );
            let mut jacobian = arm.jacobian(&q);
            for (offset, index) in side.arm().enumerate() {
                let limit = &JOINT_LIMITS[index];
                if q[offset] <= limit.lower_rad + 1e-9 || q[offset] >= limit.upper_rad - 1e-9 {
                    jacobian.column_mut(offset).fill(0.0);
                }
            }
            let Some(inverse) = (jacobian * jacobian.transpose()).try_inverse() else {
                return;
            };
            let step: SVector<f64, ARM_JOINTS> = jacobian.transpose() * (inverse * twist);
            for (offset, index) in side.arm().enumerate() {
                let limit = &JOINT_LIMITS[index];
                self.position_rad[index] = (self.position_rad[index] + step[offset])
                    .clamp(limit.lower_rad, limit.upper_rad);
            }
        }
    }

    /// Follow an executor output (ignored before it is valid).
    pub fn follow(&mut self, command: &CommandOut) {
        if command.valid {
            self.follow_rad(&command.position_rad);
        }
    }

    /// Whether all five closing fingers of `side` are past the contact angle, or closed as far
    /// as they go (the thumb's bend stops at 0.59 rad).
    fn fingers_touch(&self, side: Side) -> bool {
        let start = side.hand().start;
        (start..start + 5).all(|index| {
            let closed_rad = JOINT_LIMITS[index].upper_rad - 1e-9;
            self.position_rad[index] > self.contact_angle_rad.min(closed_rad)
        })
    }

    /// Whether both palms (or the pinching hand) hold the object off the table.
    pub fn carrying(&self) -> bool {
        let gripped = match self.pinched_by {
            Some(side) => self.object.is_some() && !self.dropped && self.fingers_touch(side),
            None => self.blocked == [true, true],
        };
        gripped && self.object_lift_m > 0.0
    }

    /// Write the robot's measurement into `state` and `sense` with a new seq (headers keep
    /// `stamp_ns` and `source` as they are; taxels the stand-in does not model are zeroed).
    pub fn fill(&mut self, state: &mut JointState, sense: &mut HandSense) {
        self.seq += 1;
        state.header.seq = self.seq;
        state.position_rad = self.position_rad;
        state.velocity_rad_s = [0.0; DOF];
        state.effort_nm = [0.0; DOF];
        sense.header.seq = self.seq;
        sense.force_n = [[0.0; 6]; 2];
        let palm = PADS.iter().find(|pad| pad.digit == Digit::Palm);
        let mass = self.object.map_or(0.0, |object| object.mass_kg);
        for side in Side::BOTH {
            for actuator in 0..5 {
                let angle = self.position_rad[side.hand().start + actuator];
                sense.force_n[side.index()][actuator] =
                    (20.0 * (angle - self.contact_angle_rad)).max(0.0) + self.finger_drag_n;
            }
            let taxels = &mut sense.tactile[side.index()];
            taxels.fill(0);
            if let Some(pad) = palm {
                if self.blocked[side.index()] && !self.dead_pads {
                    taxels[pad.offset + pad.len() / 2] = PALM_CONTACT_RAW;
                }
            }
            let share = match self.pinched_by {
                None => 0.5,
                Some(pinching) if pinching == side => 1.0,
                Some(_) => 0.0,
            };
            // The force pulling each palm down, N: a wedge's, or the weight hanging from the
            // palms (half from each; all of it from a pinching hand).
            let pull_n = if self.jammed && self.blocked[side.index()] {
                JAMMED_PULL_N
            } else if self.carrying() {
                share * mass * GRAVITY_MPS2
            } else {
                0.0
            };
            if pull_n > 0.0 {
                // τ = -Jᵀ w, as a real arm's torque sensing reads a wrench w at the palm.
                let q = arm_q(side, &self.position_rad);
                let jacobian = self.model.arm(side).jacobian(&q);
                let wrench = Vector6::new(0.0, 0.0, -pull_n, 0.0, 0.0, 0.0);
                let torque: SVector<f64, ARM_JOINTS> = -(jacobian.transpose() * wrench);
                for (offset, index) in side.arm().enumerate() {
                    state.effort_nm[index] = torque[offset];
                }
            }
        }
    }

    /// The next measurement, in fresh messages.
    pub fn state(&mut self) -> (JointState, HandSense) {
        let mut state = JointState::zeroed();
        let mut sense = HandSense::zeroed();
        self.fill(&mut state, &mut sense);
        (state, sense)
    }
}

/// A one-candidate grasp set with header seq `seq`.
pub fn grasp_set(goal: &[f64; DOF], seq: u64) -> GraspSet {
    GraspSet::one_candidate(
        goal,
        Header {
            seq,
            ..Header::default()
        },
    )
}

/// The analytic hug of [`FakeObject::DEFAULT_BOX`]: the simulator's default box (0.30 × 0.40 ×
/// 0.25 m) standing 0.45 m in front of the torso, the 0.40 m side between the palms.
pub fn default_box_goal(model: &RobotModel) -> Result<[f64; DOF], GraspError> {
    let object = FakeObject::DEFAULT_BOX;
    let geometry = ObjectGeometry::upright_box(
        Vector3::new(0.45, 0.0, 0.5 * object.top_z_m),
        [0.30, 2.0 * object.half_width_m, object.top_z_m],
        0.0,
    )?;
    Ok(analytic_grasp(model, &geometry, &ExecutorConfig::default().grasp_rules())?.joints_rad)
}
