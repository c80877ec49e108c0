//! One grasp trial with the executor and the simulator in one process, lock-step: the same
//! `Executor::step` that `bdg-rt` runs, the same `SimWorld` that `bdg-sim` steps, without the
//! processes around them. The demonstrator runs its trials here (fast, deterministic); tests
//! about physics and outcomes use it too. A trial can be recorded with the recorder's own
//! writer ([`bdg_record::trial_writer`]), stamped with simulated time, so the file is the same
//! on every run.

use bdg_model::RobotModel;
use bdg_record::trial_writer::TrialWriter;
use bdg_record::RecordError;
use bdg_rt::executor::{CommandOut, Executor, ExecutorConfig, Observation};
use bdg_sim::{SceneConfig, SimWorld, CONTROL_PERIOD_S};
use shm_schema::{
    source, ExecutorState, ExecutorStatus, GraspSet, HandSense, Header, JointCommand, JointState,
    ObjectTruth, Reason, RgbdFrame, Zeroable, DOF,
};

/// The paper's success test: lifted at least this far over the rest height, m …
pub const SUCCESS_LIFT_M: f64 = 0.05;
/// … and held there this long, s …
pub const SUCCESS_HOLD_S: f64 = 2.0;
/// … within this long after the goal, s.
pub const SUCCESS_WITHIN_S: f64 = 30.0;
/// The cycle the goal is given on (the executor has seen two states by then).
pub const GOAL_CYCLE: u64 = 3;

/// Why a trial could not be run.
#[derive(Debug, thiserror::Error)]
pub enum TrialError {
    /// The scene, the model or the executor's configuration is unusable.
    #[error("cannot set the trial up: {0}")]
    Setup(String),
    /// The simulator refused a step or a command.
    #[error("the simulator failed in cycle {cycle}: {what}")]
    Simulator {
        /// Cycle, from 1.
        cycle: u64,
        /// What failed.
        what: String,
    },
    /// The recording could not be written.
    #[error(transparent)]
    Record(#[from] RecordError),
}

/// What one trial ended with.
#[derive(Clone, Copy, Debug)]
pub struct TrialOutcome {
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
    /// Simulated time from the goal until the object had been held 2 s (None: never), s.
    pub succeeded_after_s: Option<f64>,
    /// Palm contact force when the executor left the insertion and preshape, `[left, right]`, N.
    pub palm_force_at_contact_n: [f64; 2],
    /// Largest palm-pad taxel at that moment, `[left, right]`, raw.
    pub palm_taxel_at_contact: [u16; 2],
    /// Cycles run.
    pub cycles: u64,
}

impl TrialOutcome {
    /// The paper's success: lifted ≥ 5 cm and held 2 s, within 30 s of the goal.
    pub fn lifted_and_held(&self) -> bool {
        self.succeeded_after_s
            .is_some_and(|after| after <= SUCCESS_WITHIN_S)
    }

    /// Success, and the executor says so too (it never reports Done for a grasp that did not
    /// lift; a kept demonstration needs both).
    pub fn kept(&self) -> bool {
        self.lifted_and_held() && self.state == ExecutorState::Done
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
    /// Lift of the object over its rest height at the goal, m (observed from the goal on).
    pub lift_m: f64,
}

/// How to record a trial.
pub struct TrialRecording<'a> {
    /// The open file.
    pub writer: &'a mut TrialWriter,
    /// A camera frame at cycle 1 and then every this many cycles (0: only the first).
    pub frame_every_cycles: u64,
}

/// The trial's length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrialLimits {
    /// Simulated time run on after Done, Failed or Fault (the hold is judged over it), s.
    pub settle_s: f64,
    /// Simulated time at most, s.
    pub max_s: f64,
}

impl Default for TrialLimits {
    /// 1 s after the end; at most the paper's 30 s after the goal.
    fn default() -> Self {
        TrialLimits {
            settle_s: 1.0,
            max_s: SUCCESS_WITHIN_S + GOAL_CYCLE as f64 * CONTROL_PERIOD_S,
        }
    }
}

/// Run the goal on the scene until Done, Failed or Fault and then `settle_s` more (or
/// `max_s` of simulated time).
pub fn run_trial(
    scene: SceneConfig,
    config: ExecutorConfig,
    goal: &[f64; DOF],
    settle_s: f64,
    max_s: f64,
) -> Result<TrialOutcome, TrialError> {
    let limits = TrialLimits { settle_s, max_s };
    run_trial_observed(scene, config, goal, limits, None, |_| {})
}

/// A header stamped with simulated time.
fn sim_header(seq: u64, stamp_ns: u64, source: u32) -> Header {
    Header {
        seq,
        stamp_ns,
        source,
        reserved: 0,
    }
}

/// Simulated time of a cycle as a stamp, ns (cycle 1 at 0): a recording made here is the
/// same on every run.
fn stamp_ns(cycle: u64) -> u64 {
    (cycle - 1) * (CONTROL_PERIOD_S * 1e9).round() as u64
}

/// [`run_trial`], recording it if asked and calling `observe` after every cycle.
pub fn run_trial_observed(
    scene: SceneConfig,
    config: ExecutorConfig,
    goal: &[f64; DOF],
    limits: TrialLimits,
    mut recording: Option<TrialRecording>,
    mut observe: impl FnMut(&CycleView),
) -> Result<TrialOutcome, TrialError> {
    let setup = |error: &dyn std::fmt::Display| TrialError::Setup(error.to_string());
    let model = RobotModel::own().map_err(|e| setup(&e))?;
    let mut executor = Executor::new(&model, config).map_err(|e| setup(&e))?;
    let mut world = SimWorld::new(scene).map_err(|e| setup(&e))?;
    let mut state = JointState::zeroed();
    let mut sense = HandSense::zeroed();
    let mut truth = ObjectTruth::zeroed();
    let mut command = JointCommand::zeroed();
    let mut status = ExecutorStatus::zeroed();
    let mut frame_slot: Option<Box<core::mem::MaybeUninit<RgbdFrame>>> = None;
    let mut frames_sent = 0u64;
    let set = GraspSet::one_candidate(goal, sim_header(1, stamp_ns(GOAL_CYCLE), source::LAUNCHER));
    let mut rest_z = None;
    let mut outcome = TrialOutcome {
        state: ExecutorState::Idle,
        reason: Reason::NONE,
        max_lift_m: 0.0,
        final_lift_m: 0.0,
        held_s: 0.0,
        succeeded_after_s: None,
        palm_force_at_contact_n: [0.0; 2],
        palm_taxel_at_contact: [0; 2],
        cycles: 0,
    };
    let mut lifted_since_s = None;
    let mut goal_at_s = 0.0;
    let mut ended_at_s = None;
    let mut previous = ExecutorState::Idle;
    let mut commands = 0u64;
    let max_cycles = (limits.max_s / CONTROL_PERIOD_S) as u64;
    for cycle in 1..=max_cycles {
        let header = sim_header(cycle, stamp_ns(cycle), source::SIMULATOR);
        world.fill_joint_state(&mut state);
        world.fill_hand_sense(&mut sense);
        world.fill_object_truth(&mut truth);
        state.header = header;
        sense.header = header;
        truth.header = header;
        if let Some(recording) = recording.as_mut() {
            let every = recording.frame_every_cycles;
            let due = cycle == 1 || (every > 0 && (cycle - 1) % every == 0);
            if due {
                let slot =
                    frame_slot.get_or_insert_with(|| Box::new(core::mem::MaybeUninit::uninit()));
                let slot = RgbdFrame::zero_in_place(slot);
                world.render_camera(slot);
                frames_sent += 1;
                slot.header = header;
                slot.frame_index = frames_sent;
                recording.writer.frame(slot)?;
            }
            recording.writer.joint_state(&state)?;
            recording.writer.hand_sense(&sense)?;
            recording.writer.truth(&truth)?;
        }
        let grasp = (cycle == GOAL_CYCLE).then_some(&set);
        if cycle == GOAL_CYCLE {
            rest_z = Some(truth.object_in_torso.translation_m[2]);
            goal_at_s = truth.sim_time_s;
            if let Some(recording) = recording.as_mut() {
                recording.writer.grasp_set(&set)?;
            }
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
        let lift = rest_z.map_or(0.0, |rest| truth.object_in_torso.translation_m[2] - rest);
        if rest_z.is_some() {
            let now = truth.sim_time_s;
            outcome.max_lift_m = outcome.max_lift_m.max(lift);
            outcome.final_lift_m = lift;
            if lift >= SUCCESS_LIFT_M {
                let since = *lifted_since_s.get_or_insert(now);
                outcome.held_s = outcome.held_s.max(now - since);
                if outcome.held_s >= SUCCESS_HOLD_S && outcome.succeeded_after_s.is_none() {
                    outcome.succeeded_after_s = Some(now - goal_at_s);
                }
            } else {
                lifted_since_s = None;
            }
        }
        if rest_z.is_some() {
            observe(&CycleView {
                cycle,
                out: &out,
                executor: &executor,
                joint_state: &state,
                hand_sense: &sense,
                truth: &truth,
                lift_m: lift,
            });
        }
        if out.valid {
            commands += 1;
            command.header = sim_header(commands, stamp_ns(cycle), source::EXECUTOR);
            command.state_seq = out.state_seq;
            command.position_rad = out.position_rad;
            command.mode = out.mode as u32;
            command.executor_state = out.state as u32;
        }
        if let Some(recording) = recording.as_mut() {
            executor.fill_status(&mut status);
            status.header = sim_header(cycle, stamp_ns(cycle), source::EXECUTOR);
            status.lock_step = 1;
            if out.valid {
                recording.writer.command(&command)?;
            }
            recording.writer.status(&status)?;
        }
        outcome.state = out.state;
        outcome.reason = executor.fault();
        outcome.cycles = cycle;
        if matches!(
            out.state,
            ExecutorState::Done | ExecutorState::Failed | ExecutorState::Fault
        ) {
            let end = *ended_at_s.get_or_insert(truth.sim_time_s);
            if truth.sim_time_s - end >= limits.settle_s {
                break;
            }
        }
        if out.valid {
            world
                .apply_command(&command)
                .map_err(|error| TrialError::Simulator {
                    cycle,
                    what: error.to_string(),
                })?;
        }
        world
            .step_period(CONTROL_PERIOD_S)
            .map_err(|error| TrialError::Simulator {
                cycle,
                what: error.to_string(),
            })?;
    }
    Ok(outcome)
}
