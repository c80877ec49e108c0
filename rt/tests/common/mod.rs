//! What the executor's behaviour and soak tests share: the stand-in robot of `bdg_rt::testkit`,
//! the analytic hug of its default box, and a rig that steps the executor against it checking
//! the safety envelope on every command.

#![allow(dead_code)]

use bdg_model::RobotModel;
use bdg_rt::executor::{CommandOut, Executor, ExecutorConfig, Observation};
pub use bdg_rt::testkit::{grasp_set, FakeObject, FakeRobot};
use shm_schema::{
    ExecutorState, ExecutorStatus, GraspSet, HandSense, Header, JointState, OperatorCommand,
    OperatorCommandKind, Zeroable, DOF,
};

/// The analytic hug of the stand-in's default box.
pub fn goal() -> [f64; DOF] {
    let model = RobotModel::own().expect("own model");
    bdg_rt::testkit::default_box_goal(&model).expect("the hug is reachable")
}

/// An operator's Rearm.
pub fn rearm() -> OperatorCommand {
    OperatorCommand {
        header: Header::default(),
        command: OperatorCommandKind::Rearm as u32,
        reserved: 0,
    }
}

/// The executor and the stand-in robot, stepped together.
pub struct Rig {
    pub executor: Executor,
    pub robot: FakeRobot,
    pub last: Option<CommandOut>,
    pub visited: Vec<ExecutorState>,
}

impl Rig {
    /// With nothing between the palms.
    pub fn new(config: ExecutorConfig) -> Self {
        let model = RobotModel::own().expect("own model");
        Rig {
            executor: Executor::new(&model, config).expect("valid config"),
            robot: FakeRobot::new(&model),
            last: None,
            visited: Vec::new(),
        }
    }

    /// With `object` between the palms.
    pub fn with_object(config: ExecutorConfig, object: FakeObject) -> Self {
        let mut rig = Rig::new(config);
        rig.robot.object = Some(object);
        rig
    }

    /// One cycle with fresh robot state and optional goal / operator command.
    pub fn cycle(
        &mut self,
        grasp: Option<&GraspSet>,
        operator: Option<&OperatorCommand>,
    ) -> CommandOut {
        let (state, sense) = self.robot.state();
        self.cycle_with(&state, &sense, grasp, operator)
    }

    /// One cycle on the given robot state; asserts the safety envelope.
    pub fn cycle_with(
        &mut self,
        state: &JointState,
        sense: &HandSense,
        grasp: Option<&GraspSet>,
        operator: Option<&OperatorCommand>,
    ) -> CommandOut {
        let out = self.executor.step(&Observation {
            joint_state: Some(state),
            hand_sense: Some(sense),
            grasp_set: grasp,
            operator,
        });
        if let Some(previous) = self.last {
            assert!(
                self.executor
                    .envelope()
                    .admits(&previous.position_rad, &out.position_rad),
                "command left the safety envelope in {:?}",
                out.state
            );
        }
        if out.valid {
            self.last = Some(out);
        }
        if self.visited.last() != Some(&out.state) {
            self.visited.push(out.state);
        }
        self.robot.follow(&out);
        out
    }

    /// Cycles until `state` (true) or `max_cycles` ran out (false).
    pub fn run_until(&mut self, state: ExecutorState, max_cycles: usize) -> bool {
        for _ in 0..max_cycles {
            if self.cycle(None, None).state == state {
                return true;
            }
        }
        false
    }

    /// Cycles until the executor reaches one of `states`, returning it (None: ran out).
    pub fn run_until_any(
        &mut self,
        states: &[ExecutorState],
        max_cycles: usize,
    ) -> Option<ExecutorState> {
        for _ in 0..max_cycles {
            let state = self.cycle(None, None).state;
            if states.contains(&state) {
                return Some(state);
            }
        }
        None
    }

    /// The executor's status as it would publish it.
    pub fn status(&self) -> ExecutorStatus {
        let mut status = ExecutorStatus::zeroed();
        self.executor.fill_status(&mut status);
        status
    }
}
