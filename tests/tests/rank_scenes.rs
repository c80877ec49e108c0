//! The ranking's defaults against what it will see: for each shipped scene, the analytic grasp
//! of the object (the scripted goal, which the executor lifts in every scene) ranked on the
//! cloud bdg-perception makes of the simulator's camera frame. A threshold that rejects it —
//! a table estimated under a ball's visible cap instead of its sphere, a surface distance too
//! tight for a partial cloud — fails here, naming the scene and the reason. Prints each
//! scene's terms (`-- --nocapture`); `RankConfig`'s doc quotes their extremes.

use bdg_inference::rank::{RankConfig, Ranker};
use bdg_inference::Sample;
use bdg_model::grasp::{analytic_grasp, ObjectGeometry};
use bdg_model::RobotModel;
use bdg_perception::{Perception, PerceptionConfig};
use bdg_rt::executor::ExecutorConfig;
use bdg_sim::{SceneConfig, SimWorld};
use bdg_tests::repo_root;
use shm_schema::{CloudStatus, ObjectTruth, RgbdFrame, Zeroable};

#[test]
fn the_analytic_grasp_of_every_shipped_scene_passes_the_ranking_on_its_camera_cloud() {
    let model = RobotModel::own().expect("robot model");
    let rules = ExecutorConfig::default().grasp_rules();
    let ranker = Ranker::new(&model, RankConfig::default()).expect("default rank config");
    let perception = Perception::new(PerceptionConfig::default()).expect("perception");
    let mut frame = Box::new(core::mem::MaybeUninit::<RgbdFrame>::uninit());
    let frame = RgbdFrame::zero_in_place(&mut frame);
    let dir = repo_root().join("tools/sim/scenes");
    let mut paths: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| entry.expect("directory entry").path())
        .filter(|path| path.extension().is_some_and(|e| e == "toml"))
        .collect();
    paths.sort();
    assert!(paths.len() >= 10, "{} scenes", paths.len());
    let mut rejected = Vec::new();
    for path in &paths {
        let scene = SceneConfig::from_toml_file(path).expect("scene loads");
        let name = scene.name.clone();
        let mut world = SimWorld::new(scene).expect("scene builds");
        for _ in 0..3 {
            world.step_period(0.02).expect("a period");
        }
        let mut truth = ObjectTruth::zeroed();
        world.fill_object_truth(&mut truth);
        let geometry = ObjectGeometry::from_object_truth(&truth).expect("truth geometry");
        let goal = analytic_grasp(&model, &geometry, &rules)
            .unwrap_or_else(|error| panic!("{name}: {error}"))
            .joints_rad;
        world.render_camera(frame);
        frame.header.seq = 1;
        let perceived = perception
            .perceive(frame)
            .unwrap_or_else(|error| panic!("{name}: {error}"));
        assert_eq!(perceived.status, CloudStatus::Valid, "{name}");
        let cloud = &perceived.points_in_torso;
        let table = ranker.table_z_m(cloud).expect("a table");
        let ranked = ranker.rank(
            cloud,
            &[Sample {
                joints_rad: goal,
                clipped: 0,
                invalid: None,
            }],
        );
        let terms = ranked[0].terms.expect("measured");
        println!(
            "{name:20} table {table:+.3} m (truth {:+.3}) score {:.2}: facing {:.2}/{:.2}, \
             surface {:.3}/{:.3} m, ahead {:.3}/{:.3} m, palms {:.3}/{:.3} m, hands \
             {:+.3}/{:+.3} m over the table",
            truth.table_top_z_m,
            ranked[0].score,
            terms.facing_cos[0],
            terms.facing_cos[1],
            terms.surface_distance_m[0],
            terms.surface_distance_m[1],
            terms.surface_ahead_m[0],
            terms.surface_ahead_m[1],
            terms.palm_clearance_m[0],
            terms.palm_clearance_m[1],
            terms.hand_clearance_m[0],
            terms.hand_clearance_m[1],
        );
        if let Some(why) = &ranked[0].rejection {
            rejected.push(format!("{name}: {why}"));
        }
    }
    assert!(rejected.is_empty(), "{rejected:#?}");
}
