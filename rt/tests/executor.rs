//! Behaviour of the executor state machine against a simple kinematic stand-in for the robot
//! (the physics runs in the simulator's own tests and in the workspace integration tests).

mod common;

use bdg_model::{arm_q, RobotModel};
use bdg_rt::executor::{ExecutorConfig, Observation, StageSwitches};
use common::{goal, grasp_set, rearm, FakeObject, Rig};
use proptest::prelude::*;
use shm_schema::{CommandMode, ExecutorState, ReasonCode, Side, DOF, JOINT_LIMITS};

#[test]
fn nothing_is_commanded_before_the_first_robot_state() {
    let mut rig = Rig::new(ExecutorConfig::default());
    let out = rig.executor.step(&Observation::default());
    assert!(!out.valid);
    assert!(rig.cycle(None, None).valid);
}

#[test]
fn full_grasp_visits_every_stage_in_order_and_ends_done() {
    let mut rig = Rig::with_object(ExecutorConfig::default(), FakeObject::DEFAULT_BOX);
    rig.cycle(None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    assert!(
        rig.run_until(ExecutorState::Done, 3000),
        "stuck in {:?}: {}",
        rig.executor.state(),
        rig.executor.fault()
    );
    assert_eq!(
        rig.visited,
        vec![
            ExecutorState::Idle,
            ExecutorState::Approach,
            ExecutorState::Insert,
            ExecutorState::HandPreshape,
            ExecutorState::Squeeze,
            ExecutorState::FingerClose,
            ExecutorState::Lift,
            ExecutorState::Hold,
            ExecutorState::Done,
        ]
    );
    let status = rig.status();
    assert_eq!(status.goal_seq, 1);
    assert_eq!(status.fault.code(), ReasonCode::None);
    // Done because the load check felt the box: both palms in contact, its weight (2 kg) on
    // the palms from the joint torques.
    assert!(rig.robot.carrying());
    assert!(
        status.palm_contact_raw.iter().all(|&raw| raw > 300),
        "{status:?}"
    );
    let weight_n = FakeObject::DEFAULT_BOX.mass_kg * 9.81;
    assert!(
        (status.carried_load_n - weight_n).abs() < 0.05,
        "carried {} N",
        status.carried_load_n
    );
    // The squeeze left both palms pressing into the wall and the lift raised them.
    let command = rig.executor.command_rad();
    let model = RobotModel::own().expect("own model");
    for side in Side::BOTH {
        let palm = model
            .arm(side)
            .palm_pose(&arm_q(side, command))
            .translation
            .vector;
        assert!(palm.y.abs() < 0.2 - 0.015, "{side:?} palm y {}", palm.y);
        assert!(
            palm.z > 0.5 * FakeObject::DEFAULT_BOX.top_z_m + 0.05,
            "{side:?} palm z {}",
            palm.z
        );
    }
    // Every finger stopped at contact, not at its limit; the thumb bend (range 0.5864 rad)
    // never reaches the fake contact angle and closes fully.
    for side in Side::BOTH {
        for actuator in 0..4 {
            let angle = command[side.hand().start + actuator];
            assert!(angle > 0.6 && angle < 0.8, "finger {actuator} at {angle}");
        }
        let thumb = side.hand().start + 4;
        assert!((command[thumb] - JOINT_LIMITS[thumb].upper_rad).abs() < 1e-9);
    }
}

#[test]
fn stale_state_faults_within_two_cycles() {
    let mut rig = Rig::new(ExecutorConfig::default());
    let (state, sense) = rig.robot.state();
    rig.cycle_with(&state, &sense, None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    for _ in 0..10 {
        rig.cycle(None, None);
    }
    assert_eq!(rig.executor.state(), ExecutorState::Approach);
    let (frozen_state, frozen_sense) = rig.robot.state();
    rig.cycle_with(&frozen_state, &frozen_sense, None, None);
    let held = *rig.executor.command_rad();
    let first = rig.cycle_with(&frozen_state, &frozen_sense, None, None);
    let second = rig.cycle_with(&frozen_state, &frozen_sense, None, None);
    assert_ne!(
        first.state,
        ExecutorState::Fault,
        "one missed frame is tolerated"
    );
    assert_eq!(second.state, ExecutorState::Fault);
    assert_eq!(second.mode, CommandMode::Hold);
    assert_eq!(rig.executor.fault().code(), ReasonCode::StaleRobotState);
    // Held at the last safe command: no jump, and nothing new accepted while faulted.
    let held_after = rig.cycle_with(
        &frozen_state,
        &frozen_sense,
        Some(&grasp_set(&goal(), 2)),
        None,
    );
    assert_eq!(held_after.position_rad, second.position_rad);
    let max_step = rig.executor.envelope().max_step_rad();
    for ((now, before), bound) in second.position_rad.iter().zip(held.iter()).zip(max_step) {
        assert!((now - before).abs() <= bound * 2.0 + 1e-12);
    }
    // A re-arm with fresh state returns to Idle.
    assert_eq!(rig.cycle(None, Some(&rearm())).state, ExecutorState::Idle);
}

#[test]
fn a_late_wake_up_of_our_own_is_not_counted_as_a_missed_robot_frame() {
    let mut rig = Rig::new(ExecutorConfig::default());
    let (state, sense) = rig.robot.state();
    rig.cycle_with(&state, &sense, None, None);
    // The machine stalled: we wake 60 ms late and the robot has not published yet.
    rig.executor.note_wake_lateness(60_000_000);
    assert_ne!(
        rig.cycle_with(&state, &sense, None, None).state,
        ExecutorState::Fault
    );
    // A punctual cycle without a new frame counts once: still tolerated.
    assert_ne!(
        rig.cycle_with(&state, &sense, None, None).state,
        ExecutorState::Fault
    );
    // The second punctual one faults, as any robot that stopped publishing must.
    assert_eq!(
        rig.cycle_with(&state, &sense, None, None).state,
        ExecutorState::Fault
    );
    // A late wake-up shorter than half a period excuses nothing.
    let mut rig = Rig::new(ExecutorConfig::default());
    rig.cycle_with(&state, &sense, None, None);
    rig.executor.note_wake_lateness(5_000_000);
    rig.cycle_with(&state, &sense, None, None);
    assert_eq!(
        rig.cycle_with(&state, &sense, None, None).state,
        ExecutorState::Fault
    );
}

#[test]
fn rearm_without_fresh_state_is_refused() {
    let mut rig = Rig::new(ExecutorConfig::default());
    let (state, sense) = rig.robot.state();
    for _ in 0..3 {
        rig.cycle_with(&state, &sense, None, None);
    }
    assert_eq!(rig.executor.state(), ExecutorState::Fault);
    assert_eq!(
        rig.cycle_with(&state, &sense, None, Some(&rearm())).state,
        ExecutorState::Fault
    );
    // Refused, counted and said why, in cycles.
    let status = rig.status();
    assert_eq!(status.rejected_operator_commands, 1);
    let reason = status.last_rejection;
    assert_eq!(reason.code(), ReasonCode::RearmRefused);
    assert_eq!(reason.value, 3.0);
    assert!(
        reason
            .to_string()
            .starts_with("rearm refused: the robot state is not fresh (3 cycles"),
        "{reason}"
    );
    // Rearm while a grasp runs has nothing to re-arm from.
    let mut rig = Rig::new(ExecutorConfig::default());
    rig.cycle(None, None);
    rig.cycle(None, Some(&rearm()));
    assert_eq!(rig.executor.state(), ExecutorState::Idle);
    let reason = rig.status().last_rejection;
    assert_eq!(reason.code(), ReasonCode::RearmRefused);
    assert!(reason.to_string().contains("not Idle"), "{reason}");
}

#[test]
fn nan_goal_is_rejected_with_a_reason_and_changes_nothing() {
    let mut rig = Rig::new(ExecutorConfig::default());
    let before = rig.cycle(None, None);
    let mut bad = goal();
    bad[4] = f64::NAN;
    let out = rig.cycle(Some(&grasp_set(&bad, 7)), None);
    assert_eq!(out.state, ExecutorState::Idle);
    assert_eq!(out.position_rad, before.position_rad);
    let status = rig.status();
    assert_eq!(status.rejected_goals, 1);
    assert_eq!(status.last_rejection.code(), ReasonCode::NonFinite);
    assert_eq!(status.last_rejection.joint, 4);
    assert_eq!(status.goal_seq, 0);
}

#[test]
fn out_of_range_goal_is_rejected_naming_joint_value_and_limit() {
    let mut rig = Rig::new(ExecutorConfig::default());
    rig.cycle(None, None);
    let mut bad = goal();
    bad[10] = 3.4;
    rig.cycle(Some(&grasp_set(&bad, 3)), None);
    let status = rig.status();
    assert_eq!(rig.executor.state(), ExecutorState::Idle);
    assert_eq!(
        status.last_rejection.to_string(),
        format!(
            "goal joint right_elbow_joint = 3.400 rad is above its limit 3.180 rad (in Idle, cycle {})",
            status.last_rejection.cycle
        )
    );
}

#[test]
fn unreachable_goal_pose_is_rejected_as_unplannable() {
    let mut rig = Rig::new(ExecutorConfig {
        pregrasp_backoff_m: 2.0,
        ..ExecutorConfig::default()
    });
    rig.cycle(None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    assert_eq!(rig.executor.state(), ExecutorState::Idle);
    assert_eq!(
        rig.status().last_rejection.code(),
        ReasonCode::PlanningFailed
    );
}

#[test]
fn nan_in_robot_state_is_rejected_and_counted_without_disturbing_the_loop() {
    let mut rig = Rig::new(ExecutorConfig::default());
    rig.cycle(None, None);
    let (mut state, sense) = rig.robot.state();
    state.velocity_rad_s[3] = f64::NAN;
    let out = rig.cycle_with(&state, &sense, None, None);
    assert_eq!(out.state, ExecutorState::Idle);
    assert_eq!(rig.status().rejected_robot_messages, 1);
    assert_eq!(rig.status().last_rejection.code(), ReasonCode::NonFinite);
    assert_eq!(rig.cycle(None, None).state, ExecutorState::Idle);
}

#[test]
fn measured_joint_far_outside_its_limits_faults() {
    let mut rig = Rig::new(ExecutorConfig::default());
    rig.cycle(None, None);
    let (mut state, sense) = rig.robot.state();
    state.position_rad[3] = JOINT_LIMITS[3].upper_rad + 0.5;
    let out = rig.cycle_with(&state, &sense, None, None);
    assert_eq!(out.state, ExecutorState::Fault);
    let fault = rig.executor.fault();
    assert_eq!(fault.code(), ReasonCode::MeasuredOutOfLimits);
    assert_eq!(fault.joint, 3);
    assert_eq!(fault.limit, JOINT_LIMITS[3].upper_rad);
    assert_eq!(fault.stage(), Some(ExecutorState::Idle));
    assert!(
        fault.to_string().starts_with(&format!(
            "measured joint left_elbow_joint = {:.3} rad is past its limit {:.3} rad",
            JOINT_LIMITS[3].upper_rad + 0.5,
            JOINT_LIMITS[3].upper_rad
        )),
        "{fault}"
    );
    // The same joint value as NaN is corrupt data, not a robot out of range: dropped, counted.
    let mut rig = Rig::new(ExecutorConfig::default());
    rig.cycle(None, None);
    let (mut state, sense) = rig.robot.state();
    state.position_rad[3] = f64::NAN;
    assert_eq!(
        rig.cycle_with(&state, &sense, None, None).state,
        ExecutorState::Idle
    );
    assert_eq!(rig.status().rejected_robot_messages, 1);
}

#[test]
fn disabled_refinement_skips_squeeze_and_finger_close_and_without_contact_fails() {
    let mut rig = Rig::new(ExecutorConfig {
        stages: StageSwitches {
            squeeze: false,
            finger_close: false,
            ..StageSwitches::default()
        },
        ..ExecutorConfig::default()
    });
    rig.cycle(None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    // Nothing between the palms: the lift carries nothing, and says so.
    assert_eq!(
        rig.run_until_any(&[ExecutorState::Done, ExecutorState::Failed], 3000),
        Some(ExecutorState::Failed)
    );
    assert!(!rig.visited.contains(&ExecutorState::Squeeze));
    assert!(!rig.visited.contains(&ExecutorState::FingerClose));
    assert!(rig.visited.contains(&ExecutorState::Lift));
    assert!(!rig.visited.contains(&ExecutorState::Done));
    assert_eq!(rig.executor.fault().code(), ReasonCode::NoLoad);
}

#[test]
fn squeeze_that_meets_nothing_faults_after_its_travel_limit() {
    let mut rig = Rig::new(ExecutorConfig::default());
    rig.cycle(None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    assert!(rig.run_until(ExecutorState::Fault, 3000));
    assert!(rig.visited.contains(&ExecutorState::Squeeze));
    let fault = rig.executor.fault();
    assert_eq!(fault.code(), ReasonCode::SqueezeOutOfTravel);
    assert_eq!(fault.stage(), Some(ExecutorState::Squeeze));
    assert!(fault.side().is_some());
    let config = ExecutorConfig::default();
    assert!(fault.value >= config.squeeze_max_travel_m);
    assert_eq!(fault.limit, config.squeeze_max_travel_m);
    let text = fault.to_string();
    assert!(
        text.contains("palm's command travelled") && text.contains(" m ") && !text.contains(" s"),
        "{text}"
    );
}

/// Each palm follows only `fraction` of its command's motion since the squeeze began (it pushes
/// something that gives way: an object sliding on the table, an arm yielding), never standing
/// still while its command advances. Returns the state the squeeze ended in and the largest lead
/// of a command over its palm along the squeeze seen, m.
fn squeeze_against_a_yielding_load(fraction: f64) -> (ExecutorState, f64, ReasonCode) {
    let model = RobotModel::own().expect("own model");
    let mut rig = Rig::new(ExecutorConfig::default());
    rig.cycle(None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    assert!(rig.run_until(ExecutorState::Squeeze, 3000));
    let start = rig.robot.position_rad;
    let palm = |side: Side, q: &[f64; DOF]| {
        model
            .arm(side)
            .palm_pose(&arm_q(side, q))
            .translation
            .vector
    };
    let mut worst_lead_m: f64 = 0.0;
    for _ in 0..2000 {
        let command = rig.executor.command_rad();
        let (mut state, sense) = rig.robot.state();
        for side in Side::BOTH {
            for index in side.arm() {
                state.position_rad[index] =
                    start[index] + fraction * (command[index] - start[index]);
            }
            let midpoint = 0.5 * (palm(Side::Left, &start) + palm(Side::Right, &start));
            let direction = (midpoint - palm(side, &start)).normalize();
            let lead = (palm(side, command) - palm(side, &state.position_rad)).dot(&direction);
            worst_lead_m = worst_lead_m.max(lead);
        }
        let out = rig.cycle_with(&state, &sense, None, None);
        if out.state != ExecutorState::Squeeze {
            return (out.state, worst_lead_m, rig.executor.fault().code());
        }
    }
    panic!("the squeeze neither ended nor faulted in 2000 cycles");
}

#[test]
fn a_squeeze_against_a_load_that_gives_way_presses_and_stops_instead_of_chasing_it() {
    let config = ExecutorConfig::default();
    // The palms move at 60 % of the commanded 1 mm per cycle: never still by the blocked rule
    // (0.5 mm per cycle), so without the lead limit the command would chase them until the
    // 0.15 m travel ran out (SqueezeOutOfTravel).
    let (ended_in, worst_lead_m, fault) = squeeze_against_a_yielding_load(0.6);
    assert_eq!(
        (ended_in, fault),
        (ExecutorState::FingerClose, ReasonCode::None),
        "worst lead {worst_lead_m:.4} m"
    );
    // The command never ran more than the limit (plus one cycle's step) ahead of its palm.
    let step_m = config.squeeze_speed_mps * config.period_s;
    assert!(
        worst_lead_m <= config.squeeze_max_gap_m + 1.5 * step_m,
        "lead {worst_lead_m:.4} m, limit {} m",
        config.squeeze_max_gap_m
    );
    assert!(
        worst_lead_m >= config.squeeze_min_gap_m,
        "lead {worst_lead_m:.4} m"
    );
}

#[test]
fn squeeze_max_gap_below_min_gap_is_refused() {
    let model = RobotModel::own().expect("own model");
    let config = ExecutorConfig {
        squeeze_min_gap_m: 0.03,
        squeeze_max_gap_m: 0.02,
        ..ExecutorConfig::default()
    };
    let error = bdg_rt::executor::Executor::new(&model, config).expect_err("refused");
    assert!(error.to_string().contains("squeeze_max_gap_m"), "{error}");
}

#[test]
fn stuck_finger_times_out_with_a_clear_reason() {
    let mut rig = Rig::with_object(ExecutorConfig::default(), FakeObject::DEFAULT_BOX);
    rig.robot.stuck_finger = Some(Side::Right.hand().start + 2);
    rig.cycle(None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    assert!(rig.run_until(ExecutorState::Fault, 3000));
    let fault = rig.executor.fault();
    assert_eq!(fault.code(), ReasonCode::StageTimeout);
    assert_eq!(fault.stage(), Some(ExecutorState::FingerClose));
    assert!(fault.to_string().contains("FingerClose ran"), "{fault}");
    assert!(
        fault.to_string().contains(" s, past its timeout"),
        "{fault}"
    );
}

#[test]
fn force_above_the_ceiling_faults() {
    let mut rig = Rig::with_object(ExecutorConfig::default(), FakeObject::DEFAULT_BOX);
    rig.cycle(None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    assert!(rig.run_until(ExecutorState::FingerClose, 3000));
    let (state, mut sense) = rig.robot.state();
    sense.force_n[0][3] = 30.0;
    let out = rig.cycle_with(&state, &sense, None, None);
    assert_eq!(out.state, ExecutorState::Fault);
    assert_eq!(rig.executor.fault().code(), ReasonCode::ForceCeiling);
    assert_eq!(
        rig.executor.fault().joint,
        (Side::Left.hand().start + 3) as u32
    );
}

/// One robot-side disturbance per cycle.
#[derive(Clone, Debug)]
enum Disturbance {
    Fresh,
    Frozen,
    NanPosition(usize),
    Jump(usize, f64),
    Goal(Vec<f64>),
    Rearm,
}

fn disturbance() -> impl Strategy<Value = Disturbance> {
    prop_oneof![
        10 => Just(Disturbance::Fresh),
        2 => Just(Disturbance::Frozen),
        1 => (0..DOF).prop_map(Disturbance::NanPosition),
        1 => ((0..DOF), -5.0f64..5.0).prop_map(|(joint, value)| Disturbance::Jump(joint, value)),
        1 => proptest::collection::vec(-4.0f64..4.0, DOF).prop_map(Disturbance::Goal),
        1 => Just(Disturbance::Rearm),
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn no_command_leaves_the_limits_or_the_step_bound(
        script in proptest::collection::vec(disturbance(), 1..300),
    ) {
        let mut rig = Rig::with_object(ExecutorConfig::default(), FakeObject::DEFAULT_BOX);
        let good_goal = goal();
        let mut seq = 1;
        for (cycle, item) in script.iter().enumerate() {
            let (mut state, sense) = rig.robot.state();
            let mut grasp = None;
            let mut operator = None;
            match item {
                Disturbance::Fresh => {}
                Disturbance::Frozen => {
                    state.header.seq -= 1;
                    rig.robot.seq -= 1;
                }
                Disturbance::NanPosition(joint) => state.position_rad[*joint] = f64::NAN,
                Disturbance::Jump(joint, value) => state.position_rad[*joint] = *value,
                Disturbance::Goal(values) => {
                    let mut goal = [0.0; DOF];
                    goal.copy_from_slice(values);
                    grasp = Some(grasp_set(&goal, seq));
                    seq += 1;
                }
                Disturbance::Rearm => operator = Some(rearm()),
            }
            if cycle == 1 {
                grasp = Some(grasp_set(&good_goal, seq));
                seq += 1;
            }
            // cycle_with asserts the envelope on every command.
            let out = rig.cycle_with(&state, &sense, grasp.as_ref(), operator.as_ref());
            for (index, value) in out.position_rad.iter().enumerate() {
                prop_assert!(*value >= JOINT_LIMITS[index].lower_rad && *value <= JOINT_LIMITS[index].upper_rad);
            }
        }
    }
}
