//! The executor says what became of a grasp: Done only with the object carried (the load check
//! after the lift and through the hold, from the robot's own sensing), Failed with a reason
//! otherwise; a goal that arrives while busy is refused and counted; of a grasp set the best
//! plannable candidate runs and the others' refusals are reported; a set its producer flagged
//! invalid is refused whatever its candidates say, and nothing moves.

mod common;

use bdg_rt::executor::ExecutorConfig;
use common::{goal, grasp_set, rearm, FakeObject, Rig};
use shm_schema::{
    grasp_flags, ExecutorState, GraspCandidate, GraspSet, GraspSetReason, Header, ReasonCode, Side,
    Zeroable,
};

const MAX_CYCLES: usize = 3000;

/// Cycles until the grasp ends: Done, Failed or Fault.
fn end_state(rig: &mut Rig) -> Option<ExecutorState> {
    rig.run_until_any(
        &[
            ExecutorState::Done,
            ExecutorState::Failed,
            ExecutorState::Fault,
        ],
        MAX_CYCLES,
    )
}

/// The default box's hug from Idle to its end.
fn end_of_grasp(rig: &mut Rig) -> Option<ExecutorState> {
    rig.cycle(None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    end_state(rig)
}

#[test]
fn an_object_that_stays_on_the_table_ends_in_failed_no_load_never_done() {
    let anchored = FakeObject {
        anchored: true,
        ..FakeObject::DEFAULT_BOX
    };
    let mut rig = Rig::with_object(ExecutorConfig::default(), anchored);
    assert_eq!(end_of_grasp(&mut rig), Some(ExecutorState::Failed));
    // The palms rose off its top: they close in, nothing holds them apart.
    let fault = rig.executor.fault();
    assert!(matches!(fault.code(), ReasonCode::NoLoad), "{fault}");
    assert_eq!(fault.stage(), Some(ExecutorState::Lift));
    assert!(
        fault.to_string().starts_with("no load after the lift"),
        "{fault}"
    );
    assert!(!rig.visited.contains(&ExecutorState::Hold));
    // Failed keeps still (Position mode, the last command) and stays there.
    let held = *rig.executor.command_rad();
    for _ in 0..50 {
        let out = rig.cycle(None, None);
        assert_eq!(out.state, ExecutorState::Failed);
        assert_eq!(out.position_rad, held);
    }
    // Rearm leaves it; a new goal is taken again.
    assert_eq!(rig.cycle(None, Some(&rearm())).state, ExecutorState::Idle);
    rig.robot.object = Some(FakeObject::DEFAULT_BOX);
    rig.cycle(Some(&grasp_set(&goal(), 2)), None);
    assert_eq!(rig.executor.state(), ExecutorState::Approach);
}

#[test]
fn palms_that_stay_stuck_in_the_lift_carry_nothing_whatever_they_feel() {
    // A carried box: the measured palms rose with their command.
    let mut rig = Rig::with_object(ExecutorConfig::default(), FakeObject::DEFAULT_BOX);
    assert_eq!(end_of_grasp(&mut rig), Some(ExecutorState::Done));
    let lift_m = ExecutorConfig::default().lift_height_m;
    let rose_m = rig.status().palms_rose_m;
    assert!((rose_m - lift_m).abs() < 0.005, "rose {rose_m} m");
    // Wedged palms: held far apart, pulled down hard, but they never rose.
    let mut rig = Rig::with_object(ExecutorConfig::default(), FakeObject::DEFAULT_BOX);
    rig.robot.jammed = true;
    assert_eq!(end_of_grasp(&mut rig), Some(ExecutorState::Failed));
    let fault = rig.executor.fault();
    assert_eq!(fault.code(), ReasonCode::NoLoadNotRaised, "{fault}");
    assert_eq!(fault.stage(), Some(ExecutorState::Lift));
    assert!(fault.value.abs() < 0.005, "{fault}");
    assert!(fault.to_string().contains(" m"), "{fault}");
    assert!(rig.status().carried_load_n > 100.0, "{:?}", rig.status());
    assert!(rig.status().palms_held_apart_m > 0.015);
    assert!(!rig.visited.contains(&ExecutorState::Hold));
    assert_eq!(rig.robot.object_lift_m(), 0.0);
}

#[test]
fn the_palms_midpoint_decides_the_rise_so_an_object_turned_in_the_grip_still_counts() {
    let config = ExecutorConfig::default();
    let least_m = config.load_min_rise_fraction * config.lift_height_m;
    // The left palm under an object that turned in the grip rises half the lift, the right
    // the whole of it: the lower palm alone is under the least rise, their midpoint is not.
    let mut rig = Rig::with_object(config, FakeObject::DEFAULT_BOX);
    rig.robot.rise_lag_fraction = [0.5, 0.0];
    assert_eq!(end_of_grasp(&mut rig), Some(ExecutorState::Done));
    let rose_m = rig.status().palms_rose_m;
    assert!(
        (rose_m - 0.75 * config.lift_height_m).abs() < 0.005,
        "rose {rose_m} m"
    );
    assert!(0.5 * config.lift_height_m < least_m && rose_m > least_m);
    // Both palms held back as far: the midpoint is down too, whatever the higher palm does.
    for lag in [[0.5, 0.5], [0.6, 0.3]] {
        let mut rig = Rig::with_object(config, FakeObject::DEFAULT_BOX);
        rig.robot.rise_lag_fraction = lag;
        assert_eq!(
            end_of_grasp(&mut rig),
            Some(ExecutorState::Failed),
            "{lag:?}"
        );
        let fault = rig.executor.fault();
        assert_eq!(
            fault.code(),
            ReasonCode::NoLoadNotRaised,
            "{lag:?}: {fault}"
        );
        let expected_m = (1.0 - 0.5 * (lag[0] + lag[1])) * config.lift_height_m;
        assert!((fault.value - expected_m).abs() < 0.005, "{lag:?}: {fault}");
    }
}

#[test]
fn the_rise_is_judged_once_the_palms_have_caught_up_with_the_lift() {
    // Blocked palms that close 1 % of the gap to their command's rise a cycle lag the lift by
    // centimetres and still rise 0.5 mm a cycle with 5 cm to go: judged then they would not
    // have risen enough; judged at rest, they have.
    let config = ExecutorConfig::default();
    assert!(config.lift_settle_motion_m < 0.0005);
    let mut rig = Rig::with_object(config, FakeObject::DEFAULT_BOX);
    rig.robot.rise_follow_fraction = 0.01;
    assert_eq!(
        end_of_grasp(&mut rig),
        Some(ExecutorState::Done),
        "{}",
        rig.executor.fault()
    );
    let rose_m = rig.status().palms_rose_m;
    let least_m = config.load_min_rise_fraction * config.lift_height_m;
    assert!(rose_m > least_m, "rose {rose_m} m");
    // The same palms judged while they still move 0.5 mm a cycle fall short.
    let hasty = ExecutorConfig {
        lift_settle_motion_m: 0.0005,
        ..config
    };
    let mut rig = Rig::with_object(hasty, FakeObject::DEFAULT_BOX);
    rig.robot.rise_follow_fraction = 0.01;
    assert_eq!(end_of_grasp(&mut rig), Some(ExecutorState::Failed));
    assert_eq!(rig.executor.fault().code(), ReasonCode::NoLoadNotRaised);
}

#[test]
fn a_load_that_slips_out_in_the_hold_is_lost_within_the_check_cycles() {
    let config = ExecutorConfig::default();
    let mut rig = Rig::with_object(config, FakeObject::DEFAULT_BOX);
    rig.cycle(None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    assert!(rig.run_until(ExecutorState::Hold, MAX_CYCLES));
    for _ in 0..10 {
        assert_eq!(rig.cycle(None, None).state, ExecutorState::Hold);
    }
    rig.robot.drop_object();
    let dropped_at = rig.executor.cycle();
    assert!(rig.run_until(ExecutorState::Failed, 50));
    let fault = rig.executor.fault();
    assert!(
        matches!(
            fault.code(),
            ReasonCode::LostLoad | ReasonCode::LostLoadWeight
        ),
        "{fault}"
    );
    assert_eq!(fault.stage(), Some(ExecutorState::Hold));
    // The drop is seen in the first cycle after it; the verdict needs the check cycles.
    assert_eq!(
        fault.cycle,
        dropped_at + 1 + u64::from(config.load_check_cycles),
        "{fault}"
    );
    assert!(!rig.visited.contains(&ExecutorState::Done));
}

#[test]
fn a_load_lost_after_done_turns_done_into_failed() {
    let mut rig = Rig::with_object(ExecutorConfig::default(), FakeObject::DEFAULT_BOX);
    assert_eq!(end_of_grasp(&mut rig), Some(ExecutorState::Done));
    rig.robot.drop_object();
    assert!(rig.run_until(ExecutorState::Failed, 50));
    assert_eq!(rig.executor.fault().stage(), Some(ExecutorState::Done));
}

#[test]
fn dead_palm_pads_leave_grip_and_weight_to_decide() {
    // The box is carried: held apart and its weight on the palms, though the pads read nothing.
    let mut rig = Rig::with_object(ExecutorConfig::default(), FakeObject::DEFAULT_BOX);
    rig.robot.dead_pads = true;
    assert_eq!(end_of_grasp(&mut rig), Some(ExecutorState::Done));
    assert!(rig.status().palms_held_apart_m > 0.015);
    // A tall object that stays on the table: the palms rise along its sides, still held apart,
    // but nothing hangs from them.
    let anchored = FakeObject {
        anchored: true,
        top_z_m: 0.60,
        ..FakeObject::DEFAULT_BOX
    };
    let mut rig = Rig::with_object(ExecutorConfig::default(), anchored);
    rig.robot.dead_pads = true;
    assert_eq!(end_of_grasp(&mut rig), Some(ExecutorState::Failed));
    let fault = rig.executor.fault();
    assert_eq!(fault.code(), ReasonCode::NoLoadWeight, "{fault}");
    assert!(fault.to_string().contains(" N"), "{fault}");
}

#[test]
fn a_grasp_set_while_busy_is_refused_counted_and_reported() {
    let mut rig = Rig::with_object(ExecutorConfig::default(), FakeObject::DEFAULT_BOX);
    rig.cycle(None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    assert!(rig.run_until(ExecutorState::Insert, MAX_CYCLES));
    let out = rig.cycle(Some(&grasp_set(&goal(), 2)), None);
    assert_eq!(out.state, ExecutorState::Insert);
    let status = rig.status();
    assert_eq!(status.rejected_goals, 1);
    assert_eq!(status.goal_seq, 1);
    let reason = status.last_rejection;
    assert_eq!(reason.code(), ReasonCode::Busy);
    assert_eq!(reason.stage(), Some(ExecutorState::Insert));
    assert_eq!(reason.value, 2.0);
    assert!(
        reason
            .to_string()
            .starts_with("grasp set 2 arrived while the executor was in Insert"),
        "{reason}"
    );
}

/// A left arm pose inside the joint limits whose pre-grasp (backed off 8 cm along the palm
/// normal) has no IK solution near it.
const UNPLANNABLE_LEFT_ARM: [f64; 7] = [-0.97, 3.03, -2.64, 2.32, 0.46, -0.21, -1.22];

fn candidate(joints_rad: [f64; shm_schema::DOF], score: f64, flags: u32) -> GraspCandidate {
    GraspCandidate {
        joints_rad,
        score,
        flags,
        reserved: 0,
    }
}

#[test]
fn the_best_plannable_candidate_runs_and_the_refusals_are_reported() {
    let mut unplannable = goal();
    unplannable[Side::Left.arm()].copy_from_slice(&UNPLANNABLE_LEFT_ARM);
    let mut nan = goal();
    nan[3] = f64::NAN;
    let mut set = GraspSet::zeroed();
    set.header = Header {
        seq: 5,
        ..Header::default()
    };
    set.count = 4;
    set.candidates[0] = candidate(goal(), 0.2, grasp_flags::VALID);
    set.candidates[1] = candidate(unplannable, 0.9, grasp_flags::VALID);
    set.candidates[2] = candidate(goal(), 0.95, 0);
    set.candidates[3] = candidate(nan, 0.99, grasp_flags::VALID);

    let mut rig = Rig::with_object(ExecutorConfig::default(), FakeObject::DEFAULT_BOX);
    rig.cycle(None, None);
    // First cycle: the best executable candidate (1) is planned and refused.
    assert_eq!(rig.cycle(Some(&set), None).state, ExecutorState::Idle);
    // Next cycle: candidate 0 plans and runs.
    assert_eq!(rig.cycle(None, None).state, ExecutorState::Approach);
    let status = rig.status();
    assert_eq!(status.goal_seq, 5);
    assert_eq!(status.goal_candidate, 0);
    assert_eq!(status.rejected_goals, 0);
    assert_eq!(status.candidates_refused, 3);
    let refusals = status.candidate_refusals;
    assert_eq!(refusals[0].code(), ReasonCode::None);
    assert_eq!(refusals[1].code(), ReasonCode::PlanningFailed);
    assert_eq!(refusals[1].side(), Some(Side::Left));
    assert!(refusals[1]
        .to_string()
        .contains("left palm pose could not be planned"));
    assert_eq!(refusals[2].code(), ReasonCode::CandidateFlaggedInvalid);
    assert_eq!(refusals[3].code(), ReasonCode::NonFinite);
    assert_eq!(refusals[3].joint, 3);
    assert_eq!(end_state(&mut rig), Some(ExecutorState::Done));
}

#[test]
fn a_set_whose_every_candidate_is_unplannable_is_rejected_with_the_best_ones_reason() {
    let mut unplannable = goal();
    unplannable[Side::Left.arm()].copy_from_slice(&UNPLANNABLE_LEFT_ARM);
    let mut set = GraspSet::zeroed();
    set.header.seq = 9;
    set.count = 2;
    set.candidates[0] = candidate(unplannable, 0.5, grasp_flags::VALID);
    set.candidates[1] = candidate(unplannable, 0.7, grasp_flags::VALID);
    let mut rig = Rig::new(ExecutorConfig::default());
    rig.cycle(None, None);
    rig.cycle(Some(&set), None);
    // While the second candidate waits for its cycle, another set is refused as busy.
    rig.cycle(Some(&grasp_set(&goal(), 10)), None);
    assert_eq!(rig.status().last_rejection.code(), ReasonCode::Busy);
    for _ in 0..3 {
        assert_eq!(rig.cycle(None, None).state, ExecutorState::Idle);
    }
    let status = rig.status();
    assert_eq!(status.rejected_goals, 2);
    assert_eq!(status.candidates_refused, 2);
    assert_eq!(status.last_rejection.code(), ReasonCode::PlanningFailed);
    assert_eq!(status.goal_seq, 0);
    // Idle again: the next set is taken.
    rig.cycle(Some(&grasp_set(&goal(), 11)), None);
    assert_eq!(rig.executor.state(), ExecutorState::Approach);
}

#[test]
fn a_set_its_producer_flagged_invalid_is_refused_and_nothing_moves() {
    let mut rig = Rig::with_object(ExecutorConfig::default(), FakeObject::DEFAULT_BOX);
    let rest = rig.cycle(None, None).position_rad;
    // A runnable candidate, flagged VALID, in a set inference flagged as a whole (its ranking
    // rejected everything): the set's flag wins.
    let mut flagged = grasp_set(&goal(), 3);
    flagged.invalid_reason = GraspSetReason::NoFeasibleCandidate as u32;
    assert_eq!(rig.cycle(Some(&flagged), None).state, ExecutorState::Idle);
    // A flagged set with nothing to show (a cloud perception flagged).
    let mut empty = GraspSet::zeroed();
    empty.header.seq = 4;
    empty.invalid_reason = GraspSetReason::CloudFlagged as u32;
    assert_eq!(rig.cycle(Some(&empty), None).state, ExecutorState::Idle);
    for _ in 0..20 {
        let out = rig.cycle(None, None);
        assert_eq!(out.state, ExecutorState::Idle);
        assert_eq!(out.position_rad, rest, "the arms moved");
    }
    let status = rig.status();
    assert_eq!(status.rejected_goals, 2);
    assert_eq!(status.goal_seq, 0);
    let reason = status.last_rejection;
    assert_eq!(reason.code(), ReasonCode::GraspSetFlaggedInvalid);
    assert_eq!(reason.value, GraspSetReason::CloudFlagged as u32 as f64);
    assert!(
        reason.to_string().contains("flagged by perception"),
        "{reason}"
    );
    // The next usable set is taken.
    rig.cycle(Some(&grasp_set(&goal(), 5)), None);
    assert_eq!(rig.executor.state(), ExecutorState::Approach);
}
