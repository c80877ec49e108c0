//! Hand faults: force spikes, out-of-range readings, dead tactile pads, a stuck finger.

use super::*;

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
