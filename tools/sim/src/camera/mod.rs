//! The head RGB-D camera: a RealSense D435i-like pinhole camera on the H1-2's `camera_link`,
//! rendered by casting one ray per pixel against the physics world's colliders (table, object,
//! robot links, so an arm in front of the object occludes it).
//!
//! Depth is the z coordinate in the optical frame (what a D435 reports), in mm, with Gaussian
//! noise σ = a·z² from a seeded generator (one draw per pixel: the same seed, scene and noise
//! frame give the same frame), and 0 where the ray hits nothing, hits beyond range or closer
//! than the minimum range, or meets the surface at a grazing angle. RGB is a per-role colour
//! with Lambert shading from one directional light. The simulator also keeps the noise-free
//! depth and the ground-truth object mask (pixels whose first hit is the object) for tests and
//! evaluation.
//!
//! The renderer works on a [`CameraSnapshot`] of one physics instant (the colliders' poses, the
//! shapes shared with the world through a [`CameraScene`]), never on the live world, so it can
//! run on its own thread while the physics steps on (see [`crate::camera_stream`]).
//!
//! Why not the query pipeline's `cast_ray`: rapier's broad-phase BVH is filled by the first
//! physics step (a world rendered before it sees nothing) and its leaves are one step old; and
//! one BVH query per pixel took about 53 ms a frame, against about 6 ms here. This renderer
//! projects each collider's oriented box to a pixel rectangle and ray-casts the collider's own
//! shape (parry's `cast_local_ray_and_get_normal`, what the query pipeline calls per leaf) only
//! there, nearest colliders first, skipping pixels already nearer than the collider: a z-buffer
//! of ray casts, using the colliders' poses at the snapshot's instant.

mod noise;
mod render;
mod snapshot;

pub use render::CameraRenderer;
pub(crate) use snapshot::{CameraMount, CameraPoses};
pub use snapshot::{CameraScene, CameraSnapshot};

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use shm_schema::Intrinsics;

use crate::error::SimError;

/// Settings of the head camera (`[camera]` in the scene TOML). The image is always
/// [`shm_schema::IMAGE_WIDTH`] × [`shm_schema::IMAGE_HEIGHT`].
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
    /// How far the camera really sits from its calibrated mount (the mount link and the
    /// `mount_offset_*` above), in that mounted camera's own link axes (x forward, y left,
    /// z up), m. The image is rendered from the true frame, mount × this error, while the
    /// frame's `camera_in_torso` stays the calibrated pose: the error is one perception
    /// cannot see (robustness: "the camera's mount off by 1 cm and 1°"). Zero when absent.
    #[serde(skip_serializing_if = "is_zero")]
    pub calibration_error_xyz_m: [f64; 3],
    /// The calibration error's rotation about those axes, roll, pitch, yaw (URDF convention),
    /// rad, applied after its translation. Zero when absent.
    #[serde(skip_serializing_if = "is_zero")]
    pub calibration_error_rpy_rad: [f64; 3],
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
            calibration_error_xyz_m: [0.0; 3],
            calibration_error_rpy_rad: [0.0; 3],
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
            ("calibration_error_xyz_m", &self.calibration_error_xyz_m),
            ("calibration_error_rpy_rad", &self.calibration_error_rpy_rad),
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

/// A perfect calibration is left out of a written scene, so scene files written before the
/// calibration error existed stay as they were.
fn is_zero(values: &[f64; 3]) -> bool {
    values.iter().all(|v| *v == 0.0)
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
