//! Stale robot state: frozen and missing states, on the wall clock and in lock-step.

use super::*;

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
