//! `bdg-arm-bridge`: the Unitree H1-2's two 7-DoF arms over DDS, standing in for the
//! simulator's arms on the stack's shared-memory services.
//!
//! - [`idl`]: the unitree_hg `LowCmd_` / `LowState_` types, their CDR and their C image.
//! - [`crc`]: the SDK's CRC32 over a message's C image.
//! - [`config`]: the `[arm_bridge]` table of `config/bdg.toml`.
//! - [`safety`]: when the executor's targets are sent and how the arms are let go (the
//!   arm_sdk weight ramps).
//! - [`dds`]: the DDS participant (loopback or one named interface, unicast discovery), the
//!   `rt/lowstate` reader and the command writer.
//! - [`testkit`]: the CycloneDDS protocol peer and the bridge as a child, for tests.
//! - Here: the H1-2 motor map, the command a decision becomes ([`low_cmd`]), and the
//!   `JointState` a LowState and the hand bridge's `HandState` become ([`fill_joint_state`]).
//!
//! `JointState` has one publisher: this bridge. Its arm slices come from `rt/lowstate`
//! (motor_state q, dq, tau_est, as the simulator fills position, velocity and servo torque);
//! its hand slices are copied from `bdg-hand-bridge`'s `HandState.position_rad` (the hands
//! measure no velocity or torque: those stay 0). It is withheld while either source is stale,
//! so the executor faults on stale robot state within its 2 cycles.

pub mod config;
pub mod crc;
pub mod dds;
pub mod idl;
pub mod safety;
pub mod testkit;

use shm_schema::{HandState, JointState, Side, ARM_DOF, JOINT_LIMITS, LEFT_ARM, RIGHT_ARM};

use crate::config::{ArmBridgeConfig, CommandTopic};
use crate::idl::{LowCmd, LowState, MotorCmd};

/// The arm joints of the 26-vector: left arm 0..7, right arm 7..14.
pub const ARM_JOINTS: usize = 2 * ARM_DOF;

/// H1-2 motor of the left arm's first joint (left_shoulder_pitch_joint): the URDF orders the
/// motors left leg 0–5, right leg 6–11, torso 12, left arm 13–19, right arm 20–26, each arm
/// shoulder pitch, roll, yaw, elbow, wrist roll, pitch, yaw — the order of our 26-vector.
pub const LEFT_ARM_FIRST_MOTOR: usize = 13;
/// H1-2 motor of the right arm's first joint (right_shoulder_pitch_joint).
pub const RIGHT_ARM_FIRST_MOTOR: usize = 20;
/// The slot whose `q` carries the arm_sdk weight (the H1-2 has motors 0..=26).
pub const WEIGHT_SLOT: usize = 27;
/// `MotorCmd_::mode` of a driven motor.
pub const MOTOR_ENABLED: u8 = 1;

/// The H1-2 motor of arm joint `joint` (0..14 in the 26-vector).
pub const fn motor_of_arm_joint(joint: usize) -> usize {
    if joint < ARM_DOF {
        LEFT_ARM_FIRST_MOTOR + joint
    } else {
        RIGHT_ARM_FIRST_MOTOR + joint - ARM_DOF
    }
}

/// `value` as the f32 nearest it that is still inside `[lower, upper]` (`value` is inside,
/// checked by validation; rounding to f32 must not carry it out). Not for NaN: callers only
/// pass validated values.
fn f32_inside(value: f64, lower: f64, upper: f64) -> f32 {
    let mut out = value as f32;
    if f64::from(out) > upper {
        out = f32::from_bits(if out > 0.0 {
            out.to_bits() - 1
        } else {
            out.to_bits() + 1
        });
    } else if f64::from(out) < lower {
        out = f32::from_bits(if out > 0.0 {
            out.to_bits() + 1
        } else {
            out.to_bits() - 1
        });
    }
    out
}

/// The command for `targets_rad` (the 14 arm joints, validated, inside the limits) at
/// `weight`: arm motors enabled with the configured gains, the weight in slot 27 on
/// `rt/arm_sdk` (on `rt/lowcmd` every other motor disabled and slot 27 unused),
/// `mode_machine` echoed from the robot's LowState, and the CRC.
pub fn low_cmd(
    config: &ArmBridgeConfig,
    targets_rad: &[f64; ARM_JOINTS],
    weight: f64,
    mode_machine: u8,
) -> LowCmd {
    let mut cmd = LowCmd {
        mode_machine,
        ..LowCmd::default()
    };
    for (joint, &target) in targets_rad.iter().enumerate() {
        let limit = JOINT_LIMITS[joint];
        let gain = joint % ARM_DOF;
        cmd.motor_cmd[motor_of_arm_joint(joint)] = MotorCmd {
            mode: MOTOR_ENABLED,
            q: f32_inside(target, limit.lower_rad, limit.upper_rad),
            dq: 0.0,
            tau: 0.0,
            kp: config.kp[gain] as f32,
            kd: config.kd[gain] as f32,
            reserve: 0,
        };
    }
    if config.command_topic == CommandTopic::ArmSdk {
        cmd.motor_cmd[WEIGHT_SLOT].q = weight.clamp(0.0, 1.0) as f32;
    }
    cmd.crc = cmd.computed_crc();
    cmd
}

/// Whether a LowState may be used: its CRC matches and the arm motors' q, dq and tau_est are
/// finite. The error says which check failed.
pub fn check_low_state(state: &LowState) -> Result<(), String> {
    let computed = state.computed_crc();
    if computed != state.crc {
        return Err(format!(
            "LowState crc {:#010x} does not match its contents ({computed:#010x})",
            state.crc
        ));
    }
    for joint in 0..ARM_JOINTS {
        let motor = motor_of_arm_joint(joint);
        let m = &state.motor_state[motor];
        if !(m.q.is_finite() && m.dq.is_finite() && m.tau_est.is_finite()) {
            return Err(format!(
                "LowState motor {motor} ({}) is not finite: q {} dq {} tau_est {}",
                shm_schema::JOINT_NAMES[joint],
                m.q,
                m.dq,
                m.tau_est
            ));
        }
    }
    Ok(())
}

/// Fill `out`'s values (not its header) from a checked `low_state` (arms) and `hands`
/// (fingers). Returns false — publish nothing — unless the LowState arrived no longer than
/// `stale_after_ns` before `now_ns` and the HandState is that fresh with neither hand stale.
pub fn fill_joint_state(
    low_state: Option<(&LowState, u64)>,
    hands: Option<&HandState>,
    now_ns: u64,
    stale_after_ns: u64,
    out: &mut JointState,
) -> bool {
    let (Some((low_state, received_ns)), Some(hands)) = (low_state, hands) else {
        return false;
    };
    let fresh = |stamp_ns: u64| now_ns.saturating_sub(stamp_ns) <= stale_after_ns;
    if !fresh(received_ns)
        || !fresh(hands.header.stamp_ns)
        || hands.hands.iter().any(|h| h.stale != 0 || h.stamp_ns == 0)
    {
        return false;
    }
    for joint in LEFT_ARM.chain(RIGHT_ARM) {
        let m = &low_state.motor_state[motor_of_arm_joint(joint)];
        out.position_rad[joint] = f64::from(m.q);
        out.velocity_rad_s[joint] = f64::from(m.dq);
        out.effort_nm[joint] = f64::from(m.tau_est);
    }
    for side in Side::BOTH {
        let slots = side.hand();
        out.position_rad[slots.clone()].copy_from_slice(&hands.hands[side.index()].position_rad);
        out.velocity_rad_s[slots.clone()].fill(0.0);
        out.effort_nm[slots].fill(0.0);
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_schema::{Header, Zeroable, LEFT_HAND, RIGHT_HAND};

    #[test]
    fn arm_joints_map_to_motors_13_to_26_in_order() {
        let motors: Vec<usize> = (0..ARM_JOINTS).map(motor_of_arm_joint).collect();
        assert_eq!(motors, (13..27).collect::<Vec<_>>());
    }

    #[test]
    fn a_command_carries_the_targets_gains_weight_and_a_matching_crc() {
        let config = ArmBridgeConfig::default();
        let mut targets = [0.0; ARM_JOINTS];
        // On the upper limit of the left elbow: rounding to f32 must stay inside.
        targets[3] = JOINT_LIMITS[3].upper_rad;
        targets[7] = -0.25;
        let cmd = low_cmd(&config, &targets, 0.4, 6);
        assert_eq!(cmd.mode_machine, 6);
        assert!(f64::from(cmd.motor_cmd[16].q) <= JOINT_LIMITS[3].upper_rad);
        assert!((f64::from(cmd.motor_cmd[16].q) - JOINT_LIMITS[3].upper_rad).abs() < 1e-6);
        assert_eq!(cmd.motor_cmd[20].q, -0.25);
        assert_eq!(cmd.motor_cmd[20].kp, config.kp[0] as f32);
        assert_eq!(cmd.motor_cmd[26].kd, config.kd[6] as f32);
        assert_eq!(cmd.motor_cmd[WEIGHT_SLOT].q, 0.4);
        for (slot, motor) in cmd.motor_cmd.iter().enumerate() {
            let arm = (13..27).contains(&slot);
            assert_eq!(motor.mode, u8::from(arm), "slot {slot}");
        }
        assert_eq!(cmd.crc, cmd.computed_crc());
        let lowcmd = ArmBridgeConfig {
            command_topic: CommandTopic::LowCmd,
            ..config
        };
        assert_eq!(
            low_cmd(&lowcmd, &targets, 0.4, 6).motor_cmd[WEIGHT_SLOT].q,
            0.0
        );
    }

    #[test]
    fn a_bad_crc_or_a_nan_arm_reading_is_refused_with_its_reason() {
        let mut state = LowState::default();
        state.crc = state.computed_crc();
        assert!(check_low_state(&state).is_ok());
        state.crc ^= 1;
        assert!(check_low_state(&state)
            .unwrap_err()
            .contains("does not match"));
        state.motor_state[20].dq = f32::NAN;
        state.crc = state.computed_crc();
        let error = check_low_state(&state).unwrap_err();
        assert!(
            error.contains("motor 20 (right_shoulder_pitch_joint)"),
            "{error}"
        );
    }

    fn hands(stamp_ns: u64) -> HandState {
        let mut hands = HandState::zeroed();
        hands.header = Header {
            seq: 1,
            stamp_ns,
            source: 0,
            reserved: 0,
        };
        for (i, hand) in hands.hands.iter_mut().enumerate() {
            hand.stamp_ns = stamp_ns;
            hand.position_rad = [0.1 * (i + 1) as f64; 6];
        }
        hands
    }

    #[test]
    fn joint_state_takes_arms_from_low_state_and_hands_from_hand_state_or_is_withheld() {
        let mut low = LowState::default();
        for joint in 0..ARM_JOINTS {
            let m = &mut low.motor_state[motor_of_arm_joint(joint)];
            m.q = joint as f32 * 0.125;
            m.dq = -(joint as f32);
            m.tau_est = 2.0 * joint as f32;
        }
        low.motor_state[12].q = 9.0; // the torso: not an arm joint
        let now = 1_000_000_000;
        let stale = 40_000_000;
        let mut out = JointState::zeroed();
        assert!(fill_joint_state(
            Some((&low, now - 10_000_000)),
            Some(&hands(now - 5_000_000)),
            now,
            stale,
            &mut out
        ));
        for joint in 0..ARM_JOINTS {
            assert_eq!(out.position_rad[joint], joint as f64 * 0.125);
            assert_eq!(out.velocity_rad_s[joint], -(joint as f64));
            assert_eq!(out.effort_nm[joint], 2.0 * joint as f64);
        }
        assert_eq!(out.position_rad[LEFT_HAND], [0.1; 6]);
        assert_eq!(out.position_rad[RIGHT_HAND], [0.2; 6]);
        let mut untouched = JointState::zeroed();
        assert!(!fill_joint_state(
            Some((&low, now - 50_000_000)),
            Some(&hands(now)),
            now,
            stale,
            &mut untouched
        ));
        assert!(!fill_joint_state(
            Some((&low, now)),
            Some(&hands(now - 50_000_000)),
            now,
            stale,
            &mut untouched
        ));
        let mut stale_hand = hands(now);
        stale_hand.hands[1].stale = 1;
        assert!(!fill_joint_state(
            Some((&low, now)),
            Some(&stale_hand),
            now,
            stale,
            &mut untouched
        ));
        assert!(!fill_joint_state(
            None,
            Some(&hands(now)),
            now,
            stale,
            &mut untouched
        ));
        assert!(!fill_joint_state(
            Some((&low, now)),
            None,
            now,
            stale,
            &mut untouched
        ));
        assert_eq!(untouched, JointState::zeroed());
    }
}
