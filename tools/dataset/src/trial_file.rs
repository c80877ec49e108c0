//! A recorded trial read back through `bdg_record::reader`: its first camera frame rebuilt as
//! the `RgbdFrame` the camera published (bit for bit: images, intrinsics, the camera pose, the
//! header), the perception configuration it ran with, and per executor cycle the state, the
//! measured joints it held and the object's lift at that physics instant.
//!
//! How the recorder wrote a frame (`bdg_record::visual`), and how it is inverted here:
//! - `/camera/rgb`: `rgb8` RawImage, rows of `width · 3` bytes → `RgbdFrame.rgb`;
//! - `/camera/depth`: `16UC1` little-endian mm → `depth_mm`;
//! - `/camera/calibration`: K = [fx 0 cx; 0 fy cy; 0 0 1] → `intrinsics`;
//! - `/tf`: the transform to `head_camera_optical` → `camera_in_torso` (f64 both ways);
//! - all four carry the frame's stamp as log time and its `frame_index` as MCAP sequence; the
//!   header's `seq` is that of the robot state of the same physics instant (same stamp), and
//!   its source is the camera's (`bdg.recording` metadata `camera_source`, else the simulator,
//!   the only camera recordings are made with today).

use std::collections::HashMap;
use std::path::Path;

use bdg_perception::PerceptionConfig;
use bdg_record::reader::{decode_all, RawMessage, Recording};
use bdg_record::recorder::metadata;
use bdg_record::{json, replay, topics, visual};
use foxglove::messages::{CameraCalibration, FrameTransforms, RawImage};
use prost::Message;
use serde::Deserialize;
use shm_schema::{ExecutorState, Header, JointState, RgbdFrame, IMAGE_HEIGHT, IMAGE_WIDTH};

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
        let raw = recording.collect(&[
            topics::CAMERA_RGB,
            topics::CAMERA_DEPTH,
            topics::CAMERA_CALIBRATION,
            topics::TF,
            topics::JOINT_STATE,
            topics::OBJECT_TRUTH,
        ])?;
        let mut states = decode_all(&name, topics::JOINT_STATE, &raw, json::decode_joint_state)?;
        states.sort_by_key(|s| s.header.stamp_ns);
        let truths = decode_all(&name, topics::OBJECT_TRUTH, &raw, json::decode_object_truth)?;
        let source = camera_source(&recording)?;
        let first_frame = first_frame(&name, &raw, &states, source)?;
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

fn first_message<'a>(
    raw: &'a HashMap<String, Vec<RawMessage>>,
    topic: &str,
    log_time: u64,
    sequence: u32,
) -> impl Iterator<Item = &'a RawMessage> {
    raw.get(topic)
        .into_iter()
        .flatten()
        .filter(move |m| m.log_time == log_time && m.sequence == sequence)
}

/// The first camera frame of a recording, rebuilt.
fn first_frame(
    path: &str,
    raw: &HashMap<String, Vec<RawMessage>>,
    states: &[JointState],
    source: u32,
) -> Result<Box<RgbdFrame>, DatasetError> {
    let bad = |what: String| DatasetError::at(path, what);
    let rgb_message = raw
        .get(topics::CAMERA_RGB)
        .and_then(|list| list.iter().min_by_key(|m| (m.log_time, m.sequence)))
        .ok_or_else(|| {
            bad(format!(
                "has no camera frame ({} is empty)",
                topics::CAMERA_RGB
            ))
        })?;
    let (stamp_ns, frame_index) = (rgb_message.log_time, rgb_message.sequence);
    let at = |topic: &str| format!("{topic} message of frame {frame_index}");
    let (width, height, rgb) = visual::decode_rgb(&rgb_message.data)
        .map_err(|what| bad(format!("{}: {what}", at(topics::CAMERA_RGB))))?;
    if width == 0 || height == 0 || width > IMAGE_WIDTH || height > IMAGE_HEIGHT {
        return Err(bad(format!(
            "{}: {width}×{height} is not within 1×1 … {IMAGE_WIDTH}×{IMAGE_HEIGHT}",
            at(topics::CAMERA_RGB)
        )));
    }
    let depth_message = first_message(raw, topics::CAMERA_DEPTH, stamp_ns, frame_index)
        .next()
        .ok_or_else(|| bad(format!("{} is missing", at(topics::CAMERA_DEPTH))))?;
    let depth = decode_depth(&depth_message.data, width, height)
        .map_err(|what| bad(format!("{}: {what}", at(topics::CAMERA_DEPTH))))?;
    let calibration_message = first_message(raw, topics::CAMERA_CALIBRATION, stamp_ns, frame_index)
        .next()
        .ok_or_else(|| bad(format!("{} is missing", at(topics::CAMERA_CALIBRATION))))?;
    let calibration = CameraCalibration::decode(&calibration_message.data[..])
        .map_err(|error| bad(format!("{}: {error}", at(topics::CAMERA_CALIBRATION))))?;
    if calibration.k.len() != 9 {
        return Err(bad(format!(
            "{}: k has {} values, expected 9",
            at(topics::CAMERA_CALIBRATION),
            calibration.k.len()
        )));
    }
    let camera = first_message(raw, topics::TF, stamp_ns, frame_index)
        .filter_map(|m| FrameTransforms::decode(&m.data[..]).ok())
        .flat_map(|frames| frames.transforms)
        .find(|t| t.child_frame_id == visual::CAMERA_FRAME)
        .ok_or_else(|| {
            bad(format!(
                "{} with {} is missing",
                at(topics::TF),
                visual::CAMERA_FRAME
            ))
        })?;
    let (Some(t), Some(q)) = (camera.translation, camera.rotation) else {
        return Err(bad(format!(
            "{}: the camera transform has no translation or rotation",
            at(topics::TF)
        )));
    };
    let seq = states
        .iter()
        .find(|s| s.header.stamp_ns == stamp_ns)
        .map(|s| s.header.seq)
        .ok_or_else(|| {
            bad(format!(
                "has no robot state stamped {stamp_ns} ns, the physics instant of frame {frame_index}"
            ))
        })?;

    let mut frame = bdg_perception::synthetic::zeroed_frame();
    frame.header = Header {
        seq,
        stamp_ns,
        source,
        reserved: 0,
    };
    frame.frame_index = u64::from(frame_index);
    frame.width = width as u32;
    frame.height = height as u32;
    let k = &calibration.k;
    frame.intrinsics = shm_schema::Intrinsics {
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
    };
    frame.camera_in_torso = shm_schema::Pose {
        translation_m: [t.x, t.y, t.z],
        rotation_xyzw: [q.x, q.y, q.z, q.w],
    };
    frame.rgb[..rgb.len()].copy_from_slice(&rgb);
    frame.depth_mm[..depth.len()].copy_from_slice(&depth);
    Ok(frame)
}

/// A `16UC1` RawImage (little-endian mm) of `width × height`, rows without padding.
fn decode_depth(data: &[u8], width: usize, height: usize) -> Result<Vec<u16>, String> {
    let image = RawImage::decode(data).map_err(|e| e.to_string())?;
    if image.encoding != "16UC1" {
        return Err(format!("encoding {} is not 16UC1", image.encoding));
    }
    if (image.width as usize, image.height as usize) != (width, height) {
        return Err(format!(
            "{}×{} is not the colour image's {width}×{height}",
            image.width, image.height
        ));
    }
    let step = image.step as usize;
    if step < width * 2 || image.data.len() < step * height {
        return Err(format!(
            "{} bytes do not hold {width}×{height} 16UC1 rows of {step} bytes",
            image.data.len()
        ));
    }
    let mut depth = Vec::with_capacity(width * height);
    for row in image.data.chunks(step).take(height) {
        depth.extend(
            row[..width * 2]
                .chunks_exact(2)
                .map(|pair| u16::from_le_bytes([pair[0], pair[1]])),
        );
    }
    Ok(depth)
}
