//! Perception on the simulator's own camera: for every object kind (box, ball, bucket, basin,
//! barrel) in 5 placements on the table, the segmented mask against the simulator's
//! ground-truth mask (IoU ≥ 0.95 on average, ≥ 0.85 on every frame) and the cloud against the
//! true visible surface (mean point distance ≤ 1 cm).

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
const PLACEMENTS: [(f64, f64, f64); 5] = [
    (0.45, 0.0, 0.0),
    (0.50, 0.06, 0.35),
    (0.42, -0.06, -0.26),
    (0.55, 0.0, 0.79),
    (0.48, 0.10, 0.0),
];

/// Back-projected noise-free depth of the object's pixels: a dense sample of its visible
/// surface, hashed into 1 cm cells for nearest-neighbour look-ups.
struct SurfaceSamples {
    cells: HashMap<(i64, i64, i64), Vec<Vector3<f64>>>,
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
    fn from_world(world: &SimWorld) -> Self {
        let intrinsics = world.camera_intrinsics();
        let camera_in_torso = world.camera_in_torso();
        let mask = world.camera_object_mask();
        let depth = world.camera_depth_truth_m();
        let mut cells: HashMap<(i64, i64, i64), Vec<Vector3<f64>>> = HashMap::new();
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
                let in_torso = (camera_in_torso * in_camera).coords;
                cells.entry(cell_of(&in_torso)).or_default().push(in_torso);
            }
        }
        SurfaceSamples { cells }
    }

    /// Distance to the nearest surface sample (searching the 27 cells around the point; points
    /// farther than a cell away report that bound, which only makes the figure worse).
    fn distance_m(&self, point: &Vector3<f64>) -> f64 {
        let (cx, cy, cz) = cell_of(point);
        let mut best = CELL_M;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(samples) = self.cells.get(&(cx + dx, cy + dy, cz + dz)) {
                        for sample in samples {
                            best = best.min((sample - point).norm());
                        }
                    }
                }
            }
        }
        best
    }
}

#[test]
fn perception_segments_every_object_kind_in_five_placements_against_ground_truth() {
    let config = PerceptionConfig::default();
    let mut frame = Box::new(core::mem::MaybeUninit::<RgbdFrame>::uninit());
    let frame = RgbdFrame::zero_in_place(&mut frame);
    let mut ious = Vec::new();
    let mut report = Vec::new();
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
            let distances: Vec<f64> = perceived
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
            let mean_distance = distances.iter().sum::<f64>() / distances.len() as f64;
            report.push(format!(
                "{name:6} placement {index}: IoU {iou:.4}, {} points, mean surface distance {:.2} mm",
                distances.len(),
                mean_distance * 1e3
            ));
            assert!(
                iou >= 0.85,
                "{name} placement {index}: IoU {iou:.3} below 0.85"
            );
            assert!(
                mean_distance <= 0.01,
                "{name} placement {index}: mean distance {mean_distance:.4} m above 1 cm"
            );
            ious.push(iou);
        }
    }
    let mean_iou = ious.iter().sum::<f64>() / ious.len() as f64;
    println!(
        "{}\nmean IoU over {} frames: {mean_iou:.4}",
        report.join("\n"),
        ious.len()
    );
    assert!(mean_iou >= 0.95, "mean IoU {mean_iou:.3} below 0.95");
}
