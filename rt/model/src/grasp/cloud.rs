//! The object's geometry from its partial cloud (the perception's `ObjectCloud`, torso frame),
//! what the robot itself can know. A single head-camera view sees the top and the front of the
//! object, not its back or underside; each quantity is estimated from what that view does show:
//!
//! - **top height**: the highest points (the top face, a rim, a crown), a robust maximum.
//! - **support height**: the lowest points — the foot of the front wall, which the camera sees
//!   down to the table; a ball hides its bottom, so for it the sphere fit gives it instead.
//! - **footprint, yaw and extents**: the smallest rectangle around the points seen from above.
//!   Looking down, the camera sees the whole top face of a box and the whole rim of a vessel,
//!   so the rectangle spans the full footprint even though the back faces are hidden.
//! - **profile**: a sphere fitted to all points (least squares) that leaves a residual below
//!   [`BALL_FIT_RMS_FRACTION`] of its radius makes a ball; otherwise the top band's outline
//!   decides: a rectangle has points in the corners of its smallest enclosing rectangle, a
//!   circle none (its outline stays 0.41 of its radius from each); at least
//!   [`BOX_CORNERS_SEEN`] of the four make a box, so a corner the view cuts off (the image
//!   edge, the segmentation) still leaves one.
//! - **axis and radii of a round wall**: a circle through the corners of the top band's convex
//!   outline — the rim's (or the top disc's) outer edge; where the image's edge cuts the rim,
//!   the cut is one straight hull edge whose two ends still lie on the circle, so the fit
//!   holds. The radii: the top band's farthest points from that axis (the rim's outer edge),
//!   and those of a band just above the support (the front wall's foot), extrapolated to the
//!   support.

use nalgebra::{Matrix3, Matrix4, Vector2, Vector3, Vector4};

use super::geometry::{convex_hull, min_area_rectangle, GeometryError, ObjectGeometry, Profile};

/// Fewest points a geometry is estimated from.
pub const MIN_CLOUD_POINTS: usize = 30;

/// A sphere fit leaving an RMS residual below this fraction of its radius makes a ball.
pub const BALL_FIT_RMS_FRACTION: f64 = 0.04;

/// Corners of the top outline's enclosing rectangle with a point near them that make a box
/// (a circle cut by the image's edge can put points near two, never three).
pub const BOX_CORNERS_SEEN: usize = 3;

/// "Near a corner": within this fraction of the rectangle's shorter half side — half the
/// 0.41 of its radius a circle's outline stays from the corners of its square, so a round rim
/// never has one; a box's corner loses points to the segmentation's edge trimming and the
/// downsampling (measured: 1.9 cm at a 28 cm box's near corner) — m/m ...
const CORNER_FRACTION: f64 = 0.2;
/// ... but at least this, m (the cloud's point spacing).
const CORNER_MIN_M: f64 = 0.012;

/// Height of the top and bottom bands, as a fraction of the object's height (at most 3 cm).
const BAND_FRACTION: f64 = 0.15;
const BAND_MAX_M: f64 = 0.03;

/// The wall's low band starts this far above the lowest points, m.
const FOOT_LIFT_M: f64 = 0.012;

/// Which fraction of points may lie beyond a robust extreme (noise and stray points).
const EXTREME_FRACTION: f64 = 0.01;

/// The value below which `fraction` of `values` lie (sorts `values`).
fn quantile(values: &mut [f64], fraction: f64) -> f64 {
    values.sort_by(f64::total_cmp);
    let index = ((values.len() - 1) as f64 * fraction.clamp(0.0, 1.0)).round() as usize;
    values[index]
}

/// Least-squares circle through `points` (|p|² = 2 c·p + d): centre and radius.
fn fit_circle(points: &[Vector2<f64>]) -> Option<(Vector2<f64>, f64)> {
    if points.len() < 3 {
        return None;
    }
    let mean = points.iter().sum::<Vector2<f64>>() / points.len() as f64;
    let mut normal = Matrix3::<f64>::zeros();
    let mut rhs = Vector3::<f64>::zeros();
    for p in points {
        let q = p - mean;
        let row = Vector3::new(2.0 * q.x, 2.0 * q.y, 1.0);
        normal += row * row.transpose();
        rhs += row * q.norm_squared();
    }
    let solution = normal.lu().solve(&rhs)?;
    let centre = Vector2::new(solution.x, solution.y);
    let radius_squared = solution.z + centre.norm_squared();
    (radius_squared.is_finite() && radius_squared > 0.0)
        .then(|| (centre + mean, radius_squared.sqrt()))
}

/// Least-squares sphere through `points` (|p|² = 2 c·p + d): centre, radius, RMS residual.
fn fit_sphere(points: &[Vector3<f64>]) -> Option<(Vector3<f64>, f64, f64)> {
    let mean = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let mut normal = Matrix4::<f64>::zeros();
    let mut rhs = Vector4::<f64>::zeros();
    for p in points {
        let q = p - mean;
        let row = Vector4::new(2.0 * q.x, 2.0 * q.y, 2.0 * q.z, 1.0);
        normal += row * row.transpose();
        rhs += row * q.norm_squared();
    }
    let solution = normal.lu().solve(&rhs)?;
    let centre = Vector3::new(solution.x, solution.y, solution.z);
    let radius_squared = solution.w + centre.norm_squared();
    if !(radius_squared.is_finite() && radius_squared > 0.0) {
        return None;
    }
    let radius = radius_squared.sqrt();
    let rms = (points
        .iter()
        .map(|p| ((p - mean - centre).norm() - radius).powi(2))
        .sum::<f64>()
        / points.len() as f64)
        .sqrt();
    Some((centre + mean, radius, rms))
}

impl ObjectGeometry {
    /// The geometry of the object whose partial cloud (torso frame, m) is `points_in_torso`.
    /// Fewer than [`MIN_CLOUD_POINTS`] points, a NaN or infinite point, or points spanning no
    /// area or height are errors.
    pub fn from_cloud(points_in_torso: &[[f32; 3]]) -> Result<Self, GeometryError> {
        if points_in_torso.len() < MIN_CLOUD_POINTS {
            return Err(GeometryError::TooFewPoints {
                count: points_in_torso.len(),
                min: MIN_CLOUD_POINTS,
            });
        }
        let mut points = Vec::with_capacity(points_in_torso.len());
        for (index, point) in points_in_torso.iter().enumerate() {
            if !point.iter().all(|v| v.is_finite()) {
                return Err(GeometryError::NonFinitePoint {
                    index,
                    point: *point,
                });
            }
            points.push(Vector3::new(
                f64::from(point[0]),
                f64::from(point[1]),
                f64::from(point[2]),
            ));
        }
        let mut heights: Vec<f64> = points.iter().map(|p| p.z).collect();
        let top_z = quantile(&mut heights, 1.0 - EXTREME_FRACTION);
        let low_z = quantile(&mut heights, EXTREME_FRACTION);
        let height = top_z - low_z;
        // Every point is finite here, so the height is too.
        if height <= 1e-3 {
            return Err(GeometryError::Degenerate {
                what: "height",
                value_m: height,
            });
        }

        if let Some((centre, radius_m, rms)) = fit_sphere(&points) {
            if rms < BALL_FIT_RMS_FRACTION * radius_m && radius_m < 2.0 * height {
                return ObjectGeometry::ball(centre, radius_m);
            }
        }

        let band = (BAND_FRACTION * height).min(BAND_MAX_M);
        let top_band: Vec<Vector2<f64>> = points
            .iter()
            .filter(|p| p.z >= top_z - band)
            .map(|p| p.xy())
            .collect();
        let outline = min_area_rectangle(&top_band)?;
        let centre_z = 0.5 * (top_z + low_z);
        let near_m = (CORNER_FRACTION * outline.half_extent_m[0].min(outline.half_extent_m[1]))
            .max(CORNER_MIN_M);
        let corners_seen = outline
            .corners()
            .iter()
            .filter(|corner| top_band.iter().any(|p| (p - *corner).norm() < near_m))
            .count();
        let geometry = if corners_seen < BOX_CORNERS_SEEN {
            let axis =
                fit_circle(&convex_hull(&top_band)).map_or(outline.centre, |(centre, _)| centre);
            let distances = |keep: &dyn Fn(f64) -> bool| {
                let mut d: Vec<f64> = points
                    .iter()
                    .filter(|p| keep(p.z))
                    .map(|p| (p.xy() - axis).norm())
                    .collect();
                if d.is_empty() {
                    f64::NAN
                } else {
                    quantile(&mut d, 1.0 - EXTREME_FRACTION)
                }
            };
            // The wall's radius at the top and in a band just above the support (lifted off
            // it: the perception gives back to the object the table it sees under a flared
            // rim, and the inner floor shows through a vessel's opening), the outermost
            // points of each; extrapolated linearly down to the support.
            let top_radius_m = distances(&|z| z >= top_z - band);
            let low_from = low_z + FOOT_LIFT_M;
            let low_to = low_from + band;
            let low_radius_m = distances(&|z| (low_from..=low_to).contains(&z));
            let slope = (top_radius_m - low_radius_m) / (top_z - low_to).max(1e-3);
            let bottom_radius_m = low_radius_m - slope * (low_to - low_z);
            ObjectGeometry {
                centroid_in_torso: Vector3::new(axis.x, axis.y, centre_z),
                support_z_m: low_z,
                top_z_m: top_z,
                yaw_rad: 0.0,
                half_extent_m: [top_radius_m.max(bottom_radius_m); 2],
                profile: Profile::RoundWalled {
                    top_radius_m,
                    bottom_radius_m,
                },
            }
        } else {
            // The whole cloud's outline: the top face plus the front faces' edges.
            let footprint: Vec<Vector2<f64>> = points.iter().map(|p| p.xy()).collect();
            let rectangle = min_area_rectangle(&footprint)?;
            ObjectGeometry {
                centroid_in_torso: Vector3::new(rectangle.centre.x, rectangle.centre.y, centre_z),
                support_z_m: low_z,
                top_z_m: top_z,
                yaw_rad: rectangle.yaw_rad,
                half_extent_m: rectangle.half_extent_m,
                profile: Profile::BoxLike,
            }
        };
        geometry.validate()?;
        Ok(geometry)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A noise-free partial view of an upright box: its top face and the two faces that look
    /// towards a camera behind and above it (−x and, for a yaw, the side toward the camera).
    fn box_cloud(centre: Vector3<f64>, size: [f64; 3], yaw: f64) -> Vec<[f32; 3]> {
        let (s, c) = yaw.sin_cos();
        let u = Vector3::new(c, s, 0.0);
        let v = Vector3::new(-s, c, 0.0);
        let [hx, hy, hz] = size.map(|e| e / 2.0);
        let mut points = Vec::new();
        let n = 24;
        for i in 0..=n {
            for j in 0..=n {
                let a = -1.0 + 2.0 * i as f64 / n as f64;
                let b = -1.0 + 2.0 * j as f64 / n as f64;
                // top face
                points.push(centre + u * a * hx + v * b * hy + Vector3::z() * hz);
                // the face toward −u (toward the torso for small yaw)
                points.push(centre - u * hx + v * a * hy + Vector3::z() * b * hz);
                // the face toward ∓v that the camera sees too
                let side = if yaw >= 0.0 { -1.0 } else { 1.0 };
                if yaw.abs() > 0.05 {
                    points.push(centre + u * a * hx + v * side * hy + Vector3::z() * b * hz);
                }
            }
        }
        points
            .into_iter()
            .map(|p| [p.x as f32, p.y as f32, p.z as f32])
            .collect()
    }

    #[test]
    fn a_synthetic_box_cloud_recovers_yaw_and_extents() {
        for yaw_deg in [-40.0f64, -25.0, 0.0, 12.0, 30.0] {
            let yaw = yaw_deg.to_radians();
            let centre = Vector3::new(0.47, -0.03, 0.125);
            let cloud = box_cloud(centre, [0.30, 0.40, 0.25], yaw);
            let g = ObjectGeometry::from_cloud(&cloud).expect("geometry");
            assert_eq!(g.profile, Profile::BoxLike, "{yaw_deg}°");
            assert!(
                (g.yaw_rad - yaw).abs() < 2f64.to_radians(),
                "{yaw_deg}°: yaw {}",
                g.yaw_rad.to_degrees()
            );
            assert!((g.half_extent_m[0] - 0.15).abs() < 0.01, "{g:?}");
            assert!((g.half_extent_m[1] - 0.20).abs() < 0.01, "{g:?}");
            assert!((g.centroid_in_torso - centre).norm() < 0.01, "{g:?}");
            assert!((g.top_z_m - 0.25).abs() < 0.005 && g.support_z_m.abs() < 0.005);
        }
    }

    #[test]
    fn a_synthetic_cap_of_a_sphere_is_a_ball() {
        let centre = Vector3::new(0.45, 0.02, 0.15);
        let radius = 0.15;
        let mut cloud = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                // the upper front: elevation 0..80°, azimuth facing −x ±70°
                let elevation = (80.0 * i as f64 / 39.0).to_radians();
                let azimuth = (180.0 - 70.0 + 140.0 * j as f64 / 39.0).to_radians();
                let p = centre
                    + radius
                        * Vector3::new(
                            elevation.cos() * azimuth.cos(),
                            elevation.cos() * azimuth.sin(),
                            elevation.sin(),
                        );
                cloud.push([p.x as f32, p.y as f32, p.z as f32]);
            }
        }
        let g = ObjectGeometry::from_cloud(&cloud).expect("geometry");
        match g.profile {
            Profile::Ball { radius_m } => assert!((radius_m - radius).abs() < 1e-3, "{g:?}"),
            other => panic!("expected a ball, got {other:?}"),
        }
        assert!((g.centroid_in_torso - centre).norm() < 1e-3);
        assert!(g.support_z_m.abs() < 1e-3);
    }

    /// A noise-free view of a flared bucket from above and in front: its rim all round, the
    /// inside of its back wall, and the outside of its front wall.
    fn bucket_cloud(
        centre_xy: Vector2<f64>,
        top_r: f64,
        bottom_r: f64,
        height: f64,
    ) -> Vec<[f32; 3]> {
        let mut points = Vec::new();
        for i in 0..72 {
            let azimuth = std::f64::consts::TAU * i as f64 / 72.0;
            let direction = Vector2::new(azimuth.cos(), azimuth.sin());
            let faces_camera = direction.x < -0.2;
            for j in 0..=20 {
                let z = height * j as f64 / 20.0;
                let r = bottom_r + (top_r - bottom_r) * z / height;
                let at = |radius: f64| centre_xy + direction * radius;
                if faces_camera {
                    points.push((at(r), z));
                } else if z > 0.3 * height {
                    points.push((at(r - 0.008), z));
                }
            }
            points.push((centre_xy + direction * (top_r - 0.004), height));
        }
        points
            .into_iter()
            .map(|(xy, z)| [xy.x as f32, xy.y as f32, z as f32])
            .collect()
    }

    #[test]
    fn a_synthetic_bucket_cloud_is_round_with_its_rim_and_foot_radii() {
        let centre = Vector2::new(0.46, 0.05);
        let cloud = bucket_cloud(centre, 0.16, 0.13, 0.26);
        let g = ObjectGeometry::from_cloud(&cloud).expect("geometry");
        let Profile::RoundWalled {
            top_radius_m,
            bottom_radius_m,
        } = g.profile
        else {
            panic!("expected a round wall: {g:?}");
        };
        assert!((top_radius_m - 0.16).abs() < 0.003, "{g:?}");
        assert!((bottom_radius_m - 0.13).abs() < 0.006, "{g:?}");
        assert!((g.centroid_in_torso.xy() - centre).norm() < 0.003, "{g:?}");
        assert!((g.half_width_at(1, 0.25) - 0.1588).abs() < 0.004, "{g:?}");
        // The image's edge cuts off the front of the rim: one straight hull edge, whose ends
        // still lie on the circle.
        let cut: Vec<[f32; 3]> = cloud
            .into_iter()
            .filter(|p| f64::from(p[0]) > centre.x - 0.10)
            .collect();
        let g = ObjectGeometry::from_cloud(&cut).expect("geometry");
        assert!(matches!(g.profile, Profile::RoundWalled { .. }), "{g:?}");
        assert!((g.centroid_in_torso.xy() - centre).norm() < 0.005, "{g:?}");
    }

    #[test]
    fn bad_clouds_are_errors() {
        assert!(matches!(
            ObjectGeometry::from_cloud(&[]),
            Err(GeometryError::TooFewPoints { count: 0, .. })
        ));
        let mut cloud = box_cloud(Vector3::new(0.45, 0.0, 0.125), [0.3, 0.4, 0.25], 0.0);
        cloud[7][1] = f32::NAN;
        assert!(matches!(
            ObjectGeometry::from_cloud(&cloud),
            Err(GeometryError::NonFinitePoint { index: 7, .. })
        ));
        // All points in one spot: no height, no area.
        let flat = vec![[0.45f32, 0.0, 0.1]; 100];
        assert!(matches!(
            ObjectGeometry::from_cloud(&flat),
            Err(GeometryError::Degenerate { .. })
        ));
        // A vertical line: height but no footprint.
        let line: Vec<[f32; 3]> = (0..100).map(|i| [0.45, 0.0, i as f32 * 0.003]).collect();
        assert!(matches!(
            ObjectGeometry::from_cloud(&line),
            Err(GeometryError::Degenerate { .. })
        ));
    }
}
