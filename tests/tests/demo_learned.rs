//! `bdg demo` without `--scripted`: the learned pipeline grasps the box from the camera across
//! real processes in lock-step — bdg-sim renders the frame, perception segments it,
//! bdg-inference samples and ranks candidates and publishes the GraspSet, bdg-rt runs the best
//! one; the launcher only judges. Both shapes of the stack: perception and inference as two
//! processes (the shipped configuration) and as one (`[launch] inference_with_perception`).
//! A missing model stops the demo before any process starts.
//!
//! The model is a random-weight checkpoint written by the test, not the trained one: a tiny
//! network whose joint normalisation is centred, 0.01 rad wide, on the analytic grasp of the
//! default box (`bdg_tests::inference::write_random_checkpoint`), so its samples land next to
//! a grasp the executor can run and the whole loop is tested without depending on training.

use std::path::Path;
use std::sync::Mutex;
use std::time::Duration;

use bdg_tests::inference::{scripted_goal_of_default_scene, write_random_checkpoint};
use bdg_tests::{repo_root, run_bdg, unique_prefix};

/// The demos pin processes to the same cores: run them one at a time.
static ONE_DEMO_AT_A_TIME: Mutex<()> = Mutex::new(());

fn learned_demo(tag: &str, config: &Path, model: &Path) -> bdg_tests::BdgRun {
    let _guard = ONE_DEMO_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    let prefix = unique_prefix(tag);
    let config = config.display().to_string();
    let model = model.display().to_string();
    run_bdg(
        &[
            "demo",
            "--lock-step",
            "--prefix",
            &prefix,
            "--config",
            &config,
            "--model",
            &model,
            "--sampler",
            "ddim-10",
        ],
        Duration::from_secs(300),
    )
}

fn result_line(stdout: &str) -> &str {
    stdout
        .lines()
        .rev()
        .find(|line| line.contains("SUCCESS") || line.contains("FAILURE"))
        .unwrap_or("")
}

/// The grasp came from bdg-inference's set for a camera cloud, the executor ran one of its
/// candidates, and the box was lifted and held.
fn assert_grasped_from_the_camera(run: &bdg_tests::BdgRun) {
    let stdout = &run.stdout;
    let line = stdout
        .lines()
        .find(|line| line.contains("perception sees the object"))
        .unwrap_or_else(|| panic!("no cloud reported:\n{stdout}"));
    assert!(line.contains("(Some(Valid))"), "{line}");
    let goal = stdout
        .lines()
        .find(|line| {
            line.contains("goal from bdg-inference at state ") && line.contains(": grasp set")
        })
        .unwrap_or_else(|| panic!("no grasp set from bdg-inference:\n{stdout}"));
    assert!(!goal.contains(" 0 flagged valid"), "{goal}");
    assert!(
        stdout.contains("the executor runs candidate"),
        "the executor did not take a candidate:\n{stdout}"
    );
    let result = result_line(stdout);
    assert_eq!(run.code, Some(0), "{result}");
    assert!(result.contains("SUCCESS"), "{result}");
}

#[test]
fn the_learned_pipeline_grasps_the_box_from_the_camera_in_lock_step() {
    let dir = tempfile::tempdir().expect("tempdir");
    let model = write_random_checkpoint(dir.path(), "centred", &scripted_goal_of_default_scene());
    let run = learned_demo("learned", &repo_root().join("config/bdg.toml"), &model);
    assert!(
        run.stdout
            .contains("starting bdg-sim, bdg-rt, bdg-perception and bdg-inference"),
        "{}",
        run.stdout
    );
    assert_grasped_from_the_camera(&run);
}

#[test]
fn the_one_process_shape_runs_perception_inside_bdg_inference_and_grasps() {
    let dir = tempfile::tempdir().expect("tempdir");
    let model = write_random_checkpoint(dir.path(), "centred", &scripted_goal_of_default_scene());
    let shipped =
        std::fs::read_to_string(repo_root().join("config/bdg.toml")).expect("shipped config");
    assert!(shipped.contains("inference_with_perception = false"));
    let one_process = dir.path().join("one-process.toml");
    std::fs::write(
        &one_process,
        shipped.replace(
            "inference_with_perception = false",
            "inference_with_perception = true",
        ),
    )
    .expect("write config");
    let run = learned_demo("one-process", &one_process, &model);
    assert!(
        run.stdout
            .contains("starting bdg-sim, bdg-rt and bdg-inference"),
        "{}",
        run.stdout
    );
    assert!(run.stdout.contains("perception runs inside bdg-inference"));
    assert_grasped_from_the_camera(&run);
}

#[test]
fn a_missing_model_stops_the_demo_before_any_process_starts() {
    let run = run_bdg(
        &[
            "demo",
            "--lock-step",
            "--model",
            "/nonexistent/cpu.safetensors",
        ],
        Duration::from_secs(30),
    );
    assert_eq!(run.code, Some(2));
    assert!(!run.stdout.contains("starting"), "{}", run.stdout);
    let error = run.stderr.trim();
    assert_eq!(error.lines().count(), 1, "{error}");
    assert!(
        error.contains("/nonexistent/cpu.json") && error.contains("--scripted"),
        "{error}"
    );
}
