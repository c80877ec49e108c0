//! The analytic grasp's geometry from what the robot sees against the geometry from the
//! simulator's truth: for every shipped scene (every object kind, several placements and yaws),
//! one head-camera frame rendered in process goes through `bdg_perception::perceive`, and
//! `ObjectGeometry::from_cloud` of its cloud must find the same profile class and nearly the
//! same centre, heights, yaw and extents as `ObjectGeometry::from_object_truth` — and a grasp
//! wherever the truth gives one.

use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry, Profile};
use bdg_model::RobotModel;
use bdg_perception::{perceive, PerceptionConfig};
use bdg_sim::{SceneConfig, SimWorld, CONTROL_PERIOD_S};
use bdg_tests::repo_root;
use shm_schema::{CloudStatus, ObjectTruth, RgbdFrame, Zeroable, IMAGE_HEIGHT, IMAGE_WIDTH};

/// Tolerances, m and rad; in brackets the worst error measured over the 14 shipped scenes on
/// the development VM (the test prints every scene's).
const CENTRE_XY_M: f64 = 0.008; // [2.9 mm: a bucket's axis from its rim's outline]
const TOP_M: f64 = 0.005; // [1.3 mm]
/// Only where the object's foot is in the image; where the image cuts it (11 of 14 scenes:
/// the head camera looks down past the near edge of most objects) the cloud's lowest point is
/// above the support (by 3–106 mm), never below it.
const SUPPORT_M: f64 = 0.005; // [0.7 mm]
const EXTENT_M: f64 = 0.006; // [1.4 mm: a box's half extent]
const RADIUS_M: f64 = 0.006; // [2.8 mm: a basin's rim; a ball's radius 0.1 mm]
const FOOT_RADIUS_M: f64 = 0.015; // [9.4 mm: a 12 cm basin's foot, extrapolated]
const YAW_RAD: f64 = 0.026; // [0.16°; 1.5° allowed]

/// Difference of two yaws of a rectangle (whose axes repeat every 90°), rad.
fn yaw_difference_rad(a: f64, b: f64) -> f64 {
    let quarter = std::f64::consts::FRAC_PI_2;
    let d = (a - b).rem_euclid(quarter);
    d.min(quarter - d)
}

#[test]
fn the_cloud_gives_nearly_the_truths_geometry_for_every_shipped_scene() {
    let model = RobotModel::own().expect("own model");
    let config = PerceptionConfig::default();
    let mut frame = Box::new(core::mem::MaybeUninit::<RgbdFrame>::uninit());
    let frame = RgbdFrame::zero_in_place(&mut frame);
    let dir = repo_root().join("tools/sim/scenes");
    let mut scenes: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| entry.expect("directory entry").path())
        .filter(|path| path.extension().is_some_and(|e| e == "toml"))
        .collect();
    scenes.sort();
    assert!(
        scenes.len() >= 10,
        "{} scenes in {}",
        scenes.len(),
        dir.display()
    );
    let mut worst = [0.0f64; 7];
    for path in &scenes {
        let scene = SceneConfig::from_toml_file(path).expect("scene loads");
        let name = scene.name.clone();
        let mut world = SimWorld::new(scene).expect("scene builds");
        for _ in 0..3 {
            world.step_period(CONTROL_PERIOD_S).expect("whole period");
        }
        let mut truth_message = ObjectTruth::zeroed();
        world.fill_object_truth(&mut truth_message);
        let truth = ObjectGeometry::from_object_truth(&truth_message).expect("truth geometry");
        world.render_camera(frame);
        frame.header.seq = 1;
        let perceived = perceive(frame, &config).unwrap_or_else(|error| panic!("{name}: {error}"));
        assert_eq!(perceived.status, CloudStatus::Valid, "{name}");
        let seen = ObjectGeometry::from_cloud(&perceived.points_in_torso)
            .unwrap_or_else(|error| panic!("{name}: {error}"));
        // Where the object reaches the image's bottom edge its foot is out of view: the cloud's
        // lowest point is then above the support (never below it).
        let mask = world.camera_object_mask();
        let foot_in_view = !(0..IMAGE_WIDTH).any(|u| mask[(IMAGE_HEIGHT - 1) * IMAGE_WIDTH + u]);

        let centre_m = (seen.centroid_in_torso.xy() - truth.centroid_in_torso.xy()).norm();
        let top_m = (seen.top_z_m - truth.top_z_m).abs();
        let support_m = if foot_in_view {
            (seen.support_z_m - truth.support_z_m).abs()
        } else {
            (truth.support_z_m - seen.support_z_m).max(0.0)
        };
        // [box half extents, rim or ball radius, a wall's foot radius, box yaw]
        let [extent_m, radius_m, foot_m, yaw_rad] = match (seen.profile, truth.profile) {
            (Profile::BoxLike, Profile::BoxLike) => {
                // Both yaws lie in (−45°, 45°]; near ±45° one may have wrapped, naming the
                // other axis first.
                let mut seen_half = seen.half_extent_m;
                if (seen.yaw_rad - truth.yaw_rad).abs() > std::f64::consts::FRAC_PI_4 {
                    seen_half.swap(0, 1);
                }
                let extent = (0..2)
                    .map(|i| (seen_half[i] - truth.half_extent_m[i]).abs())
                    .fold(0.0, f64::max);
                [
                    extent,
                    0.0,
                    0.0,
                    yaw_difference_rad(seen.yaw_rad, truth.yaw_rad),
                ]
            }
            (
                Profile::RoundWalled {
                    top_radius_m: seen_top,
                    bottom_radius_m: seen_bottom,
                },
                Profile::RoundWalled {
                    top_radius_m,
                    bottom_radius_m,
                },
            ) => {
                // The rim sets the palms' width; the foot, extrapolated from a band just above
                // it, is looser.
                let rim = (seen_top - top_radius_m).abs();
                [0.0, rim, (seen_bottom - bottom_radius_m).abs(), 0.0]
            }
            (Profile::Ball { radius_m: seen_r }, Profile::Ball { radius_m }) => {
                [0.0, (seen_r - radius_m).abs(), 0.0, 0.0]
            }
            (seen_profile, truth_profile) => panic!(
                "{name}: the cloud shows a {} object, the truth a {} one",
                seen_profile.name(),
                truth_profile.name()
            ),
        };
        let grasps = [truth, seen].map(|g| analytic_grasp(&model, &g, &GraspRules::default()));
        println!(
            "{name:20} {:12} centre {:4.1} mm, top {:4.1} mm, support {:4.1} mm{}, extent {:4.1} mm, \
             radius {:4.1} mm, foot {:4.1} mm, yaw {:4.2}°; grasp from truth {}, from cloud {}",
            truth.profile.name(),
            centre_m * 1e3,
            top_m * 1e3,
            support_m * 1e3,
            if foot_in_view {
                String::new()
            } else {
                format!(
                    " (foot out of view: seen {:.0} mm above it)",
                    (seen.support_z_m - truth.support_z_m) * 1e3
                )
            },
            extent_m * 1e3,
            radius_m * 1e3,
            foot_m * 1e3,
            yaw_rad.to_degrees(),
            grasps[0].is_ok(),
            grasps[1].is_ok(),
        );
        for (index, value) in [
            centre_m, top_m, support_m, extent_m, radius_m, foot_m, yaw_rad,
        ]
        .into_iter()
        .enumerate()
        {
            worst[index] = worst[index].max(value);
        }
        assert!(
            centre_m <= CENTRE_XY_M,
            "{name}: centre off by {centre_m} m"
        );
        assert!(top_m <= TOP_M, "{name}: top off by {top_m} m");
        assert!(
            support_m <= SUPPORT_M,
            "{name}: support off by {support_m} m"
        );
        assert!(extent_m <= EXTENT_M, "{name}: extent off by {extent_m} m");
        assert!(radius_m <= RADIUS_M, "{name}: radius off by {radius_m} m");
        assert!(
            foot_m <= FOOT_RADIUS_M,
            "{name}: foot radius off by {foot_m} m"
        );
        assert!(yaw_rad <= YAW_RAD, "{name}: yaw off by {yaw_rad} rad");
        assert!(
            grasps[0].is_ok(),
            "{name}: no grasp from the truth: {grasps:?}"
        );
        assert!(
            grasps[1].is_ok(),
            "{name}: no grasp from the cloud: {grasps:?}"
        );
    }
    println!(
        "worst over {} scenes: centre {:.1} mm, top {:.1} mm, support {:.1} mm, extent {:.1} mm, \
         radius {:.1} mm, foot {:.1} mm, yaw {:.2}°",
        scenes.len(),
        worst[0] * 1e3,
        worst[1] * 1e3,
        worst[2] * 1e3,
        worst[3] * 1e3,
        worst[4] * 1e3,
        worst[5] * 1e3,
        worst[6].to_degrees()
    );
}
