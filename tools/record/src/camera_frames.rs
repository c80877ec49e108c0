//! The camera frames of a recording read back: the inverse of how [`crate::visual`] writes an
//! `RgbdFrame` (one rule for it, used by `bdg-camera --from` and the dataset builder).
//!
//! Per frame the recorder writes four messages, all with the frame's stamp as log time and its
//! `frame_index` as MCAP sequence (32 bits): `/camera/rgb` (`rgb8` RawImage), `/camera/depth`
//! (`16UC1` little-endian mm), `/camera/calibration` (K = [fx 0 cx; 0 fy cy; 0 0 1]) and a `/tf`
//! transform to [`visual::CAMERA_FRAME`] (f64 both ways). Pixels, intrinsics and the pose come
//! back bit for bit. The header's `seq` is not written: a camera frame carries the seq of the
//! robot state of the same physics instant (same stamp), so it is that state's seq when the
//! recording holds it.

use std::collections::HashMap;

use foxglove::messages::{CameraCalibration, FrameTransforms, RawImage};
use prost::Message;
use shm_schema::{Intrinsics, Pose, RgbdFrame, IMAGE_HEIGHT, IMAGE_WIDTH};

use crate::reader::{decode_all, RawMessage, Recording};
use crate::{json, topics, visual, RecordError};

/// One recorded camera frame, decoded and checked (the two images agree in size, within the
/// message's 640×480).
#[derive(Debug, Clone, PartialEq)]
pub struct RecordedFrame {
    /// The frame's stamp (CLOCK_MONOTONIC of the recorded run), ns.
    pub stamp_ns: u64,
    /// The camera's frame index (the MCAP sequence: its low 32 bits).
    pub frame_index: u64,
    /// `header.seq`: that of the recorded robot state with the same stamp, if there is one.
    pub state_seq: Option<u64>,
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// RGB rows without padding, `width · height · 3` bytes.
    pub rgb: Vec<u8>,
    /// Depth rows without padding, mm, `width · height` values.
    pub depth_mm: Vec<u16>,
    /// From `/camera/calibration` (None: no calibration message for this frame).
    pub intrinsics: Option<Intrinsics>,
    /// From `/tf` (None: no camera transform for this frame).
    pub camera_in_torso: Option<Pose>,
}

impl RecordedFrame {
    /// Write size and pixels into `frame` (what lies beyond the image is zeroed); the header,
    /// frame index, intrinsics and pose are the caller's.
    pub fn write_pixels(&self, frame: &mut RgbdFrame) {
        frame.width = self.width;
        frame.height = self.height;
        frame.rgb[..self.rgb.len()].copy_from_slice(&self.rgb);
        frame.rgb[self.rgb.len()..].fill(0);
        frame.depth_mm[..self.depth_mm.len()].copy_from_slice(&self.depth_mm);
        frame.depth_mm[self.depth_mm.len()..].fill(0);
    }
}

/// Key of a frame's messages: (log time, MCAP sequence).
type Key = (u64, u32);

fn by_key(messages: Option<&Vec<RawMessage>>) -> HashMap<Key, &RawMessage> {
    messages
        .into_iter()
        .flatten()
        .map(|m| ((m.log_time, m.sequence), m))
        .collect()
}

/// Every camera frame of `recording`, in stamp order. Errors name the file and the frame: no
/// camera frame at all, an image that does not decode, a depth image of another size than its
/// colour image, a colour image without its depth.
pub fn read_camera_frames(recording: &Recording) -> Result<Vec<RecordedFrame>, RecordError> {
    let path = recording.path();
    let raw = recording.collect(&[
        topics::CAMERA_RGB,
        topics::CAMERA_DEPTH,
        topics::CAMERA_CALIBRATION,
        topics::TF,
        topics::JOINT_STATE,
    ])?;
    let bad = |what: String| RecordError::read(path, what);
    let seq_by_stamp: HashMap<u64, u64> =
        decode_all(path, topics::JOINT_STATE, &raw, json::decode_joint_state)?
            .iter()
            .map(|state| (state.header.stamp_ns, state.header.seq))
            .collect();
    let depths = by_key(raw.get(topics::CAMERA_DEPTH));
    let calibrations = by_key(raw.get(topics::CAMERA_CALIBRATION));
    let mut camera_poses: HashMap<Key, Pose> = HashMap::new();
    for message in raw.get(topics::TF).into_iter().flatten() {
        let Ok(frames) = FrameTransforms::decode(&message.data[..]) else {
            return Err(bad(format!(
                "a {} message (stamp {} ns) is not a FrameTransforms",
                topics::TF,
                message.log_time
            )));
        };
        for transform in frames.transforms {
            if transform.child_frame_id != visual::CAMERA_FRAME {
                continue;
            }
            let (Some(t), Some(q)) = (transform.translation, transform.rotation) else {
                return Err(bad(format!(
                    "{} of frame {}: the camera transform has no translation or rotation",
                    topics::TF,
                    message.sequence
                )));
            };
            camera_poses.insert(
                (message.log_time, message.sequence),
                Pose {
                    translation_m: [t.x, t.y, t.z],
                    rotation_xyzw: [q.x, q.y, q.z, q.w],
                },
            );
        }
    }

    let mut colour: Vec<&RawMessage> = raw.get(topics::CAMERA_RGB).into_iter().flatten().collect();
    if colour.is_empty() {
        return Err(bad(format!(
            "has no camera frames ({} is empty)",
            topics::CAMERA_RGB
        )));
    }
    colour.sort_by_key(|m| (m.log_time, m.sequence));
    colour.dedup_by_key(|m| (m.log_time, m.sequence));
    let mut frames = Vec::with_capacity(colour.len());
    for message in colour {
        let key = (message.log_time, message.sequence);
        let at = |topic: &str| format!("{topic} message of frame {}", message.sequence);
        let (width, height, rgb) = visual::decode_rgb(&message.data)
            .map_err(|what| bad(format!("{}: {what}", at(topics::CAMERA_RGB))))?;
        if width == 0 || height == 0 || width > IMAGE_WIDTH || height > IMAGE_HEIGHT {
            return Err(bad(format!(
                "{}: {width}×{height} is not within 1×1 … {IMAGE_WIDTH}×{IMAGE_HEIGHT}",
                at(topics::CAMERA_RGB)
            )));
        }
        let depth = depths
            .get(&key)
            .ok_or_else(|| bad(format!("{} is missing", at(topics::CAMERA_DEPTH))))?;
        let depth_mm = decode_depth(&depth.data, width, height)
            .map_err(|what| bad(format!("{}: {what}", at(topics::CAMERA_DEPTH))))?;
        let intrinsics = match calibrations.get(&key) {
            Some(message) => Some(
                decode_intrinsics(&message.data)
                    .map_err(|what| bad(format!("{}: {what}", at(topics::CAMERA_CALIBRATION))))?,
            ),
            None => None,
        };
        frames.push(RecordedFrame {
            stamp_ns: message.log_time,
            frame_index: u64::from(message.sequence),
            state_seq: seq_by_stamp.get(&message.log_time).copied(),
            width: width as u32,
            height: height as u32,
            rgb,
            depth_mm,
            intrinsics,
            camera_in_torso: camera_poses.get(&key).copied(),
        });
    }
    Ok(frames)
}

/// fx, fy, cx, cy of a CameraCalibration's K.
fn decode_intrinsics(data: &[u8]) -> Result<Intrinsics, String> {
    let calibration = CameraCalibration::decode(data).map_err(|e| e.to_string())?;
    let k = &calibration.k;
    if k.len() != 9 {
        return Err(format!("k has {} values, expected 9", k.len()));
    }
    Ok(Intrinsics {
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
    })
}

/// A `16UC1` RawImage (little-endian mm) of `width × height`, rows without padding.
pub fn decode_depth(data: &[u8], width: usize, height: usize) -> Result<Vec<u16>, String> {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn depth_message(width: u32, height: u32, encoding: &str) -> Vec<u8> {
        let image = RawImage {
            width,
            height,
            encoding: encoding.to_string(),
            step: width * 2,
            data: (0..width * height)
                .flat_map(|i| (i as u16).to_le_bytes())
                .collect::<Vec<u8>>()
                .into(),
            ..RawImage::default()
        };
        image.encode_to_vec()
    }

    #[test]
    fn depth_comes_back_little_endian_and_a_wrong_size_or_encoding_is_refused() {
        let depth = decode_depth(&depth_message(4, 3, "16UC1"), 4, 3).expect("decodes");
        assert_eq!(depth, (0..12).collect::<Vec<u16>>());
        let error = decode_depth(&depth_message(4, 2, "16UC1"), 4, 3).expect_err("too small");
        assert!(
            error.contains("4×2 is not the colour image's 4×3"),
            "{error}"
        );
        let error = decode_depth(&depth_message(4, 3, "rgb8"), 4, 3).expect_err("not depth");
        assert!(error.contains("is not 16UC1"), "{error}");
    }
}
