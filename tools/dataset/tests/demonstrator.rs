//! The demonstrator on the default 2 kg box: proposals are solved and distinct, the default
//! one lifts and holds (kept), its annotation is the first Lift cycle with the box still down,
//! and the recording the trial writer made holds every cycle and the sparse camera frames. Read
//! back as the builder reads it, the recording gives the same annotation (cycle and joints, bit
//! for bit), and `bdg replay`'s reconstruction reproduces every command: the in-process trial
//! stamps a cycle's inputs and outputs with one instant, which the reader must not shift by one.

use bdg_dataset::annotate::{annotate, MAX_ANNOTATION_LIFT_M};
use bdg_dataset::demonstrator::{demonstrate, propose};
use bdg_dataset::trial::TrialRecording;
use bdg_model::grasp::ObjectGeometry;
use bdg_model::RobotModel;
use bdg_record::reader::Recording;
use bdg_record::recorder::{RecorderOptions, RecordingInfo};
use bdg_record::replay::{reconstruct, replay, ReplayOutcome};
use bdg_record::trial_writer::TrialWriter;
use bdg_rt::executor::{Executor, ExecutorConfig};
use bdg_sim::{SceneConfig, SimWorld};
use shm_schema::{ObjectTruth, ServiceNames, Zeroable};

#[test]
fn the_default_box_is_demonstrated_kept_annotated_and_recorded() {
    let model = RobotModel::own().expect("own model");
    let scene = SceneConfig::default();
    let config = ExecutorConfig::default();
    let mut truth = ObjectTruth::zeroed();
    SimWorld::new(scene.clone())
        .expect("scene builds")
        .fill_object_truth(&mut truth);
    let geometry = ObjectGeometry::from_object_truth(&truth).expect("geometry");
    let (proposals, unreachable) = propose(&model, &geometry, &config.grasp_rules());
    println!(
        "{} proposals: {:?}; unreachable: {:?}",
        proposals.len(),
        proposals.iter().map(|p| &p.variant).collect::<Vec<_>>(),
        unreachable.iter().map(|u| &u.variant).collect::<Vec<_>>()
    );
    assert!(proposals.len() >= 3, "a box has several reachable grasps");
    assert_eq!(proposals[0].variant, "default");

    let dir = std::env::temp_dir().join(format!("bdg-demonstrator-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("trial.mcap");
    let options = RecorderOptions::new(
        ServiceNames::new("bdg-dataset-test").expect("names"),
        path.clone(),
        RecordingInfo {
            scene_toml: toml::to_string(&scene).expect("scene toml"),
            ..RecordingInfo::default()
        },
        model.clone(),
    );
    let mut writer = TrialWriter::create(&options).expect("writer");
    let demonstration = demonstrate(
        &model,
        &scene,
        &config,
        &proposals[0],
        "default_box/p01/g1",
        Some(TrialRecording {
            writer: &mut writer,
            frame_every_cycles: 50,
        }),
    )
    .expect("the trial runs");
    let report = writer.finish().expect("finished");
    let outcome = demonstration.outcome;
    println!("{outcome:?}\n{:?}", demonstration.annotated);
    assert!(outcome.kept(), "{outcome:?}");
    let annotated = demonstration.annotated.expect("annotated");
    assert!(annotated.cycle > 100 && annotated.cycle < outcome.cycles);

    let recording = Recording::open_ours(&path).expect("a complete recording");
    let counts = recording.message_counts();
    let cycles = outcome.cycles;
    assert_eq!(counts["/robot/joint_state"], cycles, "{counts:?}");
    assert_eq!(counts["/executor/status"], cycles, "{counts:?}");
    assert_eq!(counts["/sim/object_truth"], cycles, "{counts:?}");
    assert_eq!(counts["/grasp/grasp_set"], 1, "{counts:?}");
    assert_eq!(counts["/camera/rgb"], 1 + (cycles - 1) / 50, "{counts:?}");
    assert_eq!(counts["/camera/depth"], counts["/camera/rgb"]);
    assert!(report.file_bytes > 0);

    // The annotation against the recorded statuses and truth: Lift entered there, box down.
    let mut messages = recording
        .collect(&["/executor/status", "/sim/object_truth"])
        .expect("messages");
    let statuses = messages.remove("/executor/status").expect("statuses");
    let truths = messages.remove("/sim/object_truth").expect("truth");
    let state_at = |cycle: u64| {
        statuses
            .iter()
            .map(|m| serde_json::from_slice::<serde_json::Value>(&m.data).expect("json"))
            .find(|v| v["cycle"] == cycle)
            .map(|v| v["state_name"].as_str().unwrap_or_default().to_string())
    };
    assert_eq!(state_at(annotated.cycle).as_deref(), Some("Lift"));
    assert_ne!(state_at(annotated.cycle - 1).as_deref(), Some("Lift"));
    let lift_at = |cycle: u64| {
        truths
            .iter()
            .map(|m| serde_json::from_slice::<serde_json::Value>(&m.data).expect("json"))
            .find(|v| v["header"]["seq"] == cycle)
            .and_then(|v| v["object_in_torso"]["translation_m"][2].as_f64())
            .expect("truth of the cycle")
    };
    let start_z = lift_at(1);
    assert!(lift_at(annotated.cycle) - start_z < MAX_ANNOTATION_LIFT_M);

    // The builder's reading: the same cycle, the same measured joints.
    let read = bdg_dataset::trial_file::TrialRecording::open(&path).expect("the builder reads it");
    let rebuilt = annotate("default_box/p01/g1", &read.cycles, None).expect("annotated from file");
    assert_eq!(rebuilt.cycle, annotated.cycle);
    assert_eq!(rebuilt.joints_rad, annotated.joints_rad);

    // The replay: every recorded command reproduced by the executor on the recorded inputs.
    let input = reconstruct(&recording).expect("reconstructed");
    let executor = Executor::new(&model, config).expect("executor");
    match replay(&input, executor) {
        ReplayOutcome::Identical { commands, cycles } => {
            assert_eq!(cycles, outcome.cycles);
            assert!(commands > 100, "{commands} commands");
        }
        other => panic!("the in-process recording does not replay: {other:?}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}
