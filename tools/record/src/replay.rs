//! Replay: the recorded `JointState`, `HandSense`, `GraspSet` and `OperatorCommand` fed to
//! `Executor::step` — the code bdg-rt runs — one step per recorded executor cycle, and every
//! produced command compared with the recorded `JointCommand` (positions bit for bit, mode,
//! state, the state seq it answers).
//!
//! Which inputs a recorded cycle saw is rebuilt from the recording itself:
//! - cycles: one `ExecutorStatus` per cycle, `cycle` = 1, 2, …; the cycle's `JointCommand` is
//!   the one published just before its status (a cycle publishes its command, then its status);
//! - the cycle read its inputs before it published anything, so it saw the newest robot state
//!   stamped at or before its first output (at: the in-process lock-step trial stamps a cycle's
//!   inputs and outputs with one simulated instant); `JointCommand.state_seq` (the state it
//!   accepted) settles the case of a state that was published while the cycle was computing
//!   (wall clock only: in lock-step the robot waits for the command);
//! - a goal or operator command arrived in the first cycle whose outputs come after its stamp,
//!   or the next one if only the next one's status reacts to it (a rejection counted, the goal
//!   started, the state entered);
//! - on the wall clock, each cycle's wake-up lateness (`ExecutorStatus.last_lateness_ns`) is
//!   passed to the executor as bdg-rt does.

use std::path::Path;

use bdg_model::RobotModel;
use bdg_rt::driver::RtFileConfig;
use bdg_rt::executor::{CommandOut, Executor, ExecutorConfig, Observation};
use shm_schema::{
    ExecutorState, ExecutorStatus, GraspSet, HandSense, JointCommand, JointState, OperatorCommand,
    OperatorCommandKind, ReasonCode, Zeroable, JOINT_NAMES,
};

use crate::reader::{decode_all, Recording};
use crate::recorder::metadata;
use crate::{json, topics, RecordError};

/// One recorded executor cycle and the inputs it saw (indexes into [`ReplayInput`]'s lists).
#[derive(Debug, Clone)]
pub struct RecordedCycle {
    /// The cycle's status as recorded.
    pub status: ExecutorStatus,
    /// Its command as recorded (None: it published none).
    pub command: Option<JointCommand>,
    /// The newest joint state it held.
    pub joint_state: Option<usize>,
    /// The newest hand sensing it held.
    pub hand_sense: Option<usize>,
    /// The goal that arrived in it.
    pub grasp_set: Option<usize>,
    /// The operator command that arrived in it.
    pub operator: Option<usize>,
}

/// Everything a replay feeds the executor.
#[derive(Debug, Clone, Default)]
pub struct ReplayInput {
    /// Cycle 1, 2, … in order.
    pub cycles: Vec<RecordedCycle>,
    /// Joint states by stamp.
    pub joint_states: Vec<JointState>,
    /// Hand sensing by stamp.
    pub hand_senses: Vec<Box<HandSense>>,
    /// Goals by stamp.
    pub grasp_sets: Vec<Box<GraspSet>>,
    /// Operator commands by stamp.
    pub operators: Vec<OperatorCommand>,
    /// Whether bdg-rt ran in lock-step.
    pub lock_step: bool,
    /// Things a person should know (messages the recorder lost, goals that never arrived).
    pub notes: Vec<String>,
}

/// What differs first.
#[derive(Debug, Clone, PartialEq)]
pub enum Difference {
    /// A joint's position target.
    Position {
        /// 26-index.
        joint: usize,
        /// Recorded, rad.
        recorded: f64,
        /// Replayed, rad.
        replayed: f64,
    },
    /// The command mode.
    Mode {
        /// Recorded wire value.
        recorded: u32,
        /// Replayed wire value.
        replayed: u32,
    },
    /// The executor state that produced the command.
    State {
        /// Recorded.
        recorded: u32,
        /// Replayed.
        replayed: u32,
    },
    /// The robot-state seq the command answers.
    StateSeq {
        /// Recorded.
        recorded: u64,
        /// Replayed.
        replayed: u64,
    },
    /// The recording has a command, the replay produced none.
    MissingCommand,
    /// The replay produced a command where the recording has none.
    ExtraCommand,
}

/// The first cycle whose command differs.
#[derive(Debug, Clone, PartialEq)]
pub struct Divergence {
    /// Executor cycle.
    pub cycle: u64,
    /// What differs.
    pub difference: Difference,
    /// State the recorded cycle ended in.
    pub recorded_state: u32,
    /// State the replayed cycle ended in.
    pub replayed_state: u32,
}

fn state_name(state: u32) -> &'static str {
    ExecutorState::from_u32(state).map_or("?", ExecutorState::name)
}

impl std::fmt::Display for Divergence {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "diverged at cycle {}: ", self.cycle)?;
        match &self.difference {
            Difference::Position {
                joint,
                recorded,
                replayed,
            } => write!(
                f,
                "joint {} recorded {recorded:?} rad, replayed {replayed:?} rad",
                JOINT_NAMES.get(*joint).copied().unwrap_or("?")
            )?,
            Difference::Mode { recorded, replayed } => {
                write!(f, "mode recorded {recorded}, replayed {replayed}")?
            }
            Difference::State { recorded, replayed } => write!(
                f,
                "state recorded {}, replayed {}",
                state_name(*recorded),
                state_name(*replayed)
            )?,
            Difference::StateSeq { recorded, replayed } => write!(
                f,
                "command answers robot state {recorded} in the recording, {replayed} in the replay"
            )?,
            Difference::MissingCommand => write!(f, "the replay produced no command")?,
            Difference::ExtraCommand => {
                write!(f, "the replay produced a command where none was recorded")?
            }
        }
        write!(
            f,
            " (recorded state {}, replayed state {})",
            state_name(self.recorded_state),
            state_name(self.replayed_state)
        )
    }
}

/// How a replay ended.
#[derive(Debug, Clone, PartialEq)]
pub enum ReplayOutcome {
    /// Every command equal.
    Identical {
        /// Commands compared.
        commands: u64,
        /// Cycles stepped.
        cycles: u64,
    },
    /// The first difference.
    Diverged(Divergence),
}

/// The executor configuration a recording was made with (its `config` metadata), if recorded.
pub fn recorded_config(recording: &Recording) -> Result<Option<ExecutorConfig>, RecordError> {
    let Some(text) = recording
        .metadata(metadata::RECORDING)
        .and_then(|info| info.get("config"))
    else {
        return Ok(None);
    };
    let origin = format!("{} (its recorded configuration)", recording.path());
    RtFileConfig::from_toml_str(text, &origin)
        .map(|config| Some(config.executor))
        .map_err(|error| RecordError::read(recording.path(), error.to_string().replace('\n', "; ")))
}

/// The robot model a recording was made with: the project's own, or the URDF it names.
pub fn recorded_model(recording: &Recording) -> Result<RobotModel, RecordError> {
    let urdf = recording
        .metadata(metadata::RECORDING)
        .and_then(|info| info.get("urdf"))
        .filter(|urdf| urdf.as_str() != "own");
    let model = match urdf {
        Some(path) => RobotModel::from_urdf_path(Path::new(path)),
        None => RobotModel::own(),
    };
    model.map_err(|error| {
        RecordError::read(
            recording.path(),
            format!("its robot model cannot be loaded: {error}"),
        )
    })
}

fn sorted_by_stamp<T>(mut items: Vec<T>, stamp: impl Fn(&T) -> u64) -> Vec<T> {
    // Stable: messages with the same stamp keep their recorded order.
    items.sort_by_key(|item| stamp(item));
    items
}

/// Index of the last item stamped at or before `until` (items sorted by stamp).
fn last_until<T>(items: &[T], stamp: impl Fn(&T) -> u64, until: u64) -> Option<usize> {
    items
        .partition_point(|item| stamp(item) <= until)
        .checked_sub(1)
}

/// Rebuild which inputs each recorded cycle saw.
pub fn reconstruct(recording: &Recording) -> Result<ReplayInput, RecordError> {
    let path = recording.path();
    let raw = recording.collect(&[
        topics::EXECUTOR_STATUS,
        topics::JOINT_COMMAND,
        topics::JOINT_STATE,
        topics::HAND_SENSE,
        topics::GRASP_SET,
        topics::OPERATOR_COMMAND,
    ])?;
    let statuses = sorted_by_stamp(
        decode_all(
            path,
            topics::EXECUTOR_STATUS,
            &raw,
            json::decode_executor_status,
        )?,
        |s| s.header.stamp_ns,
    );
    let commands = sorted_by_stamp(
        decode_all(
            path,
            topics::JOINT_COMMAND,
            &raw,
            json::decode_joint_command,
        )?,
        |c| c.header.stamp_ns,
    );
    let joint_states = sorted_by_stamp(
        decode_all(path, topics::JOINT_STATE, &raw, json::decode_joint_state)?,
        |s| s.header.stamp_ns,
    );
    let hand_senses = sorted_by_stamp(
        decode_all(path, topics::HAND_SENSE, &raw, json::decode_hand_sense)?,
        |s| s.header.stamp_ns,
    );
    let grasp_sets = sorted_by_stamp(
        decode_all(path, topics::GRASP_SET, &raw, json::decode_grasp_set)?,
        |g| g.header.stamp_ns,
    );
    let operators = sorted_by_stamp(
        decode_all(
            path,
            topics::OPERATOR_COMMAND,
            &raw,
            json::decode_operator_command,
        )?,
        |o| o.header.stamp_ns,
    );
    drop(raw);

    if statuses.is_empty() {
        return Err(RecordError::read(
            path,
            "holds no executor status: nothing to replay (was bdg-rt running?)",
        ));
    }
    for (index, status) in statuses.iter().enumerate() {
        let expected = index as u64 + 1;
        if status.cycle != expected {
            let what = if index == 0 {
                format!(
                    "starts at executor cycle {}: a replay needs every cycle from 1 (start the \
                     recorder before bdg-rt)",
                    status.cycle
                )
            } else {
                format!(
                    "has executor cycle {} where cycle {expected} should be (a status the \
                     recorder lost, or a restarted bdg-rt): a replay needs every cycle",
                    status.cycle
                )
            };
            return Err(RecordError::read(path, what));
        }
    }

    let mut cycles: Vec<RecordedCycle> = statuses
        .iter()
        .map(|status| RecordedCycle {
            status: *status,
            command: None,
            joint_state: None,
            hand_sense: None,
            grasp_set: None,
            operator: None,
        })
        .collect();
    // A cycle publishes its command, then its status: a command belongs to the first status
    // stamped at or after it. One after the last status is the last cycle's, cut off with the
    // recording (a killed recorder's file ends anywhere): it is not replayed.
    let mut notes = Vec::new();
    for command in &commands {
        let at = statuses.partition_point(|s| s.header.stamp_ns < command.header.stamp_ns);
        let Some(cycle) = cycles.get_mut(at) else {
            notes.push(format!(
                "joint command {} comes after the last executor status (the recording ends \
                 within its cycle): not compared",
                command.header.seq
            ));
            continue;
        };
        if cycle.command.is_some() {
            return Err(RecordError::read(
                path,
                format!(
                    "has two joint commands in executor cycle {}",
                    cycle.status.cycle
                ),
            ));
        }
        cycle.command = Some(*command);
    }
    let out_start: Vec<u64> = cycles
        .iter()
        .map(|c| {
            c.command
                .map_or(c.status.header.stamp_ns, |cmd| cmd.header.stamp_ns)
        })
        .collect();

    let mut ever_commanded = false;
    let zero = ExecutorStatus::zeroed();
    for n in 0..cycles.len() {
        let previous = if n == 0 { &zero } else { &cycles[n - 1].status };
        let status = cycles[n].status;
        let rejected_robot = status.rejected_robot_messages > previous.rejected_robot_messages;
        let command = cycles[n].command;
        ever_commanded |= command.is_some();
        if !ever_commanded && status.rejected_robot_messages == 0 {
            // No state accepted or rejected yet: the executor had received none.
            continue;
        }
        let mut state = last_until(&joint_states, |s| s.header.stamp_ns, out_start[n]);
        let mut corrected = false;
        if let (Some(candidate), Some(command)) = (state, command) {
            if !rejected_robot && joint_states[candidate].header.seq != command.state_seq {
                // Published while the cycle computed: the cycle held the state it answered.
                if let Some(held) = (0..=candidate)
                    .rev()
                    .find(|&k| joint_states[k].header.seq == command.state_seq)
                {
                    state = Some(held);
                    corrected = true;
                }
            }
        }
        let sense_limit = state
            .filter(|_| corrected)
            .map(|index| joint_states[index].header.seq);
        let mut sense = last_until(&hand_senses, |s| s.header.stamp_ns, out_start[n]);
        if let (Some(limit), Some(index)) = (sense_limit, sense) {
            sense = (0..=index)
                .rev()
                .find(|&k| hand_senses[k].header.seq <= limit);
        }
        cycles[n].joint_state = state;
        cycles[n].hand_sense = sense;
    }

    // The first cycle whose outputs are not earlier than the message (same instant: in-process).
    let arrival = |stamp: u64| out_start.partition_point(|&start| start < stamp);
    for (index, set) in grasp_sets.iter().enumerate() {
        let n = arrival(set.header.stamp_ns);
        let reacted = |n: usize| goal_reaction(&cycles, n, set.header.seq);
        let n = if n < cycles.len() && !reacted(n) && n + 1 < cycles.len() && reacted(n + 1) {
            n + 1
        } else {
            n
        };
        match cycles.get_mut(n) {
            // The driver takes only the newest goal that arrived in a cycle.
            Some(cycle) => cycle.grasp_set = Some(index),
            None => notes.push(format!(
                "grasp set {} came after the last cycle",
                set.header.seq
            )),
        }
    }
    for (index, command) in operators.iter().enumerate() {
        let n = arrival(command.header.stamp_ns);
        let reacted = |n: usize| operator_reaction(&cycles, n, command);
        let n = if n < cycles.len() && !reacted(n) && n + 1 < cycles.len() && reacted(n + 1) {
            n + 1
        } else {
            n
        };
        match cycles.get_mut(n) {
            Some(cycle) => cycle.operator = Some(index),
            None => notes.push(format!(
                "operator command {} came after the last cycle",
                command.header.seq
            )),
        }
    }
    let lock_step = cycles.iter().all(|c| c.status.lock_step == 1);
    Ok(ReplayInput {
        cycles,
        joint_states,
        hand_senses,
        grasp_sets,
        operators,
        lock_step,
        notes,
    })
}

fn statuses_at(cycles: &[RecordedCycle], n: usize) -> Option<(ExecutorStatus, ExecutorStatus)> {
    let status = cycles.get(n)?.status;
    let previous = if n == 0 {
        ExecutorStatus::zeroed()
    } else {
        cycles[n - 1].status
    };
    Some((status, previous))
}

/// Whether cycle `n`'s status shows it took goal `seq`: a rejection counted, the goal started,
/// or a candidate refused in that cycle.
fn goal_reaction(cycles: &[RecordedCycle], n: usize, seq: u64) -> bool {
    let Some((s, p)) = statuses_at(cycles, n) else {
        return false;
    };
    let cycle = s.cycle;
    let started = s.goal_seq == seq
        && s.state_entered_cycle == cycle
        && matches!(
            ExecutorState::from_u32(s.state),
            Some(ExecutorState::Approach | ExecutorState::Insert)
        );
    s.rejected_goals > p.rejected_goals
        || started
        || s.candidate_refusals
            .iter()
            .any(|r| r.is_some() && r.cycle == cycle)
}

/// Whether cycle `n`'s status shows it took `command`.
fn operator_reaction(cycles: &[RecordedCycle], n: usize, command: &OperatorCommand) -> bool {
    let Some((s, p)) = statuses_at(cycles, n) else {
        return false;
    };
    let entered = s.state_entered_cycle == s.cycle;
    let state = ExecutorState::from_u32(s.state);
    s.rejected_operator_commands > p.rejected_operator_commands
        || match OperatorCommandKind::from_u32(command.command) {
            Some(OperatorCommandKind::Rearm) => entered && state == Some(ExecutorState::Idle),
            Some(OperatorCommandKind::Abort) => {
                entered
                    && state == Some(ExecutorState::Fault)
                    && s.fault.code() == ReasonCode::OperatorAbort
            }
            None => false,
        }
}

fn compare(cycle: u64, recorded: &JointCommand, out: &CommandOut) -> Option<Divergence> {
    let diverged = |difference| {
        Some(Divergence {
            cycle,
            difference,
            recorded_state: recorded.executor_state,
            replayed_state: out.state as u32,
        })
    };
    for (joint, (r, p)) in recorded
        .position_rad
        .iter()
        .zip(&out.position_rad)
        .enumerate()
    {
        if r.to_bits() != p.to_bits() {
            return diverged(Difference::Position {
                joint,
                recorded: *r,
                replayed: *p,
            });
        }
    }
    if recorded.mode != out.mode as u32 {
        return diverged(Difference::Mode {
            recorded: recorded.mode,
            replayed: out.mode as u32,
        });
    }
    if recorded.executor_state != out.state as u32 {
        return diverged(Difference::State {
            recorded: recorded.executor_state,
            replayed: out.state as u32,
        });
    }
    if recorded.state_seq != out.state_seq {
        return diverged(Difference::StateSeq {
            recorded: recorded.state_seq,
            replayed: out.state_seq,
        });
    }
    None
}

/// Step `executor` through every recorded cycle and compare each command.
pub fn replay(input: &ReplayInput, mut executor: Executor) -> ReplayOutcome {
    let mut commands = 0u64;
    for recorded in &input.cycles {
        let observation = Observation {
            joint_state: recorded.joint_state.map(|i| &input.joint_states[i]),
            hand_sense: recorded.hand_sense.map(|i| &*input.hand_senses[i]),
            grasp_set: recorded.grasp_set.map(|i| &*input.grasp_sets[i]),
            operator: recorded.operator.map(|i| &input.operators[i]),
        };
        if recorded.status.lock_step == 0 {
            executor.note_wake_lateness(recorded.status.last_lateness_ns);
        }
        let out = executor.step(&observation);
        let cycle = recorded.status.cycle;
        let divergence = match (&recorded.command, out.valid) {
            (Some(command), true) => {
                commands += 1;
                compare(cycle, command, &out)
            }
            (Some(command), false) => Some(Divergence {
                cycle,
                difference: Difference::MissingCommand,
                recorded_state: command.executor_state,
                replayed_state: out.state as u32,
            }),
            (None, true) => Some(Divergence {
                cycle,
                difference: Difference::ExtraCommand,
                recorded_state: recorded.status.state,
                replayed_state: out.state as u32,
            }),
            (None, false) => None,
        };
        if let Some(divergence) = divergence {
            return ReplayOutcome::Diverged(divergence);
        }
    }
    ReplayOutcome::Identical {
        commands,
        cycles: input.cycles.len() as u64,
    }
}
