//! Whether the executor's approach to a goal passes clear of the object and the table.
//!
//! The executor moves each arm from its rest posture, shoulders abducted (its q1), to the
//! pregrasp (q2: the goal's palm backed off along its normal) in a straight line in joint
//! space. One palm pose has several arm postures (a 7-joint arm; wrist roll ±2.2 rad are both
//! within the limits), and the line from q1 to some of them sweeps the hand through the object
//! (for a palm on a face that looks back at the torso, most do). This predicts that line — the
//! same q1, the same straight segment — and samples the hand and forearm along it against the
//! object's geometry, so the grasp can pick a posture whose approach is clear. The table is not
//! checked: the geometry knows its height, not its edges (a check against a guessed extent
//! turned down approaches that pass, and missed none that fail, on the shipped scenes).

use nalgebra::{Point3, Vector3};
use shm_schema::Side;

use super::geometry::{ObjectGeometry, Profile};
use crate::{ArmChain, ARM_JOINTS};

/// Points of the hand in the palm frame (x to the fingertips, y across, z the normal): the
/// palm and fingers plane and the thumb's tip (thumb side +y on the left hand, −y on the
/// right).
fn hand_points(side: Side) -> [Point3<f64>; 9] {
    let thumb = match side {
        Side::Left => 1.0,
        Side::Right => -1.0,
    };
    [
        Point3::new(-0.10, -0.045, 0.0),
        Point3::new(-0.10, 0.045, 0.0),
        Point3::new(0.0, -0.045, 0.0),
        Point3::new(0.0, 0.045, 0.0),
        Point3::new(0.15, -0.045, 0.0),
        Point3::new(0.15, 0.045, 0.0),
        Point3::new(0.07, 0.0, 0.0),
        Point3::new(0.0, thumb * 0.10, 0.035),
        Point3::new(-0.03, thumb * 0.05, 0.03),
    ]
}

/// Samples along the approach segment.
const SAMPLES: usize = 32;

/// Whether `point` (torso frame) lies within `margin_m` of the object.
fn collides(geometry: &ObjectGeometry, point: &Vector3<f64>, margin_m: f64) -> bool {
    if point.z < geometry.support_z_m - margin_m || point.z > geometry.top_z_m + margin_m {
        return false;
    }
    let offset = point - geometry.centroid_in_torso;
    match geometry.profile {
        Profile::BoxLike => {
            let u = offset.dot(&geometry.axis(0)).abs();
            let v = offset.dot(&geometry.axis(1)).abs();
            u < geometry.half_extent_m[0] + margin_m && v < geometry.half_extent_m[1] + margin_m
        }
        Profile::RoundWalled { .. } => {
            offset.xy().norm() < geometry.half_width_at(0, point.z) + margin_m
        }
        Profile::Ball { radius_m } => offset.norm() < radius_m + margin_m,
    }
}

/// Whether the straight joint-space segment from `start` to `pregrasp` keeps `arm`'s hand and
/// forearm `margin_m` clear of the object and above its support plane.
pub(crate) fn approach_is_clear(
    arm: &ArmChain,
    geometry: &ObjectGeometry,
    start: &[f64; ARM_JOINTS],
    pregrasp: &[f64; ARM_JOINTS],
    margin_m: f64,
) -> bool {
    let hand = hand_points(arm.side());
    for sample in 0..=SAMPLES {
        let t = sample as f64 / SAMPLES as f64;
        let mut q = [0.0; ARM_JOINTS];
        for (joint, value) in q.iter_mut().enumerate() {
            *value = start[joint] + t * (pregrasp[joint] - start[joint]);
        }
        let links = arm.link_poses(&q);
        let palm = arm.palm_pose(&q);
        // Elbow, mid-forearm and the two wrist joints (the link origins).
        let elbow = links[3].translation.vector;
        let wrist = links[5].translation.vector;
        let forearm = [
            elbow,
            0.5 * (elbow + wrist),
            links[4].translation.vector,
            wrist,
        ];
        let hits_hand = hand
            .iter()
            .any(|p| collides(geometry, &(palm * p).coords, margin_m));
        if hits_hand || forearm.iter().any(|p| collides(geometry, p, margin_m)) {
            if std::env::var_os("BDG_DEBUG_APPROACH").is_some() {
                let h: Vec<_> = hand
                    .iter()
                    .map(|p| (palm * p).coords)
                    .filter(|p| collides(geometry, p, margin_m))
                    .collect();
                let f: Vec<_> = forearm
                    .iter()
                    .filter(|p| collides(geometry, p, margin_m))
                    .collect();
                eprintln!("blocked at t={t:.2} goal={pregrasp:.2?}: hand {h:.3?} forearm {f:.3?}");
            }
            return false;
        }
    }
    true
}
