//! The object slipping in the hold: a lost load is never Done; a partial slip is re-squeezed.

use super::*;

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
