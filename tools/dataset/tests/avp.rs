//! avp_teleoperate episodes in, trials out: an episode written here in that layout (2 items,
//! tiny images) imports into a recording whose joints map back to the episode's values
//! (normalised hand → rad → the same normalised values), whose first frame holds the episode's
//! images pixel for pixel, and which `build` reads (its cloud is skipped and counted: 8×6 px
//! hold no object). Missing images, wrong qpos lengths and malformed JSON are one line naming
//! the file and the field.

use std::path::Path;

use bdg_dataset::avp::{import, normalised_from_hand_rad, ImportOptions};
use bdg_dataset::build::build;
use bdg_dataset::manifest::{Manifest, Split};
use bdg_dataset::trial_file::TrialRecording;
use image::{ImageBuffer, Luma, Rgb};
use serde_json::{json, Value};
use shm_schema::{LEFT_ARM, LEFT_HAND, RIGHT_ARM, RIGHT_HAND};

const WIDTH: u32 = 8;
const HEIGHT: u32 = 6;

fn hands(k: usize) -> [[f64; 6]; 2] {
    // Item 1 is more closed than item 0.
    let base = if k == 0 { 0.9 } else { 0.25 };
    [
        [base, base - 0.05, base - 0.1, base - 0.15, 0.5, 1.0],
        [base, 0.0, 0.33, 0.66, 0.75, base],
    ]
}

fn arm(k: usize, side: usize) -> Vec<f64> {
    (0..7)
        .map(|j| 0.1 * j as f64 - 0.3 * side as f64 + 0.01 * k as f64)
        .collect()
}

fn item(k: usize, newer: bool) -> Value {
    let [left, right] = hands(k);
    let (lh, rh) = if newer {
        ("left_ee", "right_ee")
    } else {
        ("left_hand", "right_hand")
    };
    let states = json!({
        "left_arm": {"qpos": arm(k, 0), "qvel": [], "torque": []},
        "right_arm": {"qpos": arm(k, 1)},
        lh: {"qpos": left.to_vec()},
        rh: {"qpos": right.to_vec()},
    });
    json!({
        "idx": k,
        "colors": {"color_0": format!("colors/{k:06}_color_0.png")},
        "depths": {"depth_0": format!("depths/{k:06}_depth.png")},
        "states": states,
        "actions": states,
    })
}

fn colour(k: usize) -> ImageBuffer<Rgb<u8>, Vec<u8>> {
    ImageBuffer::from_fn(WIDTH, HEIGHT, |x, y| {
        Rgb([(x * 30) as u8, (y * 40) as u8, (k * 100) as u8])
    })
}

fn depth(k: usize) -> ImageBuffer<Luma<u16>, Vec<u16>> {
    ImageBuffer::from_fn(WIDTH, HEIGHT, |x, y| {
        Luma([600 + (x * 7 + y * 11) as u16 + k as u16])
    })
}

fn write_episode(dir: &Path, newer: bool) {
    std::fs::create_dir_all(dir.join("colors")).unwrap();
    std::fs::create_dir_all(dir.join("depths")).unwrap();
    for k in 0..2 {
        colour(k)
            .save(dir.join(format!("colors/{k:06}_color_0.png")))
            .unwrap();
        depth(k)
            .save(dir.join(format!("depths/{k:06}_depth.png")))
            .unwrap();
    }
    let data = json!({
        "info": {"version": "1.0.0", "image": {"width": WIDTH, "height": HEIGHT, "fps": 30},
                 "depth": {"width": WIDTH, "height": HEIGHT, "fps": 30}},
        "text": {"goal": "lift the box", "desc": "", "steps": ""},
        "data": [item(0, newer), item(1, newer)],
    });
    std::fs::write(
        dir.join("data.json"),
        serde_json::to_string_pretty(&data).unwrap(),
    )
    .unwrap();
}

fn options() -> ImportOptions {
    ImportOptions {
        object: "crate_box".into(),
        kind: "box".into(),
        split: Split::Train,
        intrinsics: None,
        grasp_idx: None,
    }
}

#[test]
fn an_episode_round_trips_its_joints_and_images() {
    let source = tempfile::tempdir().unwrap();
    write_episode(&source.path().join("episode_0000"), false);
    write_episode(&source.path().join("episode_0001"), true);
    let dataset = tempfile::tempdir().unwrap();
    let report = import(source.path(), dataset.path(), &options()).expect("imports");
    assert_eq!(
        report.trials,
        vec!["crate_box/episode_0000/g0", "crate_box/episode_0001/g0"]
    );
    let manifest = Manifest::load(&Manifest::path_in(dataset.path())).expect("manifest");
    assert_eq!(manifest.trials.len(), 2);
    for trial in &manifest.trials {
        // The more closed hands are item 1, the second robot state.
        assert_eq!(trial.annotation_cycle, Some(2));
        let recording = TrialRecording::open(&dataset.path().join(trial.file.as_ref().unwrap()))
            .expect("reads");
        assert!(!recording.has_executor);
        assert_eq!(recording.cycles.len(), 2);
        for (k, cycle) in recording.cycles.iter().enumerate() {
            let q = cycle.joints_rad.expect("joints");
            assert_eq!(q[LEFT_ARM].to_vec(), arm(k, 0));
            assert_eq!(q[RIGHT_ARM].to_vec(), arm(k, 1));
            for (side, range) in [LEFT_HAND, RIGHT_HAND].into_iter().enumerate() {
                for joint in 0..6 {
                    let back = normalised_from_hand_rad(q[range.start + joint], joint);
                    let given = hands(k)[side][joint];
                    assert!(
                        (back - given).abs() < 1e-12,
                        "item {k} side {side} joint {joint}: {back} vs {given}"
                    );
                }
            }
        }
        // Closed (0) is the upper limit, open (1) is 0 rad.
        let q = recording.cycles[1].joints_rad.unwrap();
        assert_eq!(
            q[RIGHT_HAND.start + 1],
            shm_schema::JOINT_LIMITS[RIGHT_HAND.start + 1].upper_rad
        );
        assert_eq!(q[LEFT_HAND.start + 5], 0.0);
        assert_eq!(trial.grasp.joints_rad, q.to_vec());

        let frame = &recording.first_frame;
        assert_eq!((frame.width, frame.height), (WIDTH, HEIGHT));
        assert_eq!(
            &frame.rgb[..(WIDTH * HEIGHT * 3) as usize],
            colour(0).as_raw().as_slice()
        );
        assert_eq!(
            &frame.depth_mm[..(WIDTH * HEIGHT) as usize],
            depth(0).as_raw().as_slice()
        );
        assert_eq!(frame.intrinsics.fx, 615.0);
        assert_eq!(frame.header.source, shm_schema::source::HARDWARE);
    }
    // Importing the same episodes again is refused before anything is written.
    let error = import(source.path(), dataset.path(), &options()).expect_err("twice");
    assert!(
        error
            .to_string()
            .contains("already has trial crate_box/episode_0000/g0"),
        "{error}"
    );

    // `build` reads the imported trials; 8×6 px hold no object: skipped and counted.
    let out = dataset.path().join("pairs.safetensors");
    let built = build(dataset.path(), &out, false).expect("builds");
    assert_eq!(
        (built.kept, built.pairs, built.skipped.len()),
        (2, 0, 2),
        "{built}"
    );
}

fn import_error(edit: impl Fn(&Path)) -> String {
    let source = tempfile::tempdir().unwrap();
    let episode = source.path().join("episode_0007");
    write_episode(&episode, true);
    edit(&episode);
    let dataset = tempfile::tempdir().unwrap();
    let error = import(&episode, dataset.path(), &options()).expect_err("refused");
    assert!(!Manifest::path_in(dataset.path()).exists(), "nothing added");
    let text = error.to_string();
    assert_eq!(text.lines().count(), 1, "{text}");
    text.replace(&format!("{}/", episode.display()), "")
}

#[test]
fn bad_episodes_are_one_line_naming_the_file_and_the_field() {
    let error =
        import_error(|dir| std::fs::remove_file(dir.join("depths/000000_depth.png")).unwrap());
    assert!(
        error.starts_with("depths/000000_depth.png: cannot read the image"),
        "{error}"
    );

    let error = import_error(|dir| {
        let path = dir.join("data.json");
        let mut data: Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        data["data"][1]["states"]["left_arm"]["qpos"]
            .as_array_mut()
            .unwrap()
            .pop();
        std::fs::write(&path, data.to_string()).unwrap();
    });
    assert_eq!(
        error,
        "data.json: data[1].states.left_arm.qpos has 6 values, expected 7"
    );

    let error = import_error(|dir| {
        let path = dir.join("data.json");
        let mut data: Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        data["data"][0]["states"]["right_ee"]["qpos"][2] = json!(1.5);
        std::fs::write(&path, data.to_string()).unwrap();
    });
    assert_eq!(
        error,
        "data.json: data[0].states.right_ee.qpos[2] is 1.5, outside the normalised 0 … 1 (1 = open)"
    );

    let error = import_error(|dir| std::fs::write(dir.join("data.json"), "{\"data\": [").unwrap());
    assert!(error.starts_with("data.json: is not JSON"), "{error}");

    let error = import_error(|dir| {
        // A colour image where the depth should be: 8-bit, not a depth map.
        colour(0).save(dir.join("depths/000000_depth.png")).unwrap();
    });
    assert!(error.contains("not a 16-bit grey PNG"), "{error}");
}
