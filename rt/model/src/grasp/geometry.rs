//! What the analytic grasp knows of an object: only what one depth view can show — where it
//! stands, how high it is, its horizontal principal axes and extents along them, and a coarse
//! profile class. Built from the simulator's truth ([`ObjectGeometry::from_object_truth`], for
//! demonstrations and the judge's scripted baseline) or from a cloud
//! ([`ObjectGeometry::from_cloud`](super::cloud), what the robot would have).

use nalgebra::{Quaternion, UnitQuaternion, Vector2, Vector3};
use shm_schema::ObjectTruth;

/// The coarse shape class the grasp rule depends on.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Profile {
    /// Flat faces meeting at corners: palms on two opposite faces.
    BoxLike,
    /// A vertical wall of circular section — barrel, bucket, basin — possibly flared: palms on
    /// the wall just below the top (a vessel's rim).
    RoundWalled {
        /// Outer radius at the top, m.
        top_radius_m: f64,
        /// Outer radius at the support, m.
        bottom_radius_m: f64,
    },
    /// A sphere: palms at the equator, fingers wrapping.
    Ball {
        /// Radius, m.
        radius_m: f64,
    },
}

impl Profile {
    /// Short name for logs.
    pub fn name(&self) -> &'static str {
        match self {
            Profile::BoxLike => "box-like",
            Profile::RoundWalled { .. } => "round-walled",
            Profile::Ball { .. } => "ball",
        }
    }
}

/// An object as the analytic grasp sees it, torso frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectGeometry {
    /// Centre of the object, m: the middle of its footprint (a round object's axis, a ball's
    /// centre) at half its height.
    pub centroid_in_torso: Vector3<f64>,
    /// Height of what it stands on (its lowest point), m.
    pub support_z_m: f64,
    /// Height of its highest point (a vessel's rim), m.
    pub top_z_m: f64,
    /// Yaw of the first horizontal principal axis about torso z, rad, in (−π/4, π/4]; the
    /// second axis is 90° on (so it is the one nearer the torso's y). 0 for round objects,
    /// whose axes are arbitrary.
    pub yaw_rad: f64,
    /// Half the extent along the first and the second horizontal axis, m (a round object's
    /// widest radius).
    pub half_extent_m: [f64; 2],
    /// The profile class.
    pub profile: Profile,
}

/// Why no geometry could be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GeometryError {
    /// A value was not finite, or out of its range.
    #[error("object geometry {name} = {value} is invalid: must be {expected}")]
    Invalid {
        /// Field.
        name: &'static str,
        /// Value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// The simulator reported an object kind the grasp does not know.
    #[error("object kind {kind} is unknown (1 box, 2 ball, 3 bucket, 4 basin, 5 barrel)")]
    UnknownKind {
        /// The wire value.
        kind: u32,
    },
    /// Too few points to estimate a shape from.
    #[error("the cloud has {count} points; at least {min} are needed")]
    TooFewPoints {
        /// Points given.
        count: usize,
        /// Points needed.
        min: usize,
    },
    /// A point was NaN or infinite.
    #[error("cloud point {index} = {point:?} is not finite")]
    NonFinitePoint {
        /// Its index.
        index: usize,
        /// Its value, m.
        point: [f32; 3],
    },
    /// The points span no area or no height.
    #[error("the cloud is degenerate: {what} = {value_m} m")]
    Degenerate {
        /// Which extent vanished.
        what: &'static str,
        /// Its value, m.
        value_m: f64,
    },
}

impl ObjectGeometry {
    /// An upright box of `size_m` (extent along its own x, y, z) centred at `centre_in_torso`
    /// and turned by `yaw_rad` about torso z.
    pub fn upright_box(
        centre_in_torso: Vector3<f64>,
        size_m: [f64; 3],
        yaw_rad: f64,
    ) -> Result<Self, GeometryError> {
        let rotation = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_rad);
        Self::of_box(centre_in_torso, &rotation, size_m)
    }

    /// A ball of `radius_m` centred at `centre_in_torso`, standing on its lowest point.
    pub fn ball(centre_in_torso: Vector3<f64>, radius_m: f64) -> Result<Self, GeometryError> {
        let geometry = ObjectGeometry {
            centroid_in_torso: centre_in_torso,
            support_z_m: centre_in_torso.z - radius_m,
            top_z_m: centre_in_torso.z + radius_m,
            yaw_rad: 0.0,
            half_extent_m: [radius_m; 2],
            profile: Profile::Ball { radius_m },
        };
        geometry.validate()?;
        Ok(geometry)
    }

    /// The geometry of the object in a simulator (or motion-capture) report. A box is taken
    /// at whatever orientation it has (its footprint is the smallest rectangle around its
    /// corners seen from above); a round object is taken as upright.
    pub fn from_object_truth(truth: &ObjectTruth) -> Result<Self, GeometryError> {
        let [x, y, z] = truth.object_in_torso.translation_m;
        let [qx, qy, qz, qw] = truth.object_in_torso.rotation_xyzw;
        let centre = Vector3::new(x, y, z);
        check_finite("object position", &[x, y, z])?;
        check_finite("object rotation", &[qx, qy, qz, qw])?;
        let extent = truth.object_extent_m;
        for value in extent {
            check_positive("object extent", value)?;
        }
        let [top_radius_m, bottom_radius_m] =
            [truth.object_top_radius_m, truth.object_bottom_radius_m];
        let round = |profile: Profile, widest_m: f64, height_m: f64| {
            let geometry = ObjectGeometry {
                centroid_in_torso: centre,
                support_z_m: z - height_m / 2.0,
                top_z_m: z + height_m / 2.0,
                yaw_rad: 0.0,
                half_extent_m: [widest_m; 2],
                profile,
            };
            geometry.validate().map(|()| geometry)
        };
        match truth.object_kind {
            1 => {
                let rotation = UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz));
                Self::of_box(centre, &rotation, extent)
            }
            2 => round(
                Profile::Ball {
                    radius_m: top_radius_m,
                },
                top_radius_m,
                2.0 * top_radius_m,
            ),
            3..=5 => round(
                Profile::RoundWalled {
                    top_radius_m,
                    bottom_radius_m,
                },
                top_radius_m.max(bottom_radius_m),
                extent[2],
            ),
            kind => Err(GeometryError::UnknownKind { kind }),
        }
    }

    fn of_box(
        centre: Vector3<f64>,
        rotation: &UnitQuaternion<f64>,
        size_m: [f64; 3],
    ) -> Result<Self, GeometryError> {
        let mut corners = [Vector3::zeros(); 8];
        for (index, corner) in corners.iter_mut().enumerate() {
            let sign = |bit: usize| if index & bit == 0 { -0.5 } else { 0.5 };
            let local = Vector3::new(
                sign(1) * size_m[0],
                sign(2) * size_m[1],
                sign(4) * size_m[2],
            );
            *corner = centre + rotation * local;
        }
        let footprint: Vec<Vector2<f64>> = corners.iter().map(|c| c.xy()).collect();
        let rectangle = min_area_rectangle(&footprint)?;
        let (low, high) = corners
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), c| {
                (l.min(c.z), h.max(c.z))
            });
        let geometry = ObjectGeometry {
            centroid_in_torso: Vector3::new(rectangle.centre.x, rectangle.centre.y, centre.z),
            support_z_m: low,
            top_z_m: high,
            yaw_rad: rectangle.yaw_rad,
            half_extent_m: rectangle.half_extent_m,
            profile: Profile::BoxLike,
        };
        geometry.validate().map(|()| geometry)
    }

    /// Every value finite, extents and radii positive, the top above the support.
    pub fn validate(&self) -> Result<(), GeometryError> {
        let c = self.centroid_in_torso;
        check_finite("centroid", &[c.x, c.y, c.z])?;
        check_finite("support_z_m", &[self.support_z_m])?;
        check_finite("top_z_m", &[self.top_z_m])?;
        if !(self.yaw_rad.is_finite()
            && self.yaw_rad > -std::f64::consts::FRAC_PI_4 - 1e-9
            && self.yaw_rad <= std::f64::consts::FRAC_PI_4 + 1e-9)
        {
            return Err(GeometryError::Invalid {
                name: "yaw_rad",
                value: self.yaw_rad,
                expected: "finite and within (-pi/4, pi/4]",
            });
        }
        for value in self.half_extent_m {
            check_positive("half_extent_m", value)?;
        }
        check_positive("height (top_z_m - support_z_m)", self.height_m())?;
        match self.profile {
            Profile::BoxLike => {}
            Profile::RoundWalled {
                top_radius_m,
                bottom_radius_m,
            } => {
                check_positive("top_radius_m", top_radius_m)?;
                check_positive("bottom_radius_m", bottom_radius_m)?;
            }
            Profile::Ball { radius_m } => check_positive("radius_m", radius_m)?,
        }
        Ok(())
    }

    /// Height from the support to the top, m.
    pub fn height_m(&self) -> f64 {
        self.top_z_m - self.support_z_m
    }

    /// Horizontal unit vector of principal axis 0 or 1, torso frame.
    pub fn axis(&self, index: usize) -> Vector3<f64> {
        let (sin, cos) = self.yaw_rad.sin_cos();
        if index == 0 {
            Vector3::new(cos, sin, 0.0)
        } else {
            Vector3::new(-sin, cos, 0.0)
        }
    }

    /// Half the object's width along a horizontal direction through its axis at height
    /// `z_m` (a round object's radius there, a ball's half chord), m; for a box, the half
    /// extent along the principal axis `axis`.
    pub fn half_width_at(&self, axis: usize, z_m: f64) -> f64 {
        match self.profile {
            Profile::BoxLike => self.half_extent_m[axis.min(1)],
            Profile::RoundWalled {
                top_radius_m,
                bottom_radius_m,
            } => {
                let fraction = ((z_m - self.support_z_m) / self.height_m()).clamp(0.0, 1.0);
                bottom_radius_m + fraction * (top_radius_m - bottom_radius_m)
            }
            Profile::Ball { radius_m } => {
                let dz = z_m - self.centroid_in_torso.z;
                (radius_m * radius_m - dz * dz).max(0.0).sqrt()
            }
        }
    }
}

fn check_finite(name: &'static str, values: &[f64]) -> Result<(), GeometryError> {
    match values.iter().find(|v| !v.is_finite()) {
        Some(value) => Err(GeometryError::Invalid {
            name,
            value: *value,
            expected: "finite",
        }),
        None => Ok(()),
    }
}

fn check_positive(name: &'static str, value: f64) -> Result<(), GeometryError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(GeometryError::Invalid {
            name,
            value,
            expected: "finite and > 0",
        })
    }
}

/// The smallest-area rectangle around a set of points in the plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Rectangle {
    /// Its centre, m.
    pub centre: Vector2<f64>,
    /// Yaw of its first axis, rad, in (−π/4, π/4].
    pub yaw_rad: f64,
    /// Half its sides along the first and the second axis, m.
    pub half_extent_m: [f64; 2],
}

impl Rectangle {
    /// Its four corners, m.
    pub fn corners(&self) -> [Vector2<f64>; 4] {
        let (sin, cos) = self.yaw_rad.sin_cos();
        let u = Vector2::new(cos, sin) * self.half_extent_m[0];
        let v = Vector2::new(-sin, cos) * self.half_extent_m[1];
        [
            self.centre + u + v,
            self.centre - u + v,
            self.centre - u - v,
            self.centre + u - v,
        ]
    }
}

/// Convex hull, counter-clockwise, by the monotone chain.
pub(crate) fn convex_hull(points: &[Vector2<f64>]) -> Vec<Vector2<f64>> {
    let mut sorted: Vec<Vector2<f64>> = points.to_vec();
    sorted.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    sorted.dedup();
    if sorted.len() < 3 {
        return sorted;
    }
    let cross = |o: &Vector2<f64>, a: &Vector2<f64>, b: &Vector2<f64>| {
        (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
    };
    let mut hull: Vec<Vector2<f64>> = Vec::with_capacity(2 * sorted.len());
    for pass in 0..2 {
        let start = hull.len();
        for k in 0..sorted.len() {
            let point = if pass == 0 {
                sorted[k]
            } else {
                sorted[sorted.len() - 1 - k]
            };
            while hull.len() >= start + 2
                && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], &point) <= 0.0
            {
                hull.pop();
            }
            hull.push(point);
        }
        hull.pop();
    }
    hull
}

/// The smallest-area enclosing rectangle (one side lies on a hull edge), its axes named so
/// that the first is within ±45° of torso x. Unlike principal component analysis this finds
/// the sides of a square footprint too, whose covariance has no preferred axis.
pub(crate) fn min_area_rectangle(points: &[Vector2<f64>]) -> Result<Rectangle, GeometryError> {
    let hull = convex_hull(points);
    let hull_area = if hull.len() < 3 {
        0.0
    } else {
        0.5 * (0..hull.len())
            .map(|i| {
                let (a, b) = (hull[i], hull[(i + 1) % hull.len()]);
                a.x * b.y - b.x * a.y
            })
            .sum::<f64>()
    };
    if hull.len() < 3 || hull_area <= 1e-8 {
        return Err(GeometryError::Degenerate {
            what: "footprint area",
            value_m: hull_area.max(0.0),
        });
    }
    // (area, first axis, its span, the second axis's span) of the best rectangle so far.
    let mut best: Option<(f64, Vector2<f64>, [[f64; 2]; 2])> = None;
    for i in 0..hull.len() {
        let edge = hull[(i + 1) % hull.len()] - hull[i];
        if edge.norm() < 1e-12 {
            continue;
        }
        let u = edge.normalize();
        let v = Vector2::new(-u.y, u.x);
        let mut spans = [[f64::INFINITY, f64::NEG_INFINITY]; 2];
        for p in &hull {
            for (span, value) in spans.iter_mut().zip([p.dot(&u), p.dot(&v)]) {
                span[0] = span[0].min(value);
                span[1] = span[1].max(value);
            }
        }
        let area = (spans[0][1] - spans[0][0]) * (spans[1][1] - spans[1][0]);
        if best
            .as_ref()
            .is_none_or(|(best_area, ..)| area < *best_area - 1e-12)
        {
            best = Some((area, u, spans));
        }
    }
    let Some((_, u, [[lo_u, hi_u], [lo_v, hi_v]])) = best else {
        return Err(GeometryError::Degenerate {
            what: "footprint area",
            value_m: 0.0,
        });
    };
    let v = Vector2::new(-u.y, u.x);
    let centre = u * 0.5 * (lo_u + hi_u) + v * 0.5 * (lo_v + hi_v);
    let half = [0.5 * (hi_u - lo_u), 0.5 * (hi_v - lo_v)];
    // Name the axes so that the first lies within (−45°, 45°] of torso x.
    let quarter = std::f64::consts::FRAC_PI_2;
    let mut yaw = u.y.atan2(u.x);
    let mut half_extent_m = half;
    while yaw > std::f64::consts::FRAC_PI_4 + 1e-12 {
        yaw -= quarter;
        half_extent_m.swap(0, 1);
    }
    while yaw <= -std::f64::consts::FRAC_PI_4 + 1e-12 {
        yaw += quarter;
        half_extent_m.swap(0, 1);
    }
    Ok(Rectangle {
        centre,
        yaw_rad: yaw,
        half_extent_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_schema::Zeroable;

    #[test]
    fn the_rectangle_around_a_turned_square_finds_its_sides_and_names_the_axes() {
        for yaw_deg in [-44.0f64, -30.0, 0.0, 10.0, 44.0, 60.0, 135.0] {
            let yaw = yaw_deg.to_radians();
            let (s, c) = yaw.sin_cos();
            let corners: Vec<Vector2<f64>> = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)]
                .iter()
                .map(|(x, y)| {
                    Vector2::new(0.3 + c * 0.2 * x - s * 0.1 * y, s * 0.2 * x + c * 0.1 * y)
                })
                .collect();
            let r = min_area_rectangle(&corners).expect("rectangle");
            let wrapped = 45.0 - (45.0 - yaw_deg).rem_euclid(90.0);
            assert!(
                (r.yaw_rad.to_degrees() - wrapped).abs() < 1e-6,
                "{yaw_deg}: {r:?}"
            );
            let mut half = r.half_extent_m;
            half.sort_by(f64::total_cmp);
            assert!(
                (half[0] - 0.1).abs() < 1e-9 && (half[1] - 0.2).abs() < 1e-9,
                "{r:?}"
            );
            assert!((r.centre - Vector2::new(0.3, 0.0)).norm() < 1e-9);
            let mut found = 0;
            for corner in r.corners() {
                found += usize::from(corners.iter().any(|c| (c - corner).norm() < 1e-9));
            }
            assert_eq!(found, 4, "{r:?}");
        }
    }

    #[test]
    fn a_yawed_box_in_the_truth_keeps_its_own_extents() {
        let mut truth = ObjectTruth::zeroed();
        truth.object_kind = 1;
        truth.object_in_torso.translation_m = [0.45, 0.0, 0.125];
        let yaw = 30f64.to_radians();
        truth.object_in_torso.rotation_xyzw = [0.0, 0.0, (yaw / 2.0).sin(), (yaw / 2.0).cos()];
        truth.object_extent_m = [0.30, 0.40, 0.25];
        let g = ObjectGeometry::from_object_truth(&truth).expect("geometry");
        assert!((g.yaw_rad - yaw).abs() < 1e-9, "{g:?}");
        assert!((g.half_extent_m[0] - 0.15).abs() < 1e-9, "{g:?}");
        assert!((g.half_extent_m[1] - 0.20).abs() < 1e-9, "{g:?}");
        assert!((g.support_z_m - 0.0).abs() < 1e-9 && (g.top_z_m - 0.25).abs() < 1e-9);
        assert_eq!(g.profile, Profile::BoxLike);
    }

    #[test]
    fn a_flared_bucket_is_as_wide_as_its_wall_at_each_height() {
        let mut truth = ObjectTruth::zeroed();
        truth.object_kind = 3;
        truth.object_in_torso.translation_m = [0.45, 0.05, 0.13];
        truth.object_in_torso.rotation_xyzw = [0.0, 0.0, 0.0, 1.0];
        truth.object_extent_m = [0.32, 0.32, 0.26];
        truth.object_top_radius_m = 0.16;
        truth.object_bottom_radius_m = 0.13;
        let g = ObjectGeometry::from_object_truth(&truth).expect("geometry");
        assert!((g.half_width_at(1, 0.26) - 0.16).abs() < 1e-9);
        assert!((g.half_width_at(1, 0.0) - 0.13).abs() < 1e-9);
        assert!((g.half_width_at(1, 0.13) - 0.145).abs() < 1e-9);
        assert_eq!(g.yaw_rad, 0.0);
    }

    #[test]
    fn zero_extent_nan_pose_or_unknown_kind_in_the_truth_are_errors() {
        let mut truth = ObjectTruth::zeroed();
        truth.object_kind = 1;
        truth.object_in_torso.rotation_xyzw = [0.0, 0.0, 0.0, 1.0];
        assert!(matches!(
            ObjectGeometry::from_object_truth(&truth),
            Err(GeometryError::Invalid { .. })
        ));
        truth.object_extent_m = [0.3, 0.4, 0.25];
        truth.object_in_torso.translation_m[0] = f64::NAN;
        assert!(ObjectGeometry::from_object_truth(&truth).is_err());
        truth.object_in_torso.translation_m[0] = 0.45;
        truth.object_kind = 9;
        assert_eq!(
            ObjectGeometry::from_object_truth(&truth),
            Err(GeometryError::UnknownKind { kind: 9 })
        );
        truth.object_kind = 2; // a ball of radius 0
        assert!(ObjectGeometry::from_object_truth(&truth).is_err());
    }
}
