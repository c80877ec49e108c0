//! Slip recovery against the stand-in robot: a box that drags the fingers in the hold (the
//! sensing of an object sliding down through them) is squeezed harder and gripped tighter, every
//! command inside the joint limits and the step bound (the rig checks each one); a slip that
//! goes on after the last recovery is a lost load; with recovery off the hold does nothing.

mod common;

use bdg_model::{arm_q, RobotModel};
use bdg_rt::executor::slip::SlipCue;
use bdg_rt::executor::ExecutorConfig;
use common::{goal, grasp_set, FakeObject, Rig};
use shm_schema::{ExecutorState, ReasonCode, Side, DOF, JOINT_LIMITS};

const MAX_CYCLES: usize = 3000;

/// A rig holding the default box, ten cycles into the hold.
fn holding(config: ExecutorConfig) -> Rig {
    let mut rig = Rig::with_object(config, FakeObject::DEFAULT_BOX);
    rig.cycle(None, None);
    rig.cycle(Some(&grasp_set(&goal(), 1)), None);
    assert!(
        rig.run_until(ExecutorState::Hold, MAX_CYCLES),
        "{}",
        rig.executor.fault()
    );
    for _ in 0..10 {
        assert_eq!(rig.cycle(None, None).state, ExecutorState::Hold);
    }
    rig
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
