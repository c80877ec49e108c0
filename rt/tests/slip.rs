//! Slip recovery against the stand-in robot: a box that drags the fingers in the hold (the
//! sensing of an object sliding down through them) is squeezed harder and gripped tighter, every
//! command inside the joint limits and the step bound (the rig checks each one); a slip that
//! goes on after the last recovery is a lost load; with recovery off the hold does nothing. The
//! same drag in the lift pauses it for the same recovery, within a budget of its own.

mod common;

use bdg_model::{arm_q, RobotModel};
use bdg_rt::executor::slip::SlipCue;
use bdg_rt::executor::ExecutorConfig;
use common::{goal, grasp_set, FakeObject, Rig};
use nalgebra::Vector3;
use shm_schema::{ExecutorState, ReasonCode, Side, DOF, JOINT_LIMITS};

const MAX_CYCLES: usize = 3000;

/// A rig gripping the default box, `cycles` cycles into `stage`.
fn cycles_into(config: ExecutorConfig, stage: ExecutorState, cycles: usize) -> Rig {
    let mut rig = Rig::with_object(config, FakeObject::DEFAULT_BOX);
    rig.cycle(None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    assert!(rig.run_until(stage, MAX_CYCLES), "{}", rig.executor.fault());
    for _ in 0..cycles {
        assert_eq!(rig.cycle(None, None).state, stage);
    }
    rig
}

/// A rig holding the default box, ten cycles into the hold.
fn holding(config: ExecutorConfig) -> Rig {
    cycles_into(config, ExecutorState::Hold, 10)
}

/// The shipped configuration, the lift's slip recovery on as shipped (the tests of it say so).
fn with_lift_slip_recovery() -> ExecutorConfig {
    let config = ExecutorConfig::default();
    assert!(config.lift_slip_recovery);
    config
}

/// A rig lifting the default box, `cycles` cycles into the lift.
fn lifting(config: ExecutorConfig, cycles: usize) -> Rig {
    cycles_into(config, ExecutorState::Lift, cycles)
}

/// Position of the commanded left palm in the torso frame, m.
fn commanded_left_palm_m(command: &[f64; DOF]) -> Vector3<f64> {
    let model = RobotModel::own().expect("own model");
    model
        .arm(Side::Left)
        .palm_pose(&arm_q(Side::Left, command))
        .translation
        .vector
}

/// Height of the commanded left palm, m.
fn commanded_palm_z_m(command: &[f64; DOF]) -> f64 {
    commanded_left_palm_m(command).z
}

/// Distance between the commanded palms, m.
fn commanded_separation_m(command: &[f64; DOF]) -> f64 {
    let model = RobotModel::own().expect("own model");
    let palm = |side: Side| {
        model
            .arm(side)
            .palm_pose(&arm_q(side, command))
            .translation
            .vector
    };
    (palm(Side::Left) - palm(Side::Right)).norm()
}

#[test]
fn a_slip_in_the_hold_re_squeezes_and_re_closes_inside_the_limits_and_step_bound() {
    let config = ExecutorConfig::default();
    let mut rig = holding(config);
    let before = *rig.executor.command_rad();
    rig.robot.finger_drag_n = 2.0;
    let mut recovered_at = None;
    let mut started = false;
    for cycle in 0..200 {
        let out = rig.cycle(None, None);
        assert_ne!(out.state, ExecutorState::Fault, "{}", rig.executor.fault());
        assert_ne!(out.state, ExecutorState::Failed, "{}", rig.executor.fault());
        started |= rig.executor.recovering_from_slip();
        if started && !rig.executor.recovering_from_slip() {
            recovered_at = Some(cycle);
            break;
        }
    }
    let recovered_at = recovered_at.expect("a recovery started and ended");
    // Seen in the first cycle of the drag: the rise of 10 N per hand is over 0.6 N.
    assert_eq!(rig.executor.slip_recoveries(), 1);
    assert_eq!(rig.status().slip_recoveries, 1);
    assert!(
        matches!(rig.executor.last_slip_cue(), Some(SlipCue::FingerDrag { rise_n, .. }) if rise_n > 9.0),
        "{:?}",
        rig.executor.last_slip_cue()
    );
    // 15 mm a palm at 3 mm a cycle: done within a few cycles more for the fingers.
    assert!(recovered_at < 20, "the recovery took {recovered_at} cycles");
    let after = *rig.executor.command_rad();
    let squeezed_m = commanded_separation_m(&before) - commanded_separation_m(&after);
    assert!(
        (squeezed_m - 2.0 * config.slip_resqueeze_m).abs() < 0.003,
        "the palms' commands came {squeezed_m} m closer"
    );
    let forces = rig.robot.state().1.force_n;
    for side in Side::BOTH {
        for (actuator, &force) in forces[side.index()][..5].iter().enumerate() {
            let index = side.hand().start + actuator;
            assert!(
                after[index] >= before[index] - 1e-12,
                "finger {index} opened"
            );
            assert!(after[index] <= JOINT_LIMITS[index].upper_rad);
            let at_limit = after[index] >= JOINT_LIMITS[index].upper_rad - 1e-9;
            assert!(
                at_limit || force > config.slip_regrip_force_n,
                "finger {index}: {force} N at {} rad",
                after[index]
            );
            assert!(force < config.force_ceiling_n, "finger {index}: {force} N");
        }
    }
    // The box is still carried and the grasp ends Done.
    assert!(rig.robot.carrying());
    assert!(
        rig.run_until(ExecutorState::Done, MAX_CYCLES),
        "{}",
        rig.executor.fault()
    );
    assert_eq!(rig.executor.slip_recoveries(), 1);
}

#[test]
fn a_slip_that_goes_on_after_the_last_recovery_is_a_lost_load() {
    let config = ExecutorConfig::default();
    let mut rig = holding(config);
    let mut state = ExecutorState::Hold;
    for _ in 0..400 {
        // The box keeps dragging the fingers harder: 0.5 N a cycle on each.
        rig.robot.finger_drag_n += 0.5;
        state = rig.cycle(None, None).state;
        if state != ExecutorState::Hold {
            break;
        }
    }
    assert_eq!(state, ExecutorState::Failed, "{}", rig.executor.fault());
    let fault = rig.executor.fault();
    assert_eq!(fault.code(), ReasonCode::LostLoadSlipping, "{fault}");
    assert_eq!(fault.stage(), Some(ExecutorState::Hold), "{fault}");
    assert_eq!(fault.value, f64::from(config.slip_max_recoveries));
    assert!(fault.to_string().contains("2 recoveries"), "{fault}");
    assert_eq!(rig.executor.slip_recoveries(), config.slip_max_recoveries);
    assert!(!rig.visited.contains(&ExecutorState::Done));
}

#[test]
fn with_slip_recovery_off_the_same_drag_moves_nothing_and_the_hold_ends_done() {
    let config = ExecutorConfig {
        slip_recovery: false,
        ..ExecutorConfig::default()
    };
    let mut rig = holding(config);
    let before = *rig.executor.command_rad();
    rig.robot.finger_drag_n = 2.0;
    assert!(
        rig.run_until(ExecutorState::Done, MAX_CYCLES),
        "{}",
        rig.executor.fault()
    );
    assert_eq!(*rig.executor.command_rad(), before);
    assert_eq!(rig.executor.slip_recoveries(), 0);
    assert_eq!(rig.executor.last_slip_cue(), None);
}

#[test]
fn a_slip_in_the_lift_pauses_it_for_a_re_squeeze_and_the_lift_goes_on() {
    let config = with_lift_slip_recovery();
    let mut rig = lifting(config, 10);
    let before = *rig.executor.command_rad();
    rig.robot.finger_drag_n = 2.0;
    let mut recovery_cycles = 0;
    let mut highest_while_recovering_m = f64::NEG_INFINITY;
    for _ in 0..200 {
        let out = rig.cycle(None, None);
        assert_eq!(out.state, ExecutorState::Lift, "{}", rig.executor.fault());
        if !rig.executor.recovering_from_slip() {
            break;
        }
        recovery_cycles += 1;
        highest_while_recovering_m =
            highest_while_recovering_m.max(commanded_palm_z_m(rig.executor.command_rad()));
    }
    assert!(
        recovery_cycles > 0,
        "the drag started no recovery in the lift"
    );
    assert_eq!(rig.executor.slip_recoveries(), 1);
    assert_eq!(rig.status().slip_recoveries, 1);
    // The palms went in, not up, while it ran.
    let squeezed_m =
        commanded_separation_m(&before) - commanded_separation_m(rig.executor.command_rad());
    assert!(
        (squeezed_m - 2.0 * config.lift_slip_resqueeze_m).abs() < 0.003,
        "the palms' commands came {squeezed_m} m closer"
    );
    let rise_m = highest_while_recovering_m - commanded_palm_z_m(&before);
    assert!(
        rise_m < 0.002,
        "the lift went on {rise_m} m during the recovery"
    );
    // Then it rises the rest of the way with the deeper squeeze, and the box is carried and held.
    assert!(
        rig.run_until(ExecutorState::Done, MAX_CYCLES),
        "{}",
        rig.executor.fault()
    );
    assert!(rig.robot.carrying());
    let lifted_m = commanded_palm_z_m(rig.executor.command_rad()) - commanded_palm_z_m(&before);
    assert!(
        lifted_m > 0.05,
        "the palms rose {lifted_m} m after the pause"
    );
    let squeezed_m =
        commanded_separation_m(&before) - commanded_separation_m(rig.executor.command_rad());
    assert!(
        (squeezed_m - 2.0 * config.lift_slip_resqueeze_m).abs() < 0.003,
        "the deeper squeeze was not kept through the lift: {squeezed_m} m"
    );
    // The steady drag after the recovery is no slip in the hold.
    assert_eq!(rig.executor.slip_recoveries(), 1);
}

/// Cycles while the executor is in `state`, the drag on the fingers stepping up by 1 N every
/// 20 cycles (a slip again and again); the state it left to.
fn drag_in_steps_while(rig: &mut Rig, state: ExecutorState) -> ExecutorState {
    let mut now = state;
    for cycle in 0..MAX_CYCLES {
        if now != state {
            break;
        }
        if cycle % 20 == 0 {
            rig.robot.finger_drag_n += 1.0;
        }
        now = rig.cycle(None, None).state;
    }
    now
}

#[test]
fn a_lift_that_keeps_slipping_spends_its_own_budget_then_rises_and_the_hold_keeps_its_own() {
    let config = with_lift_slip_recovery();
    let mut rig = lifting(config, 5);
    // The box slips again and again.
    let state = drag_in_steps_while(&mut rig, ExecutorState::Lift);
    assert_eq!(state, ExecutorState::Hold, "{}", rig.executor.fault());
    assert_eq!(rig.executor.slip_recoveries(), config.slip_max_recoveries);
    // Still dragging in the hold: the hold's own recoveries, then a lost load.
    let state = drag_in_steps_while(&mut rig, ExecutorState::Hold);
    assert_eq!(state, ExecutorState::Failed, "{}", rig.executor.fault());
    assert_eq!(rig.executor.fault().code(), ReasonCode::LostLoadSlipping);
    assert_eq!(
        rig.executor.slip_recoveries(),
        2 * config.slip_max_recoveries
    );
}

#[test]
fn with_lift_slip_recovery_off_the_same_drag_in_the_lift_moves_nothing_inward() {
    let config = ExecutorConfig {
        lift_slip_recovery: false,
        ..ExecutorConfig::default()
    };
    let mut rig = lifting(config, 10);
    let before = *rig.executor.command_rad();
    rig.robot.finger_drag_n = 2.0;
    assert!(
        rig.run_until(ExecutorState::Hold, MAX_CYCLES),
        "{}",
        rig.executor.fault()
    );
    assert_eq!(rig.executor.slip_recoveries(), 0);
    let squeezed_m =
        commanded_separation_m(&before) - commanded_separation_m(rig.executor.command_rad());
    assert!(
        squeezed_m.abs() < 0.001,
        "the palms came {squeezed_m} m closer"
    );
}

/// The hold after a recovery whose re-squeeze leaves the load read from the torques 20 % lower
/// (`lighter`: the stand-in's object weighs that much less from then on).
fn hold_after_a_re_squeeze_that_reads_less(lighter: bool) -> (ExecutorState, ReasonCode) {
    let mut rig = holding(ExecutorConfig::default());
    rig.robot.finger_drag_n = 2.0;
    for _ in 0..200 {
        rig.cycle(None, None);
        if rig.executor.recovering_from_slip() {
            break;
        }
    }
    assert!(rig.executor.recovering_from_slip(), "no recovery started");
    if lighter {
        if let Some(object) = rig.robot.object.as_mut() {
            object.mass_kg *= 0.8;
        }
    }
    let end = rig.run_until_any(&[ExecutorState::Done, ExecutorState::Failed], MAX_CYCLES);
    assert!(end.is_some(), "{}", rig.executor.fault());
    (rig.executor.state(), rig.executor.fault().code())
}

#[test]
fn after_a_recovery_the_load_read_at_rest_is_the_one_the_hold_compares_with() {
    // 80 % of the load confirmed at the top would be a relaxed pull (below 85 %); read again
    // once the palms are at rest after the re-squeeze, it is the load.
    assert_eq!(
        hold_after_a_re_squeeze_that_reads_less(true),
        (ExecutorState::Done, ReasonCode::None)
    );
    assert_eq!(
        hold_after_a_re_squeeze_that_reads_less(false),
        (ExecutorState::Done, ReasonCode::None)
    );
}

#[test]
fn a_re_squeeze_an_arm_cannot_reach_ends_where_it_stopped_and_the_lift_goes_on() {
    // A slip in the lift asks 1 m more of each palm's squeeze: past the other palm and out of
    // the arm's reach with the palm's orientation held, so its command stops short of it.
    let config = ExecutorConfig {
        squeeze_max_travel_m: 1.5,
        lift_slip_resqueeze_m: 1.0,
        ..with_lift_slip_recovery()
    };
    let timeout_cycles = (config.stage_timeout_s / config.period_s) as usize;
    let mut rig = lifting(config, 10);
    let before = *rig.executor.command_rad();
    rig.robot.finger_drag_n = 2.0;
    let mut recovery_cycles = 0;
    while rig.cycle(None, None).state == ExecutorState::Lift {
        recovery_cycles += usize::from(rig.executor.recovering_from_slip());
        assert!(
            recovery_cycles < timeout_cycles / 2,
            "the recovery never ended"
        );
    }
    assert!(recovery_cycles > 0, "the drag started no recovery");
    // The left palm went in (toward −y) as far as its arm goes, far short of what was asked.
    let went_in_m =
        commanded_left_palm_m(&before).y - commanded_left_palm_m(rig.executor.command_rad()).y;
    assert!(went_in_m > 0.01, "the left palm went in {went_in_m} m");
    assert!(
        went_in_m < 0.5 * config.lift_slip_resqueeze_m,
        "the left palm went in {went_in_m} m"
    );
    // The lift then ended on its own terms (the stand-in's palms, crossed, hold nothing
    // apart: the load check refuses it), not on the stage's timeout.
    assert_eq!(rig.executor.state(), ExecutorState::Failed);
    let fault = rig.executor.fault();
    assert_eq!(fault.stage(), Some(ExecutorState::Lift), "{fault}");
    assert_eq!(fault.code(), ReasonCode::NoLoad, "{fault}");
}
