//! The ray-casting renderer: each collider's oriented box projected to a pixel rectangle, the
//! collider's own shape ray-cast only there, nearest colliders first (see [`super`]).

use nalgebra::Vector3;
use rapier3d::math::{Matrix, Pose, Vector};
use rapier3d::parry::query::Ray;
use shm_schema::{RgbdFrame, IMAGE_HEIGHT, IMAGE_PIXELS, IMAGE_WIDTH};

use super::noise::NoiseStream;
use super::snapshot::{CameraSnapshot, Kind};
use super::{CameraConfig, CameraStats};
use crate::convert::{to_pose, to_wire_pose};
use crate::error::SimError;

/// A collider to draw this frame: where it is relative to the camera and which pixels it may
/// cover.
#[derive(Clone, Copy, Debug)]
struct Target {
    /// Index of the collider in the scene.
    collider: usize,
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

/// Draws [`CameraSnapshot`]s: the camera's settings, its per-pixel ray table, reusable buffers,
/// and the ground truth of the last frame (object mask, noise-free depth). One per thread that
/// renders; [`crate::SimWorld::camera_renderer`] makes one for a world.
#[derive(Clone, Debug)]
pub struct CameraRenderer {
    config: CameraConfig,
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

impl CameraRenderer {
    /// A renderer with `config` (checked), no frame rendered yet.
    pub fn new(config: &CameraConfig) -> Result<Self, SimError> {
        config.validate()?;
        let column_rays = (0..IMAGE_WIDTH)
            .map(|u| ((u as f64 - config.cx_px) / config.fx_px) as f32)
            .collect();
        let row_rays = (0..IMAGE_HEIGHT)
            .map(|v| ((v as f64 - config.cy_px) / config.fy_px) as f32)
            .collect();
        Ok(CameraRenderer {
            config: config.clone(),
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

    /// A renderer with the same settings and no frame rendered (nor buffers allocated) yet.
    pub fn fresh(&self) -> Self {
        CameraRenderer {
            config: self.config.clone(),
            column_rays: self.column_rays.clone(),
            row_rays: self.row_rays.clone(),
            targets: Vec::new(),
            depth_truth_m: Vec::new(),
            kind: Vec::new(),
            cos_incidence: Vec::new(),
            cos_light: Vec::new(),
            object_mask: Vec::new(),
            frames_rendered: 0,
        }
    }

    /// The configuration.
    pub fn config(&self) -> &CameraConfig {
        &self.config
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

    /// Frames rendered so far.
    pub fn frames_rendered(&self) -> u64 {
        self.frames_rendered
    }

    /// Renders `snapshot` into `frame`: everything but the header (the caller stamps it with the
    /// snapshot's instant). Allocates only on the first call.
    pub fn render(&mut self, snapshot: &CameraSnapshot, frame: &mut RgbdFrame) -> CameraStats {
        if self.kind.len() != IMAGE_PIXELS {
            self.depth_truth_m = vec![f32::INFINITY; IMAGE_PIXELS];
            self.kind = vec![Kind::Nothing; IMAGE_PIXELS];
            self.cos_incidence = vec![0.0; IMAGE_PIXELS];
            self.cos_light = vec![0.0; IMAGE_PIXELS];
            self.object_mask = vec![false; IMAGE_PIXELS];
        }
        self.depth_truth_m.fill(f32::INFINITY);
        self.kind.fill(Kind::Nothing);

        // Rendered from where the camera is; published as where its calibration says it is.
        let camera_in_torso = &snapshot.true_camera_in_torso;
        let camera = to_pose(camera_in_torso);
        let light =
            camera_in_torso.rotation.inverse() * Vector3::from(self.config.light_dir_in_torso);
        let light = light.normalize();
        let light_in_camera = Vector::new(light.x as f32, light.y as f32, light.z as f32);

        self.collect_targets(snapshot, &camera);
        let mut stats = CameraStats {
            colliders_drawn: self.targets.len(),
            ..CameraStats::default()
        };
        let colliders = snapshot.scene.colliders();
        for index in 0..self.targets.len() {
            let target = self.targets[index];
            self.draw(&*colliders[target.collider].shape, &target, light_in_camera);
        }
        self.shade(frame, snapshot.noise_frame, &mut stats);
        frame.width = IMAGE_WIDTH as u32;
        frame.height = IMAGE_HEIGHT as u32;
        frame.intrinsics = self.config.intrinsics();
        frame.camera_in_torso = to_wire_pose(&snapshot.camera_in_torso);
        self.frames_rendered += 1;
        stats
    }

    /// Every collider in front of the camera with its pixel rectangle, nearest first.
    fn collect_targets(&mut self, snapshot: &CameraSnapshot, camera: &Pose) {
        self.targets.clear();
        // Anything nearer than this is behind the image plane for projection purposes.
        let near_m = 1e-3f32;
        let far_m = self.far_limit_m();
        let colliders = snapshot.scene.colliders().iter().zip(&snapshot.poses);
        for (index, (collider, at)) in colliders.enumerate() {
            if !at.enabled {
                continue;
            }
            let local_from_camera = at.pose.inv_mul(camera);
            let camera_from_local = local_from_camera.inverse();
            let aabb = collider.shape.compute_local_aabb();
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
                collider: index,
                kind: collider.kind,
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
    fn shade(&mut self, frame: &mut RgbdFrame, noise_frame: u64, stats: &mut CameraStats) {
        let c = &self.config;
        let min_cos = (c.max_incidence_deg.to_radians().cos() as f32).max(0.0);
        let (min_z, max_z) = (c.min_range_m as f32, c.max_range_m as f32);
        let noise = c.depth_noise_per_m as f32;
        let ambient = c.ambient as f32;
        let mut rng = NoiseStream::new(c.noise_seed, noise_frame);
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
            // the noise frame and i.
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
