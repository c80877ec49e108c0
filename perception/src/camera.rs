//! The frame's camera model, validated once: pinhole intrinsics, the optical frame's pose in the
//! torso, and back-projection `p = D(u,v) · K⁻¹ [u v 1]ᵀ`.

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use shm_schema::{Intrinsics, Pose, RgbdFrame, IMAGE_HEIGHT, IMAGE_WIDTH};

use crate::config::DepthConfig;
use crate::error::PerceptionError;

/// How far a quaternion's norm may be from 1 before the pose is rejected (a producer bug, not
/// rounding); within it the quaternion is renormalised.
pub const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

/// Pinhole intrinsics of a `width × height` image, checked finite with positive focal lengths.
/// Pixel (u, v) is the centre of column u, row v (OpenCV convention).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinholeCamera {
    /// Focal length along u, px.
    pub fx: f64,
    /// Focal length along v, px.
    pub fy: f64,
    /// Principal point u, px.
    pub cx: f64,
    /// Principal point v, px.
    pub cy: f64,
    /// Image width, px.
    pub width: usize,
    /// Image height, px.
    pub height: usize,
}

impl PinholeCamera {
    /// Validate `intrinsics` for an image of `width × height` px (at most the message's size).
    pub fn new(intrinsics: &Intrinsics, width: u32, height: u32) -> Result<Self, PerceptionError> {
        if width == 0
            || height == 0
            || width as usize > IMAGE_WIDTH
            || height as usize > IMAGE_HEIGHT
        {
            return Err(PerceptionError::BadImageSize {
                width,
                height,
                max_width: IMAGE_WIDTH,
                max_height: IMAGE_HEIGHT,
            });
        }
        for (field, value, must_be_positive) in [
            ("fx", intrinsics.fx, true),
            ("fy", intrinsics.fy, true),
            ("cx", intrinsics.cx, false),
            ("cy", intrinsics.cy, false),
        ] {
            if !value.is_finite() || (must_be_positive && value <= 0.0) {
                return Err(PerceptionError::BadIntrinsics { field, value });
            }
        }
        Ok(PinholeCamera {
            fx: intrinsics.fx,
            fy: intrinsics.fy,
            cx: intrinsics.cx,
            cy: intrinsics.cy,
            width: width as usize,
            height: height as usize,
        })
    }

    /// `K⁻¹ [u v 1]ᵀ`: the ray through pixel (u, v) scaled to unit depth, camera optical frame.
    pub fn ray_at_unit_depth(&self, u: f64, v: f64) -> Vector3<f64> {
        Vector3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }

    /// The camera-frame point seen at pixel (u, v) at depth `depth_m` (along the optical axis).
    pub fn back_project(&self, u: f64, v: f64, depth_m: f64) -> Point3<f64> {
        Point3::from(self.ray_at_unit_depth(u, v) * depth_m)
    }

    /// The pixel where a camera-frame point projects, None behind the camera.
    pub fn project(&self, point_in_camera: &Point3<f64>) -> Option<(f64, f64)> {
        if point_in_camera.z <= 0.0 {
            return None;
        }
        Some((
            self.fx * point_in_camera.x / point_in_camera.z + self.cx,
            self.fy * point_in_camera.y / point_in_camera.z + self.cy,
        ))
    }

    /// Per-column `(u − cx) / fx` (as f32): back-projecting a whole image becomes two multiplies
    /// per pixel.
    pub fn column_rays(&self) -> Vec<f32> {
        (0..self.width)
            .map(|u| ((u as f64 - self.cx) / self.fx) as f32)
            .collect()
    }

    /// Per-row `(v − cy) / fy` (as f32).
    pub fn row_rays(&self) -> Vec<f32> {
        (0..self.height)
            .map(|v| ((v as f64 - self.cy) / self.fy) as f32)
            .collect()
    }
}

/// A [`Pose`] as an isometry, after checking it is finite with a unit quaternion (`[x, y, z, w]`).
pub fn pose_to_isometry(pose: &Pose) -> Result<Isometry3<f64>, PerceptionError> {
    const TRANSLATION: [&str; 3] = ["translation_m[0]", "translation_m[1]", "translation_m[2]"];
    const ROTATION: [&str; 4] = [
        "rotation_xyzw[0]",
        "rotation_xyzw[1]",
        "rotation_xyzw[2]",
        "rotation_xyzw[3]",
    ];
    for (field, value) in TRANSLATION.iter().zip(pose.translation_m) {
        if !value.is_finite() {
            return Err(PerceptionError::BadCameraPose { field, value });
        }
    }
    for (field, value) in ROTATION.iter().zip(pose.rotation_xyzw) {
        if !value.is_finite() {
            return Err(PerceptionError::BadCameraPose { field, value });
        }
    }
    let [x, y, z, w] = pose.rotation_xyzw;
    let quaternion = Quaternion::new(w, x, y, z);
    let norm = quaternion.norm();
    if (norm - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(PerceptionError::BadCameraPose {
            field: "|rotation_xyzw|",
            value: norm,
        });
    }
    let [tx, ty, tz] = pose.translation_m;
    Ok(Isometry3::from_parts(
        Translation3::new(tx, ty, tz),
        UnitQuaternion::from_quaternion(quaternion),
    ))
}

/// One frame with its camera model validated: what every [`crate::Segmenter`] reads.
#[derive(Clone, Copy)]
pub struct FrameView<'a> {
    frame: &'a RgbdFrame,
    /// Intrinsics of the depth (and registered colour) image.
    pub camera: PinholeCamera,
    /// Camera optical frame (z forward, x right, y down) in the torso frame.
    pub camera_in_torso: Isometry3<f64>,
}

impl std::fmt::Debug for FrameView<'_> {
    /// Without the pixels (a derived Debug would print 1.2 million numbers).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrameView")
            .field("seq", &self.frame.header.seq)
            .field("camera", &self.camera)
            .field("camera_in_torso", &self.camera_in_torso)
            .finish_non_exhaustive()
    }
}

impl<'a> FrameView<'a> {
    /// Validate the frame's size, intrinsics and camera pose.
    pub fn new(frame: &'a RgbdFrame) -> Result<Self, PerceptionError> {
        let camera = PinholeCamera::new(&frame.intrinsics, frame.width, frame.height)?;
        let camera_in_torso = pose_to_isometry(&frame.camera_in_torso)?;
        Ok(FrameView {
            frame,
            camera,
            camera_in_torso,
        })
    }

    /// The frame itself.
    pub fn frame(&self) -> &'a RgbdFrame {
        self.frame
    }

    /// Width, px.
    pub fn width(&self) -> usize {
        self.camera.width
    }

    /// Height, px.
    pub fn height(&self) -> usize {
        self.camera.height
    }

    /// Depth of the `width × height` image, row-major with a stride of `width`, mm (0 = none).
    pub fn depth_mm(&self) -> &'a [u16] {
        &self.frame.depth_mm[..self.camera.width * self.camera.height]
    }

    /// RGB of the image, row-major with a stride of `width`, 3 bytes per pixel.
    pub fn rgb(&self) -> &'a [u8] {
        &self.frame.rgb[..self.camera.width * self.camera.height * 3]
    }

    /// Depth in metres of every pixel, 0 where the reading is missing or outside `depth`'s range.
    pub fn depth_m(&self, depth: &DepthConfig) -> Vec<f32> {
        let (min_mm, max_mm) = depth_range_mm(depth);
        self.depth_mm()
            .iter()
            .map(|&d| {
                if d >= min_mm && d <= max_mm {
                    d as f32 * 1e-3
                } else {
                    0.0
                }
            })
            .collect()
    }
}

/// The valid depth range as inclusive millimetre readings (0, "no reading", is never valid).
pub fn depth_range_mm(depth: &DepthConfig) -> (u16, u16) {
    let min_mm = (depth.min_depth_m * 1e3).ceil().clamp(1.0, 65535.0) as u16;
    let max_mm = (depth.max_depth_m * 1e3).floor().clamp(1.0, 65535.0) as u16;
    (min_mm, max_mm)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn intrinsics() -> Intrinsics {
        Intrinsics {
            fx: 600.0,
            fy: 610.0,
            cx: 320.0,
            cy: 240.0,
        }
    }

    #[test]
    fn back_projection_inverts_projection() {
        let camera = PinholeCamera::new(&intrinsics(), 640, 480).expect("valid");
        let p = camera.back_project(100.0, 400.0, 0.8);
        assert!((p.z - 0.8).abs() < 1e-12);
        assert!((p.x - (100.0 - 320.0) / 600.0 * 0.8).abs() < 1e-12);
        let (u, v) = camera.project(&p).expect("in front");
        assert!((u - 100.0).abs() < 1e-9 && (v - 400.0).abs() < 1e-9);
    }

    #[test]
    fn non_positive_or_nan_focal_lengths_are_rejected() {
        for (fx, fy, field) in [
            (f64::NAN, 600.0, "fx"),
            (0.0, 600.0, "fx"),
            (600.0, -1.0, "fy"),
        ] {
            let k = Intrinsics {
                fx,
                fy,
                ..intrinsics()
            };
            match PinholeCamera::new(&k, 640, 480) {
                Err(PerceptionError::BadIntrinsics { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{fx} {fy}: {other:?}"),
            }
        }
        let k = Intrinsics {
            cx: f64::INFINITY,
            ..intrinsics()
        };
        assert!(PinholeCamera::new(&k, 640, 480).is_err());
        assert!(matches!(
            PinholeCamera::new(&intrinsics(), 641, 480),
            Err(PerceptionError::BadImageSize { .. })
        ));
    }

    #[test]
    fn pose_quaternion_is_xyzw() {
        // 90° about z: x axis goes to y.
        let half = std::f64::consts::FRAC_PI_4;
        let pose = Pose {
            translation_m: [1.0, 2.0, 3.0],
            rotation_xyzw: [0.0, 0.0, half.sin(), half.cos()],
        };
        let iso = pose_to_isometry(&pose).expect("valid");
        let p = iso * Point3::new(1.0, 0.0, 0.0);
        assert!((p - Point3::new(1.0, 3.0, 3.0)).norm() < 1e-12, "{p}");
    }

    #[test]
    fn non_finite_or_non_unit_poses_are_rejected() {
        let mut pose = Pose::IDENTITY;
        pose.translation_m[1] = f64::NAN;
        assert!(matches!(
            pose_to_isometry(&pose),
            Err(PerceptionError::BadCameraPose {
                field: "translation_m[1]",
                ..
            })
        ));
        let mut pose = Pose::IDENTITY;
        pose.rotation_xyzw = [0.0, 0.0, 0.0, 0.0];
        assert!(pose_to_isometry(&pose).is_err());
        pose.rotation_xyzw = [0.0, 0.0, 0.0, f64::INFINITY];
        assert!(pose_to_isometry(&pose).is_err());
    }
}
