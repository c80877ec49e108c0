//! The head camera: what the default scene looks like, that depth back-projects onto the true
//! surfaces, grazing-angle holes, depth-dependent noise, determinism, occlusion by the arms, a
//! calibration error perception cannot see, and the render time.

use std::mem::MaybeUninit;

use bdg_sim::{CameraConfig, ObjectShape, SceneConfig, SimWorld};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use shm_schema::{RgbdFrame, Zeroable, DOF, IMAGE_PIXELS, IMAGE_WIDTH};

/// A zeroed frame on the heap (1.5 MB is too big for a test thread's stack).
fn frame_slot() -> Box<MaybeUninit<RgbdFrame>> {
    Box::new(MaybeUninit::uninit())
}

/// The wire pose as an isometry.
fn camera_pose(frame: &RgbdFrame) -> Isometry3<f64> {
    let [x, y, z] = frame.camera_in_torso.translation_m;
    let [qx, qy, qz, qw] = frame.camera_in_torso.rotation_xyzw;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz)),
    )
}

/// The ray through pixel `i` at unit optical depth, camera frame.
fn pixel_ray(frame: &RgbdFrame, i: usize) -> Vector3<f64> {
    let (u, v) = ((i % IMAGE_WIDTH) as f64, (i / IMAGE_WIDTH) as f64);
    let k = &frame.intrinsics;
    Vector3::new((u - k.cx) / k.fx, (v - k.cy) / k.fy, 1.0)
}

/// Optical z where the ray through pixel `i` first meets the axis-aligned box
/// `[lo, hi]` (torso frame), by the slab method.
fn box_hit_z(frame: &RgbdFrame, i: usize, lo: &Vector3<f64>, hi: &Vector3<f64>) -> Option<f64> {
    let pose = camera_pose(frame);
    let origin = pose.translation.vector;
    let dir = pose.rotation * pixel_ray(frame, i);
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for axis in 0..3 {
        if dir[axis].abs() < 1e-12 {
            if origin[axis] < lo[axis] || origin[axis] > hi[axis] {
                return None;
            }
            continue;
        }
        let a = (lo[axis] - origin[axis]) / dir[axis];
        let b = (hi[axis] - origin[axis]) / dir[axis];
        t0 = t0.max(a.min(b));
        t1 = t1.min(a.max(b));
    }
    (t0 <= t1).then_some(t0)
}

/// Distance from `p` (torso frame) to the surface of the box of half extents `half` at `pose`.
fn box_surface_distance(pose: &Isometry3<f64>, half: &Vector3<f64>, p: &Point3<f64>) -> f64 {
    let local = pose.inverse() * p;
    let q = local.coords.abs() - half;
    let outside = q.map(|c| c.max(0.0)).norm();
    let inside = q.max().min(0.0);
    (outside + inside).abs()
}

/// The default box's corners (torso frame) as the scene places it.
fn default_box() -> (Vector3<f64>, Vector3<f64>) {
    let world = SimWorld::new(SceneConfig::default()).expect("builds");
    let c = world.object_in_torso().translation.vector;
    let half = Vector3::new(0.15, 0.20, 0.125);
    (c - half, c + half)
}

#[test]
fn the_camera_sits_on_camera_link_looking_down_with_the_box_in_view() {
    let mut world = SimWorld::new(SceneConfig::default()).expect("builds");
    let mut slot = frame_slot();
    let frame = RgbdFrame::zero_in_place(&mut slot);
    let stats = world.render_camera(frame);

    // Pose: the URDF's camera_joint with the optical rotation (x right, y down, z forward).
    let pose = camera_pose(frame);
    let expected = Vector3::new(0.11109, 0.01750, 0.68789);
    assert!((pose.translation.vector - expected).norm() < 1e-6, "{pose}");
    let pitch: f64 = 0.885_929_128_312_321_6;
    let forward = Vector3::new(pitch.cos(), 0.0, -pitch.sin());
    assert!((pose.rotation * Vector3::z() - forward).norm() < 1e-6);
    assert!((pose.rotation * Vector3::x() - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-6);
    assert_eq!((frame.width, frame.height), (640, 480));
    assert_eq!(frame.intrinsics.fx, 615.0);
    assert_eq!(frame.intrinsics.cy, 240.0);

    // The mask is exactly the pixels whose ray meets the box (nothing occludes it here), up to
    // the pixels its edges cross.
    let (lo, hi) = default_box();
    let mask = world.camera_object_mask();
    assert_eq!(mask.len(), IMAGE_PIXELS);
    let analytic: Vec<bool> = (0..IMAGE_PIXELS)
        .map(|i| box_hit_z(frame, i, &lo, &hi).is_some())
        .collect();
    let expected_pixels = analytic.iter().filter(|&&m| m).count();
    let disagree = mask.iter().zip(&analytic).filter(|(a, b)| a != b).count();
    println!(
        "object pixels {} (analytic {expected_pixels}), disagreeing {disagree}; {stats:?}",
        stats.object_pixels
    );
    assert_eq!(stats.object_pixels, mask.iter().filter(|&&m| m).count());
    assert!(
        (100_000..200_000).contains(&stats.object_pixels),
        "{stats:?}"
    );
    assert!(
        disagree < 800,
        "{disagree} pixels disagree with the analytic box"
    );
    assert!(stats.table_pixels > 30_000, "{stats:?}");
    assert_eq!(stats.robot_pixels, 0, "the hanging arms are out of view");

    // Depth at the pixel of the top face's centre ≈ the true optical z there.
    let centre = pose.inverse() * Point3::new(0.45, 0.0, hi.z);
    let u = (615.0 * centre.x / centre.z + 320.0).round() as usize;
    let v = (615.0 * centre.y / centre.z + 240.0).round() as usize;
    let i = v * IMAGE_WIDTH + u;
    assert!(mask[i], "the top face's centre ({u}, {v}) is on the object");
    let true_z = box_hit_z(frame, i, &lo, &hi).expect("hits the box");
    let measured = f64::from(frame.depth_mm[i]) / 1000.0;
    let sigma = 0.0015 * true_z * true_z;
    println!("top centre at ({u}, {v}): {measured} m, true {true_z:.4} m");
    assert!(
        (measured - true_z).abs() < 4.0 * sigma + 0.0006,
        "{measured} vs {true_z}"
    );
}

#[test]
fn depth_back_projects_onto_the_true_box_surface() {
    let mut world = SimWorld::new(SceneConfig::default()).expect("builds");
    let mut slot = frame_slot();
    let frame = RgbdFrame::zero_in_place(&mut slot);
    world.render_camera(frame);
    let pose = camera_pose(frame);
    let object = world.object_in_torso();
    let half = Vector3::new(0.15, 0.20, 0.125);
    let mut distances = Vec::new();
    for (i, _) in world
        .camera_object_mask()
        .iter()
        .enumerate()
        .filter(|(_, &m)| m)
    {
        let depth_mm = frame.depth_mm[i];
        if depth_mm == 0 {
            continue;
        }
        let p_camera = Point3::from(pixel_ray(frame, i) * (f64::from(depth_mm) / 1000.0));
        distances.push(box_surface_distance(&object, &half, &(pose * p_camera)));
    }
    distances.sort_by(f64::total_cmp);
    let mean = distances.iter().sum::<f64>() / distances.len() as f64;
    let p99 = distances[distances.len() * 99 / 100];
    println!(
        "{} points: mean {:.2} mm, 99th percentile {:.2} mm off the box surface",
        distances.len(),
        mean * 1e3,
        p99 * 1e3
    );
    assert!(distances.len() > 100_000);
    assert!(mean < 0.01, "mean {mean} m");
    assert!(mean < 0.002, "mean {mean} m: more than noise and rounding");
    assert!(p99 < 0.005, "99th percentile {p99} m");
}

#[test]
fn a_ball_has_no_depth_where_the_rays_graze_its_rim() {
    let mut scene = SceneConfig::default();
    scene.object.shape = ObjectShape::Ball { radius_m: 0.15 };
    let mut world = SimWorld::new(scene).expect("builds");
    let mut slot = frame_slot();
    let frame = RgbdFrame::zero_in_place(&mut slot);
    world.render_camera(frame);
    let pose = camera_pose(frame);
    let centre = world.object_in_torso().translation.vector;
    let truth = world.camera_depth_truth_m();
    let (mut grazing, mut grazing_invalid, mut facing, mut facing_valid) = (0, 0, 0, 0);
    for (i, _) in world
        .camera_object_mask()
        .iter()
        .enumerate()
        .filter(|(_, &m)| m)
    {
        let ray = pose.rotation * pixel_ray(frame, i);
        let hit = pose.translation.vector + ray * f64::from(truth[i]);
        let normal = (hit - centre).normalize();
        let angle_deg = (normal.dot(&ray).abs() / ray.norm()).acos().to_degrees();
        if angle_deg > 80.5 {
            grazing += 1;
            grazing_invalid += usize::from(frame.depth_mm[i] == 0);
        } else if angle_deg < 79.5 {
            facing += 1;
            facing_valid += usize::from(frame.depth_mm[i] != 0);
        }
    }
    println!("grazing {grazing_invalid}/{grazing} invalid, facing {facing_valid}/{facing} valid");
    assert!(grazing > 300, "a rim of grazing pixels ({grazing})");
    assert_eq!(grazing_invalid, grazing, "every grazing pixel has no depth");
    assert_eq!(facing_valid, facing, "every facing pixel has a depth");
}

#[test]
fn depth_noise_is_unbiased_and_grows_with_the_square_of_depth() {
    let a = 0.004;
    let mut scene = SceneConfig::default();
    scene.camera.depth_noise_per_m = a;
    let mut world = SimWorld::new(scene).expect("builds");
    let mut slot = frame_slot();
    let frame = RgbdFrame::zero_in_place(&mut slot);
    let mut bins = [(0.45, 0.55, Vec::new()), (0.85, 0.97, Vec::new())];
    for _ in 0..3 {
        world.render_camera(frame);
        let truth = world.camera_depth_truth_m();
        for (i, &depth_mm) in frame.depth_mm.iter().enumerate() {
            if depth_mm == 0 {
                continue;
            }
            let z = f64::from(truth[i]);
            for (lo, hi, residuals) in bins.iter_mut() {
                if (*lo..*hi).contains(&z) {
                    residuals.push((f64::from(depth_mm) / 1000.0 - z, z));
                }
            }
        }
    }
    let mut sigmas = Vec::new();
    for (lo, hi, residuals) in &bins {
        let n = residuals.len() as f64;
        let mean = residuals.iter().map(|r| r.0).sum::<f64>() / n;
        let sigma = (residuals.iter().map(|r| (r.0 - mean).powi(2)).sum::<f64>() / n).sqrt();
        // σ = a·z² averaged over the bin, plus the 1 mm rounding (variance 1/12 mm²).
        let model = (residuals
            .iter()
            .map(|r| (a * r.1 * r.1).powi(2))
            .sum::<f64>()
            / n
            + 1e-6 / 12.0)
            .sqrt();
        println!(
            "z {lo}..{hi} m: {} px, mean {:+.3} mm, σ {:.3} mm (model {:.3} mm)",
            residuals.len(),
            mean * 1e3,
            sigma * 1e3,
            model * 1e3
        );
        assert!(residuals.len() > 10_000, "too few pixels in {lo}..{hi}");
        assert!(mean.abs() < 0.1 * model, "biased: {mean}");
        assert!(
            (sigma / model - 1.0).abs() < 0.05,
            "σ {sigma} vs model {model}"
        );
        sigmas.push(sigma);
    }
    assert!(
        sigmas[1] > 2.5 * sigmas[0],
        "noise does not grow with depth: {sigmas:?}"
    );
}

#[test]
fn frames_are_deterministic_for_a_seed_and_the_noise_changes_per_frame() {
    let render_two = |seed: u64| {
        let mut scene = SceneConfig::default();
        scene.camera.noise_seed = seed;
        let mut world = SimWorld::new(scene).expect("builds");
        let mut frames = Vec::new();
        for _ in 0..2 {
            let mut slot = frame_slot();
            let frame = RgbdFrame::zero_in_place(&mut slot);
            world.render_camera(frame);
            frames.push((frame.rgb.to_vec(), frame.depth_mm.to_vec()));
        }
        frames
    };
    let a = render_two(11);
    let b = render_two(11);
    let c = render_two(12);
    assert!(a == b, "same seed, same frames");
    let differ = |x: &[u16], y: &[u16]| x.iter().zip(y).filter(|(p, q)| p != q).count();
    assert_eq!(a[0].0, a[1].0, "the colour image has no noise");
    let between_frames = differ(&a[0].1, &a[1].1);
    let between_seeds = differ(&a[0].1, &c[0].1);
    println!("depth differs in {between_frames} px between frames, {between_seeds} between seeds");
    assert!(between_frames > 50_000, "{between_frames}");
    assert!(between_seeds > 50_000, "{between_seeds}");
}

#[test]
fn the_arms_occlude_the_object() {
    let render = |q: [f64; DOF]| {
        let scene = SceneConfig {
            initial_joint_positions: q,
            ..SceneConfig::default()
        };
        let mut world = SimWorld::new(scene).expect("builds");
        let mut slot = frame_slot();
        let frame = RgbdFrame::zero_in_place(&mut slot);
        let stats = world.render_camera(frame);
        (stats, world.camera_object_mask().to_vec())
    };
    let (hanging, hanging_mask) = render(SceneConfig::default().initial_joint_positions);
    // At all-zero the forearms point forward and the hands reach the box's sides.
    let (reaching, reaching_mask) = render([0.0; DOF]);
    let hidden = hanging_mask
        .iter()
        .zip(&reaching_mask)
        .filter(|(&before, &after)| before && !after)
        .count();
    println!("hanging {hanging:?}\nreaching {reaching:?}\n{hidden} object pixels hidden");
    assert!(reaching.robot_pixels > 1_000, "{reaching:?}");
    assert!(hidden > 200, "{hidden}");
    assert_eq!(reaching.object_pixels + hidden, hanging.object_pixels);
}

#[test]
fn a_missing_mount_link_is_an_error() {
    let mut scene = SceneConfig::default();
    scene.camera.mount_link = "no_such_link".to_owned();
    let error = SimWorld::new(scene).unwrap_err();
    assert!(error.to_string().contains("no_such_link"), "{error}");
    let error = SceneConfig::from_toml_str("[camera]\nfx_px = 0.0\n").unwrap_err();
    assert!(error.to_string().contains("camera.fx_px"), "{error}");
    let scene = SceneConfig::from_toml_str("[camera]\nmount_offset_rpy_rad = [0.0, 0.1, 0.0]\n")
        .expect("parses");
    assert_eq!(scene.camera.mount_offset_rpy_rad[1], 0.1);
    assert_eq!(scene.camera.fx_px, CameraConfig::default().fx_px);
}

/// The default scene without depth noise, its camera off its calibration by `error_xyz_m`.
fn miscalibrated(error_xyz_m: [f64; 3]) -> SimWorld {
    let mut scene = SceneConfig::default();
    scene.camera.depth_noise_per_m = 0.0;
    scene.camera.calibration_error_xyz_m = error_xyz_m;
    SimWorld::new(scene).expect("builds")
}

/// The object's pixels back-projected with the frame's published pose: their centroid, torso
/// frame, m (what perception, trusting the calibration, would make of them).
fn object_centroid_seen(world: &SimWorld, frame: &RgbdFrame) -> Vector3<f64> {
    let pose = camera_pose(frame);
    let mut sum = Vector3::zeros();
    let mut count = 0usize;
    for (i, _) in world
        .camera_object_mask()
        .iter()
        .enumerate()
        .filter(|(i, &m)| m && frame.depth_mm[*i] > 0)
    {
        let p_camera = Point3::from(pixel_ray(frame, i) * (f64::from(frame.depth_mm[i]) / 1000.0));
        sum += (pose * p_camera).coords;
        count += 1;
    }
    assert!(count > 10_000, "{count} object pixels with a depth");
    sum / count as f64
}

#[test]
fn a_calibration_error_moves_the_image_not_the_published_pose_and_the_object_seems_off_by_it() {
    let mut calibrated = miscalibrated([0.0; 3]);
    let mut off = miscalibrated([0.01, 0.0, 0.0]);
    assert_eq!(
        calibrated.camera_in_torso(),
        calibrated.true_camera_in_torso()
    );
    let (mut slot_a, mut slot_b) = (frame_slot(), frame_slot());
    let frame_a = RgbdFrame::zero_in_place(&mut slot_a);
    let frame_b = RgbdFrame::zero_in_place(&mut slot_b);
    calibrated.render_camera(frame_a);
    off.render_camera(frame_b);

    // The published pose is the calibrated one, the same in both; the image is not.
    assert_eq!(
        frame_a.camera_in_torso.translation_m,
        frame_b.camera_in_torso.translation_m
    );
    assert_eq!(
        frame_a.camera_in_torso.rotation_xyzw,
        frame_b.camera_in_torso.rotation_xyzw
    );
    assert_eq!(off.camera_in_torso(), calibrated.camera_in_torso());
    let differing = (0..IMAGE_PIXELS)
        .filter(|&i| frame_a.depth_mm[i] != frame_b.depth_mm[i])
        .count();
    assert!(differing > 10_000, "{differing} depth pixels differ");

    // The camera really sits 1 cm further along its link's x (its optical z): seen through
    // the calibration, the object comes 1 cm back towards the torso along that axis.
    let forward = off.camera_in_torso().rotation * Vector3::z();
    let moved =
        off.true_camera_in_torso().translation.vector - off.camera_in_torso().translation.vector;
    assert!((moved - 0.01 * forward).norm() < 1e-9, "{moved:?}");
    let shift = object_centroid_seen(&off, frame_b) - object_centroid_seen(&calibrated, frame_a);
    println!(
        "seen centroid moved {:.2} mm: {shift:?} (expected {:?})",
        shift.norm() * 1e3,
        -0.01 * forward
    );
    assert!((0.007..0.013).contains(&shift.norm()), "{shift:?}");
    assert!(shift.normalize().dot(&-forward) > 0.95, "{shift:?}");
}

#[test]
fn the_calibration_error_is_absent_from_a_written_scene_unless_set_and_must_be_finite() {
    let text = toml::to_string(&SceneConfig::default()).expect("writes");
    assert!(!text.contains("calibration_error"), "{text}");
    let scene = SceneConfig::from_toml_str(
        "[camera]\ncalibration_error_xyz_m = [0.01, 0.0, 0.0]\n\
         calibration_error_rpy_rad = [0.0, 0.01745, 0.0]\n",
    )
    .expect("parses");
    assert_eq!(scene.camera.calibration_error_xyz_m, [0.01, 0.0, 0.0]);
    let text = toml::to_string(&scene).expect("writes");
    let back = SceneConfig::from_toml_str(&text).expect("reads back");
    assert_eq!(back, scene);
    let error =
        SceneConfig::from_toml_str("[camera]\ncalibration_error_rpy_rad = [0.0, nan, 0.0]\n")
            .expect_err("not finite");
    assert!(
        error
            .to_string()
            .contains("camera.calibration_error_rpy_rad"),
        "{error}"
    );
}

/// Render time is measured by `cargo run --release -p bdg_sim --example camera_view`, not
/// asserted here.
#[test]
fn every_render_is_counted_and_reuses_the_frame_buffers() {
    let mut world = SimWorld::new(SceneConfig::default()).expect("builds");
    let mut slot = frame_slot();
    let frame = RgbdFrame::zero_in_place(&mut slot);
    let first = world.render_camera(frame);
    let frames = 5u32;
    for _ in 0..frames {
        let stats = world.render_camera(frame);
        assert_eq!(
            stats.object_pixels, first.object_pixels,
            "a still scene renders the same mask"
        );
    }
    assert_eq!(world.camera_frames_rendered(), u64::from(frames) + 1);
}
