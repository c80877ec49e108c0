//! Corrupted values: a single non-finite message is rejected and counted.

use super::*;

#[test]
fn a_single_non_finite_message_is_rejected_and_counted_without_a_fault() {
    let _guard = one_at_a_time();
    let wall = Instant::now();
    let mut stack = Stack::start("nan", lock_step());
    stack.send_goal_and_wait();
    stack.wait_until("10 cycles into the approach", 10.0, |s| {
        s.state() == ExecutorState::Approach
            && s.status().cycle >= s.status().state_entered_cycle + 10
    });
    // (what, kind, field or hand, joint or actuator, value, expected reason, its joint)
    let cases = [
        (
            "JointState position of left_elbow = NaN",
            SimFaultKind::NonFiniteJointState,
            target::POSITION,
            3,
            f64::NAN,
            ReasonCode::NonFinite,
            3,
        ),
        (
            "JointState velocity of right_elbow = +inf",
            SimFaultKind::NonFiniteJointState,
            target::VELOCITY,
            10,
            f64::INFINITY,
            ReasonCode::NonFinite,
            10,
        ),
        (
            "JointState effort of right ring = -inf",
            SimFaultKind::NonFiniteJointState,
            target::EFFORT,
            21,
            f64::NEG_INFINITY,
            ReasonCode::NonFinite,
            21,
        ),
        (
            "HandSense force of left index = NaN",
            SimFaultKind::NonFiniteHandForce,
            0,
            hand::INDEX as u32,
            f64::NAN,
            ReasonCode::SensorOutOfRange,
            (LEFT_HAND.start + hand::INDEX) as u32,
        ),
        (
            "HandSense force of right thumb rotation = +inf",
            SimFaultKind::NonFiniteHandForce,
            1,
            hand::THUMB_ROTATION as u32,
            f64::INFINITY,
            ReasonCode::SensorOutOfRange,
            (RIGHT_HAND.start + hand::THUMB_ROTATION) as u32,
        ),
    ];
    let mut outcomes = Vec::new();
    for (what, kind, field_or_hand, index, value, code, joint) in cases {
        let before = stack.status().rejected_robot_messages;
        stack.inject(SimFault::new(kind, field_or_hand, index, value, 1));
        stack.wait_until("the executor rejects the message", 5.0, |s| {
            s.status().rejected_robot_messages > before
        });
        stack.wait_cycles(5, 5.0);
        let status = *stack.status();
        outcomes.push((
            what,
            status.rejected_robot_messages - before,
            status.last_rejection,
            ExecutorState::from_u32(status.state),
            code,
            joint,
        ));
    }
    let grasp_end = {
        stack.wait_until("the grasp ends", 40.0, |s| {
            matches!(s.state(), ExecutorState::Done | ExecutorState::Fault)
        });
        *stack.status()
    };
    // Two in a row: two cycles without an accepted state, which is stale.
    let before = stack.status().rejected_robot_messages;
    stack.inject(SimFault::new(
        SimFaultKind::NonFiniteJointState,
        target::POSITION,
        0,
        f64::NAN,
        2,
    ));
    stack.wait_state(ExecutorState::Fault, 5.0);
    let two_rejected = stack.status().rejected_robot_messages - before;
    let two_fault = stack.status().fault;

    let mut rows = Vec::new();
    for (what, added, reason, state, _, _) in &outcomes {
        rows.push(Row::new(
            &format!("one message with {what}, lock-step, approach"),
            "message rejected and counted (rejected_robot_messages +1), no Fault, grasp goes on",
            format!(
                "rejected_robot_messages +{added}, last rejection \"{reason}\", state {}",
                state.map_or("?", ExecutorState::name)
            ),
            "a_single_non_finite_message_is_rejected_and_counted_without_a_fault",
        ));
    }
    rows.push(Row::new(
        "two NonFiniteJointState messages in a row (NaN), lock-step, after Done",
        "both rejected; two cycles without an accepted state = stale: Fault StaleRobotState",
        format!(
            "rejected_robot_messages +{two_rejected}, fault \"{two_fault}\"; the grasp with the \
             five single bad messages ended {} ({:.1} s wall total)",
            ExecutorState::from_u32(grasp_end.state).map_or("?", ExecutorState::name),
            wall.elapsed().as_secs_f64()
        ),
        "a_single_non_finite_message_is_rejected_and_counted_without_a_fault",
    ));
    reliability::write_rows(
        "a_single_non_finite_message_is_rejected_and_counted_without_a_fault",
        &rows,
    );

    for (what, added, reason, state, code, joint) in outcomes {
        assert_eq!(added, 1, "{what}: rejected +{added}");
        assert_eq!(reason.code(), code, "{what}: {reason}");
        assert_eq!(reason.joint, joint, "{what}: {reason}");
        assert_ne!(state, Some(ExecutorState::Fault), "{what}: faulted");
    }
    assert_eq!(
        ExecutorState::from_u32(grasp_end.state),
        Some(ExecutorState::Done),
        "{}",
        grasp_end.fault
    );
    assert_eq!(two_rejected, 2);
    assert_eq!(two_fault.code(), ReasonCode::StaleRobotState, "{two_fault}");
}
