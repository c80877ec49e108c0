//! The executor driven in-process by the kinematic stand-in robot of `bdg_rt::testkit`, through
//! every stage of a grasp: shared by the criterion bench (`benches/executor.rs`), the cycle-cost
//! table and the lock-step end-to-end measurement. The stand-in is the one the executor's own
//! tests use: the default box blocks the palms (so the squeeze ends), the fingers feel it (so
//! the finger stage ends), and its weight on the palms passes the load check (so Done comes).

use bdg_model::RobotModel;
use bdg_rt::executor::{CommandOut, Executor, ExecutorConfig, Observation};
pub use bdg_rt::testkit::{grasp_set, FakeObject, FakeRobot};
use shm_schema::{ExecutorState, GraspSet, HandSense, JointState, DOF};

use crate::BenchError;

/// The analytic two-palm grasp of the stand-in's default box.
pub fn goal(model: &RobotModel) -> Result<[f64; DOF], BenchError> {
    bdg_rt::testkit::default_box_goal(model).map_err(|error| BenchError::Model(error.to_string()))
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
        let mut robot = FakeRobot::with_object(model, FakeObject::DEFAULT_BOX);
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
        self.robot.follow(out);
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
            ExecutorState::Fault | ExecutorState::Failed => break,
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
