//! One grasp trial with the executor and the simulator in one process, lock-step: the same
//! `Executor::step` that `bdg-rt` runs, the same `SimWorld` that `bdg-sim` steps, without the
//! processes around them. For tests that are about physics and outcomes rather than transport
//! (the ablations), and for tuning.

use bdg_model::RobotModel;
use bdg_rt::executor::{CommandOut, Executor, ExecutorConfig, Observation};
use bdg_sim::{SceneConfig, SimWorld, CONTROL_PERIOD_S};
use shm_schema::{
    ExecutorState, GraspSet, HandSense, Header, JointCommand, JointState, ObjectTruth, Reason,
    Zeroable, DOF,
};

/// What one trial ended with.
#[derive(Clone, Copy, Debug)]
pub struct InprocOutcome {
    /// The executor's last state.
    pub state: ExecutorState,
    /// Its fault or failure reason (NONE when Done).
    pub reason: Reason,
    /// Highest lift of the object over its rest height at the goal, m.
    pub max_lift_m: f64,
    /// Lift at the end of the trial, m.
    pub final_lift_m: f64,
    /// Longest time the object stayed ≥ 5 cm up, s.
    pub held_s: f64,
    /// Palm contact force when the executor left the insertion and preshape, `[left, right]`, N.
    pub palm_force_at_contact_n: [f64; 2],
    /// Largest palm-pad taxel at that moment, `[left, right]`, raw.
    pub palm_taxel_at_contact: [u16; 2],
    /// Cycles run.
    pub cycles: u64,
}

impl InprocOutcome {
    /// The paper's success: lifted ≥ 5 cm and held 2 s.
    pub fn lifted_and_held(&self) -> bool {
        self.max_lift_m >= 0.05 && self.held_s >= 2.0
    }
}

/// What a trial's observer sees after each cycle.
pub struct CycleView<'a> {
    /// Cycle number, from 1.
    pub cycle: u64,
    /// What the executor commanded.
    pub out: &'a CommandOut,
    /// The executor (its status, its fault).
    pub executor: &'a Executor,
    /// What the robot reported this cycle.
    pub joint_state: &'a JointState,
    /// What the hands reported this cycle.
    pub hand_sense: &'a HandSense,
    /// The simulator's truth this cycle.
    pub truth: &'a ObjectTruth,
    /// Lift of the object over its rest height at the goal, m.
    pub lift_m: f64,
}

/// Run the goal on the scene until Done, Failed or Fault and then `settle_s` more (or
/// `max_s` of simulated time).
pub fn run_trial(
    scene: SceneConfig,
    config: ExecutorConfig,
    goal: &[f64; DOF],
    settle_s: f64,
    max_s: f64,
) -> Result<InprocOutcome, String> {
    run_trial_observed(scene, config, goal, settle_s, max_s, |_| {})
}

/// [`run_trial`], calling `observe` after every cycle.
pub fn run_trial_observed(
    scene: SceneConfig,
    config: ExecutorConfig,
    goal: &[f64; DOF],
    settle_s: f64,
    max_s: f64,
    mut observe: impl FnMut(&CycleView),
) -> Result<InprocOutcome, String> {
    let model = RobotModel::own().map_err(|error| error.to_string())?;
    let mut executor = Executor::new(&model, config).map_err(|error| error.to_string())?;
    let mut world = SimWorld::new(scene).map_err(|error| error.to_string())?;
    let mut state = JointState::zeroed();
    let mut sense = HandSense::zeroed();
    let mut truth = ObjectTruth::zeroed();
    let mut command = JointCommand::zeroed();
    let set = GraspSet::one_candidate(goal, Header::default());
    let mut rest_z = None;
    let mut outcome = InprocOutcome {
        state: ExecutorState::Idle,
        reason: Reason::NONE,
        max_lift_m: 0.0,
        final_lift_m: 0.0,
        held_s: 0.0,
        palm_force_at_contact_n: [0.0; 2],
        palm_taxel_at_contact: [0; 2],
        cycles: 0,
    };
    let mut lifted_since_s = None;
    let mut ended_at_s = None;
    let mut previous = ExecutorState::Idle;
    let max_cycles = (max_s / CONTROL_PERIOD_S) as u64;
    for cycle in 1..=max_cycles {
        world.fill_joint_state(&mut state);
        world.fill_hand_sense(&mut sense);
        world.fill_object_truth(&mut truth);
        state.header.seq = cycle;
        sense.header.seq = cycle;
        let grasp = (cycle == 3).then_some(&set);
        if cycle == 3 {
            rest_z = Some(truth.object_in_torso.translation_m[2]);
        }
        let out: CommandOut = executor.step(&Observation {
            joint_state: Some(&state),
            hand_sense: Some(&sense),
            grasp_set: grasp,
            operator: None,
        });
        if matches!(
            previous,
            ExecutorState::Insert | ExecutorState::HandPreshape
        ) && !matches!(
            out.state,
            ExecutorState::Insert | ExecutorState::HandPreshape
        ) {
            outcome.palm_force_at_contact_n = world.palm_force_n();
            for side in shm_schema::Side::BOTH {
                outcome.palm_taxel_at_contact[side.index()] =
                    shm_schema::max_taxel_on(world.taxels(side), shm_schema::Digit::Palm);
            }
        }
        previous = out.state;
        if let Some(rest) = rest_z {
            let now = truth.sim_time_s;
            let lift = truth.object_in_torso.translation_m[2] - rest;
            observe(&CycleView {
                cycle,
                out: &out,
                executor: &executor,
                joint_state: &state,
                hand_sense: &sense,
                truth: &truth,
                lift_m: lift,
            });
            outcome.max_lift_m = outcome.max_lift_m.max(lift);
            outcome.final_lift_m = lift;
            if lift >= 0.05 {
                let since = *lifted_since_s.get_or_insert(now);
                outcome.held_s = outcome.held_s.max(now - since);
            } else {
                lifted_since_s = None;
            }
        }
        outcome.state = out.state;
        outcome.reason = executor.fault();
        outcome.cycles = cycle;
        if matches!(
            out.state,
            ExecutorState::Done | ExecutorState::Failed | ExecutorState::Fault
        ) {
            let end = *ended_at_s.get_or_insert(truth.sim_time_s);
            if truth.sim_time_s - end >= settle_s {
                break;
            }
        }
        if out.valid {
            command.position_rad = out.position_rad;
            command.mode = out.mode as u32;
            world
                .apply_command(&command)
                .map_err(|error| error.to_string())?;
        }
        world
            .step_period(CONTROL_PERIOD_S)
            .map_err(|error| error.to_string())?;
    }
    Ok(outcome)
}
