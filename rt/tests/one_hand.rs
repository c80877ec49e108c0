//! The executor's one-hand mode (the single-hand baseline, `hands = "right"`) against the
//! stand-in robot: the right arm alone approaches, closes its fingers and lifts, the left arm
//! and hand never leave where they started, and the load is judged by its weight alone — a
//! pinch that carries the box is Done, one that closes on nothing is Failed on the weight.

mod common;

use bdg_model::{arm_q, RobotModel};
use bdg_rt::executor::{ExecutorConfig, HandsInUse};
use common::{goal, grasp_set, FakeObject, Rig};
use shm_schema::{ExecutorState, ReasonCode, Side, DOF};

const MAX_CYCLES: usize = 3000;

/// The single-hand baseline's executor: the right hand, no squeeze, no slip recovery.
fn right_hand_only() -> ExecutorConfig {
    let mut config = ExecutorConfig {
        hands: HandsInUse::Right,
        slip_recovery: false,
        lift_slip_recovery: false,
        ..ExecutorConfig::default()
    };
    config.stages.squeeze = false;
    config
}

fn palm_z_m(side: Side, command: &[f64; DOF]) -> f64 {
    let model = RobotModel::own().expect("own model");
    model
        .arm(side)
        .palm_pose(&arm_q(side, command))
        .translation
        .z
}

/// Runs the right-hand grasp of the default box's hug to Done or Failed, checking every
/// command's left arm and hand against where they started; the final state.
fn run_right_hand(rig: &mut Rig) -> ExecutorState {
    rig.cycle(None, None);
    let start = *rig.executor.command_rad();
    let left = |q: &[f64; DOF]| {
        let mut values = arm_q(Side::Left, q).to_vec();
        values.extend_from_slice(&q[Side::Left.hand()]);
        values
    };
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    for _ in 0..MAX_CYCLES {
        let out = rig.cycle(None, None);
        assert_eq!(
            left(&out.position_rad),
            left(&start),
            "the resting arm moved in {:?}",
            out.state
        );
        if matches!(
            out.state,
            ExecutorState::Done | ExecutorState::Failed | ExecutorState::Fault
        ) {
            return out.state;
        }
    }
    panic!("no verdict in {MAX_CYCLES} cycles: {:?}", rig.visited);
}

#[test]
fn one_hand_lifts_alone_and_the_load_is_confirmed_by_its_weight() {
    let mut rig = Rig::with_object(right_hand_only(), FakeObject::DEFAULT_BOX);
    rig.robot.pinched_by = Some(Side::Right);
    let start_z = palm_z_m(Side::Right, &goal());
    let state = run_right_hand(&mut rig);
    assert_eq!(state, ExecutorState::Done, "{}", rig.executor.fault());
    assert!(
        !rig.visited.contains(&ExecutorState::Squeeze),
        "{:?}",
        rig.visited
    );
    assert!(
        rig.visited.contains(&ExecutorState::Hold),
        "{:?}",
        rig.visited
    );
    // Only the right palm rose, by the lift height; the object came with it.
    let command = *rig.executor.command_rad();
    let lifted_m = palm_z_m(Side::Right, &command) - start_z;
    assert!((lifted_m - 0.10).abs() < 0.01, "lifted {lifted_m} m");
    assert!(
        rig.robot.object_lift_m() > 0.09,
        "{}",
        rig.robot.object_lift_m()
    );
    // The whole 2 kg hangs from the right palm, and no grip was asked of two palms.
    let status = rig.status();
    assert!(
        (status.carried_load_n - 2.0 * 9.81).abs() < 1.0,
        "load {} N",
        status.carried_load_n
    );
    assert!(
        status.palms_held_apart_m.abs() < 0.015,
        "{}",
        status.palms_held_apart_m
    );
    // The right fingers closed; the left hand stayed open.
    let fingers = Side::Right.hand().start;
    assert!(
        command[fingers..fingers + 5].iter().all(|q| *q > 0.5),
        "{command:?}"
    );
}

#[test]
fn one_hand_that_closes_on_nothing_is_failed_on_the_weight_never_done() {
    let mut rig = Rig::with_object(right_hand_only(), FakeObject::DEFAULT_BOX);
    // Nothing pinched: the fingers close, the palm rises empty.
    rig.robot.pinched_by = None;
    let state = run_right_hand(&mut rig);
    assert_eq!(state, ExecutorState::Failed, "{:?}", rig.visited);
    assert_eq!(rig.executor.fault().code(), ReasonCode::NoLoadWeight);
    assert!(
        rig.visited.contains(&ExecutorState::Lift),
        "{:?}",
        rig.visited
    );
}

#[test]
fn the_bimanual_grip_check_would_refuse_a_one_hand_load() {
    // The same pinch with the two-palm load check: nothing holds two palms apart, so the
    // weight alone must be what the one-hand mode accepts (this is what the mode changes).
    let mut config = ExecutorConfig {
        slip_recovery: false,
        ..ExecutorConfig::default()
    };
    config.stages.squeeze = false;
    let mut rig = Rig::with_object(config, FakeObject::DEFAULT_BOX);
    rig.robot.pinched_by = Some(Side::Right);
    rig.cycle(None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    let state = rig.run_until_any(
        &[
            ExecutorState::Done,
            ExecutorState::Failed,
            ExecutorState::Fault,
        ],
        MAX_CYCLES,
    );
    assert_eq!(state, Some(ExecutorState::Failed));
    assert_eq!(rig.executor.fault().code(), ReasonCode::NoLoad);
}
