//! The head RGB-D camera: a RealSense D435i-like pinhole camera on the H1-2's `camera_link`,
//! rendered by casting one ray per pixel against the physics world's colliders (table, object,
//! robot links, so an arm in front of the object occludes it).
//!
//! Depth is the z coordinate in the optical frame (what a D435 reports), in mm, with Gaussian
//! noise σ = a·z² from a seeded generator (one draw per pixel: the same seed, scene and frame
//! count give the same frame), and 0 where the ray hits nothing, hits beyond range or closer
//! than the minimum range, or meets the surface at a grazing angle. RGB is a per-role colour
//! with Lambert shading from one directional light. The simulator also keeps the noise-free
//! depth and the ground-truth object mask (pixels whose first hit is the object) for tests and
//! evaluation.
//!
//! Why not the query pipeline's `cast_ray`: rapier's broad-phase BVH is filled by the first
//! physics step (a world rendered before it sees nothing) and its leaves are one step old; and
//! one BVH query per pixel took about 53 ms a frame, against about 6 ms here. This renderer
//! projects each collider's oriented box to a pixel rectangle and ray-casts the collider's own
//! shape (parry's `cast_local_ray_and_get_normal`, what the query pipeline calls per leaf) only
//! there, nearest colliders first, skipping pixels already nearer than the collider: a z-buffer
//! of ray casts, using the colliders' poses as they are now.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Matrix, Vector};
use rapier3d::parry::query::Ray;
use rapier3d::prelude::{ColliderHandle, PhysicsWorld};
use serde::{Deserialize, Serialize};
use shm_schema::{Intrinsics, RgbdFrame, IMAGE_HEIGHT, IMAGE_PIXELS, IMAGE_WIDTH};

use crate::convert::{to_pose, to_wire_pose};
use crate::error::SimError;
use crate::robot::ColliderRole;

/// Settings of the head camera (`[camera]` in the scene TOML). The image is always
/// [`IMAGE_WIDTH`] × [`IMAGE_HEIGHT`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Focal length along u, px.
    pub fx_px: f64,
    /// Focal length along v, px.
    pub fy_px: f64,
    /// Principal point u, px (pixel centres at integer coordinates).
    pub cx_px: f64,
    /// Principal point v, px.
    pub cy_px: f64,
    /// URDF link the camera sits on (x forward, y left, z up; the optical frame is derived).
    pub mount_link: String,
    /// Extra offset of the camera in the mount link's frame, m (e.g. another bracket).
    pub mount_offset_xyz_m: [f64; 3],
    /// Extra rotation of the camera about the mount link's own axes, roll, pitch, yaw (URDF
    /// convention), rad: a negative pitch tilts the camera up.
    pub mount_offset_rpy_rad: [f64; 3],
    /// Nearest valid depth, m (a D435 at 640×480 sees nothing closer than about 0.17 m).
    pub min_range_m: f64,
    /// Farthest valid depth, m.
    pub max_range_m: f64,
    /// Depth noise coefficient `a` of σ = a·z², 1/m (0.001–0.002 for a D435; 0 = no noise).
    pub depth_noise_per_m: f64,
    /// Largest angle between the ray and the surface normal that still gives a depth, deg.
    pub max_incidence_deg: f64,
    /// Seed of the depth noise.
    pub noise_seed: u64,
    /// Direction towards the light, torso frame (need not be unit).
    pub light_dir_in_torso: [f64; 3],
    /// Share of the light that reaches every surface regardless of its normal, 0..=1.
    pub ambient: f64,
    /// Colour of the table.
    pub table_rgb: [u8; 3],
    /// Colour of the object.
    pub object_rgb: [u8; 3],
    /// Colour of the robot links.
    pub robot_rgb: [u8; 3],
    /// Colour where a ray hits nothing.
    pub background_rgb: [u8; 3],
}

impl Default for CameraConfig {
    /// A D435i at 640×480 (fx = fy = 615 px, centred), on the H1-2's `camera_link`.
    fn default() -> Self {
        CameraConfig {
            fx_px: 615.0,
            fy_px: 615.0,
            cx_px: 320.0,
            cy_px: 240.0,
            mount_link: "camera_link".to_owned(),
            mount_offset_xyz_m: [0.0; 3],
            mount_offset_rpy_rad: [0.0; 3],
            min_range_m: 0.17,
            max_range_m: 4.0,
            depth_noise_per_m: 0.0015,
            max_incidence_deg: 80.0,
            noise_seed: 0,
            light_dir_in_torso: [-0.4, 0.3, 1.0],
            ambient: 0.35,
            table_rgb: [150, 115, 80],
            object_rgb: [40, 110, 200],
            robot_rgb: [200, 200, 205],
            background_rgb: [60, 60, 64],
        }
    }
}

impl CameraConfig {
    /// Every value finite and in range.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |field: &str, value: f64, reason: &'static str| SimError::BadScene {
            field: format!("camera.{field}"),
            value,
            reason,
        };
        for (field, value) in [("fx_px", self.fx_px), ("fy_px", self.fy_px)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(bad(field, value, "must be finite and positive"));
            }
        }
        for (field, value) in [("cx_px", self.cx_px), ("cy_px", self.cy_px)] {
            if !value.is_finite() {
                return Err(bad(field, value, "must be finite"));
            }
        }
        for (field, values) in [
            ("mount_offset_xyz_m", &self.mount_offset_xyz_m),
            ("mount_offset_rpy_rad", &self.mount_offset_rpy_rad),
            ("light_dir_in_torso", &self.light_dir_in_torso),
        ] {
            if let Some(v) = values.iter().find(|v| !v.is_finite()) {
                return Err(bad(field, *v, "must be finite"));
            }
        }
        let light = Vector3::from(self.light_dir_in_torso);
        if light.norm() < 1e-9 {
            return Err(bad("light_dir_in_torso", light.norm(), "must not be zero"));
        }
        if !(self.min_range_m.is_finite() && self.min_range_m > 0.0) {
            return Err(bad(
                "min_range_m",
                self.min_range_m,
                "must be finite and positive",
            ));
        }
        if !(self.max_range_m.is_finite() && self.max_range_m > self.min_range_m) {
            return Err(bad(
                "max_range_m",
                self.max_range_m,
                "must be finite and above min_range_m",
            ));
        }
        // 65.535 m is the largest depth a u16 in mm holds.
        if self.max_range_m > 65.0 {
            return Err(bad("max_range_m", self.max_range_m, "must be at most 65 m"));
        }
        if !(self.depth_noise_per_m.is_finite() && self.depth_noise_per_m >= 0.0) {
            return Err(bad(
                "depth_noise_per_m",
                self.depth_noise_per_m,
                "must be finite and not negative",
            ));
        }
        if !(self.max_incidence_deg > 0.0 && self.max_incidence_deg <= 90.0) {
            return Err(bad(
                "max_incidence_deg",
                self.max_incidence_deg,
                "must be within (0, 90]",
            ));
        }
        if !(0.0..=1.0).contains(&self.ambient) {
            return Err(bad("ambient", self.ambient, "must be within 0..=1"));
        }
        Ok(())
    }

    /// The intrinsics as the wire format carries them.
    pub fn intrinsics(&self) -> Intrinsics {
        Intrinsics {
            fx: self.fx_px,
            fy: self.fy_px,
            cx: self.cx_px,
            cy: self.cy_px,
        }
    }
}

/// Rotation of the optical frame (z forward, x right, y down) in the camera link's frame
/// (x forward, y left, z up).
pub fn optical_in_link() -> UnitQuaternion<f64> {
    let columns = [
        Vector3::new(0.0, -1.0, 0.0),
        Vector3::new(0.0, 0.0, -1.0),
        Vector3::new(1.0, 0.0, 0.0),
    ];
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(
        &columns,
    )))
}

/// Counts of the last rendered frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CameraStats {
    /// Pixels whose first hit is the object (the ground-truth mask).
    pub object_pixels: usize,
    /// Pixels whose first hit is a robot link.
    pub robot_pixels: usize,
    /// Pixels whose first hit is the table.
    pub table_pixels: usize,
    /// Pixels with a depth (non-zero).
    pub valid_depth_pixels: usize,
    /// Colliders whose projection touched the image.
    pub colliders_drawn: usize,
}

/// What a pixel's first hit is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
enum Kind {
    Nothing = 0,
    Table = 1,
    Object = 2,
    Robot = 3,
}

/// A collider to draw this frame: where it is relative to the camera and which pixels it may
/// cover.
#[derive(Clone, Copy, Debug)]
struct Target {
    handle: ColliderHandle,
    kind: Kind,
    /// The camera origin in the collider's local frame.
    origin_local: Vector,
    /// Rotation from the optical frame to the collider's local frame.
    local_from_camera: Matrix,
    /// Smallest optical z of the collider's box, m: a pixel already nearer is skipped.
    z_min_m: f32,
    /// Pixel rectangle, inclusive.
    u0: usize,
    u1: usize,
    v0: usize,
    v1: usize,
}

/// The head camera: configuration, per-pixel ray table and reusable buffers.
#[derive(Clone, Debug)]
pub(crate) struct HeadCamera {
    config: CameraConfig,
    /// Robot body the camera is mounted on (its colliders are the shell around the camera).
    mount_body: usize,
    /// The optical frame in the mount body's frame.
    optical_in_body: Isometry3<f64>,
    /// `(u − cx) / fx` per column.
    column_rays: Vec<f32>,
    /// `(v − cy) / fy` per row.
    row_rays: Vec<f32>,
    targets: Vec<Target>,
    /// Noise-free optical z of the first hit per pixel, m (infinite: no hit).
    depth_truth_m: Vec<f32>,
    /// `Kind` of the first hit per pixel.
    kind: Vec<Kind>,
    /// Cosine of the angle between the ray and the surface normal per pixel.
    cos_incidence: Vec<f32>,
    /// Cosine of the angle between the surface normal and the light per pixel (may be < 0).
    cos_light: Vec<f32>,
    object_mask: Vec<bool>,
    frames_rendered: u64,
}

impl HeadCamera {
    /// A camera on robot body `mount_body`, whose mount link sits at `link_in_body`.
    pub fn new(
        config: &CameraConfig,
        mount_body: usize,
        link_in_body: Isometry3<f64>,
    ) -> Result<Self, SimError> {
        config.validate()?;
        let [x, y, z] = config.mount_offset_xyz_m;
        let [roll, pitch, yaw] = config.mount_offset_rpy_rad;
        let offset = Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        );
        let optical = Isometry3::from_parts(Translation3::identity(), optical_in_link());
        let column_rays = (0..IMAGE_WIDTH)
            .map(|u| ((u as f64 - config.cx_px) / config.fx_px) as f32)
            .collect();
        let row_rays = (0..IMAGE_HEIGHT)
            .map(|v| ((v as f64 - config.cy_px) / config.fy_px) as f32)
            .collect();
        Ok(HeadCamera {
            config: config.clone(),
            mount_body,
            optical_in_body: link_in_body * offset * optical,
            column_rays,
            row_rays,
            targets: Vec::new(),
            depth_truth_m: Vec::new(),
            kind: Vec::new(),
            cos_incidence: Vec::new(),
            cos_light: Vec::new(),
            object_mask: Vec::new(),
            frames_rendered: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &CameraConfig {
        &self.config
    }

    /// The robot body the camera rides on.
    pub fn mount_body(&self) -> usize {
        self.mount_body
    }

    /// The optical frame in the torso frame, given the mount body's pose.
    pub fn optical_in_torso(&self, mount_body_in_torso: &Isometry3<f64>) -> Isometry3<f64> {
        mount_body_in_torso * self.optical_in_body
    }

    /// Ground-truth object mask of the last frame, row-major (empty before the first).
    pub fn object_mask(&self) -> &[bool] {
        &self.object_mask
    }

    /// Noise-free optical z of the first hit of the last frame, m, row-major; infinite where the
    /// ray hit nothing (empty before the first frame).
    pub fn depth_truth_m(&self) -> &[f32] {
        &self.depth_truth_m
    }

    /// Frames rendered so far (the noise of frame k depends on the seed and k).
    pub fn frames_rendered(&self) -> u64 {
        self.frames_rendered
    }

    /// Renders the world seen from `camera_in_torso` (optical frame) into `frame` (everything
    /// but the header). `roles[user_data]` says what each collider is.
    pub fn render(
        &mut self,
        physics: &PhysicsWorld,
        roles: &[ColliderRole],
        camera_in_torso: &Isometry3<f64>,
        frame: &mut RgbdFrame,
    ) -> CameraStats {
        if self.kind.len() != IMAGE_PIXELS {
            self.depth_truth_m = vec![f32::INFINITY; IMAGE_PIXELS];
            self.kind = vec![Kind::Nothing; IMAGE_PIXELS];
            self.cos_incidence = vec![0.0; IMAGE_PIXELS];
            self.cos_light = vec![0.0; IMAGE_PIXELS];
            self.object_mask = vec![false; IMAGE_PIXELS];
        }
        self.depth_truth_m.fill(f32::INFINITY);
        self.kind.fill(Kind::Nothing);

        let camera = to_pose(camera_in_torso);
        let light =
            camera_in_torso.rotation.inverse() * Vector3::from(self.config.light_dir_in_torso);
        let light = light.normalize();
        let light_in_camera = Vector::new(light.x as f32, light.y as f32, light.z as f32);

        self.collect_targets(physics, roles, &camera);
        let mut stats = CameraStats {
            colliders_drawn: self.targets.len(),
            ..CameraStats::default()
        };
        for index in 0..self.targets.len() {
            let target = self.targets[index];
            if let Some(collider) = physics.colliders.get(target.handle) {
                self.draw(collider.shape(), &target, light_in_camera);
            }
        }
        self.shade(frame, &mut stats);
        frame.width = IMAGE_WIDTH as u32;
        frame.height = IMAGE_HEIGHT as u32;
        frame.intrinsics = self.config.intrinsics();
        frame.camera_in_torso = to_wire_pose(camera_in_torso);
        self.frames_rendered += 1;
        stats
    }

    /// Every collider in front of the camera with its pixel rectangle, nearest first.
    fn collect_targets(
        &mut self,
        physics: &PhysicsWorld,
        roles: &[ColliderRole],
        camera: &rapier3d::math::Pose,
    ) {
        self.targets.clear();
        // Anything nearer than this is behind the image plane for projection purposes.
        let near_m = 1e-3f32;
        let far_m = self.far_limit_m();
        for (handle, collider) in physics.colliders.iter() {
            if !collider.is_enabled() {
                continue;
            }
            let kind = match roles.get(collider.user_data as usize) {
                Some(ColliderRole::Table) => Kind::Table,
                Some(ColliderRole::Object) => Kind::Object,
                Some(ColliderRole::Robot { body, .. }) if *body == self.mount_body => continue,
                Some(ColliderRole::Robot { .. }) => Kind::Robot,
                None => continue,
            };
            let local_from_camera = collider.position().inv_mul(camera);
            let camera_from_local = local_from_camera.inverse();
            let aabb = collider.shape().compute_local_aabb();
            let corners: [Vector; 8] = std::array::from_fn(|k| {
                let pick = |bit: usize, lo: f32, hi: f32| if k & bit == 0 { lo } else { hi };
                camera_from_local.transform_point(Vector::new(
                    pick(1, aabb.mins.x, aabb.maxs.x),
                    pick(2, aabb.mins.y, aabb.maxs.y),
                    pick(4, aabb.mins.z, aabb.maxs.z),
                ))
            });
            let z_min = corners.iter().map(|c| c.z).fold(f32::INFINITY, f32::min);
            let z_max = corners
                .iter()
                .map(|c| c.z)
                .fold(f32::NEG_INFINITY, f32::max);
            if z_max < near_m || z_min > far_m {
                continue;
            }
            // Project the corners in front of the near plane and, for edges that cross it, the
            // crossing points: the hull of those bounds the box's visible projection.
            let mut bounds = PixelBounds::EMPTY;
            for corner in corners.iter().filter(|c| c.z >= near_m) {
                bounds.add(corner.x / corner.z, corner.y / corner.z);
            }
            if z_min < near_m {
                for a in 0..8 {
                    for bit in [1, 2, 4] {
                        let b = a | bit;
                        if b == a {
                            continue;
                        }
                        let (pa, pb) = (corners[a], corners[b]);
                        if (pa.z < near_m) != (pb.z < near_m) {
                            let t = (near_m - pa.z) / (pb.z - pa.z);
                            let p = pa + (pb - pa) * t;
                            bounds.add(p.x / near_m, p.y / near_m);
                        }
                    }
                }
            }
            let Some((u0, u1, v0, v1)) = bounds.to_pixels(&self.config) else {
                continue;
            };
            self.targets.push(Target {
                handle,
                kind,
                origin_local: local_from_camera.translation,
                local_from_camera: Matrix::from_quat(local_from_camera.rotation),
                z_min_m: z_min.max(0.0),
                u0,
                u1,
                v0,
                v1,
            });
        }
        self.targets
            .sort_unstable_by(|a, b| a.z_min_m.total_cmp(&b.z_min_m));
    }

    /// Rays beyond this are not cast: far enough to colour what lies beyond the depth range.
    fn far_limit_m(&self) -> f32 {
        (self.config.max_range_m * 4.0) as f32
    }

    /// Ray-casts one collider over its rectangle, keeping the nearer hits.
    fn draw(&mut self, shape: &dyn rapier3d::parry::shape::Shape, target: &Target, light: Vector) {
        let m = target.local_from_camera;
        let far_m = self.far_limit_m();
        for v in target.v0..=target.v1 {
            let y = self.row_rays[v];
            // Local direction of the ray through (u, v): M·(x, y, 1) = M·(0, y, 1) + x·M·e_x.
            let base = m.z_axis + m.y_axis * y;
            let row = v * IMAGE_WIDTH;
            for u in target.u0..=target.u1 {
                let i = row + u;
                let nearest = self.depth_truth_m[i];
                if nearest <= target.z_min_m {
                    continue;
                }
                let x = self.column_rays[u];
                let ray = Ray::new(target.origin_local, base + m.x_axis * x);
                // With the direction's optical z = 1 the time of impact is the optical z.
                let Some(hit) = shape.cast_local_ray_and_get_normal(&ray, nearest.min(far_m), true)
                else {
                    continue;
                };
                if hit.time_of_impact >= nearest {
                    continue;
                }
                // The normal in the optical frame: Mᵀ·n.
                let normal = m.transpose() * hit.normal;
                let dir = Vector::new(x, y, 1.0);
                self.depth_truth_m[i] = hit.time_of_impact;
                self.kind[i] = target.kind;
                self.cos_incidence[i] = normal.dot(dir).abs() / dir.length();
                self.cos_light[i] = normal.dot(light);
            }
        }
    }

    /// Turns the hits into colour, noisy depth and the mask.
    fn shade(&mut self, frame: &mut RgbdFrame, stats: &mut CameraStats) {
        let c = &self.config;
        let min_cos = (c.max_incidence_deg.to_radians().cos() as f32).max(0.0);
        let (min_z, max_z) = (c.min_range_m as f32, c.max_range_m as f32);
        let noise = c.depth_noise_per_m as f32;
        let ambient = c.ambient as f32;
        let mut rng = NoiseStream::new(c.noise_seed, self.frames_rendered);
        let colour = |kind: Kind| match kind {
            Kind::Nothing => c.background_rgb,
            Kind::Table => c.table_rgb,
            Kind::Object => c.object_rgb,
            Kind::Robot => c.robot_rgb,
        };
        let pixels = frame
            .rgb
            .chunks_exact_mut(3)
            .zip(frame.depth_mm.iter_mut())
            .zip(self.object_mask.iter_mut())
            .zip(&self.kind)
            .zip(&self.depth_truth_m)
            .zip(self.cos_incidence.iter().zip(&self.cos_light));
        for (((((rgb, depth_mm), mask), &kind), &z), (&cos_incidence, &cos_light)) in pixels {
            // One draw per pixel whatever it shows, so pixel i's noise depends only on the seed,
            // the frame count and i.
            let gaussian = if noise > 0.0 {
                rng.next_gaussian()
            } else {
                0.0
            };
            *mask = kind == Kind::Object;
            match kind {
                Kind::Nothing => {
                    rgb.copy_from_slice(&c.background_rgb);
                    *depth_mm = 0;
                    continue;
                }
                Kind::Object => stats.object_pixels += 1,
                Kind::Robot => stats.robot_pixels += 1,
                Kind::Table => stats.table_pixels += 1,
            }
            let light = ambient + (1.0 - ambient) * cos_light.max(0.0);
            for (out, base) in rgb.iter_mut().zip(colour(kind)) {
                // Float-to-int `as` saturates, and the value is not negative: + 0.5 rounds.
                *out = (f32::from(base) * light + 0.5) as u8;
            }
            *depth_mm = if z < min_z || z > max_z || cos_incidence < min_cos {
                0
            } else {
                let noisy_mm = (z + noise * z * z * gaussian) * 1000.0;
                stats.valid_depth_pixels += 1;
                // At least 1 mm: 0 means invalid.
                (noisy_mm + 0.5).max(1.0) as u16
            };
        }
    }
}

/// Bounds of a projection on the normalised image plane (x/z, y/z).
#[derive(Clone, Copy, Debug)]
struct PixelBounds {
    x_min: f32,
    x_max: f32,
    y_min: f32,
    y_max: f32,
}

impl PixelBounds {
    const EMPTY: PixelBounds = PixelBounds {
        x_min: f32::INFINITY,
        x_max: f32::NEG_INFINITY,
        y_min: f32::INFINITY,
        y_max: f32::NEG_INFINITY,
    };

    fn add(&mut self, x: f32, y: f32) {
        self.x_min = self.x_min.min(x);
        self.x_max = self.x_max.max(x);
        self.y_min = self.y_min.min(y);
        self.y_max = self.y_max.max(y);
    }

    /// The inclusive pixel rectangle (one pixel of margin), None when off the image.
    fn to_pixels(self, c: &CameraConfig) -> Option<(usize, usize, usize, usize)> {
        let u_min = f64::from(self.x_min) * c.fx_px + c.cx_px - 1.0;
        let u_max = f64::from(self.x_max) * c.fx_px + c.cx_px + 1.0;
        let v_min = f64::from(self.y_min) * c.fy_px + c.cy_px - 1.0;
        let v_max = f64::from(self.y_max) * c.fy_px + c.cy_px + 1.0;
        let (w, h) = ((IMAGE_WIDTH - 1) as f64, (IMAGE_HEIGHT - 1) as f64);
        if !(u_max >= 0.0 && v_max >= 0.0 && u_min <= w && v_min <= h) {
            return None;
        }
        Some((
            u_min.floor().clamp(0.0, w) as usize,
            u_max.ceil().clamp(0.0, w) as usize,
            v_min.floor().clamp(0.0, h) as usize,
            v_max.ceil().clamp(0.0, h) as usize,
        ))
    }
}

/// SplitMix64's output function: a strong 64-bit mix.
fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Entries of the standard normal quantile table: 16 random bits pick one.
const NORMAL_TABLE_LEN: usize = 1 << 16;

/// `Φ⁻¹((k + ½) / 65536)` for every k: a standard normal draw is then one table look-up (the
/// tails end at ±4.2 σ), four per 64-bit random number, instead of a Box–Muller transform's
/// log and sine (which took a third of the frame).
fn normal_table() -> &'static [f32] {
    static TABLE: std::sync::OnceLock<Vec<f32>> = std::sync::OnceLock::new();
    TABLE.get_or_init(|| {
        (0..NORMAL_TABLE_LEN)
            .map(|k| inverse_normal_cdf((k as f64 + 0.5) / NORMAL_TABLE_LEN as f64) as f32)
            .collect()
    })
}

/// The standard normal quantile function for p in (0, 1), by Acklam's rational approximation
/// (relative error below 1.2e-9).
fn inverse_normal_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    const P_LOW: f64 = 0.024_25;
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < P_LOW {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - P_LOW {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// Standard normal draws for one frame: a SplitMix64 stream seeded from (seed, frame), each
/// 64-bit output giving four draws from [`normal_table`].
#[derive(Clone, Debug)]
struct NoiseStream {
    state: u64,
    table: &'static [f32],
    bits: u64,
    left: u32,
}

impl NoiseStream {
    fn new(seed: u64, frame: u64) -> Self {
        NoiseStream {
            state: mix64(seed ^ mix64(frame.wrapping_add(0x9e37_79b9_7f4a_7c15))),
            table: normal_table(),
            bits: 0,
            left: 0,
        }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9e37_79b9_7f4a_7c15);
        mix64(self.state)
    }

    fn next_gaussian(&mut self) -> f32 {
        if self.left == 0 {
            self.bits = self.next_u64();
            self.left = 4;
        }
        let index = (self.bits & 0xffff) as usize;
        self.bits >>= 16;
        self.left -= 1;
        self.table[index]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_optical_frame_looks_along_the_link_x_with_x_right_and_y_down() {
        let q = optical_in_link();
        assert!((q * Vector3::z() - Vector3::x()).norm() < 1e-12);
        assert!((q * Vector3::x() + Vector3::y()).norm() < 1e-12);
        assert!((q * Vector3::y() + Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn the_noise_is_standard_normal_and_repeatable() {
        let mut a = NoiseStream::new(7, 3);
        let draws: Vec<f32> = (0..200_000).map(|_| a.next_gaussian()).collect();
        let n = draws.len() as f64;
        let mean = draws.iter().map(|&x| f64::from(x)).sum::<f64>() / n;
        let var = draws
            .iter()
            .map(|&x| (f64::from(x) - mean).powi(2))
            .sum::<f64>()
            / n;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
        let mut b = NoiseStream::new(7, 3);
        assert!(draws.iter().take(100).all(|&x| x == b.next_gaussian()));
        let mut c = NoiseStream::new(7, 4);
        assert_ne!(draws[0], c.next_gaussian());
    }

    #[test]
    fn the_quantile_function_matches_known_values() {
        for (p, z) in [
            (0.5, 0.0),
            (0.975, 1.959_963_984_540_054),
            (0.001, -3.090_232_306_167_813),
            (0.8413447460685429, 1.0),
        ] {
            assert!((inverse_normal_cdf(p) - z).abs() < 1e-8, "Φ⁻¹({p})");
        }
    }

    #[test]
    fn bad_settings_are_named() {
        let config = CameraConfig {
            fx_px: -1.0,
            ..CameraConfig::default()
        };
        let error = config.validate().unwrap_err();
        assert!(error.to_string().contains("camera.fx_px"), "{error}");
        let config = CameraConfig {
            max_range_m: 0.1,
            ..CameraConfig::default()
        };
        assert!(config.validate().is_err());
    }
}
