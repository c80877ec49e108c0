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
//! where the palms squeeze it out upwards: there the palms go to the equator instead. Where
//! an arm cannot reach a face at 45° (a face turned toward the front or the back) or the
//! fingers would reach under the table (a low basin), other tilts follow, each with the palm
//! as high as keeps the thumb over the edge ([`PalmTilt::THUMB_OVER_TOP`]).
//!
//! Which arm posture: a palm pose has several, and the executor moves to the goal in straight
//! joint-space lines from the arms' rest pose. The grasp takes the posture nearest the one the
//! arms hold the default box in, among those the executor can run: its pregrasp solvable from
//! the goal, its approach clear of the object and above the table, its squeeze and lift
//! trackable (`posture.rs`, `approach.rs`). When none exists the grasp is an error, not a
//! goal: a box yawed 45° straight ahead is such a case — the arm on the face that looks back
//! at the torso cannot come round to it — while shifted 13 cm toward that arm it is grasped
//! (`cargo run --release -p bdg_model --example reach_scan -- 0.28 0.28 0.30 45` maps where).

mod approach;
mod cloud;
mod geometry;
mod one_hand;
mod posture;

pub use geometry::{GeometryError, ObjectGeometry, Profile};
pub use one_hand::{
    one_hand_grasp, opposed_thumb_preshape, pinch_pose, OneHandGrasp, EDGE_AHEAD_OF_PALM_M,
    EDGE_TURNS_RAD, FINGER_YAWS_RAD, PALM_TILTS_RAD, PINCH_DEPTH_M,
};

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
    /// grasp of the module doc; flatter fingers keep clear of the table beside a low object,
    /// steeper ones reach palms turned toward the front or the back (a box yawed by 25–45°),
    /// which the wrist's ±26° pitch cannot at 45°.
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

impl GraspRules {
    /// The rules for an executor with this pregrasp back-off (m), lift height (m) and lateral
    /// shoulder roll of its approach start (rad), the rest the defaults: one rule for the
    /// executor's own grasp and for the ranking that predicts what that executor can run.
    pub fn for_executor(
        pregrasp_backoff_m: f64,
        lift_height_m: f64,
        lateral_shoulder_roll_rad: f64,
    ) -> Self {
        let defaults = GraspRules::default();
        let mut approach_start_rad = defaults.approach_start_rad;
        approach_start_rad[1] = lateral_shoulder_roll_rad;
        GraspRules {
            pregrasp_backoff_m,
            lift_height_m,
            approach_start_rad,
            ..defaults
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
                match posture::reach(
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
mod tests;
