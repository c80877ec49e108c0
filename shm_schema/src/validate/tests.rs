use super::*;
use crate::messages::{GraspCandidate, Header, Zeroable};

fn mid_pose() -> [f64; DOF] {
    let mut q = [0.0; DOF];
    for (value, limit) in q.iter_mut().zip(JOINT_LIMITS.iter()) {
        *value = 0.5 * (limit.lower_rad + limit.upper_rad);
    }
    q
}

#[test]
fn nan_goal_is_rejected_naming_the_joint() {
    let mut goal = mid_pose();
    goal[5] = f64::NAN;
    let error = validate_goal(&goal).expect_err("NaN must be rejected");
    assert!(matches!(error, ValidationError::NonFinite { joint: 5, .. }));
    assert!(error.to_string().contains("left_wrist_pitch_joint"));
}

#[test]
fn out_of_range_goal_is_rejected_with_value_and_limit() {
    let mut goal = mid_pose();
    goal[3] = 3.4;
    let error = validate_goal(&goal).expect_err("above limit");
    assert_eq!(
        error.to_string(),
        "joint left_elbow_joint = 3.400 rad is above its limit 3.180 rad"
    );
    goal[3] = 0.0;
    goal[20] = -0.1;
    assert!(matches!(
        validate_goal(&goal),
        Err(ValidationError::BelowLimit { joint: 20, .. })
    ));
}

#[test]
fn measured_state_gets_a_tolerance_but_not_infinity() {
    let mut state = JointState::zeroed();
    state.position_rad = mid_pose();
    state.position_rad[14] = -0.01;
    assert!(validate_joint_state(&state, 0.05).is_ok());
    state.velocity_rad_s[2] = f64::INFINITY;
    assert!(validate_joint_state(&state, 0.05).is_err());
}

#[test]
fn hand_sense_rejects_nan_force_and_overflowing_taxel() {
    let mut sense = HandSense::zeroed();
    assert!(validate_hand_sense(&sense).is_ok());
    sense.force_n[1][3] = f64::NAN;
    assert!(matches!(
        validate_hand_sense(&sense),
        Err(ValidationError::ForceOutOfRange {
            hand: 1,
            actuator: 3,
            ..
        })
    ));
    sense.force_n[1][3] = 1.0;
    sense.tactile[0][17] = 5000;
    assert!(matches!(
        validate_hand_sense(&sense),
        Err(ValidationError::TaxelOutOfRange {
            hand: 0,
            taxel: 17,
            ..
        })
    ));
}

#[test]
fn grasp_set_picks_the_best_valid_candidate() {
    let mut set = GraspSet::zeroed();
    assert!(matches!(
        validate_grasp_set(&set),
        Err(ValidationError::BadCount { .. })
    ));
    let good = GraspCandidate {
        joints_rad: mid_pose(),
        score: 0.5,
        flags: grasp_flags::VALID,
        reserved: 0,
    };
    let mut bad = good;
    bad.joints_rad[0] = f64::NAN;
    bad.score = 9.0;
    let mut better = good;
    better.score = 0.9;
    let mut unflagged = better;
    unflagged.flags = 0;
    unflagged.score = 5.0;
    let mut nan_score = good;
    nan_score.score = f64::NAN;
    set.count = 6;
    set.candidates[0] = good;
    set.candidates[1] = bad;
    set.candidates[2] = better;
    set.candidates[3] = unflagged;
    set.candidates[4] = nan_score;
    set.candidates[5] = good;
    let ranked = validate_grasp_set(&set).expect("executable candidates");
    // Best first; equal scores keep the set's order; a NaN score ranks last.
    assert_eq!(ranked.best_first(), &[2, 0, 5, 4]);
    assert!(matches!(
        ranked.refusal(1),
        Some(ValidationError::NonFinite { joint: 0, .. })
    ));
    assert_eq!(
        ranked.refusal(3),
        Some(ValidationError::FlaggedInvalid { candidate: 3 })
    );
    assert_eq!(ranked.refusal(0), None);
    set.count = 2;
    set.candidates[0].flags = 0;
    assert!(matches!(
        validate_grasp_set(&set),
        Err(ValidationError::NonFinite { .. })
    ));
    set.candidates[1].flags = 0;
    assert_eq!(
        validate_grasp_set(&set),
        Err(ValidationError::NoValidCandidate)
    );
}

#[test]
fn a_set_flagged_invalid_is_refused_even_with_a_valid_candidate() {
    let mut set = GraspSet::one_candidate(&mid_pose(), Header::default());
    assert!(validate_grasp_set(&set).is_ok());
    set.invalid_reason = GraspSetReason::NoFeasibleCandidate as u32;
    let error = validate_grasp_set(&set).expect_err("flagged");
    assert_eq!(
        error,
        ValidationError::SetFlaggedInvalid {
            reason: GraspSetReason::NoFeasibleCandidate as u32
        }
    );
    assert!(
        error.to_string().contains("rejected every candidate"),
        "{error}"
    );
    // An invalid set may have nothing to show: flagged wins over the count.
    set.count = 0;
    set.invalid_reason = GraspSetReason::CloudFlagged as u32;
    let reason = validate_grasp_set(&set).expect_err("flagged").to_reason(4);
    assert_eq!(reason.code(), ReasonCode::GraspSetFlaggedInvalid);
    assert_eq!(reason.value, 2.0);
    assert!(
        reason.to_string().contains("flagged by perception"),
        "{reason}"
    );
}

#[test]
fn a_corrupt_joint_state_is_reported_as_non_finite_before_any_limit() {
    let mut state = JointState::zeroed();
    state.position_rad = mid_pose();
    state.position_rad[3] = 9.0;
    state.effort_nm[20] = f64::NAN;
    assert!(matches!(
        validate_joint_state(&state, 0.1),
        Err(ValidationError::NonFinite {
            field: "effort",
            joint: 20,
            ..
        })
    ));
    state.effort_nm[20] = 0.0;
    assert!(matches!(
        validate_joint_state(&state, 0.1),
        Err(ValidationError::AboveLimit { joint: 3, .. })
    ));
}

#[test]
fn a_command_needs_a_known_mode_and_targets_inside_the_limits() {
    let mut command = JointCommand::zeroed();
    command.position_rad = mid_pose();
    command.mode = CommandMode::Position as u32;
    assert_eq!(validate_joint_command(&command), Ok(CommandMode::Position));
    command.mode = 7;
    assert_eq!(
        validate_joint_command(&command),
        Err(ValidationError::UnknownMode { mode: 7 })
    );
    command.mode = CommandMode::Hold as u32;
    command.position_rad[9] = f64::INFINITY;
    assert!(matches!(
        validate_joint_command(&command),
        Err(ValidationError::NonFinite { joint: 9, .. })
    ));
}

#[test]
fn age_is_measured_against_the_monotonic_stamp() {
    assert!(check_age(1_000_000_000, 1_040_000_000, 50.0).is_ok());
    assert!(matches!(
        check_age(1_000_000_000, 1_060_000_000, 50.0),
        Err(ValidationError::Stale { age_ms, .. }) if (age_ms - 60.0).abs() < 1e-9
    ));
    assert!(check_age(2_000_000_000, 1_000_000_000, 0.0).is_ok());
    assert!(check_age(0, 1, f64::NAN).is_err());
}

#[test]
fn seq_must_advance() {
    assert!(check_newer(5, 4).is_ok());
    assert!(check_newer(4, 4).is_err());
    assert!(check_newer(3, 4).is_err());
}
