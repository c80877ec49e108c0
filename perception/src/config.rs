//! Every threshold of the pipeline, named once with its unit, loadable from the `[perception]`
//! table of the stack's TOML (every field has a default, so a file names only what it changes).

use serde::{Deserialize, Serialize};
use shm_schema::MAX_CLOUD_POINTS;

use crate::error::PerceptionError;

/// The whole pipeline's configuration.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionConfig {
    /// Which depth readings are trusted.
    pub depth: DepthConfig,
    /// The table-plane fit.
    pub table: TableConfig,
    /// Depth-discontinuity region growing.
    pub growing: GrowingConfig,
    /// The selection rule that picks the object's segments.
    pub selection: SelectionConfig,
    /// Voxel grid, outlier removal and farthest-point sampling.
    pub downsample: DownsampleConfig,
}

/// Which depth readings are trusted.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DepthConfig {
    /// Nearer readings are invalid (a RealSense D4xx reads nothing sensible below ~0.1 m), m.
    pub min_depth_m: f64,
    /// Farther readings are invalid (noise grows with z², past ~4 m it is centimetres), m.
    pub max_depth_m: f64,
}

impl Default for DepthConfig {
    fn default() -> Self {
        DepthConfig {
            min_depth_m: 0.1,
            max_depth_m: 4.0,
        }
    }
}

/// RANSAC fit of the table plane, whose pixels are never part of the object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TableConfig {
    /// Fit and remove the table plane at all.
    pub enabled: bool,
    /// Most RANSAC hypotheses; the loop stops earlier once the best plane is certain enough.
    pub ransac_iterations: u32,
    /// RANSAC scores hypotheses on every `sample_stride_px`-th pixel in u and v (speed).
    pub sample_stride_px: u32,
    /// A pixel is on the plane when its distance is below `inlier_base_m + inlier_per_m2 · z²`,
    /// m (the z² term follows stereo depth noise).
    pub inlier_base_m: f64,
    /// See `inlier_base_m`, m per m² of depth.
    pub inlier_per_m2: f64,
    /// The table's normal must be within this angle of the torso's +z (up), deg; negative
    /// accepts any orientation (e.g. when the camera pose is unknown).
    pub max_tilt_deg: f64,
    /// A plane counts only with at least this fraction of the valid samples.
    pub min_inlier_fraction: f64,
    /// Horizontal planes looked for, one after the other; the table is the lowest of them (a
    /// large box's top may hold more pixels than the table, but never lies below it).
    pub max_planes: u32,
    /// The table's distance below the camera must be in this range, m (keeps the floor out).
    pub distance_below_camera_m: [f64; 2],
    /// Seed of the RANSAC sampler (the fit is deterministic for a given frame).
    pub seed: u64,
    /// Give back to the object its pixels within the plane band (a box's foot, a basin's inner
    /// bottom): a visible point on the plane inside the object's footprint cannot be table,
    /// since the object hides that part of the table.
    pub reclaim_object_base: bool,
    /// The footprint (convex hull of the object's points on the plane) is widened by this, m.
    pub reclaim_margin_m: f64,
}

impl Default for TableConfig {
    fn default() -> Self {
        TableConfig {
            enabled: true,
            ransac_iterations: 200,
            sample_stride_px: 6,
            inlier_base_m: 0.006,
            inlier_per_m2: 0.006,
            max_tilt_deg: 25.0,
            min_inlier_fraction: 0.04,
            max_planes: 3,
            distance_below_camera_m: [0.1, 1.3],
            seed: 0x5eed_7ab1e,
            reclaim_object_base: true,
            reclaim_margin_m: 0.001,
        }
    }
}

/// Region growing: 4-neighbours join one segment when their depths differ by less than
/// `depth_jump_base_m + depth_jump_per_m2 · z²` (like a RealSense's noise, growing with z²).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GrowingConfig {
    /// Depth step that always splits, m.
    pub depth_jump_base_m: f64,
    /// Extra allowed step per m² of depth, m.
    pub depth_jump_per_m2: f64,
}

impl Default for GrowingConfig {
    fn default() -> Self {
        GrowingConfig {
            depth_jump_base_m: 0.01,
            depth_jump_per_m2: 0.01,
        }
    }
}

/// The paper's selection rule: drop the largest segment touching the image border (background or
/// table), merge the small and medium segments near the image centre into the object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SelectionConfig {
    /// Segments with fewer pixels are noise (flying pixels, speckle), px.
    pub min_segment_px: u32,
    /// Segments covering more than this fraction of the image are background ("large"), unless
    /// they stand on the table.
    pub max_segment_fraction: f64,
    /// The seed segment must be "near the centre": its pixel centroid inside the ellipse whose
    /// semi-axes are this fraction of the half image size.
    pub centre_window_fraction: f64,
    /// A segment joins the seed when its 3-D bounding box is within this gap of the seed's, m
    /// (keeps a far background blob out, takes parts split off by a depth jump in).
    pub merge_gap_m: f64,
    /// A segment stands on the table when its lowest pixel is no more than this below the
    /// plane (walls and the floor reach far below it), m.
    pub below_table_tolerance_m: f64,
    /// ... and no more than this above it (the lowest visible point of a ball or of an object
    /// cut by the image border can be well above the table), m.
    pub max_lowest_above_table_m: f64,
    /// Fewer masked valid-depth pixels give `MaskTooSmall`, px.
    pub min_mask_px: u32,
}

impl Default for SelectionConfig {
    fn default() -> Self {
        SelectionConfig {
            min_segment_px: 20,
            max_segment_fraction: 0.7,
            centre_window_fraction: 0.8,
            merge_gap_m: 0.05,
            below_table_tolerance_m: 0.02,
            max_lowest_above_table_m: 0.5,
            min_mask_px: 50,
        }
    }
}

/// Voxel grid, then statistical outlier removal, then farthest-point sampling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DownsampleConfig {
    /// Edge of a voxel, m (evens out the density: near surfaces have more pixels).
    pub voxel_size_m: f64,
    /// Farthest-point sampling costs `target_points × candidates`; when the voxel grid keeps
    /// more than this, the voxel is enlarged until it does not.
    pub max_fps_candidates: usize,
    /// Points in the published cloud (fewer when the object has fewer voxels).
    pub target_points: usize,
    /// Neighbours whose mean distance rates a point (0 switches outlier removal off).
    pub outlier_k: usize,
    /// A point is an outlier when its mean neighbour distance exceeds mean + ratio · std.
    pub outlier_std_ratio: f64,
}

impl Default for DownsampleConfig {
    fn default() -> Self {
        DownsampleConfig {
            voxel_size_m: 0.006,
            max_fps_candidates: 4096,
            target_points: 2048,
            outlier_k: 8,
            outlier_std_ratio: 2.5,
        }
    }
}

fn check(
    ok: bool,
    field: &'static str,
    value: f64,
    expected: &'static str,
) -> Result<(), PerceptionError> {
    if ok {
        Ok(())
    } else {
        Err(PerceptionError::BadConfig {
            field,
            value,
            expected,
        })
    }
}

fn positive(field: &'static str, value: f64) -> Result<(), PerceptionError> {
    check(
        value.is_finite() && value > 0.0,
        field,
        value,
        "finite and > 0",
    )
}

fn non_negative(field: &'static str, value: f64) -> Result<(), PerceptionError> {
    check(
        value.is_finite() && value >= 0.0,
        field,
        value,
        "finite and >= 0",
    )
}

fn fraction(field: &'static str, value: f64) -> Result<(), PerceptionError> {
    check(
        value.is_finite() && value > 0.0 && value <= 1.0,
        field,
        value,
        "in (0, 1]",
    )
}

impl PerceptionConfig {
    /// Check every value is in range, naming the first that is not.
    pub fn validate(&self) -> Result<(), PerceptionError> {
        let d = &self.depth;
        positive("depth.min_depth_m", d.min_depth_m)?;
        positive("depth.max_depth_m", d.max_depth_m)?;
        check(
            d.max_depth_m > d.min_depth_m && d.max_depth_m <= 65.535,
            "depth.max_depth_m",
            d.max_depth_m,
            "above depth.min_depth_m and at most 65.535 (u16 mm)",
        )?;

        let t = &self.table;
        check(
            t.ransac_iterations >= 1,
            "table.ransac_iterations",
            t.ransac_iterations as f64,
            ">= 1",
        )?;
        check(
            t.sample_stride_px >= 1,
            "table.sample_stride_px",
            t.sample_stride_px as f64,
            ">= 1",
        )?;
        positive("table.inlier_base_m", t.inlier_base_m)?;
        non_negative("table.inlier_per_m2", t.inlier_per_m2)?;
        check(
            t.max_tilt_deg.is_finite() && t.max_tilt_deg <= 90.0,
            "table.max_tilt_deg",
            t.max_tilt_deg,
            "finite and <= 90 (negative: any orientation)",
        )?;
        fraction("table.min_inlier_fraction", t.min_inlier_fraction)?;
        check(
            (1..=8).contains(&t.max_planes),
            "table.max_planes",
            t.max_planes as f64,
            "in 1..=8",
        )?;
        let [nearest, farthest] = t.distance_below_camera_m;
        non_negative("table.distance_below_camera_m[0]", nearest)?;
        check(
            farthest.is_finite() && farthest > nearest,
            "table.distance_below_camera_m[1]",
            farthest,
            "finite and above distance_below_camera_m[0]",
        )?;
        non_negative("table.reclaim_margin_m", t.reclaim_margin_m)?;

        let g = &self.growing;
        positive("growing.depth_jump_base_m", g.depth_jump_base_m)?;
        non_negative("growing.depth_jump_per_m2", g.depth_jump_per_m2)?;

        let s = &self.selection;
        fraction("selection.max_segment_fraction", s.max_segment_fraction)?;
        positive("selection.centre_window_fraction", s.centre_window_fraction)?;
        non_negative("selection.merge_gap_m", s.merge_gap_m)?;
        non_negative(
            "selection.below_table_tolerance_m",
            s.below_table_tolerance_m,
        )?;
        non_negative(
            "selection.max_lowest_above_table_m",
            s.max_lowest_above_table_m,
        )?;
        check(
            s.min_mask_px >= 1,
            "selection.min_mask_px",
            s.min_mask_px as f64,
            ">= 1",
        )?;

        let ds = &self.downsample;
        positive("downsample.voxel_size_m", ds.voxel_size_m)?;
        check(
            (1..=MAX_CLOUD_POINTS).contains(&ds.target_points),
            "downsample.target_points",
            ds.target_points as f64,
            "in 1..=shm_schema::MAX_CLOUD_POINTS (4096)",
        )?;
        check(
            ds.max_fps_candidates >= ds.target_points,
            "downsample.max_fps_candidates",
            ds.max_fps_candidates as f64,
            ">= downsample.target_points",
        )?;
        check(
            ds.outlier_k <= 64,
            "downsample.outlier_k",
            ds.outlier_k as f64,
            "at most 64 (0 = off)",
        )?;
        non_negative("downsample.outlier_std_ratio", ds.outlier_std_ratio)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid() {
        PerceptionConfig::default().validate().expect("valid");
    }

    #[test]
    fn too_many_points_names_the_field() {
        let mut config = PerceptionConfig::default();
        config.downsample.target_points = MAX_CLOUD_POINTS + 1;
        config.downsample.max_fps_candidates = 100_000;
        let err = config.validate().expect_err("rejected");
        assert!(
            err.to_string().contains("downsample.target_points"),
            "{err}"
        );
    }

    #[test]
    fn a_partial_toml_table_keeps_the_other_defaults() {
        let config: PerceptionConfig =
            toml::from_str("[downsample]\ntarget_points = 1024\n[selection]\nmin_mask_px = 80\n")
                .expect("parses");
        assert_eq!(config.downsample.target_points, 1024);
        assert_eq!(config.selection.min_mask_px, 80);
        assert_eq!(config.table, TableConfig::default());
        assert!(toml::from_str::<PerceptionConfig>("[table]\nbogus = 1\n").is_err());
    }
}
