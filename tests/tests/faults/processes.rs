//! Crashed processes: perception and the simulator killed mid-grasp.

use super::*;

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
fn in_lock_step_the_world_waits_at_its_frame_for_a_slow_goal_and_the_executor_takes_it_next() {
    let _guard = one_at_a_time();
    let wall = Instant::now();
    let options = StackOptions {
        lock_step: true,
        perception: true,
        wait_for_goal: true,
        ..StackOptions::default()
    };
    let mut stack = Stack::start("goal-wait", options);
    let first_seq = stack.truth().header.seq;
    // A synthesis that takes 1.5 s of wall time: lock-step would otherwise run some hundred
    // periods meanwhile, and the goal's period would be this machine's speed.
    stack.sleep(Duration::from_millis(1500));
    let waited_seq = stack.truth().header.seq;
    let cycle_before_goal = stack.status().cycle;
    let grasp = stack.run_grasp(40.0, 0.5);
    let taken_at = stack
        .commands()
        .iter()
        .find(|c| c.executor_state != ExecutorState::Idle as u32)
        .map(|c| c.state_seq);

    reliability::write_rows(
        "in_lock_step_the_world_waits_at_its_frame_for_a_slow_goal_and_the_executor_takes_it_next",
        &[Row::new(
            "lock-step with bdg-sim --wait-for-goal (as bdg demo and bdg eval run it): the goal \
             comes 1.5 s of wall time after the first frame",
            "the world does not step while no goal has gone out; the executor takes the goal at \
             the next state, so a trial's periods do not depend on the machine's speed",
            format!(
                "state {first_seq} at the start and {waited_seq} after 1.5 s (executor at cycle \
                 {cycle_before_goal}); goal taken at state {}; grasp {} lifting {:.3} m ({:.1} s \
                 wall)",
                taken_at.map_or("-".to_string(), |s| s.to_string()),
                grasp.state.name(),
                grasp.max_lift_m,
                wall.elapsed().as_secs_f64()
            ),
            "in_lock_step_the_world_waits_at_its_frame_for_a_slow_goal_and_the_executor_takes_it_next",
        )],
    );

    assert_eq!(
        waited_seq, first_seq,
        "the world stepped on while no goal had gone out"
    );
    assert_eq!(
        taken_at,
        Some(first_seq + 1),
        "the goal was taken at another state"
    );
    assert_eq!(grasp.state, ExecutorState::Done, "{grasp:?}");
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
