//! The pipeline on ray-cast synthetic scenes: mask IoU against the renderer's ground truth,
//! cloud points against the true surface, and every bad input to its status.
//!
//! `cargo test --release -p bdg_perception --test scenes -- --nocapture` prints the figures.

use bdg_perception::synthetic::{
    boxed_copy, head_camera_pose, DepthNoise, SceneObject, Shape, SyntheticScene,
    H1_2_HEAD_CAMERA_IN_TORSO_M, H1_2_HEAD_CAMERA_PITCH_RAD,
};
use bdg_perception::{
    fill_object_cloud, perceive, FrameView, Mask, Perceived, Perception, PerceptionConfig,
    PerceptionError, Segmenter,
};
use shm_schema::{CloudStatus, ObjectCloud, Zeroable};

fn placed(shape: Shape, base_in_torso_m: [f64; 3], yaw_rad: f64) -> SyntheticScene {
    SyntheticScene {
        object: Some(SceneObject {
            shape,
            base_in_torso_m,
            yaw_rad,
        }),
        ..SyntheticScene::head_camera(None)
    }
}

/// The paper's object kinds (box, ball, bucket, basin, barrel) standing on the table in full
/// view, plus bdg-sim's default box 0.45 m ahead (its foot below the image), a barrel seen with
/// the head turned 20° left, and an off-centre, turned box.
fn scenes() -> Vec<(&'static str, SyntheticScene)> {
    let bucket = Shape::OpenCylinder {
        radius_m: 0.14,
        height_m: 0.26,
        bottom_thickness_m: 0.01,
    };
    let basin = Shape::OpenCylinder {
        radius_m: 0.20,
        height_m: 0.12,
        bottom_thickness_m: 0.008,
    };
    let barrel = Shape::Cylinder {
        radius_m: 0.15,
        height_m: 0.35,
    };
    vec![
        (
            "box",
            placed(
                Shape::Box {
                    size_m: [0.30, 0.40, 0.25],
                },
                [0.62, 0.0, 0.0],
                0.3,
            ),
        ),
        (
            "ball",
            placed(Shape::Sphere { radius_m: 0.13 }, [0.58, 0.0, 0.0], 0.0),
        ),
        ("bucket", placed(bucket, [0.58, 0.0, 0.0], 0.0)),
        ("basin", placed(basin, [0.60, 0.0, 0.0], 0.0)),
        ("barrel", placed(barrel, [0.60, 0.0, 0.0], 0.0)),
        (
            "box-near",
            placed(
                Shape::Box {
                    size_m: [0.30, 0.40, 0.25],
                },
                [0.45, 0.0, 0.0],
                0.0,
            ),
        ),
        (
            "barrel-head-turned",
            SyntheticScene {
                camera_in_torso: head_camera_pose(
                    H1_2_HEAD_CAMERA_IN_TORSO_M,
                    H1_2_HEAD_CAMERA_PITCH_RAD,
                    0.35,
                ),
                ..placed(barrel, [0.60, 0.18, 0.0], 0.0)
            },
        ),
        (
            "box-left",
            placed(
                Shape::Box {
                    size_m: [0.25, 0.30, 0.20],
                },
                [0.62, 0.18, 0.0],
                -0.4,
            ),
        ),
    ]
}

struct Figures {
    iou: f64,
    max_distance_m: f64,
    p99_distance_m: f64,
    perceived: Perceived,
}

fn evaluate(scene: &SyntheticScene, config: &PerceptionConfig) -> Figures {
    let (frame, truth) = scene.render_boxed();
    let perceived = perceive(&frame, config).expect("a valid cloud");
    let iou = perceived.mask.iou(&truth).expect("same size, not empty");
    let mut distances: Vec<f64> = perceived
        .points_in_torso
        .iter()
        .map(|p| scene.object_surface_distance_m([p[0] as f64, p[1] as f64, p[2] as f64]))
        .collect();
    distances.sort_by(f64::total_cmp);
    let max_distance_m = distances.last().copied().unwrap_or(f64::INFINITY);
    let p99_distance_m = distances[(distances.len() * 99 / 100).min(distances.len() - 1)];
    Figures {
        iou,
        max_distance_m,
        p99_distance_m,
        perceived,
    }
}

fn report(name: &str, noise: &str, f: &Figures) {
    let t = f.perceived.timings;
    eprintln!(
        "{name:>18} {noise:>9}: IoU {:.4}, mask {:>6} px, {} points, surface distance max {:.2} mm p99 {:.2} mm, {:.1} ms (segment {:.1}, back-project {:.1}, downsample {:.1})",
        f.iou,
        f.perceived.mask_pixels,
        f.perceived.points_in_torso.len(),
        f.max_distance_m * 1e3,
        f.p99_distance_m * 1e3,
        t.total().as_secs_f64() * 1e3,
        t.segment.as_secs_f64() * 1e3,
        t.back_project.as_secs_f64() * 1e3,
        t.downsample.as_secs_f64() * 1e3,
    );
}

#[test]
fn masks_match_ground_truth_and_points_lie_on_the_surface() {
    let config = PerceptionConfig::default();
    for (name, scene) in scenes() {
        let f = evaluate(&scene, &config);
        report(name, "exact", &f);
        assert!(f.iou >= 0.95, "{name}: IoU {:.4}", f.iou);
        assert!(
            f.max_distance_m <= 0.01,
            "{name}: a point {:.2} mm off the surface",
            f.max_distance_m * 1e3
        );
        assert_eq!(f.perceived.points_in_torso.len(), 2048, "{name}");
    }
}

#[test]
fn realsense_like_noise_keeps_the_mask_and_the_surface() {
    let config = PerceptionConfig::default();
    for (seed, (name, scene)) in scenes().into_iter().enumerate() {
        let scene = SyntheticScene {
            noise: DepthNoise::realsense(seed as u64 + 1),
            ..scene
        };
        let f = evaluate(&scene, &config);
        report(name, "realsense", &f);
        assert!(f.iou >= 0.95, "{name}: IoU {:.4}", f.iou);
        // σ = 3 mm·z² is ~1 mm here; the voxel centroids average it down further.
        assert!(
            f.p99_distance_m <= 0.01,
            "{name}: p99 {:.2} mm",
            f.p99_distance_m * 1e3
        );
    }
}

#[test]
fn the_footprint_reclaim_brings_back_the_parts_on_the_table_plane() {
    // Without it, everything within the plane band is table: a box loses its foot, a basin its
    // whole inner bottom (8 mm above the table).
    let mut config = PerceptionConfig::default();
    config.table.reclaim_object_base = false;
    for (name, scene) in scenes() {
        let without = evaluate(&scene, &config);
        report(name, "noreclaim", &without);
        let with = evaluate(&scene, &PerceptionConfig::default());
        assert!(with.iou >= without.iou - 1e-3, "{name}");
        if name == "basin" {
            assert!(without.iou < 0.6 && with.iou > 0.99, "{name}");
        }
    }
}

#[test]
fn flying_pixels_at_the_silhouette_stay_out_of_the_cloud() {
    // A stereo camera mixes foreground and background depth at silhouettes: put such a pixel,
    // halfway in depth, beside every other edge pixel of the object.
    for (name, scene) in scenes().into_iter().take(3) {
        let (mut frame, truth) = scene.render_boxed();
        let (w, h) = (frame.width as usize, frame.height as usize);
        let mut flying = 0;
        for v in 1..h - 1 {
            for u in 1..w - 1 {
                let i = v * w + u;
                if !truth.get(u, v) || (u + v) % 2 == 1 {
                    continue;
                }
                for q in [i - 1, i + 1, i - w, i + w] {
                    if !truth.pixels()[q] && frame.depth_mm[q] > frame.depth_mm[i] + 30 {
                        frame.depth_mm[q] = (frame.depth_mm[q] + frame.depth_mm[i]) / 2;
                        flying += 1;
                    }
                }
            }
        }
        let perceived = perceive(&frame, &PerceptionConfig::default()).expect("a cloud");
        let iou = perceived.mask.iou(&truth).expect("same size");
        let worst = perceived
            .points_in_torso
            .iter()
            .map(|p| scene.object_surface_distance_m([p[0] as f64, p[1] as f64, p[2] as f64]))
            .fold(0.0, f64::max);
        eprintln!(
            "{name}: {flying} flying pixels, IoU {iou:.4}, worst point {:.2} mm",
            worst * 1e3
        );
        assert!(flying > 100, "{name}: {flying}");
        assert!(iou >= 0.95, "{name}: IoU {iou:.4}");
        assert!(worst <= 0.01, "{name}: {:.2} mm", worst * 1e3);
    }
}

fn status_of(frame: &shm_schema::RgbdFrame, config: &PerceptionConfig) -> CloudStatus {
    match perceive(frame, config) {
        Ok(perceived) => perceived.status,
        Err(error) => error.cloud_status(),
    }
}

fn box_scene() -> SyntheticScene {
    scenes().remove(0).1
}

#[test]
fn an_empty_table_is_no_object() {
    let (frame, truth) = SyntheticScene::head_camera(None).render_boxed();
    assert_eq!(truth.count(), 0);
    let err = perceive(&frame, &PerceptionConfig::default()).expect_err("nothing to see");
    assert!(matches!(err, PerceptionError::NoObject { .. }), "{err}");
    assert_eq!(err.cloud_status(), CloudStatus::NoObject);
}

#[test]
fn all_zero_or_out_of_range_depth_is_all_depth_invalid() {
    let (mut frame, _) = box_scene().render_boxed();
    frame.depth_mm.fill(0);
    let config = PerceptionConfig::default();
    assert_eq!(status_of(&frame, &config), CloudStatus::AllDepthInvalid);
    // Readings beyond max_depth_m are no better.
    frame.depth_mm.fill(60_000);
    assert_eq!(status_of(&frame, &config), CloudStatus::AllDepthInvalid);
}

#[test]
fn nan_or_non_positive_intrinsics_are_bad_intrinsics() {
    let config = PerceptionConfig::default();
    let (frame, _) = box_scene().render_boxed();
    for (field, value) in [
        ("fx", f64::NAN),
        ("fx", 0.0),
        ("fy", -605.0),
        ("cx", f64::INFINITY),
        ("cy", f64::NAN),
    ] {
        let mut bad = boxed_copy(&frame);
        match field {
            "fx" => bad.intrinsics.fx = value,
            "fy" => bad.intrinsics.fy = value,
            "cx" => bad.intrinsics.cx = value,
            _ => bad.intrinsics.cy = value,
        }
        let err = perceive(&bad, &config).expect_err("rejected");
        assert_eq!(err.cloud_status(), CloudStatus::BadIntrinsics, "{field}");
        assert!(err.to_string().contains(field), "{err}");
    }
    let mut bad = boxed_copy(&frame);
    bad.width = 0;
    assert_eq!(status_of(&bad, &config), CloudStatus::BadIntrinsics);
    bad.width = 10_000;
    assert_eq!(status_of(&bad, &config), CloudStatus::BadIntrinsics);
}

#[test]
fn a_non_finite_or_non_unit_camera_pose_is_rejected() {
    let config = PerceptionConfig::default();
    let (frame, _) = box_scene().render_boxed();
    let mut bad = boxed_copy(&frame);
    bad.camera_in_torso.translation_m[2] = f64::NAN;
    let err = perceive(&bad, &config).expect_err("rejected");
    assert!(
        matches!(err, PerceptionError::BadCameraPose { .. }),
        "{err}"
    );
    assert_eq!(err.cloud_status(), CloudStatus::BadCameraPose);
    let mut bad = boxed_copy(&frame);
    bad.camera_in_torso.rotation_xyzw = [0.0, 0.0, 0.0, 2.0];
    assert!(matches!(
        perceive(&bad, &config),
        Err(PerceptionError::BadCameraPose { .. })
    ));
}

#[test]
fn a_mask_below_the_minimum_is_mask_too_small() {
    let (frame, truth) = box_scene().render_boxed();
    let mut config = PerceptionConfig::default();
    config.selection.min_mask_px = (truth.count() * 2) as u32;
    let err = perceive(&frame, &config).expect_err("too small");
    let PerceptionError::MaskTooSmall { pixels, min_pixels } = err else {
        panic!("{err}");
    };
    assert_eq!(min_pixels, config.selection.min_mask_px);
    assert!(pixels as usize > truth.count() * 9 / 10, "{pixels}");
    let failed = Perceived::failed(frame.header.seq, &err);
    assert_eq!(failed.status, CloudStatus::MaskTooSmall);
    assert_eq!(failed.mask_pixels, pixels);
}

#[test]
fn a_tiny_object_is_mask_too_small_or_no_object_never_valid() {
    // A 5 × 5 × 20 mm post: ~45 px in view, its lower 10 mm inside the plane band.
    let scene = placed(
        Shape::Box {
            size_m: [0.005, 0.005, 0.020],
        },
        [0.6, 0.0, 0.0],
        0.0,
    );
    let (frame, truth) = scene.render_boxed();
    eprintln!("post: {} px in view", truth.count());
    assert!(truth.count() < 60, "{}", truth.count());
    let result = perceive(&frame, &PerceptionConfig::default());
    match &result {
        Err(error) => eprintln!("post: {error}"),
        Ok(p) => eprintln!(
            "post: mask {} px, IoU {:?}",
            p.mask_pixels,
            p.mask.iou(&truth)
        ),
    }
    let status = result.map_or_else(|e| e.cloud_status(), |p| p.status);
    assert!(
        matches!(status, CloudStatus::MaskTooSmall | CloudStatus::NoObject),
        "{status:?}"
    );
}

#[test]
fn random_depth_never_panics() {
    let (mut frame, _) = box_scene().render_boxed();
    let mut state = 0x1234_5678_9abc_def0u64;
    let config = PerceptionConfig::default();
    for round in 0..3 {
        for d in frame.depth_mm.iter_mut() {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            *d = match round {
                0 => state as u16,
                1 => (state % 3000) as u16,
                _ => (500 + state % 8) as u16 * ((state >> 40) % 2) as u16,
            };
        }
        let _ = status_of(&frame, &config);
    }
}

#[test]
fn fill_object_cloud_writes_the_status_and_zeroes_the_rest() {
    let (frame, _) = box_scene().render_boxed();
    let perceived = perceive(&frame, &PerceptionConfig::default()).expect("valid");
    let mut cloud = Box::new(ObjectCloud::zeroed());
    cloud.points_in_torso.fill([9.0; 3]);
    fill_object_cloud(&perceived, &mut cloud);
    assert_eq!(cloud.status, CloudStatus::Valid as u32);
    assert_eq!(cloud.count, 2048);
    assert_eq!(cloud.mask_pixels, perceived.mask_pixels);
    assert_eq!(cloud.points_in_torso[0], perceived.points_in_torso[0]);
    assert!(cloud.points_in_torso[2048..].iter().all(|p| *p == [0.0; 3]));

    let failed = Perceived::failed(
        7,
        &PerceptionError::BadIntrinsics {
            field: "fx",
            value: f64::NAN,
        },
    );
    fill_object_cloud(&failed, &mut cloud);
    assert_eq!(cloud.status, CloudStatus::BadIntrinsics as u32);
    assert_eq!((cloud.count, cloud.frame_seq), (0, 7));
    assert!(cloud.points_in_torso.iter().all(|p| *p == [0.0; 3]));
}

/// A stand-in for a learned segmenter: answers with a fixed mask.
struct FixedMask(Mask);

impl Segmenter for FixedMask {
    fn segment(&self, _view: &FrameView<'_>) -> Result<Mask, PerceptionError> {
        Ok(self.0.clone())
    }

    fn name(&self) -> &'static str {
        "fixed"
    }
}

#[test]
fn another_segmenter_plugs_in_without_touching_the_rest() {
    let scene = box_scene();
    let (frame, truth) = scene.render_boxed();
    let perception = Perception::with_segmenter(
        PerceptionConfig::default(),
        Box::new(FixedMask(truth.clone())),
    )
    .expect("valid config");
    assert_eq!(perception.segmenter_name(), "fixed");
    let perceived = perception.perceive(&frame).expect("valid");
    assert_eq!(perceived.mask, truth);
    assert_eq!(perceived.mask_pixels as usize, truth.count());
    for p in &perceived.points_in_torso {
        let d = scene.object_surface_distance_m([p[0] as f64, p[1] as f64, p[2] as f64]);
        assert!(d < 0.01, "{d}");
    }
}

#[test]
fn target_points_is_configurable() {
    let (frame, _) = box_scene().render_boxed();
    let mut config = PerceptionConfig::default();
    config.downsample.target_points = 512;
    let perceived = perceive(&frame, &config).expect("valid");
    assert_eq!(perceived.points_in_torso.len(), 512);
    config.downsample.target_points = 0;
    assert!(matches!(
        perceive(&frame, &config),
        Err(PerceptionError::BadConfig { .. })
    ));
}
