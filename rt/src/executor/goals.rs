//! Goals and operator commands: which candidate of a grasp set runs, and why the others do not.
//!
//! Only Idle takes a grasp set; one that arrives at any other time is counted and refused with
//! [`ReasonCode::Busy`]. The set's candidates are ranked by `shm_schema::validate_grasp_set`
//! (flagged valid, goal finite and inside the limits, best score first) and planned in that
//! order, one candidate per cycle so that a run of unplannable candidates (each an IK solve
//! that may use its whole iteration budget) never stretches one cycle: the first that plans
//! runs; each refusal is kept per candidate for `ExecutorStatus`.

use shm_schema::{
    validate_grasp_set, ExecutorState, GraspSet, OperatorCommand, OperatorCommandKind, Reason,
    ReasonCode, MAX_GRASPS,
};

use super::machine::Executor;
use super::plan::plan_grasp;
use shm_schema::RankedCandidates;

/// A grasp set whose candidates are being planned, best first.
#[derive(Clone, Copy, Debug)]
pub(super) struct PendingGoal {
    set: GraspSet,
    ranked: RankedCandidates,
    /// Position in `ranked.best_first()` of the next candidate to plan.
    next: usize,
}

impl Executor {
    fn reject_goal(&mut self, reason: Reason) {
        self.rejected_goals += 1;
        self.last_rejection = reason.in_stage(self.state);
    }

    /// A grasp set arrived this cycle.
    pub(super) fn handle_grasp_set(&mut self, set: &GraspSet) {
        if self.state != ExecutorState::Idle || self.pending.is_some() {
            self.reject_goal(Reason::new(
                ReasonCode::Busy,
                Reason::NO_JOINT,
                set.header.seq as f64,
                0.0,
                self.cycle,
            ));
            return;
        }
        let ranked = match validate_grasp_set(set) {
            Ok(ranked) => ranked,
            Err(error) => {
                self.reject_goal(error.to_reason(self.cycle));
                return;
            }
        };
        self.candidate_refusals = [Reason::NONE; MAX_GRASPS];
        self.candidates_refused = 0;
        for (index, refusal) in self.candidate_refusals.iter_mut().enumerate() {
            if let Some(error) = ranked.refusal(index) {
                *refusal = error.to_reason(self.cycle);
                self.candidates_refused += 1;
            }
        }
        self.pending = Some(PendingGoal {
            set: *set,
            ranked,
            next: 0,
        });
        self.plan_next_candidate();
    }

    /// Plan the next candidate of the pending set: start it, or note its refusal (and give the
    /// set up when none is left).
    pub(super) fn plan_next_candidate(&mut self) {
        let Some(mut pending) = self.pending.take() else {
            return;
        };
        let Some(&index) = pending.ranked.best_first().get(pending.next) else {
            return;
        };
        let index = usize::from(index);
        pending.next += 1;
        let goal = pending.set.candidates[index].joints_rad;
        match plan_grasp(
            &self.arms,
            &self.limits,
            &self.config,
            &self.command_rad,
            &goal,
            self.cycle,
        ) {
            Ok(plan) => self.start_goal(pending.set.header.seq, index, plan),
            Err(reason) => {
                self.candidate_refusals[index] = reason;
                self.candidates_refused += 1;
                if pending.next < pending.ranked.best_first().len() {
                    self.pending = Some(pending);
                } else {
                    // Every executable candidate was refused: the best one's reason stands.
                    let best = usize::from(pending.ranked.best_first()[0]);
                    self.reject_goal(self.candidate_refusals[best]);
                }
            }
        }
    }

    /// An operator command arrived this cycle.
    pub(super) fn handle_operator(&mut self, command: &OperatorCommand) {
        match OperatorCommandKind::from_u32(command.command) {
            Some(OperatorCommandKind::Abort) => {
                self.pending = None;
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
                let rearmable = matches!(
                    self.state,
                    ExecutorState::Fault | ExecutorState::Done | ExecutorState::Failed
                );
                if rearmable && fresh {
                    self.fault = Reason::NONE;
                    self.plan = None;
                    // Idle settles onto where the robot is now, one bounded step at a time.
                    self.idle_target_rad = self.envelope.initial(&self.measured_rad);
                    self.enter(ExecutorState::Idle);
                } else {
                    // Refused, and said so: the operator sees why and presses again.
                    self.rejected_operator_commands += 1;
                    let stale_for = if rearmable {
                        f64::from(
                            self.joint_stream
                                .cycles_without_new
                                .max(self.sense_stream.cycles_without_new),
                        )
                    } else {
                        f64::NAN
                    };
                    self.last_rejection = Reason::new(
                        ReasonCode::RearmRefused,
                        Reason::NO_JOINT,
                        stale_for,
                        0.0,
                        self.cycle,
                    )
                    .in_stage(self.state);
                }
            }
            None => {
                self.rejected_operator_commands += 1;
                self.last_rejection = Reason::new(
                    ReasonCode::Malformed,
                    Reason::NO_JOINT,
                    f64::from(command.command),
                    0.0,
                    self.cycle,
                )
                .in_stage(self.state);
            }
        }
    }
}
