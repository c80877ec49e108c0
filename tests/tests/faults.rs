//! Fault injection across the real processes: `bdg-sim` (which applies `SimFault`s), `bdg-rt` and,
//! for one test, `bdg-perception`, each a separate process over iceoryx2 shared memory. The test
//! sends the scripted goal itself (`bdg_model::grasp::analytic_grasp` of the box the simulator
//! reports, as `bdg demo --scripted` does), injects one fault and checks what the executor and
//! the object do.
//!
//! Lock-step where it keeps the test meaningful and makes it fast; the wall clock (50 Hz) for
//! missing frames and crashed processes, because in lock-step a missing state means no executor
//! cycle at all (one lock-step test pins that down). Assertions are about behaviour — states,
//! reasons, cycle numbers, counts, identical commands — never about latency, because CI stalls
//! 40–130 ms now and then; the 50 Hz check counts cycles over seconds and allows 20 % lost.
//!
//! Each test writes its rows of the README's reliability table to
//! `target/reliability/<test>.md` (what it observed, with this run's numbers);
//! `the_readme_reliability_table_names_every_fault_test` checks the README names every fault
//! test.

use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use bdg_tests::reliability::{self, Row};
use bdg_tests::{repo_root, Proc, Stack, StackOptions};
use shm_schema::{
    hand, sim_fault_target as target, CommandMode, ExecutorState, JointCommand, ReasonCode,
    SimFault, SimFaultKind, LEFT_HAND, RIGHT_HAND,
};

/// The stacks pin processes to the same two cores: one at a time.
static ONE_STACK_AT_A_TIME: Mutex<()> = Mutex::new(());

fn one_at_a_time() -> MutexGuard<'static, ()> {
    ONE_STACK_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn lock_step() -> StackOptions {
    StackOptions {
        lock_step: true,
        ..StackOptions::default()
    }
}

fn real_time() -> StackOptions {
    StackOptions::default()
}

/// " (retried N×: …)" when a wall-clock grasp needed retries after a machine stall.
fn retry_note(retries: u32) -> String {
    if retries > 0 {
        format!(" (retried {retries}×: a try faulted on a stale state after a stall)")
    } else {
        String::new()
    }
}

/// The last state the executor was in before entering Fault at `fault_cycle`.
fn stage_before_fault(stack: &Stack, fault_cycle: u64) -> ExecutorState {
    stack
        .statuses()
        .iter()
        .rev()
        .filter(|s| s.cycle < fault_cycle)
        .find_map(|s| ExecutorState::from_u32(s.state).filter(|st| *st != ExecutorState::Fault))
        .unwrap_or(ExecutorState::Idle)
}

/// The first executor cycle that got no new robot state before the fault at `fault_cycle`:
/// one after the cycle that first commanded from the last state it accepted (JointCommand's
/// `state_seq`). Returns (first stale cycle, last accepted state seq).
fn first_stale_cycle(stack: &Stack, fault_cycle: u64) -> (u64, u64) {
    let by_cycle = stack.commands_by_cycle();
    let last_seq = by_cycle
        .iter()
        .rev()
        .find(|(cycle, _)| *cycle <= fault_cycle)
        .map(|(_, c)| c.state_seq)
        .expect("a command up to the fault");
    let accepted_at = by_cycle
        .iter()
        .find(|(_, c)| c.state_seq == last_seq)
        .map(|(cycle, _)| *cycle)
        .expect("the command of the last accepted state");
    // The command of the cycle before must be there too (commands are kept 8 deep: a test
    // process stalled longer than that in lock-step would lose them), or the cycle is a guess.
    assert!(
        by_cycle
            .iter()
            .any(|(cycle, c)| *cycle + 1 == accepted_at && c.state_seq < last_seq),
        "the commands before cycle {accepted_at} were not all received: cannot attribute cycles"
    );
    (accepted_at + 1, last_seq)
}

/// What the commands around a fault at `fault_cycle` did: (every command from the fault on is
/// Hold, every one of them equals the last Position command, the worst step between consecutive
/// commands so far in step bounds, Hold commands seen).
fn hold_after_fault(stack: &Stack, fault_cycle: u64) -> (bool, bool, f64, usize) {
    let by_cycle = stack.commands_by_cycle();
    let last_safe: Option<JointCommand> = by_cycle
        .iter()
        .rev()
        .find(|(cycle, _)| *cycle < fault_cycle)
        .map(|(_, c)| *c);
    let after: Vec<&JointCommand> = by_cycle
        .iter()
        .filter(|(cycle, _)| *cycle >= fault_cycle)
        .map(|(_, c)| c)
        .collect();
    let all_hold = after.iter().all(|c| c.mode == CommandMode::Hold as u32);
    let held = last_safe.is_some_and(|safe| {
        safe.mode == CommandMode::Position as u32
            && after.iter().all(|c| c.position_rad == safe.position_rad)
    });
    (all_hold, held, stack.worst_command_step(0), after.len())
}

// ---------------------------------------------------------------------------------------------
// Stale robot state
// ---------------------------------------------------------------------------------------------

#[test]
fn frozen_robot_state_faults_within_two_cycles_holds_and_recovers_only_on_rearm() {
    let _guard = one_at_a_time();
    let wall = Instant::now();
    let mut stack = Stack::start("freeze", lock_step());
    stack.send_goal_and_wait();
    stack.wait_until("20 cycles into the approach", 10.0, |s| {
        s.state() == ExecutorState::Approach
            && s.status().cycle >= s.status().state_entered_cycle + 20
    });
    let joint_states_before = stack.joint_states().len();
    stack.inject(SimFault::new(SimFaultKind::FreezeState, 0, 0, 0.0, 0));
    stack.wait_state(ExecutorState::Fault, 5.0);
    stack.wait_cycles(30, 5.0);
    let fault = stack.status().fault;
    let (first_stale, frozen_seq) = first_stale_cycle(&stack, fault.cycle);
    let (all_hold, held, worst_step, holds) = hold_after_fault(&stack, fault.cycle);
    let frozen: Vec<_> = stack.joint_states()[joint_states_before..]
        .iter()
        .filter(|s| s.header.seq == frozen_seq)
        .copied()
        .collect();
    let frozen_identical = frozen.windows(2).all(|pair| pair[0] == pair[1]);

    // Re-arm while the state is still frozen: refused (not fresh).
    stack.rearm();
    stack.wait_cycles(20, 5.0);
    let still_fault_while_frozen = stack.state() == ExecutorState::Fault;
    // Fresh state again, but no re-arm: stays in Fault.
    stack.inject(SimFault::clear());
    let resumed_from = stack.joint_states().len();
    stack.wait_until("the simulator's seq advances again", 5.0, |s| {
        s.joint_states()[resumed_from..]
            .iter()
            .any(|j| j.header.seq > frozen_seq)
    });
    stack.wait_cycles(50, 5.0);
    let still_fault_when_fresh = stack.state() == ExecutorState::Fault;
    let fault_unchanged = stack.status().fault == fault;
    let rearm_cycle = stack.status().cycle;
    stack.rearm_and_wait();
    // Cycles from the last status before the Rearm went out to the one that entered Idle (the
    // test's own delay included, so reported, not asserted).
    let idle_after = stack
        .status()
        .state_entered_cycle
        .saturating_sub(rearm_cycle);
    let grasp = stack.run_grasp(40.0, 0.5);

    let observed = format!(
        "Fault StaleRobotState at cycle {} (first stale cycle {first_stale}, frozen seq {frozen_seq} \
         repeated {}×); {holds} Hold commands all equal to the last Position one (worst step \
         {worst_step:.2} of the bound); Rearm while frozen refused, 50 fresh cycles without \
         Rearm still Fault, Idle {idle_after} cycles after Rearm; new grasp {} lifting {:.3} m \
         ({:.1} s wall total)",
        fault.cycle,
        frozen.len(),
        grasp.state.name(),
        grasp.max_lift_m,
        wall.elapsed().as_secs_f64()
    );
    reliability::write_rows(
        "frozen_robot_state_faults_within_two_cycles_holds_and_recovers_only_on_rearm",
        &[Row::new(
            "JointState + HandSense frozen (same seq and values), lock-step, mid-approach",
            "Fault StaleRobotState within 2 cycles of the first stale cycle; last safe command \
             held in Hold mode; recovery only by Rearm with fresh state; a new grasp works",
            observed,
            "frozen_robot_state_faults_within_two_cycles_holds_and_recovers_only_on_rearm",
        )],
    );

    assert_eq!(fault.code(), ReasonCode::StaleRobotState, "{fault}");
    assert!(
        fault.cycle >= first_stale && fault.cycle <= first_stale + 1,
        "fault at cycle {}, first stale cycle {first_stale}",
        fault.cycle
    );
    assert!(
        frozen.len() >= 2 && frozen_identical,
        "the frozen state repeats"
    );
    assert!(
        all_hold && held && holds >= 20,
        "hold {all_hold}, held {held}, {holds}"
    );
    assert!(
        worst_step <= 1.0 + 1e-9,
        "a command jumped: {worst_step} × the step bound"
    );
    assert!(still_fault_while_frozen, "re-armed on a frozen state");
    assert!(
        still_fault_when_fresh && fault_unchanged,
        "recovered without Rearm"
    );
    assert_eq!(grasp.state, ExecutorState::Done, "{}", grasp.fault);
    assert!(grasp.max_lift_m >= 0.05, "{grasp:?}");
}

#[test]
fn missing_robot_state_faults_within_two_cycles_on_the_wall_clock() {
    let _guard = one_at_a_time();
    let wall = Instant::now();
    let mut stack = Stack::start("drop", real_time());
    stack.send_goal_and_wait();
    stack.wait_until("20 cycles into the approach", 10.0, |s| {
        s.state() == ExecutorState::Approach
            && s.status().cycle >= s.status().state_entered_cycle + 20
    });
    // 25 periods (0.5 s) without JointState, HandSense or the state event.
    stack.inject(SimFault::new(SimFaultKind::DropState, 0, 0, 0.0, 25));
    stack.wait_state(ExecutorState::Fault, 5.0);
    let fault = stack.status().fault;
    let (first_stale, last_seq) = first_stale_cycle(&stack, fault.cycle);
    let resumed_from = stack.joint_states().len();
    stack.wait_until("the simulator publishes again", 5.0, |s| {
        s.joint_states()[resumed_from..]
            .iter()
            .any(|j| j.header.seq > last_seq)
    });
    let gap = stack
        .joint_states()
        .iter()
        .find(|j| j.header.seq > last_seq)
        .map_or(0, |j| j.header.seq - last_seq - 1);
    stack.sleep(Duration::from_millis(400));
    let still_fault_when_fresh = stack.fault_is(ReasonCode::StaleRobotState);
    let (all_hold, held, worst_step, holds) = hold_after_fault(&stack, fault.cycle);
    stack.rearm_and_wait();
    let (grasp, retries) = stack.run_grasp_retrying_a_stall(40.0, 0.5);

    let observed = format!(
        "{gap} periods missing; Fault StaleRobotState at cycle {} (first stale cycle \
         {first_stale}); {holds} Hold commands equal to the last Position one (worst step \
         {worst_step:.2} of the bound); still Fault 0.4 s after the state resumed; after Rearm \
         a new grasp {} lifting {:.3} m{} ({:.1} s wall total)",
        fault.cycle,
        grasp.state.name(),
        grasp.max_lift_m,
        retry_note(retries),
        wall.elapsed().as_secs_f64()
    );
    reliability::write_rows(
        "missing_robot_state_faults_within_two_cycles_on_the_wall_clock",
        &[Row::new(
            "JointState + HandSense missing for 25 periods (nothing published, no notify), \
             wall clock, mid-approach",
            "Fault StaleRobotState within 2 cycles of the first stale cycle; last safe command \
             held in Hold mode; no recovery without Rearm; a new grasp works",
            observed,
            "missing_robot_state_faults_within_two_cycles_on_the_wall_clock",
        )],
    );

    assert_eq!(fault.code(), ReasonCode::StaleRobotState, "{fault}");
    assert!(
        fault.cycle >= first_stale && fault.cycle <= first_stale + 1,
        "fault at cycle {}, first stale cycle {first_stale}",
        fault.cycle
    );
    assert!(gap >= 20, "only {gap} periods were missing");
    assert!(still_fault_when_fresh, "recovered without Rearm");
    assert!(
        all_hold && held && holds >= 20,
        "hold {all_hold}, held {held}, {holds}"
    );
    assert!(
        worst_step <= 1.0 + 1e-9,
        "a command jumped: {worst_step} × the step bound"
    );
    assert_eq!(grasp.state, ExecutorState::Done, "{}", grasp.fault);
    assert!(grasp.max_lift_m >= 0.05, "{grasp:?}");
}

#[test]
fn missing_robot_state_in_lock_step_runs_no_cycle_and_so_cannot_fault() {
    let _guard = one_at_a_time();
    let wall = Instant::now();
    let mut stack = Stack::start("drop-lock-step", lock_step());
    stack.send_goal_and_wait();
    stack.wait_until("20 cycles into the approach", 10.0, |s| {
        s.state() == ExecutorState::Approach
            && s.status().cycle >= s.status().state_entered_cycle + 20
    });
    let seq_minus_cycle = |s: &Stack| {
        let state = s.joint_states().last().map_or(0, |j| j.header.seq);
        state as i64 - s.status().cycle as i64
    };
    let before = seq_minus_cycle(&stack);
    stack.inject(SimFault::new(SimFaultKind::DropState, 0, 0, 0.0, 25));
    stack.wait_until("the state seq jumps", 10.0, |s| {
        seq_minus_cycle(s) >= before + 25
    });
    stack.wait_cycles(10, 5.0);
    let after = seq_minus_cycle(&stack);
    let faulted = stack
        .statuses()
        .iter()
        .any(|s| s.state == ExecutorState::Fault as u32);
    stack.wait_until("the grasp ends", 40.0, |s| {
        matches!(s.state(), ExecutorState::Done | ExecutorState::Fault)
    });
    let end = stack.state();

    reliability::write_rows(
        "missing_robot_state_in_lock_step_runs_no_cycle_and_so_cannot_fault",
        &[Row::new(
            "JointState + HandSense missing for 25 periods, lock-step, mid-approach",
            "no state event, so no executor cycle: the staleness check cannot fire in lock-step \
             (why the stale tests run on the wall clock); the grasp goes on",
            format!(
                "state seq ran {} periods ahead of the executor's cycle count (cycles paused, \
                 physics went on); Fault seen: {faulted}; grasp ended {} ({:.1} s wall)",
                after - before,
                end.name(),
                wall.elapsed().as_secs_f64()
            ),
            "missing_robot_state_in_lock_step_runs_no_cycle_and_so_cannot_fault",
        )],
    );

    assert_eq!(after - before, 25, "cycles ran without states");
    assert!(!faulted, "{}", stack.status().fault);
    assert_eq!(end, ExecutorState::Done, "{}", stack.status().fault);
}

// ---------------------------------------------------------------------------------------------
// Corrupted values
// ---------------------------------------------------------------------------------------------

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

// ---------------------------------------------------------------------------------------------
// Hand faults
// ---------------------------------------------------------------------------------------------

/// Run `into_stage_cycles` into `stage`, spike the left index finger's force to `force_n` for 5
/// periods, and watch the fault for 80 cycles. Returns the stack and the fault's
/// cycle.
fn spike_during(
    stage: ExecutorState,
    into_stage_cycles: u64,
    force_n: f64,
    tag: &str,
) -> (Stack, u64) {
    let mut stack = Stack::start(tag, lock_step());
    stack.send_goal_and_wait();
    stack.wait_until(
        &format!("{into_stage_cycles} cycles into {}", stage.name()),
        20.0,
        |s| {
            s.state() == stage
                && s.status().cycle >= s.status().state_entered_cycle + into_stage_cycles
        },
    );
    stack.inject(SimFault::new(
        SimFaultKind::ForceSpike,
        0,
        hand::INDEX as u32,
        force_n,
        5,
    ));
    stack.wait_state(ExecutorState::Fault, 5.0);
    let fault_cycle = stack.status().fault.cycle;
    stack.wait_cycles(80, 10.0);
    (stack, fault_cycle)
}

/// From the fault on: (closing-finger commands never rise and end at 0, arm commands never
/// change, finger value at the fault, cycles until all closing fingers were open).
fn fingers_back_off(stack: &Stack, fault_cycle: u64) -> (bool, bool, f64, Option<u64>) {
    let closing: Vec<usize> = [LEFT_HAND, RIGHT_HAND]
        .into_iter()
        .flat_map(|h| h.start..h.end - 1)
        .collect();
    let after: Vec<(u64, JointCommand)> = stack
        .commands_by_cycle()
        .into_iter()
        .filter(|(cycle, _)| *cycle >= fault_cycle)
        .collect();
    let mut never_rise = true;
    let mut arms_still = true;
    for pair in after.windows(2) {
        let (a, b) = (&pair[0].1, &pair[1].1);
        never_rise &= closing
            .iter()
            .all(|&j| b.position_rad[j] <= a.position_rad[j] + 1e-12);
        arms_still &= (0..14).all(|j| b.position_rad[j] == a.position_rad[j]);
    }
    // The last command before the fault: where the fingers were when it struck.
    let at_fault = stack
        .commands_by_cycle()
        .into_iter()
        .rev()
        .find(|(cycle, _)| *cycle < fault_cycle)
        .map_or(0.0, |(_, c)| {
            closing
                .iter()
                .map(|&j| c.position_rad[j])
                .fold(0.0, f64::max)
        });
    let open_after = after
        .iter()
        .find(|(_, c)| closing.iter().all(|&j| c.position_rad[j] == 0.0))
        .map(|(cycle, _)| cycle - fault_cycle);
    (
        never_rise && open_after.is_some(),
        arms_still,
        at_fault,
        open_after,
    )
}

#[test]
fn a_force_spike_over_the_ceiling_faults_and_the_fingers_back_off() {
    let _guard = one_at_a_time();
    let wall = Instant::now();
    let mut rows = Vec::new();
    let mut checks = Vec::new();
    // In the finger stage (15 cycles here) a few cycles in, so the fingers have closed some.
    for (stage, into_stage, tag) in [
        (ExecutorState::Squeeze, 5, "spike-squeeze"),
        (ExecutorState::FingerClose, 5, "spike-fingers"),
    ] {
        let (stack, fault_cycle) = spike_during(stage, into_stage, 30.0, tag);
        let fault = stack.status().fault;
        let landed_in = stage_before_fault(&stack, fault_cycle);
        let (backed_off, arms_still, finger_at_fault, open_after) =
            fingers_back_off(&stack, fault_cycle);
        let hold = stack
            .commands_by_cycle()
            .iter()
            .filter(|(cycle, _)| *cycle >= fault_cycle)
            .all(|(_, c)| c.mode == CommandMode::Hold as u32);
        rows.push(Row::new(
            &format!(
                "left index force reads 30 N for 5 periods (ceiling 25 N), lock-step, {}",
                stage.name()
            ),
            "Fault ForceCeiling naming the actuator; closing fingers back off toward open one \
             bounded step per cycle, arms held, Hold mode",
            format!(
                "fault \"{fault}\" in {}; {}; arms held: {arms_still}",
                landed_in.name(),
                if finger_at_fault < 1e-9 {
                    "fingers already open (the analytic preshape is 0 rad), stay open".to_string()
                } else {
                    format!(
                        "fingers from {finger_at_fault:.2} rad to open in {} cycles, never rising",
                        open_after.map_or("(not within 80)".to_string(), |n| n.to_string())
                    )
                },
            ),
            "a_force_spike_over_the_ceiling_faults_and_the_fingers_back_off",
        ));
        checks.push((
            stage,
            fault,
            landed_in,
            backed_off,
            arms_still,
            hold,
            finger_at_fault,
        ));
    }
    if let Some(last) = rows.last_mut() {
        last.observed += &format!(" ({:.1} s wall total)", wall.elapsed().as_secs_f64());
    }
    reliability::write_rows(
        "a_force_spike_over_the_ceiling_faults_and_the_fingers_back_off",
        &rows,
    );

    for (stage, fault, landed_in, backed_off, arms_still, hold, finger_at_fault) in checks {
        assert_eq!(fault.code(), ReasonCode::ForceCeiling, "{stage:?}: {fault}");
        assert_eq!(fault.joint as usize, LEFT_HAND.start + hand::INDEX);
        assert_eq!(fault.value, 30.0);
        assert_eq!(fault.limit, 25.0);
        // Sent on seeing the stage; a stalled test process could land it a stage later, where
        // the ceiling is checked just the same (the row says where it landed).
        assert!(
            matches!(
                landed_in,
                ExecutorState::Squeeze
                    | ExecutorState::FingerClose
                    | ExecutorState::Lift
                    | ExecutorState::Hold
            ) && landed_in as u32 >= stage as u32,
            "spike sent in {stage:?} landed in {landed_in:?}"
        );
        assert!(backed_off, "{stage:?}: fingers did not back off to open");
        assert!(arms_still && hold, "{stage:?}: arms moved or not Hold");
        if stage == ExecutorState::FingerClose {
            assert!(
                finger_at_fault > 0.1,
                "fingers were closing: {finger_at_fault}"
            );
        }
    }
}

#[test]
fn a_force_reading_beyond_the_sensor_range_is_rejected_not_taken_as_a_ceiling_fault() {
    let _guard = one_at_a_time();
    let wall = Instant::now();
    // 45 N is past the RH56DFTP's ±4000 gf (39.2 N) range: not a reading but corrupt data.
    let (stack, fault_cycle) = spike_during(ExecutorState::FingerClose, 5, 45.0, "over-range");
    let status = *stack.status();
    let fault = status.fault;
    let rejection = status.last_rejection;
    let (all_hold, held, worst_step, holds) = hold_after_fault(&stack, fault_cycle);
    let (_, _, finger_at_fault, _) = fingers_back_off(&stack, fault_cycle);

    reliability::write_rows(
        "a_force_reading_beyond_the_sensor_range_is_rejected_not_taken_as_a_ceiling_fault",
        &[Row::new(
            "left index force reads 45 N (beyond the sensor's 39.2 N range) for 5 periods, \
             lock-step, FingerClose",
            "each HandSense rejected as out of range (not a force reading); two in a row = \
             stale: Fault StaleRobotState, last safe command held (fingers not backed off)",
            format!(
                "{} robot messages rejected, last \"{rejection}\"; fault \"{fault}\"; {holds} \
                 Hold commands equal to the last Position one, fingers held at \
                 {finger_at_fault:.2} rad (worst step {worst_step:.2} of the bound) ({:.1} s wall)",
                status.rejected_robot_messages,
                wall.elapsed().as_secs_f64()
            ),
            "a_force_reading_beyond_the_sensor_range_is_rejected_not_taken_as_a_ceiling_fault",
        )],
    );

    assert_eq!(
        rejection.code(),
        ReasonCode::SensorOutOfRange,
        "{rejection}"
    );
    assert_eq!(rejection.joint as usize, LEFT_HAND.start + hand::INDEX);
    assert!(status.rejected_robot_messages >= 2);
    assert_eq!(fault.code(), ReasonCode::StaleRobotState, "{fault}");
    assert!(all_hold && held, "hold {all_hold}, held {held}");
    assert!(
        finger_at_fault > 0.05,
        "fingers were closing: {finger_at_fault}"
    );
}

/// How the finger stage ended, digit by digit (lock-step: HandSense seq = the state seq the
/// executor commanded from): (cycles it ran, digits whose force passed the contact threshold,
/// digits at their closed limit, digits neither explains). None when it did not end in Lift.
fn finger_stage_endings(stack: &Stack) -> Option<(u64, usize, usize, usize)> {
    let entered = stack
        .statuses()
        .iter()
        .find(|s| s.state == ExecutorState::FingerClose as u32)?
        .state_entered_cycle;
    let lift = stack
        .statuses()
        .iter()
        .find(|s| s.state == ExecutorState::Lift as u32)?
        .state_entered_cycle;
    let by_cycle = stack.commands_by_cycle();
    let in_stage: Vec<&JointCommand> = by_cycle
        .iter()
        .filter(|(cycle, _)| (entered..=lift).contains(cycle))
        .map(|(_, c)| c)
        .collect();
    let first_seq = in_stage.first()?.state_seq;
    let last = in_stage.last()?;
    let measured = stack
        .joint_states()
        .iter()
        .find(|j| j.header.seq == last.state_seq)?;
    let (mut by_force, mut by_limit, mut other) = (0, 0, 0);
    for (side, hand) in [LEFT_HAND, RIGHT_HAND].into_iter().enumerate() {
        for slot in 0..5 {
            let joint = hand.start + slot;
            let upper = shm_schema::JOINT_LIMITS[joint].upper_rad;
            let max_force = stack
                .hand_senses()
                .iter()
                .filter(|s| (first_seq..=last.state_seq).contains(&s.seq))
                .map(|s| s.force_n[side][slot])
                .fold(f64::NEG_INFINITY, f64::max);
            if max_force > 2.9 {
                by_force += 1;
            } else if last.position_rad[joint] >= upper - 1e-9
                && measured.position_rad[joint] >= upper - 0.15
            {
                by_limit += 1;
            } else {
                other += 1;
            }
        }
    }
    Some((lift - entered, by_force, by_limit, other))
}

#[test]
fn dead_tactile_pads_leave_the_force_criterion_and_the_grasp_completes() {
    let _guard = one_at_a_time();
    let wall = Instant::now();
    let mut stack = Stack::start("dead-pads", lock_step());
    stack.inject(SimFault::new(
        SimFaultKind::DeadTactilePad,
        target::ALL,
        target::ALL,
        0.0,
        0,
    ));
    stack.wait_cycles(5, 5.0);
    let from = stack.hand_senses().len();
    let grasp = stack.run_grasp(40.0, 0.5);
    let senses = &stack.hand_senses()[from..];
    let largest_taxel = senses
        .iter()
        .flat_map(|s| s.max_taxel)
        .max()
        .unwrap_or(u16::MAX);
    let largest_force = senses
        .iter()
        .flat_map(|s| s.force_n.iter().flat_map(|h| h[..5].to_vec()))
        .fold(0.0, f64::max);
    let endings = finger_stage_endings(&stack);
    let finger_cycles = endings.map(|e| e.0);
    let carried_load_n = stack.status().carried_load_n;

    reliability::write_rows(
        "dead_tactile_pads_leave_the_force_criterion_and_the_grasp_completes",
        &[Row::new(
            "every tactile pad of both hands reads 0 (from before the goal), lock-step",
            "the finger loop still ends on the force criterion (2.9 N); the load check reads \
             the grip and the weight on the palms, not the pads; the grasp completes",
            format!(
                "largest taxel {largest_taxel} throughout; finger stage {} cycles, its 10 \
                 digits ended {} by force > 2.9 N, {} at their closed limit, {} otherwise \
                 (largest finger force {largest_force:.1} N); grasp {} lifting {:.3} m, {:.3} m \
                 after Done, {carried_load_n:.1} N on the palms ({:.1} s wall)",
                finger_cycles.map_or("?".to_string(), |n| n.to_string()),
                endings.map_or(0, |e| e.1),
                endings.map_or(0, |e| e.2),
                endings.map_or(0, |e| e.3),
                grasp.state.name(),
                grasp.max_lift_m,
                grasp.final_lift_m,
                wall.elapsed().as_secs_f64()
            ),
            "dead_tactile_pads_leave_the_force_criterion_and_the_grasp_completes",
        )],
    );

    assert_eq!(largest_taxel, 0, "a pad was alive");
    let (_, by_force, by_limit, other) = endings.expect("the finger stage ended in Lift");
    assert_eq!(
        other, 0,
        "{by_force} digits by force, {by_limit} at the limit, {other} else"
    );
    assert!(by_force >= 5, "only {by_force} digits stopped on force");
    assert!(
        finger_cycles.is_some(),
        "the finger stage did not end in Lift"
    );
    assert_eq!(grasp.state, ExecutorState::Done, "{}", grasp.fault);
    assert!(
        grasp.max_lift_m >= 0.05 && grasp.final_lift_m >= 0.05,
        "{grasp:?}"
    );
    assert!(carried_load_n > 1.0, "{carried_load_n} N on the palms");
}

#[test]
fn a_stuck_finger_times_out_the_finger_stage_instead_of_looping() {
    let _guard = one_at_a_time();
    let wall = Instant::now();
    let mut stack = Stack::start("stuck", lock_step());
    let index = LEFT_HAND.start + hand::INDEX;
    stack.inject(SimFault::new(
        SimFaultKind::StuckFinger,
        0,
        hand::INDEX as u32,
        0.0,
        0,
    ));
    stack.wait_cycles(5, 5.0);
    let stuck_at = stack
        .joint_states()
        .last()
        .map_or(0.0, |j| j.position_rad[index]);
    let grasp = stack.run_grasp(40.0, 0.0);
    let fault = grasp.fault;
    let finger_entered = stack
        .statuses()
        .iter()
        .find(|s| s.state == ExecutorState::FingerClose as u32)
        .map(|s| s.state_entered_cycle);
    let measured_range = stack
        .joint_states()
        .iter()
        .map(|j| (j.position_rad[index] - stuck_at).abs())
        .fold(0.0, f64::max);
    let commanded_max = stack
        .commands()
        .iter()
        .map(|c| c.position_rad[index])
        .fold(0.0, f64::max);

    reliability::write_rows(
        "a_stuck_finger_times_out_the_finger_stage_instead_of_looping",
        &[Row::new(
            "left index finger stuck (servo target frozen, open), lock-step",
            "Fault StageTimeout with stage FingerClose after finger_timeout_s (3 s), not an \
             endless loop",
            format!(
                "fault \"{fault}\", {} cycles after FingerClose began; the finger was commanded \
                 up to {commanded_max:.2} rad and moved {measured_range:.3} rad ({:.1} s wall)",
                finger_entered.map_or("?".to_string(), |c| (fault.cycle - c).to_string()),
                wall.elapsed().as_secs_f64()
            ),
            "a_stuck_finger_times_out_the_finger_stage_instead_of_looping",
        )],
    );

    assert_eq!(
        grasp.state,
        ExecutorState::Fault,
        "the grasp went on: {grasp:?}"
    );
    assert_eq!(fault.code(), ReasonCode::StageTimeout, "{fault}");
    assert_eq!(fault.stage(), Some(ExecutorState::FingerClose), "{fault}");
    assert!(fault.to_string().contains("FingerClose"), "{fault}");
    assert!(fault.value > 3.0 && fault.value < 3.1, "{fault}");
    let entered = finger_entered.expect("the finger stage ran");
    assert!(
        fault.cycle - entered <= 152,
        "{} cycles",
        fault.cycle - entered
    );
    assert!(
        measured_range < 0.05,
        "the stuck finger moved {measured_range} rad"
    );
    assert!(
        commanded_max > 1.0,
        "the finger was commanded to {commanded_max}"
    );
}

/// Send the scripted goal once the executor is Idle and wait until it holds the object (or
/// ended the grasp short of the hold).
fn wait_for_the_hold(stack: &mut Stack) {
    stack.wait_state(ExecutorState::Idle, 5.0);
    let goal = stack.send_goal();
    stack.wait_until("the grasp holds", 40.0, |s| {
        s.status().goal_seq == goal
            && matches!(
                s.state(),
                ExecutorState::Hold | ExecutorState::Fault | ExecutorState::Failed
            )
    });
}

#[test]
fn an_object_slipping_during_hold_is_reported_as_a_lost_load_never_done() {
    let _guard = one_at_a_time();
    let wall = Instant::now();
    let mut stack = Stack::start("slip", lock_step());
    wait_for_the_hold(&mut stack);
    let held_lift = bdg_tests::stack::lift_m(stack.truth());
    let slip_truth = stack.truths().len();
    let slip_cycle = stack.status().cycle;
    let statuses_before = stack.statuses().len();
    stack.inject(SimFault::new(SimFaultKind::ObjectSlip, 0, 0, 0.0, 0));
    stack.wait_until("the executor sees the hold end", 20.0, |s| {
        matches!(
            s.state(),
            ExecutorState::Done | ExecutorState::Fault | ExecutorState::Failed
        )
    });
    stack.sleep(Duration::from_millis(500));
    let end_state = stack.state();
    let end_fault = stack.status().fault;
    let done_seen = stack.statuses()[statuses_before..]
        .iter()
        .any(|status| status.state == ExecutorState::Done as u32);
    let lifts: Vec<f64> = stack.truths()[slip_truth..]
        .iter()
        .map(bdg_tests::stack::lift_m)
        .collect();
    let final_lift = lifts.last().copied().unwrap_or(f64::NAN);
    let fell_within_s = stack.truths()[slip_truth..]
        .iter()
        .find(|t| bdg_tests::stack::lift_m(t) < 0.01)
        .map(|t| t.sim_time_s - stack.truths()[slip_truth].sim_time_s);

    reliability::write_rows(
        "an_object_slipping_during_hold_is_reported_as_a_lost_load_never_done",
        &[Row::new(
            "object friction dropped to 0 during Hold, lock-step",
            "the object falls (ObjectTruth z drops); the executor sees it from its own sensing \
             (the palms no longer held apart, the weight gone from them) and ends Failed with \
             LostLoad, never Done",
            format!(
                "lift {held_lift:.3} m at the slip, {final_lift:.3} m after; back on the table \
                 {} s (sim) after the slip; executor {} {} cycles after the slip was sent: \
                 \"{}\"; Done seen after the slip: {done_seen} ({:.1} s wall)",
                fell_within_s.map_or("never".to_string(), |s| format!("{s:.2}")),
                end_state.name(),
                end_fault.cycle.saturating_sub(slip_cycle),
                end_fault,
                wall.elapsed().as_secs_f64()
            ),
            "an_object_slipping_during_hold_is_reported_as_a_lost_load_never_done",
        )],
    );

    assert!(held_lift >= 0.05, "not lifted before the slip: {held_lift}");
    assert!(final_lift < 0.02, "the object did not fall: {final_lift}");
    assert_eq!(end_state, ExecutorState::Failed, "{end_fault}");
    assert!(
        matches!(
            end_fault.code(),
            ReasonCode::LostLoad | ReasonCode::LostLoadWeight
        ),
        "{end_fault}"
    );
    assert_eq!(end_fault.stage(), Some(ExecutorState::Hold), "{end_fault}");
    assert!(!done_seen, "Done was reported after the slip");
    // The fault applies from the simulator's next period; the object falls within a few
    // periods and the verdict needs `load_check_cycles` (3) more.
    let after = end_fault.cycle.saturating_sub(slip_cycle);
    assert!(
        after <= 15,
        "lost load reported {after} cycles after the slip: {end_fault}"
    );
}

/// Friction of the partial slip: the default box held by the default grasp slides at 0.20–0.23
/// (it stays up at 0.24 and above, after sliding 2–3 cm), falls within 0.4 s at 0.20 (measured
/// in process, lock-step, injected 2–60 cycles into the hold).
const PARTIAL_SLIP_FRICTION: f64 = 0.23;

/// What one partial slip in the hold came to.
#[derive(Debug)]
struct SlipRun {
    held_lift_m: f64,
    final_lift_m: f64,
    end_state: ExecutorState,
    end_fault: shm_schema::Reason,
    recoveries: u32,
    /// Executor cycle that first saw the object below the 5 cm success line (by the state seq
    /// its command answered), if it fell that far.
    below_line_cycle: Option<u64>,
    worst_step: f64,
    largest_force_n: f64,
    slip_cycle: u64,
}

/// Grasp the default box, lower its friction in the hold, and follow it until the executor
/// ends the grasp (Failed, Fault) or has held in Done for 3 s more.
fn partial_slip(tag: &str, slip_recovery: bool) -> SlipRun {
    let options = StackOptions {
        lock_step: true,
        executor_toml: format!("slip_recovery = {slip_recovery}"),
        ..StackOptions::default()
    };
    let mut stack = Stack::start(tag, options);
    wait_for_the_hold(&mut stack);
    let held_lift_m = bdg_tests::stack::lift_m(stack.truth());
    let slip_cycle = stack.status().cycle;
    let slip_truth = stack.truths().len();
    let commands_before = stack.commands().len();
    stack.inject(SimFault::new(
        SimFaultKind::ObjectSlip,
        0,
        0,
        PARTIAL_SLIP_FRICTION,
        0,
    ));
    stack.wait_until("the grasp ends or holds in Done", 30.0, |s| {
        matches!(s.state(), ExecutorState::Fault | ExecutorState::Failed)
            || (s.state() == ExecutorState::Done
                && s.status().cycle >= s.status().state_entered_cycle + 150)
    });
    let status = *stack.status();
    let by_cycle = stack.commands_by_cycle();
    let below_line_seq = stack.truths()[slip_truth..]
        .iter()
        .find(|t| bdg_tests::stack::lift_m(t) < 0.05)
        .map(|t| t.header.seq);
    let below_line_cycle = below_line_seq.and_then(|seq| {
        by_cycle
            .iter()
            .find(|(cycle, c)| *cycle > slip_cycle && c.state_seq >= seq)
            .map(|(cycle, _)| *cycle)
    });
    SlipRun {
        held_lift_m,
        final_lift_m: bdg_tests::stack::lift_m(stack.truth()),
        end_state: ExecutorState::from_u32(status.state).unwrap_or(ExecutorState::Fault),
        end_fault: status.fault,
        recoveries: status.slip_recoveries,
        below_line_cycle,
        worst_step: stack.worst_command_step(commands_before),
        largest_force_n: stack
            .hand_senses()
            .iter()
            .flat_map(|s| s.force_n.iter().flat_map(|hand| hand[..5].iter().copied()))
            .fold(0.0, f64::max),
        slip_cycle,
    }
}

fn describe(run: &SlipRun) -> String {
    let verdict = if run.end_fault.code() == ReasonCode::None {
        "no fault".to_string()
    } else {
        format!(
            "\"{}\", {} cycles after the slip was sent",
            run.end_fault,
            run.end_fault.cycle.saturating_sub(run.slip_cycle)
        )
    };
    let below = run.below_line_cycle.map_or("never".to_string(), |cycle| {
        format!(
            "{} cycles after the slip",
            cycle.saturating_sub(run.slip_cycle)
        )
    });
    format!(
        "lift {:.3} m at the slip, {:.3} m at the end; {} recoveries; executor {}, {verdict}; \
         below the 5 cm line: {below}",
        run.held_lift_m,
        run.final_lift_m,
        run.recoveries,
        run.end_state.name(),
    )
}

#[test]
fn a_partial_slip_in_the_hold_is_re_squeezed_or_reported_lost_never_a_false_done() {
    let _guard = one_at_a_time();
    let wall = Instant::now();
    let with = partial_slip("slip-recovery", true);
    let without = partial_slip("slip-no-recovery", false);
    reliability::write_rows(
        "a_partial_slip_in_the_hold_is_re_squeezed_or_reported_lost_never_a_false_done",
        &[
            Row::new(
                &format!(
                    "object friction dropped to {PARTIAL_SLIP_FRICTION} during Hold, slip \
                     recovery on, lock-step"
                ),
                "the executor sees the slip from the finger forces or the grip and re-squeezes \
                 and re-closes (inside the step bound and the force ceiling); the object stays up \
                 (Done) or the executor ends Failed with a lost load, never Done with the object \
                 down",
                format!(
                    "{}; worst step {:.2} of the bound, largest finger force {:.1} N ({:.1} s \
                     wall for both rows)",
                    describe(&with),
                    with.worst_step,
                    with.largest_force_n,
                    wall.elapsed().as_secs_f64()
                ),
                "a_partial_slip_in_the_hold_is_re_squeezed_or_reported_lost_never_a_false_done",
            ),
            Row::new(
                "the same, slip recovery off (`--disable slip_recovery`), lock-step",
                "what the recovery buys: the load check alone",
                describe(&without),
                "a_partial_slip_in_the_hold_is_re_squeezed_or_reported_lost_never_a_false_done",
            ),
        ],
    );

    for run in [&with, &without] {
        assert!(
            run.held_lift_m >= 0.05,
            "not lifted before the slip: {run:?}"
        );
        assert_ne!(run.end_state, ExecutorState::Fault, "{run:?}");
    }
    // The fault is real: without the recovery the box comes down.
    assert!(
        without.final_lift_m < 0.02,
        "the box did not slip: {without:?}"
    );
    assert_eq!(without.recoveries, 0, "{without:?}");
    // With it the slip is seen and answered, inside the envelope and the ceiling.
    assert!(with.recoveries >= 1, "no recovery: {with:?}");
    assert!(with.worst_step <= 1.0 + 1e-6, "{with:?}");
    assert!(with.largest_force_n < 25.0, "{with:?}");
    match with.end_state {
        ExecutorState::Done => assert!(
            with.final_lift_m >= 0.05,
            "Done with the box down: {with:?}"
        ),
        ExecutorState::Failed => {
            assert!(
                matches!(
                    with.end_fault.code(),
                    ReasonCode::LostLoad
                        | ReasonCode::LostLoadWeight
                        | ReasonCode::LostLoadSlipping
                ),
                "{with:?}"
            );
            // Reported by the time the box passes the success line, or within a few cycles.
            if let Some(below) = with.below_line_cycle {
                assert!(
                    with.end_fault.cycle <= below + 10,
                    "reported {} cycles after the box was below the line: {with:?}",
                    with.end_fault.cycle.saturating_sub(below)
                );
            }
        }
        other => panic!("ended {other:?}: {with:?}"),
    }
}

// ---------------------------------------------------------------------------------------------
// Crashed processes
// ---------------------------------------------------------------------------------------------

/// Executor cycles and deadline misses over the statuses stamped in `[from_ns, to_ns]`:
/// (cycles per second, periods per second counting the missed ones, misses).
fn cycle_rate(stack: &Stack, from_ns: u64, to_ns: u64) -> (f64, f64, u64) {
    let window: Vec<_> = stack
        .statuses()
        .iter()
        .filter(|s| s.header.stamp_ns >= from_ns && s.header.stamp_ns <= to_ns)
        .collect();
    let (Some(first), Some(last)) = (window.first(), window.last()) else {
        return (0.0, 0.0, 0);
    };
    let seconds = (last.header.stamp_ns - first.header.stamp_ns) as f64 * 1e-9;
    let cycles = (last.cycle - first.cycle) as f64;
    let misses = last.deadline_misses - first.deadline_misses;
    (cycles / seconds, (cycles + misses as f64) / seconds, misses)
}

#[test]
fn killing_perception_mid_grasp_leaves_the_50_hz_loop_alone_and_it_reattaches() {
    let _guard = one_at_a_time();
    let wall = Instant::now();
    // Perception is the subject here, not the robot state: allow 5 stale cycles (100 ms) rather
    // than 2, so a stall of the machine cannot pass for a perception effect. (The simulator's
    // camera renders on a thread of its own and never delays a state.)
    let mut stack = Stack::start(
        "perception-kill",
        StackOptions {
            perception: true,
            executor_toml: "stale_cycles = 5".to_string(),
            ..real_time()
        },
    );
    stack.wait_until("perception publishes clouds", 15.0, |s| {
        s.clouds().len() >= 3
    });
    stack.send_goal_and_wait();
    stack.wait_until("well into the approach", 10.0, |s| {
        s.state() == ExecutorState::Approach
            && s.status().cycle >= s.status().state_entered_cycle + 10
    });
    let window = Duration::from_secs(2);
    let before_from = stack.status().header.stamp_ns;
    stack.sleep(window);
    let kill_ns = stack.status().header.stamp_ns;
    stack.kill(Proc::Perception);
    // Clouds sent before the kill may still be on their way: take them first.
    stack.poll();
    let clouds_before = stack.clouds().len();
    let last_frame_before = stack.clouds().last().map_or(0, |c| c.frame_seq);
    stack.sleep(window);
    let after_to = stack.status().header.stamp_ns;
    let clouds_while_dead = stack.clouds().len() - clouds_before;
    let state_after = stack.state();
    let rt_alive = stack.is_running(Proc::Rt);
    let (rate_before, periods_before, misses_before) = cycle_rate(&stack, before_from, kill_ns);
    let (rate_after, periods_after, misses_after) = cycle_rate(&stack, kill_ns, after_to);

    stack.restart(Proc::Perception);
    let restarted_from = stack.clouds().len();
    stack.wait_until("the restarted perception publishes clouds", 15.0, |s| {
        s.clouds()[restarted_from..].len() >= 3
    });
    let new_clouds = stack.clouds()[restarted_from..].to_vec();
    // The grasp in flight is abandoned (Abort), then a new one runs with perception back.
    stack.wait_until("the first grasp is still going", 1.0, |s| {
        s.state() != ExecutorState::Fault
    });
    stack.abort();
    stack.wait_state(ExecutorState::Fault, 5.0);
    let abort_seq = stack.status().fault;
    stack.rearm_and_wait();
    let (grasp, retries) = stack.run_grasp_retrying_a_stall(40.0, 0.5);

    reliability::write_rows(
        "killing_perception_mid_grasp_leaves_the_50_hz_loop_alone_and_it_reattaches",
        &[Row::new(
            "kill -9 of bdg-perception during the approach, wall clock (stale_cycles 5 here)",
            "bdg-rt keeps its 50 Hz cycle (no misses attributable to it), the grasp goes on; a \
             restarted perception publishes clouds again; a new grasp works",
            format!(
                "executor {rate_before:.1} cycles/s ({misses_before} misses) in the 2 s before, \
                 {rate_after:.1} cycles/s ({misses_after} misses) in the 2 s after; state {} \
                 after; {clouds_while_dead} clouds while dead; restarted perception sent clouds \
                 seq {}.. from frame {} (last before: {last_frame_before}); after Abort \
                 (\"{abort_seq}\") + Rearm a new grasp {} lifting {:.3} m{} ({:.1} s wall)",
                state_after.name(),
                new_clouds.first().map_or(0, |c| c.header.seq),
                new_clouds.first().map_or(0, |c| c.frame_seq),
                grasp.state.name(),
                grasp.max_lift_m,
                retry_note(retries),
                wall.elapsed().as_secs_f64()
            ),
            "killing_perception_mid_grasp_leaves_the_50_hz_loop_alone_and_it_reattaches",
        )],
    );

    assert!(rt_alive, "bdg-rt died");
    assert_ne!(
        state_after,
        ExecutorState::Fault,
        "{}",
        stack.status().fault
    );
    // ~50 Hz: at most 20 % of the periods lost to stalls, and the periods themselves at 50 Hz.
    assert!(rate_after >= 40.0, "{rate_after} cycles/s after the kill");
    assert!(
        (periods_after - 50.0).abs() < 2.5,
        "{periods_after} periods/s after, {periods_before} before"
    );
    assert_eq!(clouds_while_dead, 0, "clouds from a dead process");
    assert!(
        new_clouds.iter().all(|c| c.frame_seq > last_frame_before),
        "old frames"
    );
    assert!(
        new_clouds.first().is_some_and(|c| c.header.seq <= 3),
        "a new process's seqs"
    );
    assert_eq!(grasp.state, ExecutorState::Done, "{}", grasp.fault);
    assert!(grasp.max_lift_m >= 0.05, "{grasp:?}");
}

#[test]
fn killing_the_simulator_faults_the_executor_which_survives_and_reattaches_a_new_one() {
    let _guard = one_at_a_time();
    let wall = Instant::now();
    let mut stack = Stack::start("sim-kill", real_time());
    stack.send_goal_and_wait();
    stack.wait_until("20 cycles into the approach", 10.0, |s| {
        s.state() == ExecutorState::Approach
            && s.status().cycle >= s.status().state_entered_cycle + 20
    });
    let last_seq_alive = stack.joint_states().last().map_or(0, |j| j.header.seq);
    stack.kill(Proc::Sim);
    stack.wait_state(ExecutorState::Fault, 5.0);
    let fault = stack.status().fault;
    let (first_stale, last_seq) = first_stale_cycle(&stack, fault.cycle);
    let dead_from_ns = stack.status().header.stamp_ns;
    stack.sleep(Duration::from_secs(2));
    let (rate_dead, _, _) = cycle_rate(&stack, dead_from_ns, stack.status().header.stamp_ns);
    let rt_alive = stack.is_running(Proc::Rt);
    let (all_hold, held, worst_step, holds) = hold_after_fault(&stack, fault.cycle);

    stack.restart(Proc::Sim);
    let states_from = stack.joint_states().len();
    let commands_from = stack.commands().len();
    stack.wait_until("the executor follows the new simulator's seq", 15.0, |s| {
        s.joint_states()[states_from..].len() > 5
            && s.commands()[commands_from..]
                .iter()
                .any(|c| c.state_seq < last_seq && c.state_seq > 0)
    });
    let new_first_seq = stack.joint_states()[states_from].header.seq;
    // The new world starts at rest, not where the old one was: Hold drives it to the held
    // command (the executor cannot know the robot side was reset).
    let held_command = stack.hold_commands().last().copied();
    let restart_gap_rad = held_command.map_or(0.0, |held| {
        (0..14)
            .map(|j| {
                (held.position_rad[j] - stack.joint_states()[states_from].position_rad[j]).abs()
            })
            .fold(0.0, f64::max)
    });
    // Let the new world's arms reach the held command before re-arming.
    stack.sleep(Duration::from_secs(1));
    let still_fault = stack.fault_is(ReasonCode::StaleRobotState);
    stack.rearm_and_wait();
    let (grasp, retries) = stack.run_grasp_retrying_a_stall(40.0, 0.5);

    reliability::write_rows(
        "killing_the_simulator_faults_the_executor_which_survives_and_reattaches_a_new_one",
        &[Row::new(
            "kill -9 of bdg-sim during the approach (reaped), then a new bdg-sim, wall clock",
            "Fault StaleRobotState within 2 cycles; bdg-rt keeps running and holding; the new \
             simulator re-attaches (dead-node cleanup); after Rearm a grasp works",
            format!(
                "fault \"{fault}\" (first stale cycle {first_stale}, last state {last_seq}); \
                 bdg-rt alive at {rate_dead:.1} cycles/s in the 2 s the simulator was dead, {holds} Hold \
                 commands equal to the last Position one (worst step {worst_step:.2} of the \
                 bound); new simulator's states from seq {new_first_seq} taken while in Fault, \
                 its arms (at rest) {restart_gap_rad:.2} rad from the held command and driven \
                 there in Hold; after Rearm the grasp {} lifting {:.3} m{} ({:.1} s wall)",
                grasp.state.name(),
                grasp.max_lift_m,
                retry_note(retries),
                wall.elapsed().as_secs_f64()
            ),
            "killing_the_simulator_faults_the_executor_which_survives_and_reattaches_a_new_one",
        )],
    );

    assert!(last_seq_alive > 0);
    assert_eq!(fault.code(), ReasonCode::StaleRobotState, "{fault}");
    assert!(
        fault.cycle >= first_stale && fault.cycle <= first_stale + 1,
        "fault at cycle {}, first stale cycle {first_stale}",
        fault.cycle
    );
    assert!(rt_alive, "bdg-rt died with the simulator");
    assert!(rate_dead >= 40.0, "{rate_dead} cycles/s");
    assert!(
        all_hold && held && holds >= 20,
        "hold {all_hold}, held {held}, {holds}"
    );
    assert!(
        worst_step <= 1.0 + 1e-9,
        "a command jumped: {worst_step} × the step bound"
    );
    assert!(
        new_first_seq < last_seq,
        "a new process starts its seq again"
    );
    assert!(still_fault, "recovered without Rearm");
    assert_eq!(grasp.state, ExecutorState::Done, "{}", grasp.fault);
    assert!(grasp.max_lift_m >= 0.05, "{grasp:?}");
}

// ---------------------------------------------------------------------------------------------
// The README's table
// ---------------------------------------------------------------------------------------------

#[test]
fn the_readme_reliability_table_names_every_fault_test() {
    let readme = std::fs::read_to_string(repo_root().join("README.md")).expect("README.md");
    let in_readme = reliability::table_tests(&readme, "## Reliability");
    let this = "the_readme_reliability_table_names_every_fault_test";
    let tests: Vec<String> = reliability::test_functions(include_str!("faults.rs"))
        .into_iter()
        .filter(|name| name != this)
        .collect();
    assert!(!tests.is_empty());
    for test in &tests {
        assert!(
            in_readme.contains(test),
            "README.md's ## Reliability table has no row for {test}"
        );
    }
    for test in &in_readme {
        assert!(
            tests.contains(test),
            "README.md's ## Reliability table names {test}, which is not a test of faults.rs"
        );
    }
    // Rows written by the fault tests of this or an earlier run.
    let mut written = 0;
    if let Ok(entries) = std::fs::read_dir(reliability::rows_dir()) {
        for entry in entries.flatten() {
            let text = std::fs::read_to_string(entry.path()).unwrap_or_default();
            for test in text.lines().filter_map(reliability::row_test) {
                assert!(
                    in_readme.contains(&test),
                    "{} has a row for {test}, which README.md's table lacks",
                    entry.path().display()
                );
                written += 1;
            }
        }
    }
    println!(
        "{} fault tests, {} README rows, {written} rows in {}",
        tests.len(),
        in_readme.len(),
        reliability::rows_dir().display()
    );
}
