//! The grasp state machine: the executor's state, one cycle (`step`), and the transitions into
//! Fault and Failed. The stages themselves are in `stages.rs`, the intake of robot state in
//! `ingest.rs`, goals and operator commands in `goals.rs`, the load check in `load.rs`, the slip
//! check and its recovery in `slip.rs` and `recovery.rs`. Every
//! outgoing command goes through the [`SafetyEnvelope`]. No allocation, no I/O, no clock: time
//! is the cycle count × period.

use nalgebra::{UnitQuaternion, Vector3};
use shm_schema::{
    CommandMode, ExecutorState, ExecutorStatus, JointLimit, Reason, ReasonCode, Side, DOF,
    HAND_DOF, MAX_GRASPS,
};

use super::config::{ConfigError, ExecutorConfig};
use super::goals::PendingGoal;
use super::ingest::StreamFreshness;
use super::load::LoadMonitor;
use super::plan::{GraspPlan, Segment};
use super::recovery::SlipRecovery;
use super::safety::SafetyEnvelope;
use super::slip::SlipDetector;
use super::{CommandOut, Observation};
use bdg_model::{ArmChain, RobotModel};

/// Per-palm progress of the squeeze.
#[derive(Clone, Copy, Debug)]
pub(super) struct SqueezeProgress {
    pub(super) start_in_torso: Vector3<f64>,
    pub(super) direction_in_torso: Vector3<f64>,
    pub(super) orientation: UnitQuaternion<f64>,
    pub(super) travelled_m: f64,
    pub(super) previous_measured_in_torso: Vector3<f64>,
    pub(super) still_cycles: u32,
    pub(super) blocked: bool,
    /// How far its command was ahead of it along the squeeze when it was blocked, m: the press
    /// the other palm matches (and stops at) once this one is blocked.
    pub(super) blocked_lead_m: f64,
}

impl SqueezeProgress {
    pub(super) const IDLE: SqueezeProgress = SqueezeProgress {
        start_in_torso: Vector3::new(0.0, 0.0, 0.0),
        direction_in_torso: Vector3::new(0.0, 0.0, 0.0),
        orientation: UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(1.0, 0.0, 0.0, 0.0)),
        travelled_m: 0.0,
        previous_measured_in_torso: Vector3::new(0.0, 0.0, 0.0),
        still_cycles: 0,
        blocked: false,
        blocked_lead_m: 0.0,
    };
}

/// Per-palm reference of the lift.
#[derive(Clone, Copy, Debug)]
pub(super) struct LiftReference {
    pub(super) start_in_torso: Vector3<f64>,
    pub(super) orientation: UnitQuaternion<f64>,
}

/// The executor.
#[derive(Clone, Debug)]
pub struct Executor {
    pub(super) arms: [ArmChain; 2],
    pub(super) limits: [JointLimit; DOF],
    pub(super) config: ExecutorConfig,
    pub(super) envelope: SafetyEnvelope,

    pub(super) state: ExecutorState,
    pub(super) cycle: u64,
    pub(super) state_entered_cycle: u64,

    // What the robot reports.
    pub(super) joint_stream: StreamFreshness,
    pub(super) sense_stream: StreamFreshness,
    pub(super) measured_rad: [f64; DOF],
    pub(super) measured_effort_nm: [f64; DOF],
    pub(super) finger_force_n: [[f64; HAND_DOF]; 2],
    pub(super) digit_max_taxel: [[u16; 5]; 2],
    pub(super) palm_contact_raw: [u16; 2],

    // What the executor commands.
    pub(super) command_rad: [f64; DOF],
    pub(super) command_valid: bool,
    pub(super) fault_target_rad: [f64; DOF],
    pub(super) idle_target_rad: [f64; DOF],

    // The goal and its progress.
    pub(super) pending: Option<PendingGoal>,
    pub(super) goal_seq: u64,
    pub(super) goal_candidate: u32,
    pub(super) candidate_refusals: [Reason; MAX_GRASPS],
    pub(super) candidates_refused: u32,
    pub(super) plan: Option<GraspPlan>,
    pub(super) approach_segment: usize,
    pub(super) segment_started_cycle: u64,
    pub(super) preshape: Option<Segment>,
    pub(super) squeeze: [SqueezeProgress; 2],
    pub(super) finger_done: [[bool; 5]; 2],
    pub(super) lift: [LiftReference; 2],
    pub(super) lifted_m: f64,
    pub(super) load: LoadMonitor,
    pub(super) previous_measured_palms: [Vector3<f64>; 2],
    pub(super) carried_load_n: f64,
    pub(super) palms_held_apart_m: f64,
    pub(super) palms_held_apart_at_lift_m: f64,
    /// The measured palms when the lift began, to tell a lift that raised them from one
    /// whose palms stayed stuck.
    pub(super) measured_palms_at_lift: [Vector3<f64>; 2],
    pub(super) palms_rose_m: f64,
    /// How far the commanded palms were from the lift's target last cycle (the worse one), m.
    pub(super) lift_error_m: f64,
    pub(super) slip: SlipDetector,
    pub(super) recovery: SlipRecovery,

    // Health.
    pub(super) late_wake_excused: bool,
    pub(super) fault: Reason,
    pub(super) last_rejection: Reason,
    pub(super) rejected_robot_messages: u64,
    pub(super) rejected_goals: u64,
    pub(super) rejected_operator_commands: u64,
}

impl Executor {
    /// An executor for `model`'s arms, in Idle, waiting for the first robot state.
    pub fn new(model: &RobotModel, config: ExecutorConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        let limits = model.limits_26();
        let arms = model.arms().clone();
        Ok(Executor {
            envelope: SafetyEnvelope::new(&limits, config.period_s, config.step_bound_fraction),
            arms,
            limits,
            config,
            state: ExecutorState::Idle,
            cycle: 0,
            state_entered_cycle: 0,
            joint_stream: StreamFreshness::default(),
            sense_stream: StreamFreshness::default(),
            measured_rad: [0.0; DOF],
            measured_effort_nm: [0.0; DOF],
            finger_force_n: [[0.0; HAND_DOF]; 2],
            digit_max_taxel: [[0; 5]; 2],
            palm_contact_raw: [0; 2],
            command_rad: [0.0; DOF],
            command_valid: false,
            fault_target_rad: [0.0; DOF],
            idle_target_rad: [0.0; DOF],
            pending: None,
            goal_seq: 0,
            goal_candidate: 0,
            candidate_refusals: [Reason::NONE; MAX_GRASPS],
            candidates_refused: 0,
            plan: None,
            approach_segment: 0,
            segment_started_cycle: 0,
            preshape: None,
            squeeze: [SqueezeProgress::IDLE; 2],
            finger_done: [[false; 5]; 2],
            lift: [LiftReference {
                start_in_torso: Vector3::zeros(),
                orientation: UnitQuaternion::identity(),
            }; 2],
            lifted_m: 0.0,
            load: LoadMonitor::new(),
            previous_measured_palms: [Vector3::zeros(); 2],
            carried_load_n: 0.0,
            palms_held_apart_m: 0.0,
            palms_held_apart_at_lift_m: 0.0,
            measured_palms_at_lift: [Vector3::zeros(); 2],
            palms_rose_m: 0.0,
            lift_error_m: f64::INFINITY,
            slip: SlipDetector::new(),
            recovery: SlipRecovery::NONE,
            late_wake_excused: false,
            fault: Reason::NONE,
            last_rejection: Reason::NONE,
            rejected_robot_messages: 0,
            rejected_goals: 0,
            rejected_operator_commands: 0,
        })
    }

    /// Tell the executor that the coming cycle's wake-up was `lateness_ns` past its deadline.
    /// More than half a period late means the machine itself stalled (this VM stalls for
    /// 40–130 ms now and then), so that cycle is not counted against the robot's freshness:
    /// staleness is judged by frames the robot missed, not by our own late wake-ups.
    pub fn note_wake_lateness(&mut self, lateness_ns: i64) {
        if lateness_ns as f64 > 0.5 * self.config.period_s * 1e9 {
            self.late_wake_excused = true;
        }
    }

    /// Current state.
    pub fn state(&self) -> ExecutorState {
        self.state
    }

    /// Why the executor is in Fault or Failed.
    pub fn fault(&self) -> Reason {
        self.fault
    }

    /// Why the last message was rejected.
    pub fn last_rejection(&self) -> Reason {
        self.last_rejection
    }

    /// The configuration in force.
    pub fn config(&self) -> &ExecutorConfig {
        &self.config
    }

    /// The safety envelope every command passes.
    pub fn envelope(&self) -> &SafetyEnvelope {
        &self.envelope
    }

    /// Cycles run.
    pub fn cycle(&self) -> u64 {
        self.cycle
    }

    /// The last command sent.
    pub fn command_rad(&self) -> &[f64; DOF] {
        &self.command_rad
    }

    /// Vertical load the palms carry by the joint torques, N (0 outside lift, hold and done).
    pub fn carried_load_n(&self) -> f64 {
        self.carried_load_n
    }

    /// Fill the executor's part of the status (the driver adds timing and scheduling).
    pub fn fill_status(&self, status: &mut ExecutorStatus) {
        status.state = self.state as u32;
        status.cycle = self.cycle;
        status.state_entered_cycle = self.state_entered_cycle;
        status.goal_seq = self.goal_seq;
        status.goal_candidate = self.goal_candidate;
        let stages = &self.config.stages;
        let mut enabled = (1 << ExecutorState::Insert as u32) | (1 << ExecutorState::Done as u32);
        for (on, state) in [
            (stages.approach, ExecutorState::Approach),
            (stages.hand_preshape, ExecutorState::HandPreshape),
            (stages.squeeze, ExecutorState::Squeeze),
            (stages.finger_close, ExecutorState::FingerClose),
            (stages.lift, ExecutorState::Lift),
            (stages.hold, ExecutorState::Hold),
        ] {
            if on {
                enabled |= 1 << state as u32;
            }
        }
        status.enabled_stages = enabled;
        status.rejected_robot_messages = self.rejected_robot_messages;
        status.rejected_goals = self.rejected_goals;
        status.rejected_operator_commands = self.rejected_operator_commands;
        status.fault = self.fault;
        status.last_rejection = self.last_rejection;
        status.candidate_refusals = self.candidate_refusals;
        status.candidates_refused = self.candidates_refused;
        status.palm_contact_raw = self.palm_contact_raw.map(u32::from);
        status.carried_load_n = self.carried_load_n;
        status.palms_held_apart_m = self.palms_held_apart_m;
        status.palms_rose_m = self.palms_rose_m;
        status.slip_recoveries = self.slip_recoveries();
    }

    /// One control cycle.
    pub fn step(&mut self, observation: &Observation) -> CommandOut {
        self.cycle += 1;
        let state_accepted = self.ingest_joint_state(observation.joint_state);
        let sense_accepted = self.ingest_hand_sense(observation.hand_sense);
        // A cycle that woke late because the whole machine stalled does not count as one the
        // robot missed: the robot side was stalled too and has not had its period yet.
        let excused = std::mem::take(&mut self.late_wake_excused);
        self.joint_stream.end_cycle(state_accepted || excused);
        self.sense_stream.end_cycle(sense_accepted || excused);

        if !self.joint_stream.ever_accepted {
            return self.output(false);
        }
        if !self.command_valid {
            self.command_rad = self.envelope.initial(&self.measured_rad);
            self.idle_target_rad = self.command_rad;
            self.command_valid = true;
        }

        if self.state != ExecutorState::Fault {
            let stale_cycles = self
                .joint_stream
                .cycles_without_new
                .max(self.sense_stream.cycles_without_new);
            if stale_cycles >= self.config.stale_cycles {
                self.pending = None;
                self.enter_fault(Reason::new(
                    ReasonCode::StaleRobotState,
                    Reason::NO_JOINT,
                    f64::from(stale_cycles),
                    f64::from(self.config.stale_cycles),
                    self.cycle,
                ));
            }
        }
        if let Some(command) = observation.operator {
            self.handle_operator(command);
        }
        if let Some(set) = observation.grasp_set {
            self.handle_grasp_set(set);
        } else if self.state == ExecutorState::Idle {
            // The candidates of a set that arrived earlier, one per cycle.
            self.plan_next_candidate();
        }
        if self.state != ExecutorState::Fault {
            self.check_forces();
        }
        if self.state != ExecutorState::Fault {
            self.check_stage_timeout();
        }

        let desired = match self.state {
            ExecutorState::Idle => self.idle_target_rad,
            ExecutorState::Approach => self.run_approach(),
            ExecutorState::Insert => self.run_insert(),
            ExecutorState::HandPreshape => self.run_preshape(),
            ExecutorState::Squeeze => self.run_squeeze(),
            ExecutorState::FingerClose => self.run_finger_close(),
            ExecutorState::Lift => self.run_lift(),
            ExecutorState::Hold => self.run_hold(),
            ExecutorState::Done => self.run_done(),
            ExecutorState::Fault => self.fault_target_rad,
            ExecutorState::Failed => self.command_rad,
        };
        self.command_rad = self.envelope.apply(&self.command_rad, &desired);
        self.output(true)
    }

    fn output(&self, valid: bool) -> CommandOut {
        CommandOut {
            position_rad: self.command_rad,
            mode: if self.state == ExecutorState::Fault {
                CommandMode::Hold
            } else {
                CommandMode::Position
            },
            state: self.state,
            state_seq: self.joint_stream.accepted_seq,
            valid,
        }
    }

    fn check_forces(&mut self) {
        if !matches!(
            self.state,
            ExecutorState::Squeeze
                | ExecutorState::FingerClose
                | ExecutorState::Lift
                | ExecutorState::Hold
                | ExecutorState::Done
                | ExecutorState::Failed
        ) {
            return;
        }
        for side in Side::BOTH {
            for actuator in 0..HAND_DOF {
                let force = self.finger_force_n[side.index()][actuator];
                if force > self.config.force_ceiling_n {
                    self.enter_fault(
                        Reason::new(
                            ReasonCode::ForceCeiling,
                            (side.hand().start + actuator) as u32,
                            force,
                            self.config.force_ceiling_n,
                            self.cycle,
                        )
                        .on_side(side),
                    );
                    return;
                }
            }
        }
    }

    pub(super) fn elapsed_s(&self, since_cycle: u64) -> f64 {
        (self.cycle - since_cycle) as f64 * self.config.period_s
    }

    fn check_stage_timeout(&mut self) {
        let limit = match self.state {
            ExecutorState::Idle
            | ExecutorState::Done
            | ExecutorState::Fault
            | ExecutorState::Failed => return,
            ExecutorState::FingerClose => self.config.finger_timeout_s,
            _ => self.config.stage_timeout_s,
        };
        let elapsed = self.elapsed_s(self.state_entered_cycle);
        if elapsed > limit {
            self.enter_fault(Reason::new(
                ReasonCode::StageTimeout,
                Reason::NO_JOINT,
                elapsed,
                limit,
                self.cycle,
            ));
        }
    }

    /// Enter Fault, noting the state it came from. The arms hold the last safe command; after a
    /// force over the ceiling the fingers also back off to open (one bounded step per cycle), so
    /// neither the hand nor the object keeps being crushed.
    pub(super) fn enter_fault(&mut self, reason: Reason) {
        self.fault = reason.in_stage(self.state);
        self.state = ExecutorState::Fault;
        self.state_entered_cycle = self.cycle;
        self.fault_target_rad = self.command_rad;
        if reason.code() == ReasonCode::ForceCeiling {
            for side in Side::BOTH {
                let hand = side.hand();
                // The five closing actuators; the thumb rotation stays where it is.
                for value in &mut self.fault_target_rad[hand.start..hand.end - 1] {
                    *value = 0.0;
                }
            }
        }
    }

    /// The grasp ran but does not carry the object: Failed, keeping the last command.
    pub(super) fn enter_failed(&mut self, reason: Reason) {
        self.fault = reason.in_stage(self.state);
        self.state = ExecutorState::Failed;
        self.state_entered_cycle = self.cycle;
    }

    /// The stage after `state` among those enabled.
    fn next_stage(&self, state: ExecutorState) -> ExecutorState {
        let stages = &self.config.stages;
        let order = [
            (ExecutorState::Approach, stages.approach),
            (ExecutorState::Insert, true),
            (ExecutorState::HandPreshape, stages.hand_preshape),
            (ExecutorState::Squeeze, stages.squeeze),
            (ExecutorState::FingerClose, stages.finger_close),
            (ExecutorState::Lift, stages.lift),
            (ExecutorState::Hold, stages.hold),
            (ExecutorState::Done, true),
        ];
        let position = order.iter().position(|(stage, _)| *stage == state);
        let start = position.map_or(0, |index| index + 1);
        order[start..]
            .iter()
            .find(|(_, enabled)| *enabled)
            .map_or(ExecutorState::Done, |(stage, _)| *stage)
    }

    pub(super) fn advance(&mut self) {
        let next = self.next_stage(self.state);
        self.enter(next);
    }

    /// Take a planned candidate: its progress starts from nothing.
    pub(super) fn start_goal(&mut self, goal_seq: u64, candidate: usize, plan: GraspPlan) {
        self.plan = Some(plan);
        self.goal_seq = goal_seq;
        self.goal_candidate = candidate as u32;
        self.approach_segment = 0;
        self.segment_started_cycle = self.cycle;
        self.squeeze = [SqueezeProgress::IDLE; 2];
        self.load = LoadMonitor::new();
        self.recovery = SlipRecovery::NONE;
        if plan.approach_segments > 0 {
            self.enter(ExecutorState::Approach);
        } else {
            self.enter(ExecutorState::Insert);
        }
    }

    /// Enter `state`, initialising what it needs.
    pub(super) fn enter(&mut self, state: ExecutorState) {
        self.state = state;
        self.state_entered_cycle = self.cycle;
        match state {
            ExecutorState::HandPreshape => self.begin_preshape(),
            ExecutorState::Squeeze => self.begin_squeeze(),
            ExecutorState::FingerClose => {
                self.finger_done = [[false; 5]; 2];
                if let Some(resting) = self.config.hands.resting() {
                    self.finger_done[resting.index()] = [true; 5];
                }
            }
            ExecutorState::Lift => self.begin_lift(),
            ExecutorState::Hold => self.slip.restart(),
            ExecutorState::Idle => {
                self.carried_load_n = 0.0;
                self.palms_held_apart_m = 0.0;
                self.palms_rose_m = 0.0;
            }
            _ => {}
        }
    }
}
