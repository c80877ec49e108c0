//! What can go wrong with one frame, and which [`CloudStatus`] tells the consumer about it.

use shm_schema::CloudStatus;

/// Why a frame gave no usable cloud. Every variant maps to the [`CloudStatus`] published in its
/// place ([`PerceptionError::cloud_status`]), so a bad frame is reported, never fatal.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum PerceptionError {
    /// The frame's size is zero or larger than the message's buffers.
    #[error("image size {width}×{height} px is outside 1..={max_width}×1..={max_height}")]
    BadImageSize {
        /// Width, px.
        width: u32,
        /// Height, px.
        height: u32,
        /// Largest width, px.
        max_width: usize,
        /// Largest height, px.
        max_height: usize,
    },
    /// An intrinsic parameter is not finite or not positive.
    #[error("intrinsic {field} = {value} is not finite and positive")]
    BadIntrinsics {
        /// `fx`, `fy`, `cx` or `cy`.
        field: &'static str,
        /// The value, px.
        value: f64,
    },
    /// The camera pose is not finite, or its quaternion is not of unit length.
    #[error("camera_in_torso {field} = {value} is not valid (finite; unit quaternion ±1e-3)")]
    BadCameraPose {
        /// `translation_m[i]`, `rotation_xyzw[i]` or `|rotation_xyzw|`.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// No pixel had a depth inside the valid range.
    #[error("no depth pixel inside {min_depth_m:.2}..{max_depth_m:.2} m")]
    AllDepthInvalid {
        /// Nearest valid depth, m.
        min_depth_m: f64,
        /// Farthest valid depth, m.
        max_depth_m: f64,
    },
    /// The segment map held no segment that the selection rule takes for the object.
    #[error("no object segment among {segments} segments")]
    NoObject {
        /// Segments in the map.
        segments: usize,
    },
    /// The object mask had fewer valid-depth pixels than required.
    #[error("object mask has {pixels} px with valid depth, fewer than {min_pixels}")]
    MaskTooSmall {
        /// Masked pixels with valid depth.
        pixels: u32,
        /// Required.
        min_pixels: u32,
    },
    /// The frame is older than allowed.
    #[error("frame is {age_ms:.1} ms old, more than {max_age_ms:.1} ms")]
    StaleFrame {
        /// Age, ms.
        age_ms: f64,
        /// Limit, ms.
        max_age_ms: f64,
    },
    /// A configuration value is out of its range.
    #[error("config {field} = {value} is invalid: {expected}")]
    BadConfig {
        /// Dotted field name, e.g. `downsample.target_points`.
        field: &'static str,
        /// The value.
        value: f64,
        /// What it should be.
        expected: &'static str,
    },
}

impl PerceptionError {
    /// The status an [`shm_schema::ObjectCloud`] carries for this error. A bad image size means
    /// the frame's camera model is unusable and reads as `BadIntrinsics`. A bad configuration is caught at start-up by
    /// the process; should it reach a frame it reads as `NoObject`.
    pub fn cloud_status(&self) -> CloudStatus {
        match self {
            PerceptionError::BadImageSize { .. } | PerceptionError::BadIntrinsics { .. } => {
                CloudStatus::BadIntrinsics
            }
            PerceptionError::BadCameraPose { .. } => CloudStatus::BadCameraPose,
            PerceptionError::AllDepthInvalid { .. } => CloudStatus::AllDepthInvalid,
            PerceptionError::NoObject { .. } | PerceptionError::BadConfig { .. } => {
                CloudStatus::NoObject
            }
            PerceptionError::MaskTooSmall { .. } => CloudStatus::MaskTooSmall,
            PerceptionError::StaleFrame { .. } => CloudStatus::StaleFrame,
        }
    }
}
