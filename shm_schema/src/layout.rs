//! The 26-DoF joint vector shared by the model, the executor, the simulator and the learner:
//! `[left arm 7, right arm 7, left hand 6, right hand 6]`.
//!
//! Arm joints are the H1-2's (vendor URDF names). Hand joints are the six actuators of each
//! Inspire RH56DFTP in the hardware's order `[little, ring, middle, index, thumb bend, thumb
//! rotation]`, as the angles (rad) of the URDF joint each actuator drives; 0 rad is open.

use core::ops::Range;

/// Number of joints in the command and state vectors.
pub const DOF: usize = 26;
/// Joints per arm.
pub const ARM_DOF: usize = 7;
/// Actuators per hand.
pub const HAND_DOF: usize = 6;

/// Left arm slice of the 26-vector.
pub const LEFT_ARM: Range<usize> = 0..7;
/// Right arm slice of the 26-vector.
pub const RIGHT_ARM: Range<usize> = 7..14;
/// Left hand slice of the 26-vector.
pub const LEFT_HAND: Range<usize> = 14..20;
/// Right hand slice of the 26-vector.
pub const RIGHT_HAND: Range<usize> = 20..26;

/// Index of each actuator inside a hand's 6-slice (hardware order).
pub mod hand {
    /// Little finger flexion.
    pub const LITTLE: usize = 0;
    /// Ring finger flexion.
    pub const RING: usize = 1;
    /// Middle finger flexion.
    pub const MIDDLE: usize = 2;
    /// Index finger flexion.
    pub const INDEX: usize = 3;
    /// Thumb bend (flexion towards the palm).
    pub const THUMB_BEND: usize = 4;
    /// Thumb rotation (opposition).
    pub const THUMB_ROTATION: usize = 5;
    /// Human-readable names in that order.
    pub const NAMES: [&str; 6] = [
        "little",
        "ring",
        "middle",
        "index",
        "thumb_bend",
        "thumb_rotation",
    ];
}

/// Which arm or hand.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Side {
    /// The robot's left.
    Left,
    /// The robot's right.
    Right,
}

impl Side {
    /// Both sides, left first (the order of the 26-vector).
    pub const BOTH: [Side; 2] = [Side::Left, Side::Right];

    /// Slice of the 26-vector holding this arm.
    pub const fn arm(self) -> Range<usize> {
        match self {
            Side::Left => LEFT_ARM,
            Side::Right => RIGHT_ARM,
        }
    }

    /// Slice of the 26-vector holding this hand.
    pub const fn hand(self) -> Range<usize> {
        match self {
            Side::Left => LEFT_HAND,
            Side::Right => RIGHT_HAND,
        }
    }

    /// 0 for left, 1 for right: the index into per-hand arrays such as [`crate::HandSense`].
    pub const fn index(self) -> usize {
        match self {
            Side::Left => 0,
            Side::Right => 1,
        }
    }

    /// URDF name prefix.
    pub const fn prefix(self) -> &'static str {
        match self {
            Side::Left => "left",
            Side::Right => "right",
        }
    }
}

/// Limits of one joint, in SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimit {
    /// Lowest position, rad.
    pub lower_rad: f64,
    /// Highest position, rad.
    pub upper_rad: f64,
    /// Largest speed, rad/s.
    pub velocity_rad_s: f64,
    /// Largest actuator effort, N·m.
    pub effort_nm: f64,
}

const fn lim(lower_rad: f64, upper_rad: f64, effort_nm: f64, velocity_rad_s: f64) -> JointLimit {
    JointLimit {
        lower_rad,
        upper_rad,
        velocity_rad_s,
        effort_nm,
    }
}

/// Speed of an RH56DFTP actuator. The vendor URDF says 1 rad/s, but the hand's register map
/// gives a full open→close stroke (1.4381 rad) in about 600 ms unloaded at SPEED_SET 1000,
/// i.e. ≈ 2.4 rad/s; the paper's finger loop closes at 1.57 rad/s, which needs the real figure.
pub const HAND_VELOCITY_RAD_S: f64 = 2.4;

/// Effort of an RH56DFTP actuator as the vendor URDF states it.
pub const HAND_EFFORT_NM: f64 = 10.0;

/// Joint names of the 26-vector, as in Unitree's `h1_2_with_FTP_hand.urdf`.
pub const JOINT_NAMES: [&str; DOF] = [
    "left_shoulder_pitch_joint",
    "left_shoulder_roll_joint",
    "left_shoulder_yaw_joint",
    "left_elbow_joint",
    "left_wrist_roll_joint",
    "left_wrist_pitch_joint",
    "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint",
    "right_shoulder_roll_joint",
    "right_shoulder_yaw_joint",
    "right_elbow_joint",
    "right_wrist_roll_joint",
    "right_wrist_pitch_joint",
    "right_wrist_yaw_joint",
    "left_little_1_joint",
    "left_ring_1_joint",
    "left_middle_1_joint",
    "left_index_1_joint",
    "left_thumb_2_joint",
    "left_thumb_1_joint",
    "right_little_1_joint",
    "right_ring_1_joint",
    "right_middle_1_joint",
    "right_index_1_joint",
    "right_thumb_2_joint",
    "right_thumb_1_joint",
];

/// Joint limits of the 26-vector, from the vendor URDF (arm lower/upper/effort/velocity; hand
/// lower/upper), with the hand speed of [`HAND_VELOCITY_RAD_S`]. The robot model checks at load
/// time that the URDF it reads agrees with this table. (The vendor writes 3.14, not π.)
#[allow(clippy::approx_constant)]
pub const JOINT_LIMITS: [JointLimit; DOF] = [
    lim(-3.14, 1.57, 40.0, 9.0),
    lim(-0.38, 3.40, 40.0, 9.0),
    lim(-2.66, 3.01, 18.0, 20.0),
    lim(-0.95, 3.18, 18.0, 20.0),
    lim(-3.01, 2.75, 19.0, 31.4),
    lim(-0.4625, 0.4625, 19.0, 31.4),
    lim(-1.27, 1.27, 19.0, 31.4),
    lim(-3.14, 1.57, 40.0, 9.0),
    lim(-3.40, 0.38, 40.0, 9.0),
    lim(-3.01, 2.66, 18.0, 20.0),
    lim(-0.95, 3.18, 18.0, 20.0),
    lim(-2.75, 3.01, 19.0, 31.4),
    lim(-0.4625, 0.4625, 19.0, 31.4),
    lim(-1.27, 1.27, 19.0, 31.4),
    lim(0.0, 1.4381, HAND_EFFORT_NM, HAND_VELOCITY_RAD_S),
    lim(0.0, 1.4381, HAND_EFFORT_NM, HAND_VELOCITY_RAD_S),
    lim(0.0, 1.4381, HAND_EFFORT_NM, HAND_VELOCITY_RAD_S),
    lim(0.0, 1.4381, HAND_EFFORT_NM, HAND_VELOCITY_RAD_S),
    lim(0.0, 0.5864, HAND_EFFORT_NM, HAND_VELOCITY_RAD_S),
    lim(0.0, 1.1641, HAND_EFFORT_NM, HAND_VELOCITY_RAD_S),
    lim(0.0, 1.4381, HAND_EFFORT_NM, HAND_VELOCITY_RAD_S),
    lim(0.0, 1.4381, HAND_EFFORT_NM, HAND_VELOCITY_RAD_S),
    lim(0.0, 1.4381, HAND_EFFORT_NM, HAND_VELOCITY_RAD_S),
    lim(0.0, 1.4381, HAND_EFFORT_NM, HAND_VELOCITY_RAD_S),
    lim(0.0, 0.5864, HAND_EFFORT_NM, HAND_VELOCITY_RAD_S),
    lim(0.0, 1.1641, HAND_EFFORT_NM, HAND_VELOCITY_RAD_S),
];

/// Newtons per gram-force: the RH56DFTP reports and takes forces in gram-force (FORCE_ACT,
/// FORCE_SET); everything inside the stack is in N.
pub const NEWTON_PER_GRAM_FORCE: f64 = 9.806_65e-3;

/// The one map between an Inspire hand value and radians. The hand's own values are
/// normalised `v` (1 = open, 0 = closed; the register ANGLE_SET/ANGLE_ACT holds `1000·v`, the
/// teleoperation recordings `v`), in the hardware order of [`hand`]; each maps linearly to the
/// URDF joint its actuator drives, 1 → 0 rad (open) and 0 → that joint's upper limit in
/// [`JOINT_LIMITS`]: `q = (1 − v) · upper`. `joint` is the index in the hand's 6-slice (0..6).
pub fn hand_rad_from_normalised(value: f64, joint: usize) -> f64 {
    (1.0 - value) * JOINT_LIMITS[LEFT_HAND.start + joint].upper_rad
}

/// The inverse of [`hand_rad_from_normalised`]: `v = 1 − q / upper`.
pub fn normalised_from_hand_rad(q_rad: f64, joint: usize) -> f64 {
    1.0 - q_rad / JOINT_LIMITS[LEFT_HAND.start + joint].upper_rad
}

/// Index of a joint in the 26-vector by its URDF name.
pub fn joint_index(name: &str) -> Option<usize> {
    JOINT_NAMES.iter().position(|n| *n == name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slices_tile_the_vector_in_order() {
        assert_eq!(LEFT_ARM.end, RIGHT_ARM.start);
        assert_eq!(RIGHT_ARM.end, LEFT_HAND.start);
        assert_eq!(LEFT_HAND.end, RIGHT_HAND.start);
        assert_eq!(RIGHT_HAND.end, DOF);
        for side in Side::BOTH {
            assert_eq!(side.arm().len(), ARM_DOF);
            assert_eq!(side.hand().len(), HAND_DOF);
            for i in side.arm().chain(side.hand()) {
                assert!(JOINT_NAMES[i].starts_with(side.prefix()));
            }
        }
    }

    #[test]
    fn every_limit_is_a_nonempty_finite_interval() {
        for (name, limit) in JOINT_NAMES.iter().zip(JOINT_LIMITS.iter()) {
            assert!(limit.lower_rad < limit.upper_rad, "{name}");
            assert!(
                limit.velocity_rad_s > 0.0 && limit.effort_nm > 0.0,
                "{name}"
            );
        }
        assert_eq!(joint_index("right_thumb_1_joint"), Some(25));
        assert_eq!(joint_index("no_such_joint"), None);
    }

    #[test]
    fn hand_values_map_open_to_zero_and_closed_to_the_upper_limit_and_back() {
        for joint in 0..HAND_DOF {
            let upper = JOINT_LIMITS[RIGHT_HAND.start + joint].upper_rad;
            assert_eq!(hand_rad_from_normalised(1.0, joint), 0.0);
            assert!((hand_rad_from_normalised(0.0, joint) - upper).abs() < 1e-12);
            let q = 0.3 * upper;
            assert!(
                (hand_rad_from_normalised(normalised_from_hand_rad(q, joint), joint) - q).abs()
                    < 1e-12
            );
        }
    }
}
