//! The executor's load check on the real physics: an object too heavy to leave the table is
//! squeezed and the palms rise along it (held apart, feeling its pull), yet the executor ends
//! Failed with a no-load reason, never Done; and the same scene at its own mass is carried and
//! Done. In process, lock-step (`bdg_dataset::trial`): the check is the executor's, the physics
//! the simulator's, and the outcome is judged from the simulator's truth.

use bdg_dataset::trial::{run_trial, TrialOutcome};
use bdg_model::grasp::{analytic_grasp, ObjectGeometry};
use bdg_model::RobotModel;
use bdg_rt::executor::ExecutorConfig;
use bdg_sim::{SceneConfig, SimWorld};
use bdg_tests::repo_root;
use shm_schema::{ExecutorState, ObjectTruth, Zeroable};

/// One scene per kind.
const SCENES: [&str; 5] = [
    "box_yaw_0",
    "ball_centre",
    "bucket",
    "basin",
    "barrel_right",
];

/// Far more than the arms lift with the squeeze's grip: the object stays on the table.
const TOO_HEAVY_KG: f64 = 25.0;

fn trial(scene: SceneConfig) -> TrialOutcome {
    let model = RobotModel::own().expect("own model");
    let config = ExecutorConfig::default();
    let mut truth = ObjectTruth::zeroed();
    SimWorld::new(scene.clone())
        .expect("scene builds")
        .fill_object_truth(&mut truth);
    let geometry = ObjectGeometry::from_object_truth(&truth).expect("an object");
    let goal = analytic_grasp(&model, &geometry, &config.grasp_rules())
        .expect("a grasp")
        .joints_rad;
    run_trial(scene, config, &goal, 1.0, 30.0).expect("the trial runs")
}

#[test]
fn an_object_too_heavy_to_lift_ends_failed_with_no_load_and_a_liftable_one_done() {
    let mut report = Vec::new();
    let mut wrong = Vec::new();
    for name in SCENES {
        let path = repo_root().join(format!("tools/sim/scenes/{name}.toml"));
        let scene = SceneConfig::from_toml_file(&path).expect("scene loads");
        let mut heavy = scene.clone();
        heavy.object.mass_kg = TOO_HEAVY_KG;
        for (label, scene) in [("own mass", scene), ("25 kg", heavy)] {
            let outcome = trial(scene);
            report.push(format!(
                "{name:14} {label:8}: lifted {:.3} m, held {:.2} s; executor {} {}",
                outcome.max_lift_m,
                outcome.held_s,
                outcome.state.name(),
                if outcome.reason.is_some() {
                    outcome.reason.to_string()
                } else {
                    String::new()
                }
            ));
            let done = outcome.state == ExecutorState::Done;
            let failed_no_load =
                outcome.state == ExecutorState::Failed && outcome.reason.code().is_load_failure();
            // Done exactly when the truth says lifted and held; otherwise a load failure.
            let consistent = if outcome.lifted_and_held() {
                done
            } else {
                failed_no_load
            };
            if !consistent || (label == "own mass") != outcome.lifted_and_held() {
                wrong.push(report.last().cloned().unwrap_or_default());
            }
        }
    }
    println!("{}", report.join("\n"));
    assert!(wrong.is_empty(), "wrong outcomes:\n{}", wrong.join("\n"));
}
