//! The analytic bimanual grasp: symmetric palms about the object's centre, placed by its shape.
//! It is the scripted goal of `bdg demo --scripted` and the "no DDPM" baseline of the ablations
//! (symmetric open palms on the object), so it may use only what a cloud shows — the
//! [`ObjectGeometry`]: centre, support and top heights, horizontal principal axes and extents,
//! and a coarse [`Profile`] — whether that geometry comes from the simulator's truth or from a
//! cloud ([`ObjectGeometry::from_cloud`]).
//!
//! One rule per profile class, nothing per object:
//!
//! - **box-like**: palms on the two opposite faces whose normals are the box axis nearer the
//!   torso's y (for a box yawed by up to ±45°), centred on them, sized by the box's extent
//!   along that axis — not by a bounding box, which for a yawed box is wider than the faces
//!   are apart, so the palms would meet the box on an edge and push it away.
//! - **round-walled** (barrel, bucket, basin): palms on the wall along the torso's ±y, sized by
//!   the wall's diameter at the palm's height (a flared bucket is narrower below its rim).
//! - **ball**: palms at the equator with the fingers curled to wrap round it.
//!
//! Height of the palms on a box or a wall: not at the centroid but just below the top edge,
//! fingers tilted down. The H1-2 wrist stands about 1.5 cm proud of the palm plane behind the
//! palm, and the RH56DFTP thumb 2–4 cm proud on its side: with the fingers horizontal at the
//! centroid's height the palm never reaches a flat face (measured in the simulator: it stops
//! 4.9 cm off the face and only the thumbs press). With the palm a centimetre below the top
//! edge and the fingers 45° down, the thumb and the wrist pass over the top edge — the way a
//! person carries a box from the sides, thumbs on top. On a ball that height is its crown,
//! where the palms squeeze it out upwards: there the palms go to the equator instead.

mod approach;
mod cloud;
mod geometry;

pub use geometry::{GeometryError, ObjectGeometry, Profile};

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use shm_schema::{Side, DOF, HAND_DOF};

use crate::{IkError, IkParams, RobotModel, ARM_JOINTS};

/// How the palms and fingers meet the object, per profile class.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GraspRules {
    /// Palms stop this far outside the surface; the squeeze closes the gap, m.
    pub clearance_m: f64,
    /// Box or wall: how the palm meets the face, tried in order for each arm until it reaches
    /// the palm pose. The first (fingers 45° down, palm 1.2 cm below the top edge) is the
    /// grasp of the module doc; steeper fingers reach palms turned toward the front or the
    /// back (a box yawed by 25–45°), which the wrist's ±26° pitch cannot at 45°.
    pub tilts: [PalmTilt; 5],
    /// The executor's pregrasp: each palm is also reached this far back along its normal, m
    /// (`ExecutorConfig::pregrasp_backoff_m`; a goal whose pregrasp is out of reach is refused).
    pub pregrasp_backoff_m: f64,
    /// The executor's lift: each palm is also reached this far above the squeezed grasp, m
    /// (`ExecutorConfig::lift_height_m`; a grasp it cannot lift is no grasp).
    pub lift_height_m: f64,
    /// How far past the surface the squeeze drives a palm's command before both count as
    /// blocked (measured: 2–4 cm), m; the lift starts from there.
    pub squeeze_depth_m: f64,
    /// The executor's q1, the left arm's posture its approach leaves from (the rest pose, arms
    /// hanging, with `ExecutorConfig::lateral_shoulder_roll_rad`; mirrored for the right), rad.
    pub approach_start_rad: [f64; ARM_JOINTS],
    /// The hand and forearm must pass this far clear of the object on the way from there to
    /// the pregrasp, m.
    pub approach_margin_m: f64,
    /// Ball: fingers this far below horizontal, rad.
    pub ball_fingers_down_rad: f64,
    /// Ball: the hand preshape, `[little, ring, middle, index, thumb bend, thumb rotation]`,
    /// rad (0 = open), the same on both hands.
    pub ball_preshape_rad: [f64; HAND_DOF],
}

impl Default for GraspRules {
    fn default() -> Self {
        GraspRules {
            clearance_m: 0.01,
            tilts: PalmTilt::THUMB_OVER_TOP,
            pregrasp_backoff_m: 0.08,
            lift_height_m: 0.10,
            squeeze_depth_m: 0.05,
            approach_start_rad: [0.0, 1.0, 0.0, 1.57, 0.0, 0.0, 0.0],
            approach_margin_m: 0.02,
            ball_fingers_down_rad: 0.0,
            ball_preshape_rad: [0.3, 0.3, 0.3, 0.3, 0.0, 0.0],
        }
    }
}

/// Fingers' tilt and palm height on a box face or a wall.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PalmTilt {
    /// Fingers this far below horizontal, rad.
    pub fingers_down_rad: f64,
    /// Palm origin this far below the top edge, m (negative: above it).
    pub palm_below_top_m: f64,
}

impl PalmTilt {
    /// Thumb clearance above the top edge at every tilt of [`PalmTilt::THUMB_OVER_TOP`], m.
    pub const THUMB_MARGIN_M: f64 = 0.0026;

    /// Fingers 45°, 30°, 60°, 75°, 90° down, each palm as high as puts the lowest corner of
    /// the thumb's collision boxes that stands proud of the palm plane (hand open)
    /// [`THUMB_MARGIN_M`](Self::THUMB_MARGIN_M) above the top edge — so the thumb passes over
    /// it. The steeper the fingers, the more the thumb swings down beside the palm: at 45° the
    /// palm sits 1.2 cm below the edge, at 90° 3 cm above it (the fingers then take the face).
    /// 30° comes second, for an object so low (a basin) that fingers at 45° would reach under
    /// the table top; the steeper ones after it. Kept equal to the model's geometry by a test.
    pub const THUMB_OVER_TOP: [PalmTilt; 5] = [
        PalmTilt {
            fingers_down_rad: std::f64::consts::FRAC_PI_4,
            palm_below_top_m: 0.0120,
        },
        PalmTilt {
            fingers_down_rad: std::f64::consts::FRAC_PI_6,
            palm_below_top_m: 0.0173,
        },
        PalmTilt {
            fingers_down_rad: std::f64::consts::FRAC_PI_3,
            palm_below_top_m: 0.0056,
        },
        PalmTilt {
            fingers_down_rad: 5.0 * std::f64::consts::PI / 12.0,
            palm_below_top_m: -0.0080,
        },
        PalmTilt {
            fingers_down_rad: std::f64::consts::FRAC_PI_2,
            palm_below_top_m: -0.0302,
        },
    ];
}

/// Why no analytic grasp was found.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GraspError {
    /// The geometry was invalid.
    #[error(transparent)]
    Geometry(#[from] GeometryError),
    /// A rule value was not finite.
    #[error("grasp rule {name} = {value} is invalid")]
    InvalidRule {
        /// Field.
        name: &'static str,
        /// Value.
        value: f64,
    },
    /// Every arm posture that reaches the palm pose approaches it through the object or below
    /// its support.
    #[error("{side:?} palm at {palm_in_torso_m:?} m: every posture reaching it approaches through the object or the table")]
    ApproachBlocked {
        /// Which arm.
        side: Side,
        /// Where the palm should have gone.
        palm_in_torso_m: [f64; 3],
    },
    /// A palm pose was out of reach.
    #[error("{side:?} palm at {palm_in_torso_m:?} m is out of reach: {source}")]
    Unreachable {
        /// Which arm.
        side: Side,
        /// Where the palm should have gone.
        palm_in_torso_m: [f64; 3],
        /// The IK failure.
        source: Box<IkError>,
    },
}

/// The palm poses `[left, right]` on the faces across principal axis `axis` (0 or 1), each
/// palm normal (+z) pointing into the object, fingers (+x) forward and tilted down as
/// `tilts[side]` says, a ball's palms at its equator.
pub fn palm_poses_across(
    geometry: &ObjectGeometry,
    rules: &GraspRules,
    axis: usize,
    tilts: [PalmTilt; 2],
) -> [Isometry3<f64>; 2] {
    let centre = geometry.centroid_in_torso;
    // The outward normal of the left face: the axis, turned to point to the torso's +y.
    let mut left_outward = geometry.axis(axis);
    if left_outward.y < 0.0 || (left_outward.y == 0.0 && left_outward.x < 0.0) {
        left_outward = -left_outward;
    }
    // Along the face, forward.
    let mut along = Vector3::z().cross(&left_outward);
    if along.x < 0.0 {
        along = -along;
    }
    let pose = |outward: Vector3<f64>, tilt: PalmTilt| {
        let palm_z = match geometry.profile {
            Profile::Ball { .. } => centre.z,
            Profile::BoxLike | Profile::RoundWalled { .. } => {
                geometry.top_z_m - tilt.palm_below_top_m
            }
        };
        let half_width = geometry.half_width_at(axis, palm_z);
        let (sin, cos) = tilt.fingers_down_rad.sin_cos();
        let fingers = cos * along - sin * Vector3::z();
        let position =
            Vector3::new(centre.x, centre.y, palm_z) + outward * (half_width + rules.clearance_m);
        let normal = -outward;
        let third = normal.cross(&fingers);
        let axes = Matrix3::from_columns(&[fingers, third, normal]);
        Isometry3::from_parts(
            Translation3::from(position),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes)),
        )
    };
    [pose(left_outward, tilts[0]), pose(-left_outward, tilts[1])]
}

/// The tilts to try, in order, for the profile.
fn tilts_for(geometry: &ObjectGeometry, rules: &GraspRules) -> Vec<PalmTilt> {
    match geometry.profile {
        Profile::Ball { .. } => vec![PalmTilt {
            fingers_down_rad: rules.ball_fingers_down_rad,
            palm_below_top_m: 0.0,
        }],
        Profile::BoxLike | Profile::RoundWalled { .. } => rules.tilts.to_vec(),
    }
}

/// The principal axes to put the palms across, in order of preference: the one nearer the
/// torso's y (axis 1 by [`ObjectGeometry::yaw_rad`]'s convention). A box within 5° of 45° has
/// both pairs of faces about as square to the arms, and which axis is "nearer" then flips
/// with a hair of yaw: there the narrower pair comes first (its palms are closer together in
/// depth, so both arms reach), then the other.
pub fn palm_axes(geometry: &ObjectGeometry) -> &'static [usize] {
    match geometry.profile {
        Profile::BoxLike if geometry.yaw_rad.abs() > 40f64.to_radians() => {
            if geometry.half_extent_m[0] < geometry.half_extent_m[1] {
                &[0, 1]
            } else {
                &[1, 0]
            }
        }
        _ => &[1],
    }
}

/// The first-choice palm poses `[left, right]`: across the first of [`palm_axes`], fingers at
/// the first tilt. [`analytic_grasp`] reports the poses it actually chose.
pub fn palm_poses(geometry: &ObjectGeometry, rules: &GraspRules) -> [Isometry3<f64>; 2] {
    let tilt = tilts_for(geometry, rules)[0];
    palm_poses_across(geometry, rules, palm_axes(geometry)[0], [tilt; 2])
}

/// An analytic grasp: the goal and how it was chosen.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnalyticGrasp {
    /// The 26 goal values: arms by IK, hands at the profile's preshape, rad.
    pub joints_rad: [f64; DOF],
    /// The palm poses `[left, right]` the arms reach, torso frame.
    pub palms_in_torso: [Isometry3<f64>; 2],
    /// The principal axis the palms are across (0 or 1).
    pub across_axis: usize,
    /// How each palm meets its face.
    pub tilts: [PalmTilt; 2],
}

/// The hand preshape of the goal (per hand), by profile.
fn preshape(geometry: &ObjectGeometry, rules: &GraspRules) -> [f64; HAND_DOF] {
    match geometry.profile {
        Profile::Ball { .. } => rules.ball_preshape_rad,
        Profile::BoxLike | Profile::RoundWalled { .. } => [0.0; HAND_DOF],
    }
}

/// Seed of the IK: a configuration near the hug (found by IK on the default box).
fn hug_seed(side: Side) -> [f64; ARM_JOINTS] {
    let mirror = match side {
        Side::Left => 1.0,
        Side::Right => -1.0,
    };
    [
        -0.97,
        0.82 * mirror,
        -mirror,
        -0.26,
        -2.0 * mirror,
        0.4 * mirror,
        1.27 * mirror,
    ]
}

fn check_rules(rules: &GraspRules) -> Result<(), GraspError> {
    let named = [
        ("clearance_m", rules.clearance_m),
        ("ball_fingers_down_rad", rules.ball_fingers_down_rad),
        ("pregrasp_backoff_m", rules.pregrasp_backoff_m),
        ("lift_height_m", rules.lift_height_m),
        ("squeeze_depth_m", rules.squeeze_depth_m),
        ("approach_margin_m", rules.approach_margin_m),
    ];
    let start = rules
        .approach_start_rad
        .iter()
        .map(|v| ("approach_start_rad", *v));
    let tilts = rules.tilts.iter().flat_map(|t| {
        [
            ("tilts.fingers_down_rad", t.fingers_down_rad),
            ("tilts.palm_below_top_m", t.palm_below_top_m),
        ]
    });
    let preshape = rules
        .ball_preshape_rad
        .iter()
        .map(|v| ("ball_preshape_rad", *v));
    for (name, value) in named.into_iter().chain(tilts).chain(preshape).chain(start) {
        if !value.is_finite() {
            return Err(GraspError::InvalidRule { name, value });
        }
    }
    Ok(())
}

/// Step of the squeeze-and-lift tracking check, m.
const TRACKING_STEP_M: f64 = 0.01;

/// Pseudo-random IK seeds tried after [`hug_seed`].
const EXTRA_SEEDS: usize = 96;

/// Joints of the 7-joint arm whose sign flips between the left arm and its mirror image (the
/// shoulder roll and yaw, the wrist's three); pitch and elbow are the same on both sides.
const MIRRORED_JOINTS: [bool; ARM_JOINTS] = [false, true, true, false, true, true, true];

/// `left`, a left-arm configuration, for `side`.
fn mirrored(side: Side, left: &[f64; ARM_JOINTS]) -> [f64; ARM_JOINTS] {
    let mut q = *left;
    if side == Side::Right {
        for (value, flips) in q.iter_mut().zip(MIRRORED_JOINTS) {
            if flips {
                *value = -*value;
            }
        }
    }
    q
}

/// The IK seeds of `side`: [`hug_seed`], then [`EXTRA_SEEDS`] configurations drawn uniformly
/// within the left arm's limits by a fixed generator, mirrored for the right arm — so a
/// mirrored object gets the mirrored grasp, which the solver's own restarts do not promise.
fn seeds(model: &RobotModel, side: Side) -> Vec<[f64; ARM_JOINTS]> {
    let limits = model.arm(Side::Left).limits();
    let mut state: u64 = 0x6A09_E667_F3BC_C908;
    let mut next_unit = || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut seeds = vec![hug_seed(side)];
    for _ in 0..EXTRA_SEEDS {
        let mut q = [0.0; ARM_JOINTS];
        for (joint, value) in q.iter_mut().enumerate() {
            let limit = limits[joint];
            *value = limit.lower_rad + (limit.upper_rad - limit.lower_rad) * next_unit();
        }
        seeds.push(mirrored(side, &q));
    }
    seeds
}

/// Joint values of `side`'s arm with its palm at `palm` nearest the hug posture: every seed
/// of [`seeds`] is solved without restarts, and among the solutions the executor can also
/// plan from ([`plannable`]) the one nearest [`hug_seed`] wins — the posture the arms hold
/// the default box in (elbow out, wrist natural), from which the executor's joint-space
/// approach is known to pass clear of the table and the object.
fn reach(
    model: &RobotModel,
    body: &approach::ArmBody,
    geometry: &ObjectGeometry,
    side: Side,
    palm: &Isometry3<f64>,
    rules: &GraspRules,
    params: &IkParams,
) -> Result<[f64; ARM_JOINTS], GraspError> {
    let arm = model.arm(side);
    let hug = hug_seed(side);
    let single = IkParams {
        max_restarts: 0,
        max_iterations: params.iterations_per_seed,
        ..*params
    };
    let mut best: Option<(f64, [f64; ARM_JOINTS])> = None;
    let mut first_error = None;
    for seed in seeds(model, side) {
        let result = arm.ik(palm, &seed, &single).and_then(|solution| {
            plannable(model, side, palm, &solution.q, rules).map(|q2| (solution.q, q2))
        });
        match result {
            Ok((q, q2)) => {
                let start = mirrored(side, &rules.approach_start_rad);
                let margin_m = rules.approach_margin_m;
                if !approach::approach_is_clear(model, body, side, geometry, &start, &q2, margin_m)
                {
                    continue;
                }
                let distance: f64 = q.iter().zip(&hug).map(|(a, b)| (a - b).powi(2)).sum();
                if best.is_none_or(|(d, _)| distance < d) {
                    best = Some((distance, q));
                }
            }
            Err(error) => {
                first_error.get_or_insert(error);
            }
        }
    }
    let palm_in_torso_m = palm.translation.vector.into();
    match (best, first_error) {
        (Some((_, q)), _) => Ok(q),
        (None, None) => Err(GraspError::ApproachBlocked {
            side,
            palm_in_torso_m,
        }),
        (None, Some(source)) => Err(GraspError::Unreachable {
            side,
            palm_in_torso_m,
            source: Box::new(source),
        }),
    }
}

/// The pregrasp configuration the executor plans from `goal`, if it can: the pregrasp (the
/// palm backed off along its normal) solved from the goal as the executor solves it — its own
/// first seed, 1 mm and 0.01 rad — without restarts, so the insertion stays in the goal's
/// branch; and the squeeze and the lift, which its differential IK tracks from there: the
/// palm driven [`GraspRules::squeeze_depth_m`] past the clearance, then raised
/// [`GraspRules::lift_height_m`], followed in 1 cm steps each seeded by the last, as a
/// tracking controller would (a lifted pose reachable only in another branch is not).
fn plannable(
    model: &RobotModel,
    side: Side,
    palm: &Isometry3<f64>,
    goal: &[f64; ARM_JOINTS],
    rules: &GraspRules,
) -> Result<[f64; ARM_JOINTS], IkError> {
    let arm = model.arm(side);
    let normal = palm.rotation * Vector3::z();
    let shifted = |offset: Vector3<f64>| {
        Isometry3::from_parts(
            Translation3::from(palm.translation.vector + offset),
            palm.rotation,
        )
    };
    let executor_like = IkParams {
        position_tolerance_m: 1e-3,
        orientation_tolerance_rad: 1e-2,
        max_restarts: 0,
        max_iterations: IkParams::default().iterations_per_seed,
        ..IkParams::default()
    };
    let pregrasp = arm.ik(
        &shifted(-rules.pregrasp_backoff_m * normal),
        goal,
        &executor_like,
    )?;
    let squeeze = (rules.clearance_m + rules.squeeze_depth_m) * normal;
    let lift = rules.lift_height_m * Vector3::z();
    let path_m = squeeze.norm() + lift.norm();
    let steps = (path_m / TRACKING_STEP_M).ceil().max(1.0) as usize;
    let mut q = *goal;
    for step in 1..=steps {
        // Along the squeeze, then up.
        let travelled = path_m * step as f64 / steps as f64;
        let offset = if travelled <= squeeze.norm() {
            normal * travelled
        } else {
            squeeze + Vector3::z() * (travelled - squeeze.norm())
        };
        q = arm.ik(&shifted(offset), &q, &executor_like)?.q;
    }
    Ok(pregrasp.q)
}

/// The analytic grasp of the object: across the first of [`palm_axes`] both arms reach, each
/// arm at the first finger tilt it reaches, hands at the profile's preshape.
pub fn analytic_grasp(
    model: &RobotModel,
    geometry: &ObjectGeometry,
    rules: &GraspRules,
) -> Result<AnalyticGrasp, GraspError> {
    geometry.validate()?;
    check_rules(rules)?;
    let params = IkParams {
        position_tolerance_m: 5e-4,
        orientation_tolerance_rad: 5e-3,
        ..IkParams::default()
    };
    let tilts = tilts_for(geometry, rules);
    let bodies = Side::BOTH.map(|side| approach::ArmBody::of(model, side));
    let mut first_error = None;
    'axes: for &axis in palm_axes(geometry) {
        let mut grasp = AnalyticGrasp {
            joints_rad: [0.0; DOF],
            palms_in_torso: [Isometry3::identity(); 2],
            across_axis: axis,
            tilts: [tilts[0]; 2],
        };
        for side in Side::BOTH {
            let mut reached = false;
            for &tilt in &tilts {
                let palm = palm_poses_across(geometry, rules, axis, [tilt; 2])[side.index()];
                match reach(
                    model,
                    &bodies[side.index()],
                    geometry,
                    side,
                    &palm,
                    rules,
                    &params,
                ) {
                    Ok(q) => {
                        grasp.joints_rad[side.arm()].copy_from_slice(&q);
                        grasp.palms_in_torso[side.index()] = palm;
                        grasp.tilts[side.index()] = tilt;
                        reached = true;
                        break;
                    }
                    Err(error) => {
                        first_error.get_or_insert(error);
                    }
                }
            }
            if !reached {
                continue 'axes;
            }
        }
        let hand = preshape(geometry, rules);
        for side in Side::BOTH {
            grasp.joints_rad[side.hand()].copy_from_slice(&hand);
        }
        return Ok(grasp);
    }
    Err(first_error.unwrap_or(GraspError::InvalidRule {
        name: "tilts",
        value: f64::NAN,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_box() -> ObjectGeometry {
        ObjectGeometry::upright_box(Vector3::new(0.45, 0.0, 0.125), [0.30, 0.40, 0.25], 0.0)
            .expect("box")
    }

    #[test]
    fn palms_face_each_other_on_opposite_faces_below_the_top_edge() {
        let rules = GraspRules::default();
        let [left, right] = palm_poses(&default_box(), &rules);
        assert!((left.translation.vector.y - 0.21).abs() < 1e-12);
        assert!((right.translation.vector.y + 0.21).abs() < 1e-12);
        assert!((left.translation.vector.z - 0.238).abs() < 1e-12);
        let left_normal = left.rotation * Vector3::z();
        let right_normal = right.rotation * Vector3::z();
        assert!((left_normal + Vector3::y()).norm() < 1e-12);
        assert!((right_normal - Vector3::y()).norm() < 1e-12);
        let fingers = left.rotation * Vector3::x();
        assert!(fingers.x > 0.7 && fingers.z < -0.7);
    }

    #[test]
    fn the_palms_of_a_30_degree_box_lie_on_its_faces_along_its_normals() {
        let rules = GraspRules::default();
        let yaw = 30f64.to_radians();
        let centre = Vector3::new(0.45, 0.02, 0.125);
        let geometry = ObjectGeometry::upright_box(centre, [0.30, 0.40, 0.25], yaw).expect("box");
        // The box's own y axis (its 0.40 m extent) is the one nearer the torso's y.
        let face_normal = Vector3::new(-yaw.sin(), yaw.cos(), 0.0);
        let [left, right] = palm_poses(&geometry, &rules);
        for (palm, outward) in [(left, face_normal), (right, -face_normal)] {
            let normal = palm.rotation * Vector3::z();
            assert!((normal + outward).norm() < 1e-9, "normal {normal:?}");
            // Centred on the face, a clearance outside it.
            let offset = palm.translation.vector - centre;
            assert!((offset.dot(&outward) - 0.21).abs() < 1e-9, "{offset:?}");
            let along = Vector3::new(yaw.cos(), yaw.sin(), 0.0);
            assert!(offset.dot(&along).abs() < 1e-9, "{offset:?}");
            // Fingers along the face, tilted down.
            let fingers = palm.rotation * Vector3::x();
            assert!(fingers.dot(&outward).abs() < 1e-9 && fingers.z < -0.7);
        }
        // The arms reach palms on those faces, at whichever tilt each arm reached.
        let model = RobotModel::own().expect("own model loads");
        let grasp = analytic_grasp(&model, &geometry, &rules).expect("reachable");
        for (side, outward) in [(Side::Left, face_normal), (Side::Right, -face_normal)] {
            let reached = model
                .arm(side)
                .palm_pose(&crate::arm_q(side, &grasp.joints_rad));
            let chosen = grasp.palms_in_torso[side.index()];
            let position_error = (reached.translation.vector - chosen.translation.vector).norm();
            assert!(position_error < 1e-3, "{side:?}: {position_error} m");
            let normal = reached.rotation * Vector3::z();
            assert!(
                normal.angle(&-outward) < 0.01,
                "{side:?}: normal {normal:?}"
            );
            let offset = chosen.translation.vector - centre;
            assert!((offset.dot(&outward) - 0.21).abs() < 1e-9, "{offset:?}");
        }
    }

    /// Corners of the thumb links' collision boxes, hand open, in `side`'s palm frame, that
    /// stand proud of the palm plane (toward the object).
    fn proud_thumb_corners(model: &RobotModel, side: Side) -> Vec<Vector3<f64>> {
        let q = [0.0; DOF];
        let palm = model.arm(side).palm_pose(&crate::arm_q(side, &q));
        let poses = model.all_link_poses(&RobotModel::joint_map_26(&q));
        let mut corners = Vec::new();
        for link in &model.urdf().links {
            if !(link.name.starts_with(side.prefix()) && link.name.contains("thumb")) {
                continue;
            }
            let link_in_torso = poses[&link.name];
            for collision in &link.collision {
                let urdf_rs::Geometry::Box { size } = &collision.geometry else {
                    continue;
                };
                let [x, y, z] = collision.origin.xyz.0;
                let [roll, pitch, yaw] = collision.origin.rpy.0;
                let origin = Isometry3::from_parts(
                    Translation3::new(x, y, z),
                    UnitQuaternion::from_euler_angles(roll, pitch, yaw),
                );
                for corner in 0..8 {
                    let sign = |bit: usize| if corner & bit == 0 { -0.5 } else { 0.5 };
                    let local = nalgebra::Point3::new(
                        sign(1) * size[0],
                        sign(2) * size[1],
                        sign(4) * size[2],
                    );
                    let in_palm = palm.inverse() * (link_in_torso * (origin * local));
                    if in_palm.z > 0.002 {
                        corners.push(in_palm.coords);
                    }
                }
            }
        }
        corners
    }

    #[test]
    fn each_tilts_palm_height_puts_the_thumb_just_over_the_top_edge() {
        let model = RobotModel::own().expect("own model loads");
        let geometry = default_box();
        for side in Side::BOTH {
            let corners = proud_thumb_corners(&model, side);
            assert!(
                corners.len() >= 8,
                "{side:?}: {} thumb corners",
                corners.len()
            );
            for tilt in PalmTilt::THUMB_OVER_TOP {
                let palm = palm_poses_across(&geometry, &GraspRules::default(), 1, [tilt; 2])
                    [side.index()];
                let lowest_m = corners
                    .iter()
                    .map(|c| (palm * nalgebra::Point3::from(*c)).z)
                    .fold(f64::INFINITY, f64::min);
                let above_top_m = lowest_m - geometry.top_z_m;
                assert!(
                    (above_top_m - PalmTilt::THUMB_MARGIN_M).abs() < 5e-4,
                    "{side:?} fingers {:.0}° down: thumb {above_top_m:.4} m above the top edge",
                    tilt.fingers_down_rad.to_degrees()
                );
            }
        }
    }

    #[test]
    fn a_balls_palms_are_at_its_centre_height_and_its_fingers_curl() {
        let rules = GraspRules::default();
        let geometry = ObjectGeometry {
            centroid_in_torso: Vector3::new(0.45, 0.0, 0.15),
            support_z_m: 0.0,
            top_z_m: 0.30,
            yaw_rad: 0.0,
            half_extent_m: [0.15; 2],
            profile: Profile::Ball { radius_m: 0.15 },
        };
        let [left, right] = palm_poses(&geometry, &rules);
        for palm in [left, right] {
            assert!((palm.translation.vector.z - 0.15).abs() < 1e-12);
            assert!((palm.translation.vector.y.abs() - 0.16).abs() < 1e-12);
        }
        let model = RobotModel::own().expect("own model loads");
        let goal = analytic_grasp(&model, &geometry, &rules)
            .expect("reachable")
            .joints_rad;
        for side in Side::BOTH {
            let fingers = &goal[side.hand()][..4];
            assert!(fingers.iter().all(|q| *q > 0.1), "{fingers:?}");
        }
    }

    #[test]
    fn a_walls_palms_are_as_far_apart_as_the_wall_at_their_height() {
        let rules = GraspRules::default();
        let geometry = ObjectGeometry {
            centroid_in_torso: Vector3::new(0.45, 0.05, 0.13),
            support_z_m: 0.0,
            top_z_m: 0.26,
            yaw_rad: 0.0,
            half_extent_m: [0.16; 2],
            profile: Profile::RoundWalled {
                top_radius_m: 0.16,
                bottom_radius_m: 0.13,
            },
        };
        let [left, right] = palm_poses(&geometry, &rules);
        let z = 0.26 - rules.tilts[0].palm_below_top_m;
        let radius = 0.13 + 0.03 * z / 0.26;
        assert!((left.translation.vector.y - 0.05 - radius - 0.01).abs() < 1e-12);
        assert!((right.translation.vector.y - 0.05 + radius + 0.01).abs() < 1e-12);
        assert!((left.translation.vector.z - z).abs() < 1e-12);
    }

    #[test]
    fn nan_geometry_or_rules_are_rejected() {
        let model = RobotModel::own().expect("own model loads");
        let mut geometry = default_box();
        geometry.centroid_in_torso.x = f64::NAN;
        assert!(matches!(
            analytic_grasp(&model, &geometry, &GraspRules::default()),
            Err(GraspError::Geometry(_))
        ));
        let mut geometry = default_box();
        geometry.half_extent_m[1] = 0.0;
        assert!(matches!(
            analytic_grasp(&model, &geometry, &GraspRules::default()),
            Err(GraspError::Geometry(_))
        ));
        let rules = GraspRules {
            clearance_m: f64::NAN,
            ..GraspRules::default()
        };
        assert!(matches!(
            analytic_grasp(&model, &default_box(), &rules),
            Err(GraspError::InvalidRule { .. })
        ));
    }
}
