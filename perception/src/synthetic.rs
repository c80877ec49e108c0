//! Analytic RGB-D scenes for tests and benchmarks: a table, the floor, a back wall and one
//! object (box, sphere, closed cylinder = barrel, open cylinder = bucket or basin), ray-cast
//! exactly from the head camera, with the ground-truth object mask and the distance of any point
//! to the object's surface. Depth can carry RealSense-like noise (σ = k·z²) and drop-outs.
//!
//! The default layout follows bdg-sim's default scene (torso frame: x forward, y left, z up;
//! table top at z = 0, 0.6 × 1.2 m, centred 0.5 m ahead).

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, UnitQuaternion, Vector3};
use shm_schema::{Intrinsics, Pose, RgbdFrame, Zeroable, IMAGE_HEIGHT, IMAGE_WIDTH};

use crate::mask::Mask;
use crate::rng::SplitMix64;

/// Shape of the synthetic object; sizes in metres, vertical axis = torso z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// A box of `size_m` (x, y, z before the yaw).
    Box {
        /// Edge lengths, m.
        size_m: [f64; 3],
    },
    /// A ball.
    Sphere {
        /// Radius, m.
        radius_m: f64,
    },
    /// A closed cylinder (a barrel).
    Cylinder {
        /// Radius, m.
        radius_m: f64,
        /// Height, m.
        height_m: f64,
    },
    /// An open-topped thin-walled cylinder (a bucket or a basin) whose inner bottom lies
    /// `bottom_thickness_m` above its base.
    OpenCylinder {
        /// Radius, m.
        radius_m: f64,
        /// Height, m.
        height_m: f64,
        /// Height of the inner bottom above the base, m.
        bottom_thickness_m: f64,
    },
}

/// The object and where it stands.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneObject {
    /// Its shape.
    pub shape: Shape,
    /// Centre of its base (lowest point), torso frame, m.
    pub base_in_torso_m: [f64; 3],
    /// Rotation about the torso's z, rad (boxes only; round shapes do not care).
    pub yaw_rad: f64,
}

/// The table slab, axis-aligned in the torso frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Table {
    /// Height of the top, m.
    pub top_z_m: f64,
    /// Centre of the top in x, y, m.
    pub center_xy_m: [f64; 2],
    /// Extent in x, y and thickness, m.
    pub size_m: [f64; 3],
}

/// Depth noise of the simulated sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthNoise {
    /// Standard deviation per m² of depth (a D435 at 640×480 is about 0.002–0.004), m.
    pub sigma_per_m2: f64,
    /// Fraction of pixels with no reading.
    pub dropout_fraction: f64,
    /// Seed of the noise.
    pub seed: u64,
}

impl DepthNoise {
    /// No noise (depth is still rounded to millimetres).
    pub const NONE: DepthNoise = DepthNoise {
        sigma_per_m2: 0.0,
        dropout_fraction: 0.0,
        seed: 0,
    };

    /// RealSense-like: σ = 0.003·z², 1 % drop-outs.
    pub fn realsense(seed: u64) -> Self {
        DepthNoise {
            sigma_per_m2: 0.003,
            dropout_fraction: 0.01,
            seed,
        }
    }
}

/// What a camera ray hit first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Hit {
    /// Nothing within range.
    Nothing,
    /// The table.
    Table,
    /// The floor.
    Floor,
    /// The back wall.
    Wall,
    /// The object.
    Object,
}

/// One scene as seen by the head camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyntheticScene {
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Pinhole intrinsics.
    pub intrinsics: Intrinsics,
    /// Camera optical frame in the torso frame.
    pub camera_in_torso: Pose,
    /// The table.
    pub table: Table,
    /// Height of the floor, m.
    pub floor_z_m: f64,
    /// The back wall is the plane x = `wall_x_m`, m.
    pub wall_x_m: f64,
    /// The object (None: an empty table).
    pub object: Option<SceneObject>,
    /// Sensor noise.
    pub noise: DepthNoise,
    /// Readings beyond this are missing, m.
    pub max_range_m: f64,
}

/// Position of the H1-2 head camera in `torso_link` (Unitree's URDF, `camera_joint`), m.
pub const H1_2_HEAD_CAMERA_IN_TORSO_M: [f64; 3] = [0.11109, 0.0175, 0.68789];
/// Its downward pitch (`camera_joint` rpy), rad.
pub const H1_2_HEAD_CAMERA_PITCH_RAD: f64 = 0.885_929_128_312_321_6;

/// D435-like intrinsics of the 640×480 stream (about 56° × 43°).
pub fn head_intrinsics() -> Intrinsics {
    Intrinsics {
        fx: 605.0,
        fy: 605.0,
        cx: 319.5,
        cy: 239.5,
    }
}

/// The optical frame (z forward, x right, y down) of a camera at `position_m` in the torso,
/// looking forward (+x) and pitched down by `pitch_down_rad`, then turned left by `yaw_rad`.
pub fn head_camera_pose(position_m: [f64; 3], pitch_down_rad: f64, yaw_rad: f64) -> Pose {
    let (s, c) = pitch_down_rad.sin_cos();
    let forward = Vector3::new(c, 0.0, -s);
    let right = Vector3::new(0.0, -1.0, 0.0);
    let down = forward.cross(&right);
    let pitched = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[right, down, forward]));
    let rotation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw_rad)
        * UnitQuaternion::from_rotation_matrix(&pitched);
    let q = rotation.into_inner();
    Pose {
        translation_m: position_m,
        rotation_xyzw: [q.i, q.j, q.k, q.w],
    }
}

impl SyntheticScene {
    /// bdg-sim's default table, the H1-2 head camera where Unitree's URDF puts `camera_link`
    /// (0.111, 0.0175, 0.688 m in `torso_link`, pitched 0.886 rad down), and `object` resting on
    /// the table 0.45 m ahead.
    pub fn head_camera(shape: Option<Shape>) -> Self {
        SyntheticScene {
            width: IMAGE_WIDTH as u32,
            height: IMAGE_HEIGHT as u32,
            intrinsics: head_intrinsics(),
            camera_in_torso: head_camera_pose(
                H1_2_HEAD_CAMERA_IN_TORSO_M,
                H1_2_HEAD_CAMERA_PITCH_RAD,
                0.0,
            ),
            table: Table {
                top_z_m: 0.0,
                center_xy_m: [0.5, 0.0],
                size_m: [0.6, 1.2, 0.05],
            },
            floor_z_m: -1.0,
            wall_x_m: 2.5,
            object: shape.map(|shape| SceneObject {
                shape,
                base_in_torso_m: [0.45, 0.0, 0.0],
                yaw_rad: 0.0,
            }),
            noise: DepthNoise::NONE,
            max_range_m: 6.0,
        }
    }

    fn camera(&self) -> Isometry3<f64> {
        let [tx, ty, tz] = self.camera_in_torso.translation_m;
        let [x, y, z, w] = self.camera_in_torso.rotation_xyzw;
        Isometry3::from_parts(
            nalgebra::Translation3::new(tx, ty, tz),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z)),
        )
    }

    /// First hit of the ray `origin + t·direction` (t > 0), torso frame.
    pub fn cast(&self, origin: &Point3<f64>, direction: &Vector3<f64>) -> (f64, Hit) {
        let mut best = (f64::INFINITY, Hit::Nothing);
        let mut offer = |t: Option<f64>, hit: Hit| {
            if let Some(t) = t {
                if t > 1e-9 && t < best.0 {
                    best = (t, hit);
                }
            }
        };
        let t = &self.table;
        let lo = Vector3::new(
            t.center_xy_m[0] - t.size_m[0] / 2.0,
            t.center_xy_m[1] - t.size_m[1] / 2.0,
            t.top_z_m - t.size_m[2],
        );
        let hi = Vector3::new(
            t.center_xy_m[0] + t.size_m[0] / 2.0,
            t.center_xy_m[1] + t.size_m[1] / 2.0,
            t.top_z_m,
        );
        offer(ray_box(&origin.coords, direction, &lo, &hi), Hit::Table);
        offer(ray_plane(origin.z, direction.z, self.floor_z_m), Hit::Floor);
        offer(ray_plane(origin.x, direction.x, self.wall_x_m), Hit::Wall);
        if let Some(object) = &self.object {
            offer(ray_object(object, origin, direction), Hit::Object);
        }
        best
    }

    /// Render into `frame` (header untouched) and return the ground-truth object mask: pixels
    /// whose first hit is the object and whose reading is valid.
    pub fn render(&self, frame: &mut RgbdFrame) -> Mask {
        let (width, height) = (
            (self.width as usize).min(IMAGE_WIDTH),
            (self.height as usize).min(IMAGE_HEIGHT),
        );
        frame.width = width as u32;
        frame.height = height as u32;
        frame.intrinsics = self.intrinsics;
        frame.camera_in_torso = self.camera_in_torso;
        let camera = self.camera();
        let origin = Point3::from(camera.translation.vector);
        let k = self.intrinsics;
        let mut rng = SplitMix64::new(self.noise.seed);
        let mut truth = Mask::new(width, height);
        for v in 0..height {
            for u in 0..width {
                let i = v * width + u;
                let ray_in_camera =
                    Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
                // The ray's camera z is 1, so its parameter t is the depth along the optical axis.
                let direction = camera.rotation * ray_in_camera;
                let (t, hit) = self.cast(&origin, &direction);
                let mut depth_m = t;
                if self.noise.sigma_per_m2 > 0.0 {
                    depth_m += self.noise.sigma_per_m2 * t * t * rng.normal();
                }
                let dropped =
                    self.noise.dropout_fraction > 0.0 && rng.unit() < self.noise.dropout_fraction;
                let valid = hit != Hit::Nothing
                    && !dropped
                    && depth_m > 0.0
                    && depth_m < self.max_range_m.min(65.535);
                frame.depth_mm[i] = if valid {
                    (depth_m * 1e3).round() as u16
                } else {
                    0
                };
                let rgb: [u8; 3] = match hit {
                    Hit::Nothing => [0, 0, 0],
                    Hit::Table => [150, 110, 70],
                    Hit::Floor => [90, 90, 90],
                    Hit::Wall => [200, 200, 190],
                    Hit::Object => [200, 40, 40],
                };
                frame.rgb[3 * i..3 * i + 3].copy_from_slice(&rgb);
                if valid && hit == Hit::Object {
                    truth.set(u, v, true);
                }
            }
        }
        truth
    }

    /// A freshly allocated frame with this scene rendered in it, and the ground-truth mask.
    pub fn render_boxed(&self) -> (Box<RgbdFrame>, Mask) {
        let mut frame = zeroed_frame();
        let truth = self.render(&mut frame);
        (frame, truth)
    }

    /// Distance of a torso-frame point to the object's (visible and hidden) surface, m;
    /// infinite without an object.
    pub fn object_surface_distance_m(&self, point_in_torso: [f64; 3]) -> f64 {
        let Some(object) = &self.object else {
            return f64::INFINITY;
        };
        let p = Vector3::from(point_in_torso) - Vector3::from(object.base_in_torso_m);
        match object.shape {
            Shape::Box { size_m } => {
                let local = Rotation3::from_axis_angle(&Vector3::z_axis(), -object.yaw_rad) * p
                    - Vector3::new(0.0, 0.0, size_m[2] / 2.0);
                let half = Vector3::from(size_m) / 2.0;
                let q = local.abs() - half;
                (q.sup(&Vector3::zeros()).norm() + q.max().min(0.0)).abs()
            }
            Shape::Sphere { radius_m } => {
                ((p - Vector3::new(0.0, 0.0, radius_m)).norm() - radius_m).abs()
            }
            Shape::Cylinder { radius_m, height_m } => {
                let rho = (p.x * p.x + p.y * p.y).sqrt();
                let q = [
                    rho - radius_m,
                    (p.z - height_m / 2.0).abs() - height_m / 2.0,
                ];
                let outside = (q[0].max(0.0).powi(2) + q[1].max(0.0).powi(2)).sqrt();
                (outside + q[0].max(q[1]).min(0.0)).abs()
            }
            Shape::OpenCylinder {
                radius_m,
                height_m,
                bottom_thickness_m,
            } => {
                let rho = (p.x * p.x + p.y * p.y).sqrt();
                let beyond = (p.z - height_m).max(-p.z).max(0.0);
                let wall = ((rho - radius_m).powi(2) + beyond * beyond).sqrt();
                let bottom =
                    ((rho - radius_m).max(0.0).powi(2) + (p.z - bottom_thickness_m).powi(2)).sqrt();
                wall.min(bottom)
            }
        }
    }
}

/// A zeroed frame on the heap (1.5 MB: never on the stack).
pub fn zeroed_frame() -> Box<RgbdFrame> {
    let mut slot = Box::<RgbdFrame>::new_uninit();
    RgbdFrame::zero_in_place(&mut slot);
    // SAFETY: zero_in_place initialised every byte, and all-zero is a valid RgbdFrame.
    unsafe { slot.assume_init() }
}

/// A heap copy of `frame`, field by field (`Box::new(frame.clone())` may build the 1.5 MB value
/// on the stack first, which overflows a test thread's stack in debug builds).
pub fn boxed_copy(frame: &RgbdFrame) -> Box<RgbdFrame> {
    let mut copy = zeroed_frame();
    copy_frame(frame, &mut copy);
    copy
}

/// Copy `frame` into `out` without a stack temporary (e.g. into a loaned shared-memory sample).
pub fn copy_frame(frame: &RgbdFrame, out: &mut RgbdFrame) {
    out.header = frame.header;
    out.width = frame.width;
    out.height = frame.height;
    out.intrinsics = frame.intrinsics;
    out.camera_in_torso = frame.camera_in_torso;
    out.rgb.copy_from_slice(&frame.rgb);
    out.depth_mm.copy_from_slice(&frame.depth_mm);
}

/// Entry parameter of a ray into an axis-aligned box (or the exit one when starting inside).
fn ray_box(
    o: &Vector3<f64>,
    d: &Vector3<f64>,
    lo: &Vector3<f64>,
    hi: &Vector3<f64>,
) -> Option<f64> {
    let (mut t_near, mut t_far) = (f64::NEG_INFINITY, f64::INFINITY);
    for k in 0..3 {
        if d[k].abs() < 1e-15 {
            if o[k] < lo[k] || o[k] > hi[k] {
                return None;
            }
            continue;
        }
        let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
        t_near = t_near.max(a.min(b));
        t_far = t_far.min(a.max(b));
    }
    if t_near > t_far || t_far <= 0.0 {
        return None;
    }
    Some(if t_near > 0.0 { t_near } else { t_far })
}

/// Parameter where `o + t d` reaches coordinate `level` along one axis.
fn ray_plane(o: f64, d: f64, level: f64) -> Option<f64> {
    (d.abs() > 1e-15)
        .then(|| (level - o) / d)
        .filter(|&t| t > 0.0)
}

/// Both roots of `|(o + t d)_xy|² = r²` (in order), if the ray meets the infinite cylinder.
fn ray_infinite_cylinder(o: &Vector3<f64>, d: &Vector3<f64>, r: f64) -> Option<(f64, f64)> {
    let a = d.x * d.x + d.y * d.y;
    if a < 1e-18 {
        return None;
    }
    let b = 2.0 * (o.x * d.x + o.y * d.y);
    let c = o.x * o.x + o.y * o.y - r * r;
    let disc = b * b - 4.0 * a * c;
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    Some(((-b - s) / (2.0 * a), (-b + s) / (2.0 * a)))
}

/// The disk `z = level, ρ ≤ r` (object frame).
fn ray_disk(o: &Vector3<f64>, d: &Vector3<f64>, level: f64, r: f64) -> Option<f64> {
    ray_plane(o.z, d.z, level).filter(|&t| {
        let p = o + d * t;
        p.x * p.x + p.y * p.y <= r * r
    })
}

fn ray_object(object: &SceneObject, origin: &Point3<f64>, direction: &Vector3<f64>) -> Option<f64> {
    // Object frame: base centre at the origin, yaw undone.
    let unyaw = Rotation3::from_axis_angle(&Vector3::z_axis(), -object.yaw_rad);
    let o = unyaw * (origin.coords - Vector3::from(object.base_in_torso_m));
    let d = unyaw * direction;
    let first = |candidates: &[Option<f64>]| {
        candidates
            .iter()
            .flatten()
            .copied()
            .filter(|&t| t > 1e-9)
            .min_by(f64::total_cmp)
    };
    let z_at = |t: f64| o.z + d.z * t;
    match object.shape {
        Shape::Box { size_m } => {
            let (hx, hy) = (size_m[0] / 2.0, size_m[1] / 2.0);
            ray_box(
                &o,
                &d,
                &Vector3::new(-hx, -hy, 0.0),
                &Vector3::new(hx, hy, size_m[2]),
            )
        }
        Shape::Sphere { radius_m } => {
            let oc = o - Vector3::new(0.0, 0.0, radius_m);
            let a = d.dot(&d);
            let b = 2.0 * oc.dot(&d);
            let c = oc.dot(&oc) - radius_m * radius_m;
            let disc = b * b - 4.0 * a * c;
            (disc >= 0.0).then(|| (-b - disc.sqrt()) / (2.0 * a))
        }
        Shape::Cylinder { radius_m, height_m } => {
            let side = ray_infinite_cylinder(&o, &d, radius_m)
                .map(|(t, _)| t)
                .filter(|&t| (0.0..=height_m).contains(&z_at(t)));
            first(&[
                side,
                ray_disk(&o, &d, height_m, radius_m),
                ray_disk(&o, &d, 0.0, radius_m),
            ])
        }
        Shape::OpenCylinder {
            radius_m,
            height_m,
            bottom_thickness_m,
        } => {
            let (outer, inner) = match ray_infinite_cylinder(&o, &d, radius_m) {
                Some((t1, t2)) => (
                    Some(t1).filter(|&t| (0.0..=height_m).contains(&z_at(t))),
                    Some(t2).filter(|&t| (bottom_thickness_m..=height_m).contains(&z_at(t))),
                ),
                None => (None, None),
            };
            first(&[outer, inner, ray_disk(&o, &d, bottom_thickness_m, radius_m)])
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_camera_looks_forward_and_down() {
        let pose = head_camera_pose([0.0, 0.0, 0.5], 50f64.to_radians(), 0.0);
        let scene = SyntheticScene {
            camera_in_torso: pose,
            ..SyntheticScene::head_camera(None)
        };
        let camera = scene.camera();
        let forward = camera.rotation * Vector3::z();
        let right = camera.rotation * Vector3::x();
        assert!(forward.x > 0.6 && forward.z < -0.7, "{forward}");
        assert!(
            (right - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12,
            "{right}"
        );
    }

    #[test]
    fn the_centre_ray_hits_the_box_top_at_its_height() {
        let scene = SyntheticScene::head_camera(Some(Shape::Box {
            size_m: [0.3, 0.4, 0.25],
        }));
        let camera = scene.camera();
        let origin = Point3::from(camera.translation.vector);
        // The optical axis points at the box.
        let (t, hit) = scene.cast(&origin, &(camera.rotation * Vector3::z()));
        assert_eq!(hit, Hit::Object);
        let p = origin + camera.rotation * Vector3::z() * t;
        assert!(scene.object_surface_distance_m(p.coords.into()) < 1e-9);
    }

    #[test]
    fn surface_distance_is_zero_on_every_rendered_object_pixel() {
        for shape in [
            Shape::Sphere { radius_m: 0.12 },
            Shape::Cylinder {
                radius_m: 0.15,
                height_m: 0.3,
            },
            Shape::OpenCylinder {
                radius_m: 0.15,
                height_m: 0.2,
                bottom_thickness_m: 0.01,
            },
        ] {
            let scene = SyntheticScene {
                width: 160,
                height: 120,
                intrinsics: Intrinsics {
                    fx: 151.0,
                    fy: 151.0,
                    cx: 79.5,
                    cy: 59.5,
                },
                ..SyntheticScene::head_camera(Some(shape))
            };
            let camera = scene.camera();
            let origin = Point3::from(camera.translation.vector);
            let (frame, truth) = scene.render_boxed();
            assert!(truth.count() > 200, "{shape:?}: {}", truth.count());
            for v in 0..120 {
                for u in 0..160 {
                    if truth.get(u, v) {
                        let k = frame.intrinsics;
                        let z = frame.depth_mm[v * 160 + u] as f64 * 1e-3;
                        let ray =
                            Vector3::new((u as f64 - k.cx) / k.fx, (v as f64 - k.cy) / k.fy, 1.0);
                        let p = origin + camera.rotation * ray * z;
                        // mm rounding of depth only.
                        let d = scene.object_surface_distance_m(p.coords.into());
                        assert!(d < 1e-3, "{shape:?} ({u},{v}): {d}");
                    }
                }
            }
        }
    }
}
