//! `bdg-inference` as a real process, the test standing in for perception (clouds, or camera
//! frames for `--perception`) and for an executor that is Idle and refuses every set
//! (`bdg_tests::inference::InferencePeer`): what cannot be grasped is answered with a set
//! flagged invalid and its reason; a usable cloud with a ranked set the executor would take;
//! nothing is served to a busy or absent executor; a `kill -9`ed process is replaced and the
//! new one serves the next cloud; the one-process shape publishes the cloud and a set.
//!
//! The models are random-weight checkpoints written by the test, not the trained model
//! (`write_random_checkpoint`: a tiny network centred on the analytic grasp of the box); the
//! baseline without DDPM (`--synthesis analytic`) runs with no model at all.

use std::time::Duration;

use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use bdg_model::{arm_q, RobotModel};
use bdg_perception::synthetic::{Shape, SyntheticScene};
use bdg_tests::inference::{write_random_checkpoint, InferencePeer};
use nalgebra::Vector3;
use shm_schema::{
    grasp_flags, source, validate_goal, validate_grasp_set, CloudStatus, ExecutorState,
    GraspSetReason, Side, DOF, JOINT_LIMITS,
};

const WAIT: Duration = Duration::from_secs(60);

/// The 30 × 40 × 25 cm box on the table 0.45 m ahead (also the synthetic camera's box).
fn box_goal() -> [f64; DOF] {
    let geometry =
        ObjectGeometry::upright_box(Vector3::new(0.45, 0.0, 0.125), [0.30, 0.40, 0.25], 0.0)
            .expect("box");
    let model = RobotModel::own().expect("robot");
    analytic_grasp(&model, &geometry, &GraspRules::default())
        .expect("graspable")
        .joints_rad
}

/// Its top and the two faces along the torso's y, every 2 cm.
fn box_cloud() -> Vec<[f32; 3]> {
    let mut points = Vec::new();
    for i in 0..=15 {
        for j in 0..=20 {
            let (x, y) = (0.30 + 0.02 * i as f32, -0.20 + 0.02 * j as f32);
            points.push([x, y, 0.25]);
            if j == 0 || j == 20 {
                for k in 0..12 {
                    points.push([x, y, 0.02 * k as f32]);
                }
            }
        }
    }
    points
}

fn checkpoint(dir: &tempfile::TempDir) -> String {
    write_random_checkpoint(dir.path(), "centred", &box_goal())
        .display()
        .to_string()
}

fn start(tag: &str, model: &str, extra: &[&str]) -> InferencePeer {
    let mut args = vec!["--model", model, "--sampler", "ddim-5", "--candidates", "8"];
    args.extend_from_slice(extra);
    let mut peer = InferencePeer::start(tag, &args);
    peer.wait_until_connected(WAIT);
    peer
}

#[test]
fn clouds_that_cannot_be_grasped_get_invalid_sets_with_their_reason_and_a_good_one_a_ranked_set() {
    bdg_tests::require_release("this test");
    let dir = tempfile::tempdir().expect("tempdir");
    let mut peer = start("reasons", &checkpoint(&dir), &[]);

    let flagged = peer.send_cloud(CloudStatus::NoObject, &box_cloud());
    let set = peer.wait_set_for(flagged, WAIT);
    assert_eq!(set.flagged(), Some(GraspSetReason::CloudFlagged));
    assert_eq!((set.count, set.header.source), (0, source::INFERENCE));

    let small = peer.send_cloud(CloudStatus::Valid, &box_cloud()[..40]);
    let set = peer.wait_set_for(small, WAIT);
    assert_eq!(set.flagged(), Some(GraspSetReason::CloudTooSmall));
    assert_eq!(set.count, 0);

    let empty = peer.send_cloud(CloudStatus::Valid, &[]);
    let set = peer.wait_set_for(empty, WAIT);
    assert_eq!(set.flagged(), Some(GraspSetReason::CloudTooSmall));

    let mut nan = box_cloud();
    nan[5][0] = f32::NAN;
    let nan = peer.send_cloud(CloudStatus::Valid, &nan);
    assert_eq!(
        peer.wait_set_for(nan, WAIT).flagged(),
        Some(GraspSetReason::CloudNonFinite)
    );

    let good = peer.send_cloud(CloudStatus::Valid, &box_cloud());
    let set = peer.wait_set_for(good, WAIT);
    assert_eq!(set.flagged(), None, "{}", peer.log_text());
    assert!(set.count >= 1 && set.count <= 8, "{}", set.count);
    let ranked = validate_grasp_set(&set).expect("the executor would take it");
    assert_eq!(ranked.best_first()[0], 0, "best first");
    for candidate in &set.candidates[..set.count as usize] {
        assert!(validate_goal(&candidate.joints_rad).is_ok());
    }
    assert_ne!(set.candidates[0].flags & grasp_flags::VALID, 0);
    // One set per cloud, each flagged as the executor sees it.
    assert_eq!(peer.sets().len(), 5);
    for set in peer.sets() {
        let refused = validate_grasp_set(set).is_err();
        assert_eq!(refused, set.flagged().is_some(), "{set:?}");
    }
    let log = peer.log_text();
    assert!(log.contains("fewer than the 128"), "{log}");
}

#[test]
fn a_model_that_does_not_load_is_answered_with_invalid_sets_not_a_crash() {
    bdg_tests::require_release("this test");
    let mut peer = start("no-model", "/nonexistent/model.safetensors", &[]);
    let seq = peer.send_cloud(CloudStatus::Valid, &box_cloud());
    let set = peer.wait_set_for(seq, WAIT);
    assert_eq!(set.flagged(), Some(GraspSetReason::ModelUnavailable));
    assert_eq!(set.count, 0);
    let log = peer.log_text();
    assert!(log.contains("/nonexistent/model.json"), "{log}");
}

#[test]
fn nothing_is_served_while_the_executor_is_busy_and_the_next_cloud_once_it_is_idle() {
    bdg_tests::require_release("this test");
    let dir = tempfile::tempdir().expect("tempdir");
    let mut peer = start("busy", &checkpoint(&dir), &[]);
    peer.set_executor_state(ExecutorState::Approach);
    peer.pump_for(Duration::from_millis(100));
    let while_busy = peer.send_cloud(CloudStatus::Valid, &box_cloud());
    peer.pump_for(Duration::from_secs(2));
    assert!(peer.sets().is_empty(), "served a busy executor");
    peer.set_executor_state(ExecutorState::Idle);
    peer.pump_for(Duration::from_millis(100));
    let next = peer.send_cloud(CloudStatus::Valid, &box_cloud());
    let set = peer.wait_set_for(next, WAIT);
    assert!(set.cloud_seq > while_busy);
    assert_eq!(peer.sets().len(), 1);
}

#[test]
fn a_killed_bdg_inference_is_replaced_and_the_new_one_serves_the_next_cloud() {
    bdg_tests::require_release("this test");
    let dir = tempfile::tempdir().expect("tempdir");
    let mut peer = start("restart", &checkpoint(&dir), &[]);
    let first = peer.send_cloud(CloudStatus::Valid, &box_cloud());
    let set = peer.wait_set_for(first, WAIT);
    assert_eq!(set.header.seq, 1);

    peer.kill();
    peer.restart();
    peer.wait_until_connected(WAIT);
    let second = peer.send_cloud(CloudStatus::Valid, &box_cloud());
    let set = peer.wait_set_for(second, WAIT);
    // A new process: its own numbering, from 1, answering the cloud sent after it started.
    assert_eq!((set.header.seq, set.cloud_seq), (1, second));
    assert_eq!(set.flagged(), None);
}

#[test]
fn the_one_process_shape_publishes_the_cloud_on_its_service_and_a_grasp_set_for_it() {
    bdg_tests::require_release("this test");
    let dir = tempfile::tempdir().expect("tempdir");
    let mut peer = start("one-process", &checkpoint(&dir), &["--perception"]);
    let scene = SyntheticScene::head_camera(Some(Shape::Box {
        size_m: [0.30, 0.40, 0.25],
    }));
    let (mut frame, _) = scene.render_boxed();
    let frame_seq = peer.send_frame(&mut frame);
    let deadline = std::time::Instant::now() + WAIT;
    while peer.clouds().is_empty() {
        assert!(std::time::Instant::now() < deadline, "{}", peer.log_text());
        peer.pump_for(Duration::from_millis(10));
    }
    let cloud = peer.clouds()[0];
    assert_eq!(cloud.source, source::PERCEPTION);
    let set = peer.wait_set_for(cloud.seq, WAIT);
    assert_eq!(set.header.source, source::INFERENCE);
    assert!(
        matches!(
            set.flagged(),
            None | Some(GraspSetReason::NoFeasibleCandidate)
        ),
        "the cloud of frame {frame_seq} was usable: {:?}\n{}",
        set.flagged(),
        peer.log_text()
    );
    assert!(set.count >= 1);
}

#[test]
fn the_analytic_baseline_serves_one_open_symmetric_grasp_without_a_model_and_flags_bad_clouds() {
    bdg_tests::require_release("this test");
    // A checkpoint that does not exist: the baseline must not try to load it.
    let args = [
        "--synthesis",
        "analytic",
        "--model",
        "/nonexistent/model.safetensors",
    ];
    let mut peer = InferencePeer::start("analytic", &args);
    peer.wait_until_connected(WAIT);

    let cloud = box_cloud();
    let good = peer.send_cloud(CloudStatus::Valid, &cloud);
    let set = peer.wait_set_for(good, WAIT);
    assert_eq!(set.flagged(), None, "{}", peer.log_text());
    assert_eq!(
        (set.count, set.cloud_seq, set.header.source),
        (1, good, source::INFERENCE)
    );
    validate_grasp_set(&set).expect("the executor would take it");
    let goal = set.candidates[0].joints_rad;
    for side in Side::BOTH {
        for index in side.hand() {
            assert_eq!(
                goal[index], JOINT_LIMITS[index].lower_rad,
                "hand joint {index} open"
            );
        }
    }
    let model = RobotModel::own().expect("robot");
    let [left, right] = Side::BOTH.map(|side| {
        model
            .arm(side)
            .palm_pose(&arm_q(side, &goal))
            .translation
            .vector
    });
    let centroid = cloud
        .iter()
        .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .sum::<Vector3<f64>>()
        / cloud.len() as f64;
    let middle = (left + right) / 2.0;
    assert!(
        (middle.xy() - centroid.xy()).norm() < 0.01 && (left.z - right.z).abs() < 0.005,
        "palms {left:?} and {right:?} are not symmetric about the centroid {centroid:?}"
    );

    let small = peer.send_cloud(CloudStatus::Valid, &cloud[..40]);
    assert_eq!(
        peer.wait_set_for(small, WAIT).flagged(),
        Some(GraspSetReason::CloudTooSmall)
    );
    let mut nan = cloud.clone();
    nan[5][2] = f32::NAN;
    let nan = peer.send_cloud(CloudStatus::Valid, &nan);
    let set = peer.wait_set_for(nan, WAIT);
    assert_eq!(set.flagged(), Some(GraspSetReason::CloudNonFinite));
    assert_eq!(set.count, 0);
    let log = peer.log_text();
    assert!(log.contains("synthesis analytic"), "{log}");
    assert!(!log.contains("ModelUnavailable"), "{log}");
}
