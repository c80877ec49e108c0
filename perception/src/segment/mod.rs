//! Segmentation: which pixels of a frame are the object.
//!
//! [`Segmenter`] is the seam: the pipeline only needs a [`Mask`], so a learned segmenter (SAM
//! behind a cargo feature, later) slots in without touching back-projection or downsampling.
//! [`GeometricSegmenter`] is the paper's geometric one:
//!
//! 1. depth → metres, outside the valid range → invalid;
//! 2. RANSAC table plane ([`TablePlane`]) on a pixel grid, normal within `max_tilt_deg` of the
//!    torso's up; every valid pixel within `base + k·z²` of it is classed "plane";
//! 3. region growing over 4-neighbours of the same class with a z²-growing depth-jump threshold
//!    ([`SegmentMap`]); plane segments touching the border, and the largest one, are the table;
//! 4. the selection rule ([`select_object`]): drop the plane segments and the largest segment
//!    touching the border (unless it stands on the table: then it is a large object), drop noise and large
//!    segments; seed with the largest segment near the image centre that stands on the table,
//!    merge the others whose 3-D box is within `merge_gap_m` of the seed's (a bucket's inside
//!    and its front wall, split by a depth jump at the rim);
//! 5. reclaim the object's pixels within the plane band (a box's foot, a basin's inner bottom),
//!    inside its footprint on the table ([`reclaim_object_base`]).

mod grow;
mod plane;
mod select;

use nalgebra::Vector3;

pub use grow::NO_SEGMENT;
pub use plane::TablePlane;
pub use select::{reclaim_object_base, select_object};

use crate::camera::{depth_range_mm, FrameView};
use crate::config::PerceptionConfig;
use crate::error::PerceptionError;
use crate::mask::Mask;
use grow::{class, grow_segments};
use plane::{find_table_plane, inlier_threshold_m, Sample};

/// Produces the object mask of a frame.
pub trait Segmenter {
    /// The object's pixels in `view` (same size as the view). Errors say why there is none.
    fn segment(&self, view: &FrameView<'_>) -> Result<Mask, PerceptionError>;

    /// Name for logs.
    fn name(&self) -> &'static str;
}

/// Statistics of one segment of a [`SegmentMap`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// Pixels in the segment.
    pub pixels: u32,
    /// Its pixels lie on the table plane.
    pub on_table_plane: bool,
    /// It is (part of) the table: a plane segment touching the border, or the largest one.
    pub is_table: bool,
    /// It has a pixel in the first or last row or column.
    pub touches_border: bool,
    /// Mean pixel position `[u, v]`, px.
    pub centroid_px: [f64; 2],
    /// Lower corner of its axis-aligned box, camera frame, m.
    pub min_in_camera: [f32; 3],
    /// Upper corner of its axis-aligned box, camera frame, m.
    pub max_in_camera: [f32; 3],
    /// Height of its lowest pixel above the table plane, m (infinite without a plane): an
    /// object stands on the table, a wall or the floor reaches below it.
    pub lowest_above_table_m: f32,
}

/// The segment map of a frame: a label per pixel and each segment's statistics.
#[derive(Debug, Clone)]
pub struct SegmentMap {
    /// Width, px.
    pub width: usize,
    /// Height, px.
    pub height: usize,
    /// Row-major segment index per pixel, [`NO_SEGMENT`] where depth is invalid.
    pub labels: Vec<u32>,
    /// Statistics, indexed by label.
    pub segments: Vec<Segment>,
    /// The table plane, when one was found.
    pub table_plane: Option<TablePlane>,
    /// Depth per pixel, m (0 = invalid).
    pub depth_m: Vec<f32>,
    /// Per-column `(u − cx)/fx`.
    pub column_rays: Vec<f32>,
    /// Per-row `(v − cy)/fy`.
    pub row_rays: Vec<f32>,
    /// Class per pixel (invalid, free, plane).
    pub(crate) classes: Vec<u8>,
}

impl SegmentMap {
    /// Camera-frame point of pixel (u, v) (meaningful where its depth is valid).
    pub fn point_in_camera(&self, u: usize, v: usize) -> [f32; 3] {
        let z = self.depth_m[v * self.width + u];
        [self.column_rays[u] * z, self.row_rays[v] * z, z]
    }

    /// The mask of the given segments.
    pub fn mask_of(&self, segment_ids: &[u32]) -> Mask {
        let mut chosen = vec![false; self.segments.len()];
        for &id in segment_ids {
            if let Some(slot) = chosen.get_mut(id as usize) {
                *slot = true;
            }
        }
        let pixels = self
            .labels
            .iter()
            .map(|&l| l != NO_SEGMENT && chosen[l as usize])
            .collect();
        Mask::from_pixels(self.width, self.height, pixels)
            .unwrap_or_else(|| Mask::new(self.width, self.height))
    }
}

/// The geometric segmenter: table plane + depth-discontinuity growing + the selection rule.
#[derive(Debug, Clone, Default)]
pub struct GeometricSegmenter {
    config: PerceptionConfig,
}

impl GeometricSegmenter {
    /// A segmenter with `config` (validate it first: see [`PerceptionConfig::validate`]).
    pub fn new(config: PerceptionConfig) -> Self {
        GeometricSegmenter { config }
    }

    /// The configuration.
    pub fn config(&self) -> &PerceptionConfig {
        &self.config
    }

    /// Table plane, classes and region growing: the frame's segment map.
    pub fn segment_map(&self, view: &FrameView<'_>) -> Result<SegmentMap, PerceptionError> {
        let (width, height) = (view.width(), view.height());
        let depth_mm = view.depth_mm();
        let (min_mm, max_mm) = depth_range_mm(&self.config.depth);
        let column_rays = view.camera.column_rays();
        let row_rays = view.camera.row_rays();

        let table = &self.config.table;
        let table_plane = if table.enabled {
            let samples = plane_samples(
                depth_mm,
                (min_mm, max_mm),
                &column_rays,
                &row_rays,
                table.sample_stride_px as usize,
                |z| inlier_threshold_m(table, z),
            );
            // The torso's +z, seen from the camera.
            let up_in_camera = view.camera_in_torso.rotation.inverse() * Vector3::z();
            find_table_plane(&samples, &up_in_camera, table)
        } else {
            None
        };

        let (base, per_m2) = (table.inlier_base_m as f32, table.inlier_per_m2 as f32);
        let (depth_m, classes) = classify(
            depth_mm,
            (min_mm, max_mm),
            &column_rays,
            &row_rays,
            table_plane.as_ref(),
            |z| base + per_m2 * z * z,
        );
        if !classes.iter().any(|&c| c != class::INVALID) {
            return Err(PerceptionError::AllDepthInvalid {
                min_depth_m: self.config.depth.min_depth_m,
                max_depth_m: self.config.depth.max_depth_m,
            });
        }
        let (labels, count) =
            grow_segments(&depth_m, &classes, width, height, &self.config.growing);
        let mut map = SegmentMap {
            width,
            height,
            labels,
            segments: Vec::new(),
            table_plane,
            depth_m,
            column_rays,
            row_rays,
            classes,
        };
        map.segments = segment_statistics(&map, count);
        Ok(map)
    }
}

impl Segmenter for GeometricSegmenter {
    fn segment(&self, view: &FrameView<'_>) -> Result<Mask, PerceptionError> {
        let map = self.segment_map(view)?;
        let chosen = select_object(&map, &self.config.selection)?;
        let mut mask = map.mask_of(&chosen);
        if self.config.table.reclaim_object_base {
            reclaim_object_base(&map, &mut mask, &self.config);
        }
        Ok(mask)
    }

    fn name(&self) -> &'static str {
        "geometric"
    }
}

/// Camera-frame samples on a `stride` grid for the plane fit.
fn plane_samples(
    depth_mm: &[u16],
    (min_mm, max_mm): (u16, u16),
    column_rays: &[f32],
    row_rays: &[f32],
    stride: usize,
    threshold_m: impl Fn(f64) -> f64,
) -> Vec<Sample> {
    let width = column_rays.len();
    let mut samples = Vec::new();
    for (v, &row_ray) in row_rays.iter().enumerate().skip(stride / 2).step_by(stride) {
        for (u, &column_ray) in column_rays
            .iter()
            .enumerate()
            .skip(stride / 2)
            .step_by(stride)
        {
            let d = depth_mm[v * width + u];
            if (min_mm..=max_mm).contains(&d) {
                let z = d as f64 * 1e-3;
                samples.push(Sample {
                    point: Vector3::new(column_ray as f64 * z, row_ray as f64 * z, z),
                    threshold_m: threshold_m(z),
                });
            }
        }
    }
    samples
}

/// Depth in metres (0 = invalid) and class (invalid, on the plane, free) of every pixel, in one
/// pass.
fn classify(
    depth_mm: &[u16],
    (min_mm, max_mm): (u16, u16),
    column_rays: &[f32],
    row_rays: &[f32],
    plane: Option<&TablePlane>,
    threshold_m: impl Fn(f32) -> f32,
) -> (Vec<f32>, Vec<u8>) {
    let width = column_rays.len();
    let mut depth_m = vec![0.0f32; depth_mm.len()];
    let mut classes = vec![class::INVALID; depth_mm.len()];
    // distance = z · (nx·ru + ny·rv + nz) + d, with the per-column and per-row parts precomputed;
    // without a plane every valid pixel is free (an infinite offset).
    let (n, offset) = match plane {
        Some(p) => (p.normal_in_camera.cast::<f32>(), p.offset_m as f32),
        None => (Vector3::zeros(), f32::INFINITY),
    };
    let column_terms: Vec<f32> = column_rays.iter().map(|&r| n.x * r).collect();
    for (v, &row_ray) in row_rays.iter().enumerate() {
        let row_term = n.y * row_ray + n.z;
        let range = v * width..(v + 1) * width;
        for (((&d, z_out), class_out), &column_term) in depth_mm[range.clone()]
            .iter()
            .zip(&mut depth_m[range.clone()])
            .zip(&mut classes[range])
            .zip(&column_terms)
        {
            if d < min_mm || d > max_mm {
                continue;
            }
            let z = d as f32 * 1e-3;
            *z_out = z;
            let distance = z * (column_term + row_term) + offset;
            *class_out = if distance.abs() < threshold_m(z) {
                class::PLANE
            } else {
                class::FREE
            };
        }
    }
    (depth_m, classes)
}

/// Per-segment pixel count, border contact, centroid and 3-D box; then which plane segments
/// are the table.
fn segment_statistics(map: &SegmentMap, count: usize) -> Vec<Segment> {
    let classes = &map.classes;
    let mut segments = vec![
        Segment {
            pixels: 0,
            on_table_plane: false,
            is_table: false,
            touches_border: false,
            centroid_px: [0.0; 2],
            min_in_camera: [f32::INFINITY; 3],
            max_in_camera: [f32::NEG_INFINITY; 3],
            lowest_above_table_m: f32::INFINITY,
        };
        count
    ];
    let mut sums = vec![[0u64; 2]; count];
    let (width, height) = (map.width, map.height);
    let (normal, offset) = match map.table_plane {
        Some(p) => (p.normal_in_camera.cast::<f32>(), p.offset_m as f32),
        None => (Vector3::zeros(), f32::INFINITY),
    };
    /// Statistics of a run of equal labels along a row, kept in registers until it ends.
    struct Run {
        label: u32,
        first_u: usize,
        pixels: u32,
        sum_u: u64,
        min: [f32; 3],
        max: [f32; 3],
        lowest: f32,
        on_plane: bool,
    }
    let flush =
        |run: &Run, last_u: usize, v: usize, segments: &mut [Segment], sums: &mut [[u64; 2]]| {
            let s = &mut segments[run.label as usize];
            s.pixels += run.pixels;
            s.on_table_plane = run.on_plane;
            s.touches_border |=
                v == 0 || v + 1 == height || run.first_u == 0 || last_u + 1 == width;
            for k in 0..3 {
                s.min_in_camera[k] = s.min_in_camera[k].min(run.min[k]);
                s.max_in_camera[k] = s.max_in_camera[k].max(run.max[k]);
            }
            s.lowest_above_table_m = s.lowest_above_table_m.min(run.lowest);
            let sum = &mut sums[run.label as usize];
            sum[0] += run.sum_u;
            sum[1] += v as u64 * run.pixels as u64;
        };
    for v in 0..height {
        let row_ray = map.row_rays[v];
        let range = v * width..(v + 1) * width;
        let mut run: Option<Run> = None;
        for (u, ((&label, &z), &c)) in map.labels[range.clone()]
            .iter()
            .zip(&map.depth_m[range.clone()])
            .zip(&classes[range])
            .enumerate()
        {
            if run.as_ref().is_some_and(|r| r.label != label) {
                if let Some(r) = run.take() {
                    flush(&r, u - 1, v, &mut segments, &mut sums);
                }
            }
            if label == NO_SEGMENT {
                continue;
            }
            let p = [map.column_rays[u] * z, row_ray * z, z];
            let height_m = normal.x * p[0] + normal.y * p[1] + normal.z * p[2] + offset;
            let r = run.get_or_insert(Run {
                label,
                first_u: u,
                pixels: 0,
                sum_u: 0,
                min: p,
                max: p,
                lowest: height_m,
                on_plane: c == class::PLANE,
            });
            r.pixels += 1;
            r.sum_u += u as u64;
            for ((lo, hi), &value) in r.min.iter_mut().zip(r.max.iter_mut()).zip(&p) {
                *lo = lo.min(value);
                *hi = hi.max(value);
            }
            r.lowest = r.lowest.min(height_m);
        }
        if let Some(r) = run.take() {
            flush(&r, width - 1, v, &mut segments, &mut sums);
        }
    }
    for (s, sum) in segments.iter_mut().zip(&sums) {
        let n = s.pixels.max(1) as f64;
        s.centroid_px = [sum[0] as f64 / n, sum[1] as f64 / n];
    }
    let largest_plane = segments
        .iter()
        .enumerate()
        .filter(|(_, s)| s.on_table_plane)
        .max_by_key(|(_, s)| s.pixels)
        .map(|(i, _)| i);
    for (i, s) in segments.iter_mut().enumerate() {
        s.is_table = s.on_table_plane && (s.touches_border || Some(i) == largest_plane);
    }
    segments
}
