//! Perception for the bimanual grasp stack: one head RGB-D frame to the segmented, downsampled
//! partial cloud of the object, in the torso frame.
//!
//! ```text
//! RgbdFrame ─▶ FrameView (validated K, pose) ─▶ Segmenter ─▶ Mask ─▶ back-projection (torso)
//!           ─▶ voxel grid ─▶ statistical outlier removal ─▶ farthest-point sampling ─▶ ObjectCloud
//! ```
//!
//! Bad input never panics: each failure is a [`PerceptionError`] whose
//! [`PerceptionError::cloud_status`] is what the published [`ObjectCloud`] carries.
//!
//! ```
//! use bdg_perception::synthetic::{Shape, SyntheticScene};
//! use bdg_perception::{fill_object_cloud, perceive, PerceptionConfig};
//! use shm_schema::{CloudStatus, ObjectCloud, Zeroable};
//!
//! let scene = SyntheticScene::head_camera(Some(Shape::Sphere { radius_m: 0.13 }));
//! let (frame, _truth) = scene.render_boxed();
//! let perceived = perceive(&frame, &PerceptionConfig::default()).expect("a ball");
//! let mut cloud = Box::new(ObjectCloud::zeroed());
//! fill_object_cloud(&perceived, &mut cloud);
//! assert_eq!(cloud.status, CloudStatus::Valid as u32);
//! assert_eq!(cloud.count, 2048);
//! ```

pub mod camera;
pub mod cloud;
pub mod config;
pub mod downsample;
pub mod error;
pub mod mask;
mod rng;
pub mod segment;
pub mod serve;
pub mod synthetic;

use std::time::{Duration, Instant};

use shm_schema::{CloudStatus, ObjectCloud, RgbdFrame, MAX_CLOUD_POINTS};

pub use camera::{FrameView, PinholeCamera};
pub use cloud::back_project_mask;
pub use config::PerceptionConfig;
pub use error::PerceptionError;
pub use mask::Mask;
pub use segment::{GeometricSegmenter, SegmentMap, Segmenter};

/// Wall time of each stage of one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StageTimings {
    /// Validation and segmentation (table fit, growing, selection).
    pub segment: Duration,
    /// Back-projection of the masked pixels into the torso frame.
    pub back_project: Duration,
    /// Voxel grid, outlier removal and farthest-point sampling.
    pub downsample: Duration,
}

impl StageTimings {
    /// All stages together.
    pub fn total(&self) -> Duration {
        self.segment + self.back_project + self.downsample
    }
}

/// What perception made of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Perceived {
    /// `header.seq` of the frame.
    pub frame_seq: u64,
    /// Valid, or why not.
    pub status: CloudStatus,
    /// The object mask (empty, 0 × 0, when the frame failed before segmentation).
    pub mask: Mask,
    /// Masked pixels with valid depth.
    pub mask_pixels: u32,
    /// The downsampled cloud, torso frame, m (empty unless Valid).
    pub points_in_torso: Vec<[f32; 3]>,
    /// Where the time went.
    pub timings: StageTimings,
}

impl Perceived {
    /// The result standing in for a frame that failed with `error`: no points, the error's
    /// status, and the mask size when the error knows it.
    pub fn failed(frame_seq: u64, error: &PerceptionError) -> Self {
        let mask_pixels = match error {
            PerceptionError::MaskTooSmall { pixels, .. } => *pixels,
            _ => 0,
        };
        Perceived {
            frame_seq,
            status: error.cloud_status(),
            mask: Mask::default(),
            mask_pixels,
            points_in_torso: Vec::new(),
            timings: StageTimings::default(),
        }
    }
}

/// The pipeline: a validated configuration and a segmenter.
pub struct Perception {
    config: PerceptionConfig,
    segmenter: Box<dyn Segmenter + Send>,
}

impl std::fmt::Debug for Perception {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Perception")
            .field("segmenter", &self.segmenter.name())
            .field("config", &self.config)
            .finish()
    }
}

impl Perception {
    /// The pipeline with the [`GeometricSegmenter`].
    pub fn new(config: PerceptionConfig) -> Result<Self, PerceptionError> {
        let segmenter = Box::new(GeometricSegmenter::new(config.clone()));
        Self::with_segmenter(config, segmenter)
    }

    /// The pipeline with another segmenter (e.g. a learned one).
    pub fn with_segmenter(
        config: PerceptionConfig,
        segmenter: Box<dyn Segmenter + Send>,
    ) -> Result<Self, PerceptionError> {
        config.validate()?;
        Ok(Perception { config, segmenter })
    }

    /// The configuration.
    pub fn config(&self) -> &PerceptionConfig {
        &self.config
    }

    /// The segmenter's name.
    pub fn segmenter_name(&self) -> &'static str {
        self.segmenter.name()
    }

    /// Segment, back-project and downsample one frame.
    pub fn perceive(&self, frame: &RgbdFrame) -> Result<Perceived, PerceptionError> {
        let start = Instant::now();
        let view = FrameView::new(frame)?;
        let (min_mm, max_mm) = camera::depth_range_mm(&self.config.depth);
        if !view
            .depth_mm()
            .iter()
            .any(|&d| (min_mm..=max_mm).contains(&d))
        {
            return Err(PerceptionError::AllDepthInvalid {
                min_depth_m: self.config.depth.min_depth_m,
                max_depth_m: self.config.depth.max_depth_m,
            });
        }
        let mask = self.segmenter.segment(&view)?;
        let segmented = Instant::now();

        let points = back_project_mask(&view, &mask, &self.config.depth);
        let mask_pixels = points.len().min(u32::MAX as usize) as u32;
        let min_pixels = self.config.selection.min_mask_px;
        if mask_pixels < min_pixels {
            return Err(PerceptionError::MaskTooSmall {
                pixels: mask_pixels,
                min_pixels,
            });
        }
        let projected = Instant::now();

        let points_in_torso = downsample::downsample(&points, &self.config.downsample);
        if points_in_torso.is_empty() {
            return Err(PerceptionError::NoObject { segments: 0 });
        }
        let done = Instant::now();
        Ok(Perceived {
            frame_seq: frame.header.seq,
            status: CloudStatus::Valid,
            mask,
            mask_pixels,
            points_in_torso,
            timings: StageTimings {
                segment: segmented - start,
                back_project: projected - segmented,
                downsample: done - projected,
            },
        })
    }
}

/// [`Perception::perceive`] with the geometric segmenter and `config` (validated on each call;
/// a process should build one [`Perception`] instead).
pub fn perceive(
    frame: &RgbdFrame,
    config: &PerceptionConfig,
) -> Result<Perceived, PerceptionError> {
    Perception::new(config.clone())?.perceive(frame)
}

/// Write `perceived` into `cloud`: frame seq, status, mask size, points (the rest zeroed). The
/// header is the publisher's to set.
pub fn fill_object_cloud(perceived: &Perceived, cloud: &mut ObjectCloud) {
    let valid = perceived.status == CloudStatus::Valid;
    let count = if valid {
        perceived.points_in_torso.len().min(MAX_CLOUD_POINTS)
    } else {
        0
    };
    cloud.frame_seq = perceived.frame_seq;
    cloud.status = perceived.status as u32;
    cloud.count = count as u32;
    cloud.mask_pixels = perceived.mask_pixels;
    cloud.reserved = 0;
    cloud.points_in_torso[..count].copy_from_slice(&perceived.points_in_torso[..count]);
    cloud.points_in_torso[count..].fill([0.0; 3]);
}

/// Age of `frame` at `now_ns` (CLOCK_MONOTONIC), checked against `max_age_ms`. A stamp in the
/// future (another clock) reads as age 0.
pub fn check_fresh(frame: &RgbdFrame, now_ns: u64, max_age_ms: f64) -> Result<(), PerceptionError> {
    shm_schema::check_age(frame.header.stamp_ns, now_ns, max_age_ms).map_err(|error| match error {
        shm_schema::ValidationError::Stale { age_ms, max_age_ms } => {
            PerceptionError::StaleFrame { age_ms, max_age_ms }
        }
        _ => PerceptionError::StaleFrame {
            age_ms: f64::NAN,
            max_age_ms,
        },
    })
}
