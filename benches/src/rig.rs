//! The executor driven in-process by a kinematic stand-in for the robot, through every stage
//! of a grasp: shared by the criterion bench (`benches/executor.rs`), the cycle-cost table and
//! the lock-step end-to-end measurement.
//!
//! The stand-in follows `rt/tests/executor.rs`: joints jump to the command; an arm whose
//! commanded palm would enter the slab |y| < 0.2 m stays put (the box blocks it, so the
//! squeeze ends); a finger past 0.6 rad feels a force growing with the overshoot (so the
//! finger close ends on contact).

use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use bdg_model::{arm_q, RobotModel};
use bdg_rt::executor::{CommandOut, Executor, ExecutorConfig, Observation};
use nalgebra::Vector3;
use shm_schema::{
    grasp_flags, ExecutorState, GraspSet, HandSense, JointState, Side, Zeroable, DOF,
};

use crate::BenchError;

/// Half the width of the box between the palms, m.
pub const WALL_HALF_WIDTH_M: f64 = 0.2;
/// Finger angle at which the fake contact starts, rad.
pub const CONTACT_ANGLE_RAD: f64 = 0.6;

/// Kinematic robot: see the module doc.
#[derive(Clone, Debug)]
pub struct FakeRobot {
    model: RobotModel,
    position_rad: [f64; DOF],
    seq: u64,
}

impl FakeRobot {
    /// At the zero pose.
    pub fn new(model: &RobotModel) -> Self {
        FakeRobot {
            model: model.clone(),
            position_rad: [0.0; DOF],
            seq: 0,
        }
    }

    /// Move toward `command_rad` (blocked arms stay).
    pub fn follow(&mut self, command_rad: &[f64; DOF]) {
        for side in Side::BOTH {
            let palm = self
                .model
                .arm(side)
                .palm_pose(&arm_q(side, command_rad))
                .translation
                .vector;
            if palm.y.abs() >= WALL_HALF_WIDTH_M {
                for index in side.arm() {
                    self.position_rad[index] = command_rad[index];
                }
            }
            for index in side.hand() {
                self.position_rad[index] = command_rad[index];
            }
        }
    }

    /// The next measurement (new seq), unstamped.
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
                    (20.0 * (angle - CONTACT_ANGLE_RAD)).max(0.0);
            }
        }
        (state, sense)
    }
}

/// The 40 cm wide box of the integration tests, in front of the torso.
pub fn hug_target() -> Result<ObjectGeometry, BenchError> {
    ObjectGeometry::upright_box(
        Vector3::new(0.45, 0.0, 0.125),
        [0.30, 2.0 * WALL_HALF_WIDTH_M, 0.25],
        0.0,
    )
    .map_err(|error| BenchError::Model(error.to_string()))
}

/// The analytic two-palm grasp of [`hug_target`].
pub fn goal(model: &RobotModel) -> Result<[f64; DOF], BenchError> {
    analytic_grasp(model, &hug_target()?, &GraspRules::default())
        .map(|grasp| grasp.joints_rad)
        .map_err(|error| BenchError::Model(error.to_string()))
}

/// A one-candidate grasp set.
pub fn grasp_set(goal: &[f64; DOF], seq: u64) -> GraspSet {
    let mut set = GraspSet::zeroed();
    set.header.seq = seq;
    set.count = 1;
    set.candidates[0].joints_rad = *goal;
    set.candidates[0].flags = grasp_flags::VALID;
    set.candidates[0].score = 1.0;
    set
}

/// The robot model the stack uses by default.
pub fn model() -> Result<RobotModel, BenchError> {
    RobotModel::own().map_err(|error| BenchError::Model(error.to_string()))
}

/// Executor plus fake robot, stepped one cycle at a time. `Clone`, so a bench can start many
/// timed steps from the same state.
#[derive(Clone, Debug)]
pub struct Rig {
    /// The executor under test.
    pub executor: Executor,
    /// The robot stand-in.
    pub robot: FakeRobot,
    state: JointState,
    sense: HandSense,
}

impl Rig {
    /// A fresh executor (default configuration: 50 Hz) and robot at the zero pose, with the
    /// first measurement ready.
    pub fn new(model: &RobotModel) -> Result<Self, BenchError> {
        let executor = Executor::new(model, ExecutorConfig::default())
            .map_err(|error| BenchError::Model(error.to_string()))?;
        let mut robot = FakeRobot::new(model);
        let (state, sense) = robot.state();
        Ok(Rig {
            executor,
            robot,
            state,
            sense,
        })
    }

    /// One executor step on the prepared measurement (this is what a bench times), without
    /// advancing the robot.
    pub fn step(&mut self, grasp: Option<&GraspSet>) -> CommandOut {
        self.executor.step(&Observation {
            joint_state: Some(&self.state),
            hand_sense: Some(&self.sense),
            grasp_set: grasp,
            operator: None,
        })
    }

    /// Let the robot follow `out` and prepare the next measurement.
    pub fn advance(&mut self, out: &CommandOut) {
        if out.valid {
            self.robot.follow(&out.position_rad);
        }
        let (state, sense) = self.robot.state();
        self.state = state;
        self.sense = sense;
    }

    /// [`Rig::step`] then [`Rig::advance`].
    pub fn cycle(&mut self, grasp: Option<&GraspSet>) -> CommandOut {
        let out = self.step(grasp);
        self.advance(&out);
        out
    }
}

/// Cycles of Idle run before the grasp is sent.
pub const IDLE_CYCLES: usize = 20;
/// Cycles run in Done before an episode ends.
pub const DONE_CYCLES: usize = 20;
/// An episode that has not reached Done after this many cycles is cut off.
pub const MAX_EPISODE_CYCLES: usize = 6000;

/// Run one grasp episode (Idle, grasp, every stage, a little Done), calling `on_step` around
/// each executor step with the step's output. `time_step` wraps the bare `Rig::step` call so a
/// caller can time exactly that and nothing else.
pub fn run_episode(
    model: &RobotModel,
    goal: &[f64; DOF],
    mut time_step: impl FnMut(&mut Rig, Option<&GraspSet>) -> CommandOut,
) -> Result<Vec<ExecutorState>, BenchError> {
    let mut rig = Rig::new(model)?;
    let set = grasp_set(goal, 1);
    let mut visited = Vec::new();
    let mut done_cycles = 0;
    for cycle in 0..MAX_EPISODE_CYCLES {
        let grasp = (cycle == IDLE_CYCLES).then_some(&set);
        let out = time_step(&mut rig, grasp);
        rig.advance(&out);
        if visited.last() != Some(&out.state) {
            visited.push(out.state);
        }
        match out.state {
            ExecutorState::Done => {
                done_cycles += 1;
                if done_cycles >= DONE_CYCLES {
                    break;
                }
            }
            ExecutorState::Fault => break,
            _ => {}
        }
    }
    Ok(visited)
}

/// A copy of the rig at the first cycle of each state of one episode (state, cycles into the
/// episode, rig ready to step in that state).
pub fn snapshots(
    model: &RobotModel,
    goal: &[f64; DOF],
) -> Result<Vec<(ExecutorState, Rig)>, BenchError> {
    let mut found: Vec<(ExecutorState, Rig)> = Vec::new();
    let mut seen_previous: Option<ExecutorState> = None;
    run_episode(model, goal, |rig, grasp| {
        let before = rig.clone();
        let out = rig.step(grasp);
        // The second cycle in a state is the typical one (the first also does the entry work).
        if seen_previous == Some(out.state) && !found.iter().any(|(s, _)| *s == out.state) {
            found.push((out.state, before));
        }
        seen_previous = Some(out.state);
        out
    })?;
    Ok(found)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_episode_visits_every_stage_and_ends_done() {
        let model = model().expect("model");
        let goal = goal(&model).expect("goal");
        let visited = run_episode(&model, &goal, |rig, grasp| rig.step(grasp)).expect("episode");
        assert_eq!(
            visited,
            vec![
                ExecutorState::Idle,
                ExecutorState::Approach,
                ExecutorState::Insert,
                ExecutorState::HandPreshape,
                ExecutorState::Squeeze,
                ExecutorState::FingerClose,
                ExecutorState::Lift,
                ExecutorState::Hold,
                ExecutorState::Done,
            ]
        );
        let snapshots = snapshots(&model, &goal).expect("snapshots");
        assert_eq!(snapshots.len(), visited.len());
    }
}
