//! The failure taxonomy: one cause per failed trial, taken from what the processes reported —
//! the grasp set's flag (bdg-inference), the executor's rejection or fault reason (bdg-rt) —
//! and, where they are silent, from the judge's view of the object (dropped, slipped).

use serde::{Deserialize, Serialize};
use shm_schema::{ExecutorState, GraspSetReason, Reason, ReasonCode};

use crate::trial::{Criterion, Verdict};

/// Why a trial failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    /// No cloud, or one perception flagged (too small, non-finite, bad frame).
    Perception,
    /// The synthesis offered no valid candidate (none feasible, non-finite output, no model).
    NoValidCandidate,
    /// The executor refused every candidate (IK, limits) or the goal.
    PlanningRefused,
    /// A palm's squeeze travelled its whole allowance without being blocked.
    SqueezeOutOfTravel,
    /// The finger closing ran past its timeout.
    FingersTimedOut,
    /// After the lift the palms carried nothing (not held apart, no weight, slid, relaxed).
    NoLoadAfterLift,
    /// Lifted, then it moved in the hands during the hold (the judge's drift or rotation
    /// bound) or the executor lost the load while it was still up.
    SlippedInHold,
    /// Lifted ≥ the criterion, then it fell back below it.
    Dropped,
    /// No verdict within the deadline (a stage still running, or nothing lifted in time).
    Timeout,
    /// The executor faulted for safety (force ceiling, stale state, limits).
    ExecutorFault,
    /// A process of the stack exited or broke.
    StackBroke,
}

impl Cause {
    /// Every cause, in table order.
    pub const ALL: [Cause; 11] = [
        Cause::Perception,
        Cause::NoValidCandidate,
        Cause::PlanningRefused,
        Cause::SqueezeOutOfTravel,
        Cause::FingersTimedOut,
        Cause::NoLoadAfterLift,
        Cause::SlippedInHold,
        Cause::Dropped,
        Cause::Timeout,
        Cause::ExecutorFault,
        Cause::StackBroke,
    ];

    /// The name used in tables and JSON.
    pub fn name(self) -> &'static str {
        match self {
            Cause::Perception => "perception",
            Cause::NoValidCandidate => "no_valid_candidate",
            Cause::PlanningRefused => "planning_refused",
            Cause::SqueezeOutOfTravel => "squeeze_out_of_travel",
            Cause::FingersTimedOut => "fingers_timed_out",
            Cause::NoLoadAfterLift => "no_load_after_lift",
            Cause::SlippedInHold => "slipped_in_hold",
            Cause::Dropped => "dropped",
            Cause::Timeout => "timeout",
            Cause::ExecutorFault => "executor_fault",
            Cause::StackBroke => "stack_broke",
        }
    }

    /// A lost load is a drop when the object is no longer up at all.
    pub fn refined_by(self, verdict: &Verdict, criterion: &Criterion) -> Cause {
        match self {
            Cause::SlippedInHold if verdict.max_lift_m < criterion.lift_m => Cause::NoLoadAfterLift,
            other => other,
        }
    }
}

/// The cause a flagged grasp set states.
pub fn cause_of_flagged_set(reason: GraspSetReason) -> Cause {
    match reason {
        GraspSetReason::CloudFlagged
        | GraspSetReason::CloudTooSmall
        | GraspSetReason::CloudNonFinite => Cause::Perception,
        GraspSetReason::None
        | GraspSetReason::ModelUnavailable
        | GraspSetReason::NonFiniteOutput
        | GraspSetReason::NoFeasibleCandidate
        | GraspSetReason::SynthesisFailed => Cause::NoValidCandidate,
    }
}

/// The cause an executor reason (its fault, or a goal's rejection) states; None for a reason
/// that is no failure (`None`).
pub fn cause_of_reason(reason: &Reason) -> Option<Cause> {
    let code = ReasonCode::from_u32(reason.code)?;
    let in_finger_close = reason.stage == ExecutorState::FingerClose as u32;
    Some(match code {
        ReasonCode::None => return None,
        ReasonCode::SqueezeOutOfTravel => Cause::SqueezeOutOfTravel,
        ReasonCode::StageTimeout if in_finger_close => Cause::FingersTimedOut,
        ReasonCode::StageTimeout => Cause::Timeout,
        ReasonCode::NoLoad
        | ReasonCode::NoLoadWeight
        | ReasonCode::NoLoadSlid
        | ReasonCode::NoLoadNotRaised
        | ReasonCode::NoLoadRelaxed => Cause::NoLoadAfterLift,
        ReasonCode::LostLoad | ReasonCode::LostLoadWeight | ReasonCode::LostLoadSlipping => {
            Cause::SlippedInHold
        }
        ReasonCode::NoValidCandidate
        | ReasonCode::CandidateFlaggedInvalid
        | ReasonCode::GraspSetFlaggedInvalid
        | ReasonCode::BadCount => Cause::NoValidCandidate,
        ReasonCode::PlanningFailed | ReasonCode::BelowLimit | ReasonCode::AboveLimit => {
            Cause::PlanningRefused
        }
        ReasonCode::StaleRobotState
        | ReasonCode::NonFinite
        | ReasonCode::ForceCeiling
        | ReasonCode::MeasuredOutOfLimits
        | ReasonCode::SeqRegressed
        | ReasonCode::SensorOutOfRange
        | ReasonCode::OperatorAbort
        | ReasonCode::Busy
        | ReasonCode::Malformed
        | ReasonCode::RearmRefused => Cause::ExecutorFault,
    })
}

/// The cause of a trial that ran out of time with no report from the processes: a goal never
/// came (perception when no valid cloud was ever seen), or the object was dropped, slipped,
/// or never lifted in time.
pub fn cause_of_timeout(
    verdict: &Verdict,
    criterion: &Criterion,
    goal_sent: bool,
    valid_cloud_seen: bool,
) -> Cause {
    if !goal_sent {
        return if valid_cloud_seen {
            Cause::Timeout
        } else {
            Cause::Perception
        };
    }
    if verdict.max_lift_m >= criterion.lift_m {
        if verdict.slips > 0 {
            Cause::SlippedInHold
        } else {
            Cause::Dropped
        }
    } else {
        Cause::Timeout
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn verdict(max_lift_m: f64, slips: u32) -> Verdict {
        Verdict {
            success: false,
            max_lift_m,
            hold_s: 0.0,
            elapsed_s: 30.0,
            samples: 1500,
            missed_samples: 0,
            max_drift_m: 0.0,
            max_rotation_deg: 0.0,
            slips,
        }
    }

    fn reason(code: ReasonCode, stage: ExecutorState) -> Reason {
        Reason::new(code, Reason::NO_JOINT, 1.0, 0.5, 7).in_stage(stage)
    }

    #[test]
    fn executor_reasons_map_to_their_causes() {
        let cases = [
            (
                ReasonCode::SqueezeOutOfTravel,
                ExecutorState::Squeeze,
                Cause::SqueezeOutOfTravel,
            ),
            (
                ReasonCode::StageTimeout,
                ExecutorState::FingerClose,
                Cause::FingersTimedOut,
            ),
            (
                ReasonCode::StageTimeout,
                ExecutorState::Lift,
                Cause::Timeout,
            ),
            (
                ReasonCode::NoLoad,
                ExecutorState::Lift,
                Cause::NoLoadAfterLift,
            ),
            (
                ReasonCode::NoLoadSlid,
                ExecutorState::Lift,
                Cause::NoLoadAfterLift,
            ),
            (
                ReasonCode::NoLoadNotRaised,
                ExecutorState::Lift,
                Cause::NoLoadAfterLift,
            ),
            (
                ReasonCode::NoLoadRelaxed,
                ExecutorState::Hold,
                Cause::NoLoadAfterLift,
            ),
            (
                ReasonCode::LostLoadWeight,
                ExecutorState::Hold,
                Cause::SlippedInHold,
            ),
            (
                ReasonCode::PlanningFailed,
                ExecutorState::Idle,
                Cause::PlanningRefused,
            ),
            (
                ReasonCode::ForceCeiling,
                ExecutorState::FingerClose,
                Cause::ExecutorFault,
            ),
            (
                ReasonCode::StaleRobotState,
                ExecutorState::Hold,
                Cause::ExecutorFault,
            ),
        ];
        for (code, stage, cause) in cases {
            assert_eq!(
                cause_of_reason(&reason(code, stage)),
                Some(cause),
                "{code:?} in {stage:?}"
            );
        }
        assert_eq!(cause_of_reason(&Reason::NONE), None);
    }

    #[test]
    fn every_reason_code_has_a_cause() {
        for code in ReasonCode::ALL {
            let found = cause_of_reason(&reason(code, ExecutorState::Hold));
            assert_eq!(found.is_none(), code == ReasonCode::None, "{code:?}");
        }
    }

    #[test]
    fn flagged_sets_separate_perception_from_synthesis() {
        assert_eq!(
            cause_of_flagged_set(GraspSetReason::CloudTooSmall),
            Cause::Perception
        );
        assert_eq!(
            cause_of_flagged_set(GraspSetReason::CloudFlagged),
            Cause::Perception
        );
        assert_eq!(
            cause_of_flagged_set(GraspSetReason::NoFeasibleCandidate),
            Cause::NoValidCandidate
        );
    }

    #[test]
    fn a_lost_load_is_a_slip_when_it_was_up_and_no_load_when_it_never_was() {
        let criterion = Criterion::default();
        let lost = cause_of_reason(&reason(ReasonCode::LostLoad, ExecutorState::Hold)).unwrap();
        assert_eq!(
            lost.refined_by(&verdict(0.08, 0), &criterion),
            Cause::SlippedInHold
        );
        assert_eq!(
            lost.refined_by(&verdict(0.01, 0), &criterion),
            Cause::NoLoadAfterLift
        );
    }

    #[test]
    fn timeouts_say_what_was_missing() {
        let criterion = Criterion::default();
        assert_eq!(
            cause_of_timeout(&verdict(0.0, 0), &criterion, false, false),
            Cause::Perception
        );
        assert_eq!(
            cause_of_timeout(&verdict(0.0, 0), &criterion, false, true),
            Cause::Timeout
        );
        assert_eq!(
            cause_of_timeout(&verdict(0.08, 0), &criterion, true, true),
            Cause::Dropped
        );
        assert_eq!(
            cause_of_timeout(&verdict(0.08, 1), &criterion, true, true),
            Cause::SlippedInHold
        );
        assert_eq!(
            cause_of_timeout(&verdict(0.02, 0), &criterion, true, true),
            Cause::Timeout
        );
    }

    #[test]
    fn names_are_unique() {
        let mut names: Vec<_> = Cause::ALL.iter().map(|c| c.name()).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), Cause::ALL.len());
    }
}
