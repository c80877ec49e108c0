//! A recorded trial read back through `bdg_record::reader`: its first camera frame rebuilt as
//! the `RgbdFrame` the camera published (bit for bit: images, intrinsics, the camera pose, the
//! header), the perception configuration it ran with, and per executor cycle the state, the
//! measured joints it held and the object's lift at that physics instant.
//!
//! The frame is decoded by `bdg_record::camera_frames` (images, intrinsics, pose, and the
//! header's `seq`: that of the robot state of the same physics instant); its source is the
//! camera's (`bdg.recording` metadata `camera_source`, else the simulator, the only camera
//! recordings are made with today).

use std::collections::HashMap;
use std::path::Path;

use bdg_perception::PerceptionConfig;
use bdg_record::camera_frames::read_camera_frames;
use bdg_record::reader::{decode_all, Recording};
use bdg_record::recorder::metadata;
use bdg_record::{json, replay, topics, visual};
use serde::Deserialize;
use shm_schema::{ExecutorState, Header, JointState, RgbdFrame};

use crate::annotate::CycleRecord;
use crate::error::DatasetError;

/// The stack configuration as shipped: its `[perception]` table is what a recording without a
/// recorded configuration ran with.
pub const SHIPPED_CONFIG_TOML: &str = include_str!("../../../config/bdg.toml");

/// Metadata key (in `bdg.recording`) naming the camera's `Header.source` as a number.
pub const CAMERA_SOURCE_KEY: &str = "camera_source";

/// A recorded trial, read.
pub struct TrialRecording {
    /// The file.
    pub path: String,
    /// The first camera frame, as published.
    pub first_frame: Box<RgbdFrame>,
    /// The `[perception]` configuration the stack ran with.
    pub perception: PerceptionConfig,
    /// Per executor cycle (or per robot state, for a recording without an executor).
    pub cycles: Vec<CycleRecord>,
    /// Whether `cycles` are executor cycles (false: robot states numbered from 1).
    pub has_executor: bool,
}

#[derive(Deserialize)]
struct StackPerception {
    #[serde(default)]
    perception: PerceptionConfig,
}

/// The `[perception]` table of a stack TOML (`origin` names it in errors).
pub fn perception_config(toml_text: &str, origin: &str) -> Result<PerceptionConfig, DatasetError> {
    let stack: StackPerception = toml::from_str(toml_text).map_err(|error| {
        DatasetError::at(
            origin,
            format!(
                "its [perception] table: {}",
                error.message().replace('\n', " ")
            ),
        )
    })?;
    stack
        .perception
        .validate()
        .map_err(|error| DatasetError::at(origin, format!("its [perception] table: {error}")))?;
    Ok(stack.perception)
}

/// The perception configuration a recording ran with: its recorded stack configuration, else
/// the shipped one.
pub fn recorded_perception(recording: &Recording) -> Result<PerceptionConfig, DatasetError> {
    match recording
        .metadata(metadata::RECORDING)
        .and_then(|info| info.get("config"))
    {
        Some(text) => perception_config(
            text,
            &format!("{} (its recorded configuration)", recording.path()),
        ),
        None => perception_config(SHIPPED_CONFIG_TOML, "config/bdg.toml (built in)"),
    }
}

impl TrialRecording {
    /// Open and read `path`.
    pub fn open(path: &Path) -> Result<Self, DatasetError> {
        let recording = Recording::open_ours(path)?;
        let name = recording.path().to_string();
        let raw = recording.collect(&[topics::JOINT_STATE, topics::OBJECT_TRUTH])?;
        let mut states = decode_all(&name, topics::JOINT_STATE, &raw, json::decode_joint_state)?;
        states.sort_by_key(|s| s.header.stamp_ns);
        let truths = decode_all(&name, topics::OBJECT_TRUTH, &raw, json::decode_object_truth)?;
        let source = camera_source(&recording)?;
        let first_frame = first_frame(&recording, source)?;
        let perception = recorded_perception(&recording)?;

        let lift_by_seq: HashMap<u64, f64> = truths
            .iter()
            .map(|t| {
                let lift =
                    t.object_in_torso.translation_m[2] - t.initial_object_in_torso.translation_m[2];
                (t.header.seq, lift)
            })
            .collect();
        let lift_of = |state: &JointState| lift_by_seq.get(&state.header.seq).copied();
        let has_executor = recording
            .message_counts()
            .get(topics::EXECUTOR_STATUS)
            .is_some_and(|&count| count > 0);
        let cycles = if has_executor {
            // Which state each cycle held: the replay's reconstruction, the one rule for it.
            let input = replay::reconstruct(&recording)?;
            input
                .cycles
                .iter()
                .map(|cycle| {
                    let state = cycle.joint_state.map(|index| &input.joint_states[index]);
                    CycleRecord {
                        cycle: cycle.status.cycle,
                        state: ExecutorState::from_u32(cycle.status.state),
                        joints_rad: state.map(|s| s.position_rad),
                        lift_m: state.and_then(lift_of),
                    }
                })
                .collect()
        } else {
            states
                .iter()
                .enumerate()
                .map(|(index, state)| CycleRecord {
                    cycle: index as u64 + 1,
                    state: None,
                    joints_rad: Some(state.position_rad),
                    lift_m: lift_of(state),
                })
                .collect()
        };
        Ok(TrialRecording {
            path: name,
            first_frame,
            perception,
            cycles,
            has_executor,
        })
    }
}

fn camera_source(recording: &Recording) -> Result<u32, DatasetError> {
    match recording
        .metadata(metadata::RECORDING)
        .and_then(|info| info.get(CAMERA_SOURCE_KEY))
    {
        Some(text) => text.parse().map_err(|_| {
            DatasetError::at(
                recording.path(),
                format!(
                    "metadata {}.{CAMERA_SOURCE_KEY} {text:?} is not a number",
                    metadata::RECORDING
                ),
            )
        }),
        None => Ok(shm_schema::source::SIMULATOR),
    }
}

/// The first camera frame of a recording, rebuilt (`bdg_record::camera_frames`, the one
/// decoder of recorded frames); the dataset needs all of it recorded.
fn first_frame(recording: &Recording, source: u32) -> Result<Box<RgbdFrame>, DatasetError> {
    let path = recording.path();
    let recorded = read_camera_frames(recording)?;
    let Some(first) = recorded.first() else {
        return Err(DatasetError::at(path, "has no camera frame"));
    };
    let frame_index = first.frame_index;
    let missing =
        |what: String| DatasetError::at(path, format!("{what} of frame {frame_index} is missing"));
    let intrinsics = first
        .intrinsics
        .ok_or_else(|| missing(format!("the {} message", topics::CAMERA_CALIBRATION)))?;
    let camera_in_torso = first.camera_in_torso.ok_or_else(|| {
        missing(format!(
            "the {} transform to {}",
            topics::TF,
            visual::CAMERA_FRAME
        ))
    })?;
    let seq = first.state_seq.ok_or_else(|| {
        DatasetError::at(
            path,
            format!(
                "has no robot state stamped {} ns, the physics instant of frame {frame_index}",
                first.stamp_ns
            ),
        )
    })?;
    let mut frame = bdg_perception::synthetic::zeroed_frame();
    frame.header = Header {
        seq,
        stamp_ns: first.stamp_ns,
        source,
        reserved: 0,
    };
    frame.frame_index = frame_index;
    frame.intrinsics = intrinsics;
    frame.camera_in_torso = camera_in_torso;
    first.write_pixels(&mut frame);
    Ok(frame)
}
