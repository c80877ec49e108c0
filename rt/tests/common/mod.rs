//! A kinematic stand-in for the robot, shared by the executor's behaviour and soak tests.

#![allow(dead_code)]

use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use bdg_model::{arm_q, RobotModel};
use bdg_rt::executor::CommandOut;
use nalgebra::Vector3;
use shm_schema::{grasp_flags, GraspSet, HandSense, JointState, Side, Zeroable, DOF};

/// Kinematic robot: joints move toward the command at a fixed rate; an arm whose commanded
/// palm would enter the slab |y| < wall_half_width_m stays where it is (the object blocks it);
/// a finger past `contact_angle_rad` feels a force growing with the overshoot.
pub struct FakeRobot {
    pub model: RobotModel,
    pub position_rad: [f64; DOF],
    pub seq: u64,
    pub wall_half_width_m: Option<f64>,
    pub contact_angle_rad: f64,
    pub stuck_finger: Option<usize>,
}

impl FakeRobot {
    pub fn new(model: &RobotModel) -> Self {
        FakeRobot {
            model: model.clone(),
            position_rad: [0.0; DOF],
            seq: 0,
            wall_half_width_m: None,
            contact_angle_rad: 0.6,
            stuck_finger: None,
        }
    }

    pub fn follow(&mut self, command: &CommandOut) {
        if !command.valid {
            return;
        }
        for side in Side::BOTH {
            let arm = self.model.arm(side);
            let palm = arm.palm_pose(&arm_q(side, &command.position_rad));
            let blocked = self
                .wall_half_width_m
                .is_some_and(|half_width| palm.translation.vector.y.abs() < half_width);
            if !blocked {
                for index in side.arm() {
                    self.position_rad[index] = command.position_rad[index];
                }
            }
            for index in side.hand() {
                if Some(index) != self.stuck_finger {
                    self.position_rad[index] = command.position_rad[index];
                }
            }
        }
    }

    pub fn state(&mut self) -> (JointState, HandSense) {
        self.seq += 1;
        let mut state = JointState::zeroed();
        state.header.seq = self.seq;
        state.position_rad = self.position_rad;
        let mut sense = HandSense::zeroed();
        sense.header.seq = self.seq;
        for side in Side::BOTH {
            for actuator in 0..5 {
                let angle = self.position_rad[side.hand().start + actuator];
                sense.force_n[side.index()][actuator] =
                    (20.0 * (angle - self.contact_angle_rad)).max(0.0);
            }
        }
        (state, sense)
    }
}

pub fn hug_target() -> ObjectGeometry {
    ObjectGeometry::upright_box(Vector3::new(0.45, 0.0, 0.125), [0.30, 0.40, 0.25], 0.0)
        .expect("the default box")
}

pub fn grasp_set(goal: &[f64; DOF], seq: u64) -> GraspSet {
    let mut set = GraspSet::zeroed();
    set.header.seq = seq;
    set.count = 1;
    set.candidates[0].joints_rad = *goal;
    set.candidates[0].flags = grasp_flags::VALID;
    set.candidates[0].score = 1.0;
    set
}

/// The analytic hug of [`hug_target`].
pub fn goal() -> [f64; DOF] {
    let model = RobotModel::own().expect("own model");
    analytic_grasp(&model, &hug_target(), &GraspRules::default())
        .expect("the hug is reachable")
        .joints_rad
}
