//! The grasp state machine. One function per stage; every outgoing command goes through the
//! [`SafetyEnvelope`]. No allocation, no I/O, no clock: time is the cycle count × period.

use nalgebra::{UnitQuaternion, Vector3, Vector6};
use shm_schema::{
    check_finite, max_taxel_on, validate_goal, validate_grasp_set, validate_hand_sense,
    CommandMode, Digit, ExecutorState, ExecutorStatus, GraspSet, HandSense, JointLimit, JointState,
    OperatorCommand, OperatorCommandKind, Reason, ReasonCode, Side, ValidationError, DOF, HAND_DOF,
};

use super::config::{ConfigError, ExecutorConfig};
use super::plan::{plan_grasp, segment_duration, GraspPlan, Segment};
use super::safety::SafetyEnvelope;
use super::{CommandOut, Observation};
use bdg_model::{arm_q, ArmChain, RobotModel, ARM_JOINTS};

/// Digits closed in the finger stage, by actuator index (thumb rotation stays put).
const CLOSING_DIGITS: [Digit; 5] = [
    Digit::Little,
    Digit::Ring,
    Digit::Middle,
    Digit::Index,
    Digit::Thumb,
];

/// Tracks one robot-side stream: which seq was seen, which accepted, how many cycles without
/// a new accepted message.
#[derive(Clone, Copy, Debug, Default)]
struct StreamFreshness {
    seen_seq: u64,
    accepted_seq: u64,
    cycles_without_new: u32,
    ever_accepted: bool,
}

/// What happened to the newest message of a stream this cycle.
enum Arrival {
    /// Nothing new.
    Nothing,
    /// A new message to validate.
    New,
    /// The seq went backwards (the robot side restarted, or a replayed message).
    Regressed,
}

impl StreamFreshness {
    fn arrival(&mut self, seq: u64) -> Arrival {
        if seq == self.seen_seq {
            return Arrival::Nothing;
        }
        self.seen_seq = seq;
        if seq > self.accepted_seq {
            Arrival::New
        } else {
            Arrival::Regressed
        }
    }

    fn accept(&mut self, seq: u64) {
        self.accepted_seq = seq;
        self.cycles_without_new = 0;
        self.ever_accepted = true;
    }

    fn end_cycle(&mut self, accepted_this_cycle: bool) {
        if !accepted_this_cycle && self.ever_accepted {
            self.cycles_without_new = self.cycles_without_new.saturating_add(1);
        }
    }

    /// Forget the seq history: the next message is accepted whatever its seq.
    fn restart(&mut self) {
        self.accepted_seq = 0;
    }
}

/// Per-palm progress of the squeeze.
#[derive(Clone, Copy, Debug)]
struct SqueezeProgress {
    start_in_torso: Vector3<f64>,
    direction_in_torso: Vector3<f64>,
    orientation: UnitQuaternion<f64>,
    travelled_m: f64,
    previous_measured_in_torso: Vector3<f64>,
    still_cycles: u32,
    blocked: bool,
}

impl SqueezeProgress {
    const IDLE: SqueezeProgress = SqueezeProgress {
        start_in_torso: Vector3::new(0.0, 0.0, 0.0),
        direction_in_torso: Vector3::new(0.0, 0.0, 0.0),
        orientation: UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(1.0, 0.0, 0.0, 0.0)),
        travelled_m: 0.0,
        previous_measured_in_torso: Vector3::new(0.0, 0.0, 0.0),
        still_cycles: 0,
        blocked: false,
    };
}

/// Per-palm reference of the lift.
#[derive(Clone, Copy, Debug)]
struct LiftReference {
    start_in_torso: Vector3<f64>,
    orientation: UnitQuaternion<f64>,
}

/// The executor.
#[derive(Clone, Debug)]
pub struct Executor {
    arms: [ArmChain; 2],
    limits: [JointLimit; DOF],
    config: ExecutorConfig,
    envelope: SafetyEnvelope,

    state: ExecutorState,
    cycle: u64,
    state_entered_cycle: u64,

    joint_stream: StreamFreshness,
    sense_stream: StreamFreshness,
    measured_rad: [f64; DOF],
    finger_force_n: [[f64; HAND_DOF]; 2],
    digit_max_taxel: [[u16; 5]; 2],

    command_rad: [f64; DOF],
    command_valid: bool,
    fault_target_rad: [f64; DOF],
    idle_target_rad: [f64; DOF],

    goal_seq: u64,
    goal_candidate: u32,
    plan: Option<GraspPlan>,
    approach_segment: usize,
    segment_started_cycle: u64,
    preshape: Option<Segment>,
    squeeze: [SqueezeProgress; 2],
    finger_done: [[bool; 5]; 2],
    lift: [LiftReference; 2],
    lifted_m: f64,

    late_wake_excused: bool,
    fault: Reason,
    last_rejection: Reason,
    rejected_robot_messages: u64,
    rejected_goals: u64,
    rejected_operator_commands: u64,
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
            finger_force_n: [[0.0; HAND_DOF]; 2],
            digit_max_taxel: [[0; 5]; 2],
            command_rad: [0.0; DOF],
            command_valid: false,
            fault_target_rad: [0.0; DOF],
            idle_target_rad: [0.0; DOF],
            goal_seq: 0,
            goal_candidate: 0,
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

    /// Why the executor is in Fault.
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
            ExecutorState::Done => self.command_rad,
            ExecutorState::Fault => self.fault_target_rad,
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

    fn reject_robot(&mut self, error: ValidationError) {
        self.rejected_robot_messages += 1;
        self.last_rejection = error.to_reason(self.cycle);
    }

    /// Validate and take a new joint state. Returns whether one was accepted.
    fn ingest_joint_state(&mut self, joint_state: Option<&JointState>) -> bool {
        let Some(message) = joint_state else {
            return false;
        };
        let seq = message.header.seq;
        match self.joint_stream.arrival(seq) {
            Arrival::Nothing => return false,
            Arrival::Regressed => {
                if self.state == ExecutorState::Fault || !self.joint_stream.ever_accepted {
                    // The robot side restarted while we hold: follow its new numbering.
                    self.joint_stream.restart();
                } else {
                    self.reject_robot(ValidationError::NotNewer {
                        seq,
                        last_seq: self.joint_stream.accepted_seq,
                    });
                    return false;
                }
            }
            Arrival::New => {}
        }
        for (field, values) in [
            ("position", &message.position_rad),
            ("velocity", &message.velocity_rad_s),
            ("effort", &message.effort_nm),
        ] {
            if let Err(error) = check_finite(field, values) {
                self.reject_robot(error);
                return false;
            }
        }
        self.joint_stream.accept(seq);
        self.measured_rad = message.position_rad;
        if self.state != ExecutorState::Fault {
            let tolerance = self.config.measured_limit_tolerance_rad;
            for (joint, (&value, limit)) in
                self.measured_rad.iter().zip(self.limits.iter()).enumerate()
            {
                if value < limit.lower_rad - tolerance || value > limit.upper_rad + tolerance {
                    self.enter_fault(Reason::new(
                        ReasonCode::MeasuredOutOfLimits,
                        joint as u32,
                        value,
                        tolerance,
                        self.cycle,
                    ));
                    break;
                }
            }
        }
        true
    }

    /// Validate and take new hand sensing. Returns whether one was accepted.
    fn ingest_hand_sense(&mut self, hand_sense: Option<&HandSense>) -> bool {
        let Some(message) = hand_sense else {
            return false;
        };
        let seq = message.header.seq;
        match self.sense_stream.arrival(seq) {
            Arrival::Nothing => return false,
            Arrival::Regressed => {
                if self.state == ExecutorState::Fault || !self.sense_stream.ever_accepted {
                    self.sense_stream.restart();
                } else {
                    self.reject_robot(ValidationError::NotNewer {
                        seq,
                        last_seq: self.sense_stream.accepted_seq,
                    });
                    return false;
                }
            }
            Arrival::New => {}
        }
        if let Err(error) = validate_hand_sense(message) {
            self.reject_robot(error);
            return false;
        }
        self.sense_stream.accept(seq);
        self.finger_force_n = message.force_n;
        for side in Side::BOTH {
            let hand = side.index();
            for (slot, digit) in CLOSING_DIGITS.iter().enumerate() {
                self.digit_max_taxel[hand][slot] = max_taxel_on(&message.tactile[hand], *digit);
            }
        }
        true
    }

    fn handle_operator(&mut self, command: &OperatorCommand) {
        match OperatorCommandKind::from_u32(command.command) {
            Some(OperatorCommandKind::Abort) => {
                if self.state != ExecutorState::Fault {
                    self.enter_fault(Reason::new(
                        ReasonCode::OperatorAbort,
                        Reason::NO_JOINT,
                        0.0,
                        0.0,
                        self.cycle,
                    ));
                }
            }
            Some(OperatorCommandKind::Rearm) => {
                let fresh = self.joint_stream.cycles_without_new == 0
                    && self.sense_stream.cycles_without_new < self.config.stale_cycles;
                let rearmable = matches!(self.state, ExecutorState::Fault | ExecutorState::Done);
                if rearmable && fresh {
                    self.fault = Reason::NONE;
                    self.plan = None;
                    // Idle settles onto where the robot is now, one bounded step at a time.
                    self.idle_target_rad = self.envelope.initial(&self.measured_rad);
                    self.enter(ExecutorState::Idle);
                } else if !rearmable {
                    self.rejected_operator_commands += 1;
                }
            }
            None => {
                self.rejected_operator_commands += 1;
                self.last_rejection = Reason::new(
                    ReasonCode::BadCount,
                    Reason::NO_JOINT,
                    f64::from(command.command),
                    2.0,
                    self.cycle,
                );
            }
        }
    }

    fn reject_goal(&mut self, reason: Reason) {
        self.rejected_goals += 1;
        self.last_rejection = reason;
    }

    fn handle_grasp_set(&mut self, set: &GraspSet) {
        if self.state != ExecutorState::Idle {
            return;
        }
        let index = match validate_grasp_set(set) {
            Ok(index) => index,
            Err(error) => {
                self.reject_goal(error.to_reason(self.cycle));
                return;
            }
        };
        let goal = set.candidates[index].joints_rad;
        if let Err(error) = validate_goal(&goal) {
            self.reject_goal(error.to_reason(self.cycle));
            return;
        }
        match plan_grasp(
            &self.arms,
            &self.limits,
            &self.config,
            &self.command_rad,
            &goal,
            self.cycle,
        ) {
            Ok(plan) => {
                self.plan = Some(plan);
                self.goal_seq = set.header.seq;
                self.goal_candidate = index as u32;
                self.approach_segment = 0;
                self.segment_started_cycle = self.cycle;
                if plan.approach_segments > 0 {
                    self.enter(ExecutorState::Approach);
                } else {
                    self.enter(ExecutorState::Insert);
                }
            }
            Err(reason) => self.reject_goal(reason),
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
        ) {
            return;
        }
        for side in Side::BOTH {
            for actuator in 0..HAND_DOF {
                let force = self.finger_force_n[side.index()][actuator];
                if force > self.config.force_ceiling_n {
                    self.enter_fault(Reason::new(
                        ReasonCode::ForceCeiling,
                        (side.hand().start + actuator) as u32,
                        force,
                        self.config.force_ceiling_n,
                        self.cycle,
                    ));
                    return;
                }
            }
        }
    }

    fn elapsed_s(&self, since_cycle: u64) -> f64 {
        (self.cycle - since_cycle) as f64 * self.config.period_s
    }

    fn check_stage_timeout(&mut self) {
        let limit = match self.state {
            ExecutorState::Idle | ExecutorState::Done | ExecutorState::Fault => return,
            ExecutorState::FingerClose => self.config.finger_timeout_s,
            _ => self.config.stage_timeout_s,
        };
        let elapsed = self.elapsed_s(self.state_entered_cycle);
        if elapsed > limit {
            self.enter_fault(Reason::new(
                ReasonCode::StageTimeout,
                self.state as u32,
                elapsed,
                limit,
                self.cycle,
            ));
        }
    }

    /// Enter Fault. The arms hold the last safe command; after a force over the ceiling the
    /// fingers also back off to open (one bounded step per cycle), so neither the hand nor the
    /// object keeps being crushed.
    fn enter_fault(&mut self, reason: Reason) {
        self.fault = reason;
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

    fn advance(&mut self) {
        let next = self.next_stage(self.state);
        self.enter(next);
    }

    /// Enter `state`, initialising what it needs.
    fn enter(&mut self, state: ExecutorState) {
        self.state = state;
        self.state_entered_cycle = self.cycle;
        match state {
            ExecutorState::HandPreshape => self.begin_preshape(),
            ExecutorState::Squeeze => self.begin_squeeze(),
            ExecutorState::FingerClose => self.finger_done = [[false; 5]; 2],
            ExecutorState::Lift => self.begin_lift(),
            _ => {}
        }
    }

    fn palm_pose_of(&self, side: Side, q: &[f64; DOF]) -> nalgebra::Isometry3<f64> {
        self.arms[side.index()].palm_pose(&arm_q(side, q))
    }

    fn run_approach(&mut self) -> [f64; DOF] {
        let Some(plan) = self.plan else {
            return self.command_rad;
        };
        let segment = plan.approach[self.approach_segment.min(1)];
        let elapsed = self.elapsed_s(self.segment_started_cycle);
        let desired = segment.at(elapsed);
        if segment.finished(elapsed) {
            self.approach_segment += 1;
            self.segment_started_cycle = self.cycle;
            if self.approach_segment >= plan.approach_segments {
                self.enter(ExecutorState::Insert);
            }
        }
        desired
    }

    fn run_insert(&mut self) -> [f64; DOF] {
        let Some(plan) = self.plan else {
            return self.command_rad;
        };
        let elapsed = self.elapsed_s(self.state_entered_cycle);
        let desired = plan.insert.at(elapsed);
        if plan.insert.finished(elapsed) {
            self.advance();
        }
        desired
    }

    fn begin_preshape(&mut self) {
        let Some(plan) = self.plan else {
            self.preshape = None;
            return;
        };
        let mut target = self.command_rad;
        for side in Side::BOTH {
            let hand = side.hand();
            target[hand.clone()].copy_from_slice(&plan.goal_rad[hand]);
        }
        let mut config = self.config;
        config.min_segment_s = self.config.preshape_s;
        let duration = segment_duration(
            &self.arms,
            &self.limits,
            &self.command_rad,
            &target,
            self.config.palm_speed_slow_mps,
            &config,
        );
        self.preshape = Some(Segment {
            from_rad: self.command_rad,
            to_rad: target,
            duration_s: duration,
        });
    }

    fn run_preshape(&mut self) -> [f64; DOF] {
        let Some(segment) = self.preshape else {
            self.advance();
            return self.command_rad;
        };
        let elapsed = self.elapsed_s(self.state_entered_cycle);
        let desired = segment.at(elapsed);
        if segment.finished(elapsed) {
            self.advance();
        }
        desired
    }

    fn begin_squeeze(&mut self) {
        let left = self.palm_pose_of(Side::Left, &self.command_rad);
        let right = self.palm_pose_of(Side::Right, &self.command_rad);
        let midpoint = 0.5 * (left.translation.vector + right.translation.vector);
        for (side, palm) in [(Side::Left, left), (Side::Right, right)] {
            let toward_midpoint = midpoint - palm.translation.vector;
            let direction = if toward_midpoint.norm() > 1e-6 {
                toward_midpoint.normalize()
            } else {
                palm.rotation * Vector3::z()
            };
            let measured = self.palm_pose_of(side, &self.measured_rad);
            self.squeeze[side.index()] = SqueezeProgress {
                start_in_torso: palm.translation.vector,
                direction_in_torso: direction,
                orientation: palm.rotation,
                travelled_m: 0.0,
                previous_measured_in_torso: measured.translation.vector,
                still_cycles: 0,
                blocked: false,
            };
        }
    }

    /// Joint delta that moves `side`'s commanded palm toward the given pose.
    fn track_palm(
        &self,
        side: Side,
        target_in_torso: &Vector3<f64>,
        orientation: &UnitQuaternion<f64>,
    ) -> [f64; ARM_JOINTS] {
        let arm = &self.arms[side.index()];
        let q = arm_q(side, &self.command_rad);
        let palm = arm.palm_pose(&q);
        let position_error = target_in_torso - palm.translation.vector;
        let orientation_error = (orientation * palm.rotation.inverse()).scaled_axis();
        let twist = Vector6::new(
            position_error.x,
            position_error.y,
            position_error.z,
            orientation_error.x,
            orientation_error.y,
            orientation_error.z,
        );
        arm.dls_step(&q, &twist, self.config.differential_ik_damping)
    }

    fn run_squeeze(&mut self) -> [f64; DOF] {
        let mut desired = self.command_rad;
        let step_m = self.config.squeeze_speed_mps * self.config.period_s;
        for side in Side::BOTH {
            let hand = side.index();
            let measured = self
                .palm_pose_of(side, &self.measured_rad)
                .translation
                .vector;
            let commanded = self
                .palm_pose_of(side, &self.command_rad)
                .translation
                .vector;
            let progress = self.squeeze[hand];
            if progress.blocked {
                self.squeeze[hand].previous_measured_in_torso = measured;
                continue;
            }
            let motion_m = (measured - progress.previous_measured_in_torso).norm();
            let gap_m = (commanded - measured).dot(&progress.direction_in_torso);
            let still = motion_m < self.config.squeeze_still_motion_m
                && gap_m >= self.config.squeeze_min_gap_m;
            let still_cycles = if still { progress.still_cycles + 1 } else { 0 };
            self.squeeze[hand].still_cycles = still_cycles;
            self.squeeze[hand].previous_measured_in_torso = measured;
            if still_cycles >= self.config.squeeze_still_cycles {
                self.squeeze[hand].blocked = true;
                continue;
            }
            if progress.travelled_m >= self.config.squeeze_max_travel_m {
                self.enter_fault(Reason::new(
                    ReasonCode::StageTimeout,
                    ExecutorState::Squeeze as u32,
                    progress.travelled_m,
                    self.config.squeeze_max_travel_m,
                    self.cycle,
                ));
                return self.command_rad;
            }
            let travelled = progress.travelled_m + step_m;
            self.squeeze[hand].travelled_m = travelled;
            let target = progress.start_in_torso + travelled * progress.direction_in_torso;
            let delta = self.track_palm(side, &target, &progress.orientation);
            for (offset, index) in side.arm().enumerate() {
                desired[index] = self.command_rad[index] + delta[offset];
            }
        }
        if self.squeeze.iter().all(|progress| progress.blocked) {
            self.advance();
        }
        desired
    }

    fn run_finger_close(&mut self) -> [f64; DOF] {
        let mut desired = self.command_rad;
        let step_rad = self.config.finger_speed_rad_s * self.config.period_s;
        for side in Side::BOTH {
            let hand = side.index();
            for (slot, _digit) in CLOSING_DIGITS.iter().enumerate() {
                if self.finger_done[hand][slot] {
                    continue;
                }
                let index = side.hand().start + slot;
                let upper = self.limits[index].upper_rad;
                let touched = self.finger_force_n[hand][slot] > self.config.contact_force_n
                    || self.digit_max_taxel[hand][slot] > self.config.tactile_threshold_raw;
                let closed = self.command_rad[index] >= upper - 1e-9
                    && self.measured_rad[index] >= upper - self.config.finger_closed_tolerance_rad;
                if touched || closed {
                    self.finger_done[hand][slot] = true;
                } else {
                    desired[index] = (self.command_rad[index] + step_rad).min(upper);
                }
            }
        }
        if self.finger_done.iter().flatten().all(|done| *done) {
            self.advance();
        }
        desired
    }

    fn begin_lift(&mut self) {
        self.lifted_m = 0.0;
        for side in Side::BOTH {
            let palm = self.palm_pose_of(side, &self.command_rad);
            self.lift[side.index()] = LiftReference {
                start_in_torso: palm.translation.vector,
                orientation: palm.rotation,
            };
        }
    }

    fn run_lift(&mut self) -> [f64; DOF] {
        let mut desired = self.command_rad;
        let height = self.config.lift_height_m;
        self.lifted_m =
            (self.lifted_m + self.config.lift_speed_mps * self.config.period_s).min(height);
        let mut worst_error_m: f64 = 0.0;
        for side in Side::BOTH {
            let reference = self.lift[side.index()];
            let target = reference.start_in_torso + self.lifted_m * Vector3::z();
            let commanded = self
                .palm_pose_of(side, &self.command_rad)
                .translation
                .vector;
            worst_error_m = worst_error_m.max((target - commanded).norm());
            let delta = self.track_palm(side, &target, &reference.orientation);
            for (offset, index) in side.arm().enumerate() {
                desired[index] = self.command_rad[index] + delta[offset];
            }
        }
        if self.lifted_m >= height && worst_error_m < 0.002 {
            self.advance();
        }
        desired
    }

    fn run_hold(&mut self) -> [f64; DOF] {
        if self.elapsed_s(self.state_entered_cycle) >= self.config.hold_s {
            self.advance();
        }
        self.command_rad
    }
}
