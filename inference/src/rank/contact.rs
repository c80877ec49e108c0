//! Where the squeeze first meets the object. The executor drives each palm toward the palms'
//! midpoint until the hand is blocked; what blocks it is the first part of the hand to reach
//! the object along that line — the palm, or a curled finger, the thumb, the palm's edge when
//! it is tilted to the surface. That distance sizes the squeeze the arm must be able to follow
//! (`track.rs`).
//!
//! The object is the solid `ObjectGeometry::from_cloud` makes of the cloud (the box, the
//! flared wall or the ball the analytic grasp uses), so the hidden faces are there too; rays
//! from the palm origin and from every corner of the hand's collision boxes are traced into it
//! by sphere tracing on a distance bound.

use bdg_model::grasp::{ObjectGeometry, Profile};
use nalgebra::Vector3;

/// A ray is on the surface within this, m.
const HIT_M: f64 = 5e-4;
/// Most steps of one trace (a ray that grazes an edge creeps; it counts as a miss).
const MAX_STEPS: usize = 64;

/// A lower bound of the distance from `point` to the object's solid, exact inside (negative)
/// and on the faces: the largest signed distance to its bounding planes (the box's six faces,
/// the wall's cone and its two caps), or to the ball's sphere.
pub(super) fn distance_bound_m(geometry: &ObjectGeometry, point: &Vector3<f64>) -> f64 {
    let centre = geometry.centroid_in_torso;
    let above_top = point.z - geometry.top_z_m;
    let below_support = geometry.support_z_m - point.z;
    let caps = above_top.max(below_support);
    match geometry.profile {
        Profile::BoxLike => {
            let (sin, cos) = geometry.yaw_rad.sin_cos();
            let offset = point - centre;
            let along = [
                (cos * offset.x + sin * offset.y).abs(),
                (-sin * offset.x + cos * offset.y).abs(),
            ];
            let sides =
                (along[0] - geometry.half_extent_m[0]).max(along[1] - geometry.half_extent_m[1]);
            sides.max(caps)
        }
        Profile::RoundWalled {
            top_radius_m,
            bottom_radius_m,
        } => {
            let height = (geometry.top_z_m - geometry.support_z_m).max(1e-6);
            let slope = (top_radius_m - bottom_radius_m) / height;
            let radius = bottom_radius_m + slope * (point.z - geometry.support_z_m);
            let radial = (point.xy() - centre.xy()).norm();
            // Distance to the cone's side, not to the radius at this height.
            let wall = (radial - radius) / (1.0 + slope * slope).sqrt();
            wall.max(caps)
        }
        Profile::Ball { radius_m } => (point - centre).norm() - radius_m,
    }
}

/// How far `origin` travels along `direction` (unit) before it reaches the object, m: 0 when
/// it starts inside; None when it passes it within `max_m`.
pub(super) fn travel_to_surface_m(
    geometry: &ObjectGeometry,
    origin: &Vector3<f64>,
    direction: &Vector3<f64>,
    max_m: f64,
) -> Option<f64> {
    let mut travelled = 0.0;
    for _ in 0..MAX_STEPS {
        let distance = distance_bound_m(geometry, &(origin + travelled * direction));
        if distance < HIT_M {
            return Some(travelled);
        }
        travelled += distance;
        if travelled > max_m {
            return None;
        }
    }
    None
}
