//! Perception on the simulator's own camera: for every object kind (box, ball, bucket, basin,
//! barrel) in 5 placements on the table, the segmented mask against the simulator's
//! ground-truth mask (IoU ≥ 0.95 on average, ≥ 0.85 on every frame) and the cloud against the
//! true visible surface: the exact distance of every cloud point to the nearest back-projected
//! noise-free surface pixel, its mean ≤ 1 cm and its 95th percentile ≤ 2 cm on every frame, and
//! its 95th percentile over all frames ≤ 2.5 mm. The per-frame table (IoU, mean, p95, max,
//! share beyond 1 cm) is printed for the README (`-- --nocapture`).

use std::collections::HashMap;

use bdg_perception::{perceive, PerceptionConfig};
use bdg_sim::{ObjectShape, SceneConfig, SimWorld, VesselSpec, CONTROL_PERIOD_S};
use nalgebra::{Point3, Vector3};
use shm_schema::{CloudStatus, RgbdFrame, Zeroable, IMAGE_HEIGHT, IMAGE_WIDTH};

fn shapes() -> Vec<(&'static str, ObjectShape)> {
    vec![
        (
            "box",
            ObjectShape::Box {
                size_m: [0.30, 0.40, 0.25],
            },
        ),
        ("ball", ObjectShape::Ball { radius_m: 0.15 }),
        (
            "bucket",
            ObjectShape::Bucket(VesselSpec {
                top_radius_m: 0.16,
                bottom_radius_m: 0.13,
                height_m: 0.30,
                wall_thickness_m: 0.008,
                wall_segments: 16,
            }),
        ),
        (
            "basin",
            ObjectShape::Basin(VesselSpec {
                top_radius_m: 0.22,
                bottom_radius_m: 0.17,
                height_m: 0.12,
                wall_thickness_m: 0.008,
                wall_segments: 16,
            }),
        ),
        (
            "barrel",
            ObjectShape::Barrel {
                radius_m: 0.15,
                height_m: 0.35,
            },
        ),
    ]
}

/// (x, y, yaw) placements on the table, torso frame.
/// Per frame: the mean distance of the cloud's points to the true visible surface.
const MEAN_DISTANCE_LIMIT_M: f64 = 0.01;
/// Per frame: the 95th percentile of that distance (worst frame 10.2 mm today: a bucket whose
/// cloud keeps ~5 % of points from off the object).
const P95_DISTANCE_LIMIT_M: f64 = 0.02;
/// Over every point of every frame: the 95th percentile (1.18 mm today).
const OVERALL_P95_DISTANCE_LIMIT_M: f64 = 0.0025;

const PLACEMENTS: [(f64, f64, f64); 5] = [
    (0.45, 0.0, 0.0),
    (0.50, 0.06, 0.35),
    (0.42, -0.06, -0.26),
    (0.55, 0.0, 0.79),
    (0.48, 0.10, 0.0),
];

/// Back-projected noise-free depth of the object's pixels: a dense sample of its visible
/// surface, hashed into 1 cm cells for exact nearest-neighbour look-ups.
struct SurfaceSamples {
    cells: HashMap<(i64, i64, i64), Vec<Vector3<f64>>>,
    /// Smallest and largest occupied cell index on each axis.
    cell_bounds: [(i64, i64); 3],
}

const CELL_M: f64 = 0.01;

fn cell_of(point: &Vector3<f64>) -> (i64, i64, i64) {
    (
        (point.x / CELL_M).floor() as i64,
        (point.y / CELL_M).floor() as i64,
        (point.z / CELL_M).floor() as i64,
    )
}

impl SurfaceSamples {
    fn from_points(points: impl IntoIterator<Item = Vector3<f64>>) -> Self {
        let mut cells: HashMap<(i64, i64, i64), Vec<Vector3<f64>>> = HashMap::new();
        let mut cell_bounds = [(i64::MAX, i64::MIN); 3];
        for point in points {
            let cell = cell_of(&point);
            for (bounds, index) in cell_bounds.iter_mut().zip([cell.0, cell.1, cell.2]) {
                *bounds = (bounds.0.min(index), bounds.1.max(index));
            }
            cells.entry(cell).or_default().push(point);
        }
        SurfaceSamples { cells, cell_bounds }
    }

    fn from_world(world: &SimWorld) -> Self {
        let intrinsics = world.camera_intrinsics();
        let camera_in_torso = world.camera_in_torso();
        let mask = world.camera_object_mask();
        let depth = world.camera_depth_truth_m();
        let mut points = Vec::new();
        for v in 0..IMAGE_HEIGHT {
            for u in 0..IMAGE_WIDTH {
                let index = v * IMAGE_WIDTH + u;
                let z = f64::from(depth[index]);
                if !mask[index] || !z.is_finite() {
                    continue;
                }
                let in_camera = Point3::new(
                    (u as f64 - intrinsics.cx) / intrinsics.fx * z,
                    (v as f64 - intrinsics.cy) / intrinsics.fy * z,
                    z,
                );
                points.push((camera_in_torso * in_camera).coords);
            }
        }
        Self::from_points(points)
    }

    /// Exact distance to the nearest surface sample: cells are searched in growing cubic
    /// shells around the point's cell until the best distance found is no larger than the
    /// distance from the point to the searched cube's faces (every sample not yet looked at
    /// lies outside the cube, so at least that far away), or the cube holds every sample.
    fn distance_m(&self, point: &Vector3<f64>) -> f64 {
        assert!(!self.cells.is_empty(), "no surface samples");
        let center = cell_of(point);
        let center = [center.0, center.1, center.2];
        let coords = [point.x, point.y, point.z];
        let mut best = f64::INFINITY;
        for radius in 0i64.. {
            for dx in -radius..=radius {
                for dy in -radius..=radius {
                    for dz in -radius..=radius {
                        if dx.abs().max(dy.abs()).max(dz.abs()) != radius {
                            continue; // inside: an earlier shell
                        }
                        let cell = (center[0] + dx, center[1] + dy, center[2] + dz);
                        if let Some(samples) = self.cells.get(&cell) {
                            for sample in samples {
                                best = best.min((sample - point).norm());
                            }
                        }
                    }
                }
            }
            let mut unsearched_at_least_m = f64::INFINITY;
            let mut covers_all = true;
            for axis in 0..3 {
                let low_m = (center[axis] - radius) as f64 * CELL_M;
                let high_m = (center[axis] + radius + 1) as f64 * CELL_M;
                unsearched_at_least_m = unsearched_at_least_m
                    .min(coords[axis] - low_m)
                    .min(high_m - coords[axis]);
                let (lowest, highest) = self.cell_bounds[axis];
                covers_all &= center[axis] - radius <= lowest && center[axis] + radius >= highest;
            }
            if best <= unsearched_at_least_m || covers_all {
                return best;
            }
        }
        unreachable!("the shells grow until they cover every sample")
    }
}

/// Nearest-rank percentile of sorted values.
fn percentile(sorted: &[f64], q: f64) -> f64 {
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

/// Share of `distances` farther than 1 cm.
fn far_share(distances: &[f64]) -> f64 {
    distances.iter().filter(|&&d| d > 0.01).count() as f64 / distances.len() as f64
}

/// Mean, p95 and max of `values` (sorted in place), m.
fn spread(values: &mut [f64]) -> (f64, f64, f64) {
    values.sort_by(f64::total_cmp);
    let mean = values.iter().sum::<f64>() / values.len() as f64;
    (mean, percentile(values, 0.95), values[values.len() - 1])
}

#[test]
fn the_surface_distance_is_the_exact_nearest_sample_distance_at_any_range() {
    // Samples on a 10 cm sphere around (0.5, 0, 0.3); queries from on the sphere to 12 cm off
    // it, inside and out, checked against a brute-force search over every sample.
    let center = Vector3::new(0.5, 0.0, 0.3);
    let mut samples = Vec::new();
    for i in 0..40 {
        for j in 0..80 {
            let theta = std::f64::consts::PI * (i as f64 + 0.5) / 40.0;
            let phi = 2.0 * std::f64::consts::PI * j as f64 / 80.0;
            samples.push(
                center
                    + 0.1
                        * Vector3::new(
                            theta.sin() * phi.cos(),
                            theta.sin() * phi.sin(),
                            theta.cos(),
                        ),
            );
        }
    }
    let surface = SurfaceSamples::from_points(samples.iter().copied());
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut uniform = || {
        // xorshift64*: a fixed, dependency-free sequence.
        state ^= state >> 12;
        state ^= state << 25;
        state ^= state >> 27;
        (state.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut farthest_m: f64 = 0.0;
    for _ in 0..2_000 {
        let direction = Vector3::new(uniform() - 0.5, uniform() - 0.5, uniform() - 0.5).normalize();
        let radius_m = 0.1 + (uniform() * 0.24 - 0.12);
        let query = center + radius_m * direction;
        let brute = samples
            .iter()
            .map(|s| (s - query).norm())
            .fold(f64::INFINITY, f64::min);
        let found = surface.distance_m(&query);
        assert!(
            (found - brute).abs() < 1e-12,
            "query {query:?}: {found} m, brute force {brute} m"
        );
        farthest_m = farthest_m.max(brute);
    }
    assert!(farthest_m > 0.09, "the queries reach far from the samples");
}

#[test]
fn perception_segments_every_object_kind_in_five_placements_against_ground_truth() {
    let config = PerceptionConfig::default();
    let mut frame = Box::new(core::mem::MaybeUninit::<RgbdFrame>::uninit());
    let frame = RgbdFrame::zero_in_place(&mut frame);
    let mut ious = Vec::new();
    let mut report = vec![
        "| object | placement | IoU | points | mean mm | p95 mm | max mm | > 1 cm % |".to_string(),
        "|---|---:|---:|---:|---:|---:|---:|---:|".to_string(),
    ];
    let mut all_distances = Vec::new();
    for (name, shape) in shapes() {
        for (index, &(x, y, yaw)) in PLACEMENTS.iter().enumerate() {
            let mut scene = SceneConfig {
                name: format!("{name}-{index}"),
                ..SceneConfig::default()
            };
            scene.object.shape = shape.clone();
            scene.object.position_m = [x, y, 0.0];
            scene.object.rpy_rad = [0.0, 0.0, yaw];
            scene.object.rest_on_table = true;
            let mut world = SimWorld::new(scene).expect("scene builds");
            for _ in 0..5 {
                world.step_period(CONTROL_PERIOD_S).expect("whole period");
            }
            world.render_camera(frame);
            frame.header.seq = 1;
            let perceived = perceive(frame, &config)
                .unwrap_or_else(|error| panic!("{name} placement {index}: {error}"));
            assert_eq!(perceived.status, CloudStatus::Valid, "{name} {index}");
            let truth = bdg_perception::Mask::from_pixels(
                IMAGE_WIDTH,
                IMAGE_HEIGHT,
                world.camera_object_mask().to_vec(),
            )
            .expect("mask size");
            let iou = perceived.mask.iou(&truth).expect("non-empty masks");
            let surface = SurfaceSamples::from_world(&world);
            let mut distances: Vec<f64> = perceived
                .points_in_torso
                .iter()
                .map(|p| {
                    surface.distance_m(&Vector3::new(
                        f64::from(p[0]),
                        f64::from(p[1]),
                        f64::from(p[2]),
                    ))
                })
                .collect();
            assert!(!distances.is_empty(), "{name} {index}: empty cloud");
            all_distances.extend_from_slice(&distances);
            let (mean_m, p95_m, max_m) = spread(&mut distances);
            let far = far_share(&distances);
            report.push(format!(
                "| {name} | {index} | {iou:.4} | {} | {:.2} | {:.2} | {:.2} | {:.1} |",
                distances.len(),
                mean_m * 1e3,
                p95_m * 1e3,
                max_m * 1e3,
                far * 100.0,
            ));
            assert!(
                iou >= 0.85,
                "{name} placement {index}: IoU {iou:.3} below 0.85"
            );
            assert!(
                mean_m <= MEAN_DISTANCE_LIMIT_M,
                "{name} placement {index}: mean distance {mean_m:.4} m above 1 cm"
            );
            assert!(
                p95_m <= P95_DISTANCE_LIMIT_M,
                "{name} placement {index}: p95 distance {p95_m:.4} m above {P95_DISTANCE_LIMIT_M} m"
            );
            ious.push(iou);
        }
    }
    let mean_iou = ious.iter().sum::<f64>() / ious.len() as f64;
    let worst_iou = ious.iter().copied().fold(f64::INFINITY, f64::min);
    let (mean_m, p95_m, max_m) = spread(&mut all_distances);
    println!(
        "{}\n\nover {} frames: mean IoU {mean_iou:.4}, worst {worst_iou:.4}; cloud-to-surface \
         distance over {} points: mean {:.2} mm, p95 {:.2} mm, max {:.2} mm, {:.2} % beyond 1 cm",
        report.join("\n"),
        ious.len(),
        all_distances.len(),
        mean_m * 1e3,
        p95_m * 1e3,
        max_m * 1e3,
        far_share(&all_distances) * 100.0
    );
    assert!(mean_iou >= 0.95, "mean IoU {mean_iou:.3} below 0.95");
    assert!(
        p95_m <= OVERALL_P95_DISTANCE_LIMIT_M,
        "p95 distance over every frame {p95_m:.4} m above {OVERALL_P95_DISTANCE_LIMIT_M} m"
    );
}
