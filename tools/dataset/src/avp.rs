//! Unitree avp_teleoperate / xr_teleoperate episodes → trials of the dataset's one format (an
//! MCAP recording written by `bdg_record`'s own writer, and a manifest entry), so `build` and
//! `show` read them like generated trials.
//!
//! Episode layout: `episode_NNNN/` with `colors/`, `depths/` and `data.json` holding `info`,
//! `text` and `data`, a list of items with `idx`, `colors` / `depths` (image paths relative
//! to the episode, e.g. `{"color_0": "colors/000000_color_0.jpg"}`), and `states` per part:
//! `left_arm` / `right_arm` `qpos` (7 each, the H1-2 arm joints in our order: shoulder pitch,
//! roll, yaw, elbow, wrist roll, pitch, yaw) and the hands as `left_hand` / `right_hand` (older
//! files) or `left_ee` / `right_ee` (newer), `qpos` 6 each. `actions` are not imported: the
//! pair is the measured grasp.
//!
//! Hands: the Inspire values are normalised, 1 = open, 0 = closed, in the Inspire's own order
//! `[little, ring, middle, index, thumb bend, thumb rotation]`, which is our hand layout
//! (`shm_schema::layout::hand`), index for index. Each maps linearly to radians of the URDF
//! joint the actuator drives: 1 → 0 rad (open), 0 → that joint's upper limit
//! (`shm_schema::JOINT_LIMITS`, from the RH56DFTP in `h1_2_bimanual.urdf`):
//! `q = (1 − v) · upper`, and back `v = 1 − q / upper`.
//!
//! The recording holds one robot state per item (stamped `idx / fps`; velocities and efforts
//! are not in the episode and are written as NaN) and the first item's camera frame: colour
//! (JPEG/PNG) and depth (16-bit PNG, mm), with the intrinsics given (default: the simulator's
//! D435i, 615 px, centred at 640×480; the episode has none) and the camera pose from FK of the
//! head's `camera_link`. Teleoperation has no executor and no ground truth: the manifest's
//! `annotation_cycle` says which item is the grasp (default: the first item with the hands most
//! closed), the outcome is `success: true` (an episode is a kept demonstration) with lift and
//! hold time null.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bdg_model::RobotModel;
use bdg_record::recorder::{RecorderOptions, RecordingInfo};
use bdg_record::trial_writer::TrialWriter;
use nalgebra::{Isometry3, Translation3};
use serde_json::Value;
use shm_schema::{
    Header, Intrinsics, JointState, Pose, ServiceNames, DOF, HAND_DOF, IMAGE_HEIGHT, IMAGE_WIDTH,
    LEFT_ARM, LEFT_HAND, RIGHT_ARM, RIGHT_HAND,
};

use crate::error::DatasetError;
use crate::manifest::{GraspSpec, Manifest, Outcome, Split, Trial};
use crate::trial_file::CAMERA_SOURCE_KEY;

/// The data file of an episode.
pub const DATA_FILE: &str = "data.json";
/// Frames per second when `info` gives none.
pub const DEFAULT_FPS: f64 = 30.0;

/// How to import.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    /// The object the episodes handle.
    pub object: String,
    /// Its kind.
    pub kind: String,
    /// Its split.
    pub split: Split,
    /// Camera intrinsics (None: the simulator's head camera).
    pub intrinsics: Option<Intrinsics>,
    /// Which item (its `idx`) is the grasp, for every episode (None: the most closed hands).
    pub grasp_idx: Option<u64>,
}

/// What an import did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ImportReport {
    /// Trial ids added to the manifest.
    pub trials: Vec<String>,
}

/// The hand map `q = (1 − v) · upper` and back, kept in `shm_schema` (the hand bridge uses the
/// same rule for the register values).
pub use shm_schema::{hand_rad_from_normalised, normalised_from_hand_rad};

/// One item of an episode, read.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeItem {
    /// `idx`.
    pub idx: u64,
    /// Measured joints, 26-DoF layout, rad.
    pub joints_rad: [f64; DOF],
    /// Hand values as recorded (left 6, right 6), for choosing the grasp.
    pub hands_normalised: [f64; 2 * HAND_DOF],
    /// The first colour image's path, relative to the episode.
    pub color: Option<String>,
    /// The first depth image's path.
    pub depth: Option<String>,
}

/// An episode's `data.json`, read and checked.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    /// The episode's folder.
    pub dir: PathBuf,
    /// Frames per second.
    pub fps: f64,
    /// Items in order.
    pub items: Vec<EpisodeItem>,
}

fn numbers(value: &Value, field: &str, expected: usize) -> Result<Vec<f64>, String> {
    let list = value
        .as_array()
        .ok_or_else(|| format!("{field} is not a list"))?;
    if list.len() != expected {
        return Err(format!(
            "{field} has {} values, expected {expected}",
            list.len()
        ));
    }
    list.iter()
        .enumerate()
        .map(|(k, item)| {
            item.as_f64()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("{field}[{k}] is {item}, not a finite number"))
        })
        .collect()
}

fn part<'v>(states: &'v Value, names: &[&str], at: &str) -> Result<(&'v Value, String), String> {
    for name in names {
        if let Some(part) = states.get(*name) {
            let field = format!("{at}.{name}.qpos");
            let qpos = part
                .get("qpos")
                .ok_or_else(|| format!("{field} is missing"))?;
            return Ok((qpos, field));
        }
    }
    Err(format!("{at}.{} is missing", names.join(" (or ")) + if names.len() > 1 { ")" } else { "" })
}

fn first_path(item: &Value, key: &str, at: &str) -> Result<Option<String>, String> {
    let Some(map) = item.get(key) else {
        return Ok(None);
    };
    if map.is_null() {
        return Ok(None);
    }
    let map = map
        .as_object()
        .ok_or_else(|| format!("{at}.{key} is not an object of image paths"))?;
    // The first camera by name: color_0 before color_1.
    let mut keys: Vec<&String> = map.keys().collect();
    keys.sort();
    match keys.first() {
        None => Ok(None),
        Some(name) => map[*name]
            .as_str()
            .map(|path| Some(path.to_string()))
            .ok_or_else(|| format!("{at}.{key}.{name} is not a path")),
    }
}

fn read_item(item: &Value, k: usize) -> Result<EpisodeItem, String> {
    let at = format!("data[{k}]");
    let idx = item
        .get("idx")
        .and_then(Value::as_u64)
        .ok_or_else(|| format!("{at}.idx is missing or not an unsigned integer"))?;
    let states = item
        .get("states")
        .ok_or_else(|| format!("{at}.states is missing"))?;
    let at_states = format!("{at}.states");
    let mut joints_rad = [0.0; DOF];
    let mut hands_normalised = [0.0; 2 * HAND_DOF];
    for (names, range) in [
        (&["left_arm"][..], LEFT_ARM),
        (&["right_arm"][..], RIGHT_ARM),
    ] {
        let (qpos, field) = part(states, names, &at_states)?;
        let values = numbers(qpos, &field, range.len())?;
        joints_rad[range].copy_from_slice(&values);
    }
    for (side, (names, range)) in [
        (&["left_ee", "left_hand"][..], LEFT_HAND),
        (&["right_ee", "right_hand"][..], RIGHT_HAND),
    ]
    .into_iter()
    .enumerate()
    {
        let (qpos, field) = part(states, names, &at_states)?;
        let values = numbers(qpos, &field, HAND_DOF)?;
        for (joint, &value) in values.iter().enumerate() {
            if !(0.0..=1.0).contains(&value) {
                return Err(format!(
                    "{field}[{joint}] is {value}, outside the normalised 0 … 1 (1 = open)"
                ));
            }
            joints_rad[range.start + joint] = hand_rad_from_normalised(value, joint);
            hands_normalised[side * HAND_DOF + joint] = value;
        }
    }
    Ok(EpisodeItem {
        idx,
        joints_rad,
        hands_normalised,
        color: first_path(item, "colors", &at)?,
        depth: first_path(item, "depths", &at)?,
    })
}

impl Episode {
    /// Read `dir/data.json`.
    pub fn load(dir: &Path) -> Result<Self, DatasetError> {
        let path = dir.join(DATA_FILE);
        let name = path.display().to_string();
        let text = std::fs::read_to_string(&path)
            .map_err(|error| DatasetError::at(&name, format!("cannot read it: {error}")))?;
        let value: Value = serde_json::from_str(&text)
            .map_err(|error| DatasetError::at(&name, format!("is not JSON: {error}")))?;
        let bad = |what: String| DatasetError::at(&name, what);
        let fps = ["/info/image/fps", "/info/fps"]
            .iter()
            .find_map(|pointer| value.pointer(pointer).and_then(Value::as_f64))
            .unwrap_or(DEFAULT_FPS);
        if !(fps.is_finite() && fps > 0.0) {
            return Err(bad(format!("info fps {fps} is not a positive number")));
        }
        let data = value
            .get("data")
            .ok_or_else(|| bad("data is missing".into()))?
            .as_array()
            .ok_or_else(|| bad("data is not a list".into()))?;
        if data.is_empty() {
            return Err(bad("data has no items".into()));
        }
        let items = data
            .iter()
            .enumerate()
            .map(|(k, item)| read_item(item, k))
            .collect::<Result<Vec<_>, String>>()
            .map_err(bad)?;
        Ok(Episode {
            dir: dir.to_path_buf(),
            fps,
            items,
        })
    }

    /// The item that is the grasp: `idx` if given, else the first with the hands most closed.
    pub fn grasp_item(&self, idx: Option<u64>) -> Result<&EpisodeItem, DatasetError> {
        match idx {
            Some(idx) => self.items.iter().find(|i| i.idx == idx).ok_or_else(|| {
                DatasetError::at(
                    self.dir.join(DATA_FILE).display(),
                    format!("has no item with idx {idx} (the grasp item asked for)"),
                )
            }),
            None => {
                let openness = |item: &EpisodeItem| item.hands_normalised.iter().sum::<f64>();
                let mut best = &self.items[0];
                for item in &self.items[1..] {
                    if openness(item) < openness(best) {
                        best = item;
                    }
                }
                Ok(best)
            }
        }
    }
}

/// Read the first item's colour and depth into a frame.
fn first_frame(
    episode: &Episode,
    model: &RobotModel,
    intrinsics: Intrinsics,
    stamp_ns: u64,
) -> Result<Box<shm_schema::RgbdFrame>, DatasetError> {
    let item = &episode.items[0];
    let data = episode.dir.join(DATA_FILE).display().to_string();
    let color = item
        .color
        .as_ref()
        .ok_or_else(|| DatasetError::at(&data, "data[0].colors has no image: no first frame"))?;
    let depth = item
        .depth
        .as_ref()
        .ok_or_else(|| DatasetError::at(&data, "data[0].depths has no image: no first frame"))?;
    let color_path = episode.dir.join(color);
    let depth_path = episode.dir.join(depth);
    let open = |path: &Path| {
        image::open(path).map_err(|error| {
            DatasetError::at(path.display(), format!("cannot read the image: {error}"))
        })
    };
    let rgb = open(&color_path)?.to_rgb8();
    let depth_image = match open(&depth_path)? {
        image::DynamicImage::ImageLuma16(depth) => depth,
        other => {
            return Err(DatasetError::at(
                depth_path.display(),
                format!(
                    "is {:?}, not a 16-bit grey PNG (depth in mm)",
                    other.color()
                ),
            ))
        }
    };
    let (width, height) = rgb.dimensions();
    if width as usize > IMAGE_WIDTH || height as usize > IMAGE_HEIGHT {
        return Err(DatasetError::at(
            color_path.display(),
            format!("is {width}×{height}, larger than the frame's {IMAGE_WIDTH}×{IMAGE_HEIGHT}"),
        ));
    }
    if depth_image.dimensions() != (width, height) {
        let (dw, dh) = depth_image.dimensions();
        return Err(DatasetError::at(
            depth_path.display(),
            format!("is {dw}×{dh}, not the colour image's {width}×{height}"),
        ));
    }
    let poses = model.all_link_poses(&RobotModel::joint_map_26(&item.joints_rad));
    let camera_link = poses.get("camera_link").ok_or_else(|| {
        DatasetError::at(&data, "the robot model has no camera_link: no camera pose")
    })?;
    let optical = camera_link
        * Isometry3::from_parts(Translation3::identity(), bdg_sim::camera::optical_in_link());
    let q = optical.rotation.quaternion();
    let mut frame = bdg_perception::synthetic::zeroed_frame();
    frame.header = Header {
        seq: 1,
        stamp_ns,
        source: shm_schema::source::HARDWARE,
        reserved: 0,
    };
    frame.frame_index = 1;
    frame.width = width;
    frame.height = height;
    frame.intrinsics = intrinsics;
    let t = optical.translation.vector;
    frame.camera_in_torso = Pose {
        translation_m: [t.x, t.y, t.z],
        rotation_xyzw: [q.i, q.j, q.k, q.w],
    };
    let pixels = (width * height) as usize;
    frame.rgb[..pixels * 3].copy_from_slice(rgb.as_raw());
    frame.depth_mm[..pixels].copy_from_slice(depth_image.as_raw());
    Ok(frame)
}

/// Import one episode as a trial: writes `dataset/trials/<object>_<episode>.mcap` and returns
/// the manifest entry (not yet added).
pub fn import_episode(
    episode_dir: &Path,
    dataset: &Path,
    options: &ImportOptions,
    model: &RobotModel,
) -> Result<Trial, DatasetError> {
    let episode = Episode::load(episode_dir)?;
    let episode_name = episode_dir
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "episode".into());
    let grasp = episode.grasp_item(options.grasp_idx)?;
    let grasp_cycle = episode
        .items
        .iter()
        .position(|item| item.idx == grasp.idx)
        .map_or(1, |k| k as u64 + 1);
    let period_ns = (1e9 / episode.fps).round() as u64;
    // Stamps from 1 s: 0 reads as "no stamp" to some readers.
    let stamp = |k: usize| 1_000_000_000 + k as u64 * period_ns;
    let intrinsics = options
        .intrinsics
        .unwrap_or_else(|| bdg_sim::CameraConfig::default().intrinsics());
    let frame = first_frame(&episode, model, intrinsics, stamp(0))?;

    let relative = format!("trials/{}_{episode_name}.mcap", options.object);
    let out = dataset.join(&relative);
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent).map_err(|error| {
            DatasetError::at(parent.display(), format!("cannot create it: {error}"))
        })?;
    }
    let mut extra = BTreeMap::new();
    extra.insert(
        CAMERA_SOURCE_KEY.to_string(),
        shm_schema::source::HARDWARE.to_string(),
    );
    extra.insert(
        "imported_from".to_string(),
        episode_dir.display().to_string(),
    );
    let info = RecordingInfo {
        prefix: "avp-import".to_string(),
        extra,
        ..RecordingInfo::default()
    };
    let names = ServiceNames::new(&info.prefix)
        .map_err(|error| DatasetError::at(out.display(), error.to_string()))?;
    let mut writer = TrialWriter::create(&RecorderOptions::new(
        names,
        out.clone(),
        info,
        model.clone(),
    ))?;
    for (k, item) in episode.items.iter().enumerate() {
        let state = JointState {
            header: Header {
                seq: k as u64 + 1,
                stamp_ns: stamp(k),
                source: shm_schema::source::HARDWARE,
                reserved: 0,
            },
            position_rad: item.joints_rad,
            velocity_rad_s: [f64::NAN; DOF],
            effort_nm: [f64::NAN; DOF],
        };
        writer.joint_state(&state)?;
        if k == 0 {
            writer.frame(&frame)?;
        }
    }
    writer.finish()?;

    Ok(Trial {
        id: trial_id(&options.object, &episode_name),
        object: options.object.clone(),
        split: options.split,
        kind: options.kind.clone(),
        placement: None,
        grasp: GraspSpec {
            variant: "teleoperation".to_string(),
            joints_rad: grasp.joints_rad.to_vec(),
        },
        outcome: Outcome {
            success: true,
            max_lift_m: None,
            held_s: None,
            executor_state: "none (teleoperation)".to_string(),
            reason: format!("avp_teleoperate episode {episode_name}, imported, not judged"),
        },
        file: Some(relative),
        annotation_cycle: Some(grasp_cycle),
    })
}

/// The id of the trial an episode becomes.
pub fn trial_id(object: &str, episode_name: &str) -> String {
    format!("{object}/{episode_name}/g0")
}

/// The episodes under `source`: `source` itself if it holds a `data.json`, else its
/// `episode_*` folders in name order.
pub fn episode_dirs(source: &Path) -> Result<Vec<PathBuf>, DatasetError> {
    if source.join(DATA_FILE).is_file() {
        return Ok(vec![source.to_path_buf()]);
    }
    let entries = std::fs::read_dir(source)
        .map_err(|error| DatasetError::at(source.display(), format!("cannot list it: {error}")))?;
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|entry| entry.path())
        .filter(|path| {
            path.is_dir()
                && path
                    .file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("episode_"))
        })
        .collect();
    dirs.sort();
    if dirs.is_empty() {
        return Err(DatasetError::at(
            source.display(),
            format!("has no {DATA_FILE} and no episode_* folders"),
        ));
    }
    Ok(dirs)
}

/// Import every episode under `source` into the dataset folder `dataset` (its manifest is
/// created, or appended to and saved atomically once all episodes are written).
pub fn import(
    source: &Path,
    dataset: &Path,
    options: &ImportOptions,
) -> Result<ImportReport, DatasetError> {
    let model =
        RobotModel::own().map_err(|error| DatasetError::at("robot model", error.to_string()))?;
    let manifest_path = Manifest::path_in(dataset);
    std::fs::create_dir_all(dataset).map_err(|error| {
        DatasetError::at(dataset.display(), format!("cannot create it: {error}"))
    })?;
    let mut manifest = if manifest_path.exists() {
        Manifest::load(&manifest_path)?
    } else {
        Manifest::new(0, "", "avp_teleoperate import (bdg dataset import-avp)")
    };
    let mut report = ImportReport { trials: Vec::new() };
    for dir in episode_dirs(source)? {
        let episode_name = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let id = trial_id(&options.object, &episode_name);
        if manifest.trials.iter().any(|trial| trial.id == id) {
            return Err(DatasetError::at(
                manifest_path.display(),
                format!(
                    "already has trial {id}: {} was imported before",
                    dir.display()
                ),
            ));
        }
        let trial = import_episode(&dir, dataset, options, &model)?;
        report.trials.push(trial.id.clone());
        manifest.trials.push(trial);
    }
    manifest.save(&manifest_path)?;
    Ok(report)
}
