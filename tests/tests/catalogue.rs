//! Every object of the shipped catalogue (`objects/catalogue.toml`) is one the robot can be
//! shown: at each corner of its placement range (x, y and yaw at their ends) and at its
//! centre, the world builds, the object settles on the table within 0.5 s, the head camera
//! sees it, and the analytic grasp — with the executor's own rules, so a goal it can plan and
//! lift — finds a goal from the truth of the settled object (for a mesh, from its surface
//! points). This is the reachability check of the catalogue's ranges.

use bdg_model::grasp::{analytic_grasp, ObjectGeometry};
use bdg_model::RobotModel;
use bdg_rt::executor::ExecutorConfig;
use bdg_sim::{Catalogue, SimWorld, CONTROL_PERIOD_S};
use bdg_tests::repo_root;
use shm_schema::{ObjectTruth, RgbdFrame, Zeroable};

/// Settled: the object's centre moved less than this in the last 0.1 s of the 0.5 s, m.
const STILL_M: f64 = 1e-3;
/// Visible: at least this many of the frame's pixels show the object first (the fewest
/// measured: the 12 cm basketball, about 41 000).
const MIN_OBJECT_PIXELS: usize = 5000;

#[test]
fn every_catalogue_object_settles_is_seen_and_is_graspable_at_the_corners_of_its_range() {
    let catalogue = Catalogue::load(&repo_root().join("objects/catalogue.toml"))
        .unwrap_or_else(|error| panic!("{error}"));
    let model = RobotModel::own().expect("own model");
    let rules = ExecutorConfig::default().grasp_rules();
    let mut frame = Box::new(core::mem::MaybeUninit::<RgbdFrame>::uninit());
    let frame = RgbdFrame::zero_in_place(&mut frame);
    let mut failures = Vec::new();
    let mut checked = 0;
    println!("object                   placements  last-0.1s motion  sink  object pixels");
    for object in catalogue.objects() {
        let mut worst_motion_m: f64 = 0.0;
        let mut worst_sink_m: f64 = 0.0;
        let mut fewest_pixels = usize::MAX;
        let placements = object.corners_and_centre();
        for placement in &placements {
            let at = format!(
                "{} at x {:.3} y {:+.3} yaw {:+.1}°",
                object.name,
                placement.x_m,
                placement.y_m,
                placement.yaw_rad.to_degrees()
            );
            let mut world = match SimWorld::new(object.scene(placement)) {
                Ok(world) => world,
                Err(error) => {
                    failures.push(format!("{at}: does not build: {error}"));
                    continue;
                }
            };
            let start_z = world.object_in_torso().translation.z;
            let mut before = world.object_in_torso().translation.vector;
            for period in 0..25 {
                if period == 20 {
                    before = world.object_in_torso().translation.vector;
                }
                world.step_period(CONTROL_PERIOD_S).expect("whole period");
            }
            let after = world.object_in_torso().translation.vector;
            let motion_m = (after - before).norm();
            let sink_m = (after.z - start_z).abs();
            worst_motion_m = worst_motion_m.max(motion_m);
            worst_sink_m = worst_sink_m.max(sink_m);
            if motion_m > STILL_M || sink_m > 2e-3 || !world.object_on_table() {
                failures.push(format!(
                    "{at}: not at rest on the table after 0.5 s: moved {motion_m:.4} m in the \
                     last 0.1 s, {sink_m:.4} m from where it was put, on table {}",
                    world.object_on_table()
                ));
            }
            let pixels = world.render_camera(frame).object_pixels;
            fewest_pixels = fewest_pixels.min(pixels);
            if pixels < MIN_OBJECT_PIXELS {
                failures.push(format!("{at}: the camera sees {pixels} object pixels"));
            }
            let mut truth = ObjectTruth::zeroed();
            world.fill_object_truth(&mut truth);
            let geometry = match ObjectGeometry::from_object_truth(&truth) {
                Ok(geometry) => geometry,
                // A mesh: the truth names no shape the grasp knows, its surface does.
                Err(_) => ObjectGeometry::from_cloud(&world.object_surface_points_in_torso(0.01))
                    .unwrap_or_else(|error| panic!("{at}: {error}")),
            };
            if let Err(error) = analytic_grasp(&model, &geometry, &rules) {
                failures.push(format!("{at}: no analytic grasp: {error}"));
            }
            checked += 1;
        }
        println!(
            "{:<24} {:>10}  {:>13.2} mm  {:>4.1} mm  {:>8}",
            object.name,
            placements.len(),
            worst_motion_m * 1e3,
            worst_sink_m * 1e3,
            fewest_pixels
        );
    }
    assert!(checked >= 33 * 2, "{checked} placements checked");
    assert!(
        failures.is_empty(),
        "{} of {checked} placements fail:\n{}",
        failures.len(),
        failures.join("\n")
    );
}
