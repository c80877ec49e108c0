//! The single-hand baseline's grasp (the issue's "one hand, thumb opposing the fingers, the
//! other arm at rest"): one hand pinches the object's top edge — palm down just above it (or
//! turned 45° toward the object), fingers reaching in across it, the thumb turned to oppose
//! them — while the other arm stays where it is. Like [`analytic_grasp`] it reads only the
//! [`ObjectGeometry`] a cloud shows, one rule for every profile: on a vessel the wall passes
//! between the thumb and the curling fingers; on a closed box, barrel or ball there is no thin
//! edge to pinch, and the baseline shows what one hand cannot do.
//!
//! Where on the edge: the first place, from the hand's own side (the torso's −y for the right
//! hand, where the bimanual grasp puts that palm) round toward the front in 15° steps, that the
//! executor can run ([`EDGE_TURNS_RAD`] × [`PALM_TILTS_RAD`] × [`FINGER_YAWS_RAD`]). Straight
//! from the side the palm-down hand has its fingers across the torso, at the edge of the
//! wrist's range; the place nearest the shoulder is 26 cm in front of the chest, which the
//! H1-2 arm cannot reach face down (IK residual 11 cm on the held-out bucket).
//!
//! [`analytic_grasp`]: super::analytic_grasp

use std::f64::consts::{FRAC_PI_2, FRAC_PI_3, FRAC_PI_4, FRAC_PI_6, PI};

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use shm_schema::{hand_rad_from_normalised, Side, DOF, HAND_DOF};

use super::{approach, check_rules, posture, GraspError, GraspRules, ObjectGeometry, Profile};
use crate::{IkParams, RobotModel};

/// The edge is pinched this far below the top, m: where the width of the object under the
/// palm is read (a flared bucket's rim, a ball's chord).
pub const PINCH_DEPTH_M: f64 = 0.02;

/// The edge lies this far ahead of the palm origin along the fingers, m: under the fingers'
/// roots (the RH56DFTP's fingers start 6 cm ahead of the palm origin, `palm_in_hand_base`),
/// where the opposed thumb's tip meets the curling fingers.
pub const EDGE_AHEAD_OF_PALM_M: f64 = 0.05;

/// Places on the edge the arm's posture is searched for (those a quick IK solve reaches),
/// at most.
const MAX_POSTURE_SEARCHES: usize = 8;

/// Index of the thumb's rotation in a hand's six values.
const THUMB_ROTATION: usize = 5;

/// A single-hand grasp: the goal and the palm pose it reaches.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OneHandGrasp {
    /// The 26 goal values: the grasping arm by IK, its hand open with the thumb opposed; the
    /// resting arm and hand at `resting_rad`'s values, rad.
    pub joints_rad: [f64; DOF],
    /// The grasping hand.
    pub side: Side,
    /// Its palm pose, torso frame.
    pub palm_in_torso: Isometry3<f64>,
    /// Where on the edge: the entry of [`EDGE_TURNS_RAD`] it reached, rad.
    pub edge_turn_rad: f64,
    /// How the palm faces it: the entry of [`PALM_TILTS_RAD`], rad.
    pub tilt_rad: f64,
    /// How the fingers cross it: the entry of [`FINGER_YAWS_RAD`], signed for the side, rad.
    pub finger_yaw_rad: f64,
}

/// The hand preshape of the single-hand grasp: the five closing actuators open, the thumb
/// turned fully across the palm to oppose the fingers (the Inspire's normalised 0 on its
/// rotation), through the one map to radians.
pub fn opposed_thumb_preshape() -> [f64; HAND_DOF] {
    let mut hand = [0.0; HAND_DOF];
    for (joint, value) in hand.iter_mut().enumerate() {
        let normalised = if joint == THUMB_ROTATION { 0.0 } else { 1.0 };
        *value = hand_rad_from_normalised(normalised, joint);
    }
    hand
}

/// Where on the top edge the hand tries, in order: the point where the direction from the
/// object's centre, turned this far from the hand's own side (the torso's ±y) toward the front
/// (−x), meets the top's outline, rad. Straight from the side the palm-down hand with its
/// fingers across the torso is at the edge of the wrist's range; toward the front the edge
/// comes nearer the chest.
pub const EDGE_TURNS_RAD: [f64; 7] = [
    0.0,
    PI / 12.0,
    FRAC_PI_6,
    FRAC_PI_4,
    FRAC_PI_3,
    5.0 * PI / 12.0,
    FRAC_PI_2,
];

/// How the fingers cross the edge, tried in order: turned about the palm normal from square
/// across it toward the front of the torso by this much, rad (mirrored for the left hand).
/// Square across a box's side face the right hand's fingers would point across the torso.
pub const FINGER_YAWS_RAD: [f64; 2] = [0.0, FRAC_PI_6];

/// The point of the top's outline (at the top's height) in horizontal direction `direction`
/// from the centre, and the outward normal of the outline there: a box's face normal, a round
/// object's radius (its width read at the pinch height).
fn edge_toward(
    geometry: &ObjectGeometry,
    direction: &Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let centre = geometry.centroid_in_torso;
    let top_centre = Vector3::new(centre.x, centre.y, geometry.top_z_m);
    let pinch_z = geometry.top_z_m - PINCH_DEPTH_M;
    match geometry.profile {
        Profile::BoxLike => {
            // Where the ray leaves the rectangle: the nearer of its two face pairs.
            let reach = |axis: usize| {
                let along = direction.dot(&geometry.axis(axis));
                let half = geometry.half_width_at(axis, pinch_z);
                if along.abs() > 1e-9 {
                    (half / along.abs(), along.signum() * geometry.axis(axis))
                } else {
                    (f64::INFINITY, geometry.axis(axis))
                }
            };
            let (s0, n0) = reach(0);
            let (s1, n1) = reach(1);
            let (distance, normal) = if s0 < s1 { (s0, n0) } else { (s1, n1) };
            (top_centre + direction * distance, normal)
        }
        Profile::RoundWalled { .. } | Profile::Ball { .. } => (
            top_centre + direction * geometry.half_width_at(1, pinch_z),
            *direction,
        ),
    }
}

/// Horizontal unit direction `turn_rad` from `side`'s side of the torso toward the front.
fn direction_from_side(side: Side, turn_rad: f64) -> Vector3<f64> {
    let (sin, cos) = turn_rad.sin_cos();
    match side {
        Side::Left => Vector3::new(-sin, cos, 0.0),
        Side::Right => Vector3::new(-sin, -cos, 0.0),
    }
}

/// How the palm faces the edge, tried in order for each place on it: its normal turned from
/// straight down toward the object by this much, rad (the fingers rise as much over the top).
/// At 45° the palm meets a box's edge from outside and above — fingers over the top, thumb on
/// the side face — where the arm reaches more of the edge than palm-down.
pub const PALM_TILTS_RAD: [f64; 2] = [0.0, FRAC_PI_4];

/// The palm pose that pinches the top edge at `edge` (torso frame, m), whose outline's
/// outward normal there is `outward`: the normal (+z) down, turned `tilt_rad` toward the
/// object; the fingers (+x) pointing in across the edge, turned `yaw_rad` about the normal
/// (positive: counter-clockwise seen from above); the edge [`EDGE_AHEAD_OF_PALM_M`] ahead of
/// the palm origin and `rules.clearance_m` in front of the palm.
pub fn pinch_pose(
    rules: &GraspRules,
    edge: &Vector3<f64>,
    outward: &Vector3<f64>,
    tilt_rad: f64,
    yaw_rad: f64,
) -> Isometry3<f64> {
    let (sin, cos) = tilt_rad.sin_cos();
    let normal = -Vector3::z() * cos - outward * sin;
    let square = -outward * cos + Vector3::z() * sin;
    let fingers = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad) * square;
    let fingers = (fingers - normal * fingers.dot(&normal)).normalize();
    let position = edge - fingers * EDGE_AHEAD_OF_PALM_M - normal * rules.clearance_m;
    let third = normal.cross(&fingers);
    let axes = Matrix3::from_columns(&[fingers, third, normal]);
    Isometry3::from_parts(
        Translation3::from(position),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes)),
    )
}

/// The single-hand grasp of the object by `side`'s hand; the other arm and hand keep
/// `resting_rad`'s values (the executor in one-hand mode holds them where they are). The arm
/// posture is chosen as the bimanual grasp's is (`posture.rs`): its pregrasp — here straight
/// above the palm — solvable, its approach clear of the object, its lift trackable.
pub fn one_hand_grasp(
    model: &RobotModel,
    geometry: &ObjectGeometry,
    rules: &GraspRules,
    side: Side,
    resting_rad: &[f64; DOF],
) -> Result<OneHandGrasp, GraspError> {
    geometry.validate()?;
    check_rules(rules)?;
    if let Some(value) = resting_rad.iter().find(|value| !value.is_finite()) {
        return Err(GraspError::InvalidRule {
            name: "resting_rad",
            value: *value,
        });
    }
    // No squeeze in one-hand mode: the lift starts at the goal.
    let rules = GraspRules {
        squeeze_depth_m: 0.0,
        ..*rules
    };
    let body = approach::ArmBody::of(model, side);
    let arm = model.arm(side);
    let hug = posture::hug_seed(side);
    let quick = IkParams {
        max_iterations: 800,
        max_restarts: 7,
        position_tolerance_m: 1e-3,
        orientation_tolerance_rad: 1e-2,
        ..IkParams::default()
    };
    let params = IkParams {
        position_tolerance_m: 5e-4,
        orientation_tolerance_rad: 5e-3,
        ..IkParams::default()
    };
    // What a failure reports: the last posture search's reason, else the first place out of
    // the quick solve's reach.
    let mut reported_error = None;
    let mut searches = 0;
    // Toward the front is counter-clockwise for the right hand, clockwise for the left.
    let front = match side {
        Side::Left => -1.0,
        Side::Right => 1.0,
    };
    let tries = EDGE_TURNS_RAD.iter().flat_map(|turn| {
        PALM_TILTS_RAD.iter().flat_map(move |tilt| {
            FINGER_YAWS_RAD
                .iter()
                .map(move |yaw| (*turn, *tilt, front * *yaw))
        })
    });
    for (turn_rad, tilt_rad, yaw_rad) in tries {
        let (edge, outward) = edge_toward(geometry, &direction_from_side(side, turn_rad));
        let palm = pinch_pose(&rules, &edge, &outward, tilt_rad, yaw_rad);
        // One IK solve with a few restarts from the hug first: most places on the edge are
        // out of the arm's reach, and the posture search solves every one of its 97 seeds.
        // At most MAX_POSTURE_SEARCHES of those, so that a synthesis with no pinch answers
        // well within the inference gate's 0.5 s.
        if let Err(source) = arm.ik(&palm, &hug, &quick) {
            reported_error.get_or_insert(GraspError::Unreachable {
                side,
                palm_in_torso_m: palm.translation.vector.into(),
                source: Box::new(source),
            });
            continue;
        }
        if searches == MAX_POSTURE_SEARCHES {
            break;
        }
        searches += 1;
        match posture::reach(model, &body, geometry, side, &palm, &rules, &params) {
            Ok(q) => {
                let mut joints_rad = *resting_rad;
                joints_rad[side.arm()].copy_from_slice(&q);
                joints_rad[side.hand()].copy_from_slice(&opposed_thumb_preshape());
                return Ok(OneHandGrasp {
                    joints_rad,
                    side,
                    palm_in_torso: palm,
                    edge_turn_rad: turn_rad,
                    tilt_rad,
                    finger_yaw_rad: yaw_rad,
                });
            }
            Err(error) => {
                reported_error = Some(error);
            }
        }
    }
    Err(reported_error.unwrap_or(GraspError::InvalidRule {
        name: "EDGE_TURNS_RAD",
        value: f64::NAN,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::arm_q;
    use shm_schema::JOINT_LIMITS;

    /// The held-out bucket where its scene stands it: 16 cm rim radius, 26 cm tall.
    fn bucket() -> ObjectGeometry {
        ObjectGeometry {
            centroid_in_torso: Vector3::new(0.452, 0.048, 0.13),
            support_z_m: 0.0,
            top_z_m: 0.26,
            yaw_rad: 0.0,
            half_extent_m: [0.16, 0.16],
            profile: Profile::RoundWalled {
                top_radius_m: 0.16,
                bottom_radius_m: 0.13,
            },
        }
    }

    fn resting() -> [f64; DOF] {
        let mut q = [0.0f64; DOF];
        for (value, limit) in q.iter_mut().zip(JOINT_LIMITS.iter()) {
            *value = value.clamp(limit.lower_rad, limit.upper_rad);
        }
        q
    }

    #[test]
    fn the_right_hand_pinches_the_rim_with_its_thumb_opposed_and_the_left_arm_rests() {
        let model = RobotModel::own().expect("own model");
        let geometry = bucket();
        let rules = GraspRules::default();
        let grasp = one_hand_grasp(&model, &geometry, &rules, Side::Right, &resting())
            .expect("the rim is within the right arm's reach");
        let palm = grasp.palm_in_torso;
        let normal = palm.rotation * Vector3::z();
        let fingers = palm.rotation * Vector3::x();
        // Facing down onto the rim (at most 45° off), fingers reaching in across it.
        assert!(normal.z <= -FRAC_PI_4.cos() + 1e-9, "normal {normal:?}");
        let centre = geometry.centroid_in_torso;
        let edge = palm.translation.vector + fingers * EDGE_AHEAD_OF_PALM_M + normal * 0.01;
        let radius = ((edge.x - centre.x).powi(2) + (edge.y - centre.y).powi(2)).sqrt();
        let rim = geometry.half_width_at(1, geometry.top_z_m - PINCH_DEPTH_M);
        assert!(
            (radius - rim).abs() < 1e-9,
            "edge {radius} m from the axis, rim {rim} m"
        );
        assert!((edge.z - geometry.top_z_m).abs() < 1e-9, "{edge:?}");
        assert!(edge.y < centre.y, "the right hand's own side: {edge:?}");
        let inward = Vector3::new(centre.x - edge.x, centre.y - edge.y, 0.0).normalize();
        assert!(fingers.dot(&inward) > 0.5, "fingers {fingers:?}");
        // The arm reaches that palm.
        let reached = model
            .arm(Side::Right)
            .palm_pose(&arm_q(Side::Right, &grasp.joints_rad));
        let error_m = (reached.translation.vector - palm.translation.vector).norm();
        assert!(error_m < 1e-3, "{error_m} m");
        // The left arm and hand keep the resting values; the right hand is open, thumb across.
        let rest = resting();
        assert_eq!(grasp.joints_rad[Side::Left.arm()], rest[Side::Left.arm()]);
        assert_eq!(grasp.joints_rad[Side::Left.hand()], rest[Side::Left.hand()]);
        let hand = &grasp.joints_rad[Side::Right.hand()];
        assert!(hand[..THUMB_ROTATION].iter().all(|q| *q == 0.0), "{hand:?}");
        let rotation = JOINT_LIMITS[Side::Right.hand().start + THUMB_ROTATION];
        assert_eq!(hand[THUMB_ROTATION], rotation.upper_rad);
    }

    #[test]
    fn an_edge_out_of_reach_or_a_non_finite_rest_is_an_error_not_a_goal() {
        let model = RobotModel::own().expect("own model");
        let rules = GraspRules::default();
        let mut far = bucket();
        far.centroid_in_torso.x = 1.4;
        assert!(one_hand_grasp(&model, &far, &rules, Side::Right, &resting()).is_err());
        let mut rest = resting();
        rest[3] = f64::NAN;
        let error =
            one_hand_grasp(&model, &bucket(), &rules, Side::Right, &rest).expect_err("NaN rest");
        assert!(error.to_string().contains("resting_rad"), "{error}");
    }

    #[test]
    fn the_left_hand_pinches_on_its_own_side() {
        let model = RobotModel::own().expect("own model");
        let mut geometry = bucket();
        geometry.centroid_in_torso.y = -geometry.centroid_in_torso.y;
        let grasp = one_hand_grasp(
            &model,
            &geometry,
            &GraspRules::default(),
            Side::Left,
            &resting(),
        )
        .expect("the mirrored rim is within the left arm's reach");
        assert!(grasp.palm_in_torso.translation.vector.y > geometry.centroid_in_torso.y);
        assert_eq!(grasp.side, Side::Left);
    }
}
