//! A recording's camera frames as a [`CameraSource`]: read whole and checked when opened
//! (`bdg_record::camera_frames`, the one decoder of recorded frames), so a truncated or damaged
//! file, a file without frames, images of mismatched sizes or a frame without intrinsics or
//! mount (and none configured) fail before the first frame is published.
//!
//! What each published frame carries:
//! - pixels, size, intrinsics and mount as recorded, bit for bit (or the `[camera]` ones where
//!   the recording lacks them or [`Overrides`] ask for them);
//! - `frame_index` as recorded, and `header.seq` as the recorded frame had it (the seq of the
//!   robot state of the same stamp), so the clouds perception makes of the replay name the same
//!   frames as those of the recorded run; a recording without that state gives the frame index
//!   instead (counted in [`McapReplay::seq_from_frame_index`]);
//! - the stamp of when it is sent (perception refuses stale frames): the recorded stamp has no
//!   field of its own in `RgbdFrame` and is not published — `frame_index` names the recorded
//!   frame, and [`CameraFrame::stamp_ns`] keeps it for the pacing.
//!
//! With `looping`, pass p (from 0) adds p × the last recorded value to `seq` and `frame_index`,
//! and p × (the recording's span + one mean frame period) to the stamp, so every count keeps
//! rising (a receiver sees no gap or step back) and the cadence goes on across the seam.

use std::path::Path;

use bdg_record::camera_frames::read_camera_frames;
use bdg_record::reader::Recording;

use crate::{CameraConfig, CameraError, CameraFrame, CameraSource};

/// Which of the recording's values the `[camera]` table replaces.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Overrides {
    /// Use `[camera] intrinsics` for every frame.
    pub intrinsics: bool,
    /// Use `[camera] camera_in_torso` for every frame.
    pub camera_in_torso: bool,
}

/// The recorded values of a frame, before a pass's offsets.
#[derive(Debug, Clone, Copy)]
struct Base {
    seq: u64,
    frame_index: u64,
    stamp_ns: u64,
}

/// The camera frames of one recording, in order, once or looping.
#[derive(Debug)]
pub struct McapReplay {
    path: String,
    frames: Vec<CameraFrame>,
    bases: Vec<Base>,
    next: usize,
    pass: u64,
    looping: bool,
    seq_from_frame_index: usize,
    intrinsics_from: &'static str,
    mount_from: &'static str,
}

fn pick<T: Copy>(
    recorded: Option<T>,
    configured: Option<T>,
    overridden: bool,
) -> Result<(T, bool), ()> {
    match (overridden, recorded, configured) {
        (true, _, Some(value)) => Ok((value, true)),
        (false, Some(value), _) => Ok((value, false)),
        (false, None, Some(value)) => Ok((value, true)),
        _ => Err(()),
    }
}

impl McapReplay {
    /// Open `path` and check every frame. `config` gives what the recording lacks, or what
    /// `overrides` ask for (an override without the configured value is an error).
    pub fn open(
        path: &Path,
        config: &CameraConfig,
        overrides: Overrides,
        looping: bool,
    ) -> Result<Self, CameraError> {
        config.validate()?;
        let recording = Recording::open_ours(path)?;
        let name = recording.path().to_string();
        let missing = |frame_index, what, key| CameraError::Missing {
            path: name.clone(),
            frame_index,
            what,
            key,
        };
        let recorded = read_camera_frames(&recording)?;
        drop(recording);
        let mut frames = Vec::with_capacity(recorded.len());
        let mut bases = Vec::with_capacity(recorded.len());
        let (mut seq_from_frame_index, mut configured_k, mut configured_mount) = (0, 0, 0);
        for frame in recorded {
            let (intrinsics, from_config) =
                pick(frame.intrinsics, config.intrinsics(), overrides.intrinsics).map_err(
                    |()| {
                        missing(
                            frame.frame_index,
                            "intrinsics (/camera/calibration)",
                            "intrinsics",
                        )
                    },
                )?;
            configured_k += usize::from(from_config);
            let (camera_in_torso, from_config) = pick(
                frame.camera_in_torso,
                config.camera_in_torso(),
                overrides.camera_in_torso,
            )
            .map_err(|()| {
                missing(
                    frame.frame_index,
                    "camera mount (/tf head_camera_optical)",
                    "camera_in_torso",
                )
            })?;
            configured_mount += usize::from(from_config);
            let seq = frame.state_seq.unwrap_or_else(|| {
                seq_from_frame_index += 1;
                frame.frame_index
            });
            bases.push(Base {
                seq,
                frame_index: frame.frame_index,
                stamp_ns: frame.stamp_ns,
            });
            frames.push(CameraFrame::new(
                seq,
                frame.frame_index,
                frame.stamp_ns,
                intrinsics,
                camera_in_torso,
                frame.width,
                frame.height,
                frame.rgb,
                frame.depth_mm,
            )?);
        }
        let source = |configured: usize| match configured {
            0 => "recording",
            n if n == frames.len() => "config",
            _ => "recording, config where it lacks them",
        };
        Ok(McapReplay {
            path: name,
            intrinsics_from: source(configured_k),
            mount_from: source(configured_mount),
            frames,
            bases,
            next: 0,
            pass: 0,
            looping,
            seq_from_frame_index,
        })
    }

    /// Frames in one pass.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Never true: a recording without frames does not open.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Frames whose `header.seq` is their frame index (no recorded robot state at their stamp).
    pub fn seq_from_frame_index(&self) -> usize {
        self.seq_from_frame_index
    }

    /// Completed passes over the recording.
    pub fn passes(&self) -> u64 {
        self.pass
    }

    /// What a pass adds to seq, frame index and stamp.
    fn pass_offsets(&self) -> (u64, u64, u64) {
        let (Some(first), Some(last)) = (self.bases.first(), self.bases.last()) else {
            return (0, 0, 0);
        };
        let span = last.stamp_ns.saturating_sub(first.stamp_ns);
        let gaps = (self.bases.len() as u64).saturating_sub(1).max(1);
        // One frame: the mean period (a single-frame recording: 1/15 s, the camera's rate).
        let period = if self.bases.len() > 1 {
            span / gaps
        } else {
            1_000_000_000 / 15
        };
        (last.seq, last.frame_index, span + period)
    }
}

impl CameraSource for McapReplay {
    fn next_frame(&mut self) -> Result<Option<&CameraFrame>, CameraError> {
        if self.next == self.frames.len() {
            if !self.looping {
                return Ok(None);
            }
            self.next = 0;
            self.pass += 1;
        }
        let (seq_step, index_step, stamp_step) = self.pass_offsets();
        let pass = self.pass;
        let base = self.bases[self.next];
        let frame = &mut self.frames[self.next];
        frame.seq = base.seq + pass * seq_step;
        frame.frame_index = base.frame_index + pass * index_step;
        frame.stamp_ns = base.stamp_ns + pass * stamp_step;
        self.next += 1;
        Ok(Some(&self.frames[self.next - 1]))
    }

    fn source_id(&self) -> u32 {
        shm_schema::source::REPLAY
    }

    fn describe(&self) -> String {
        let (width, height) = self.frames.first().map_or((0, 0), CameraFrame::size);
        let (first, last) = (
            self.bases.first().map_or(0, |b| b.frame_index),
            self.bases.last().map_or(0, |b| b.frame_index),
        );
        let mut text = format!(
            "{}: {} frames (index {first}..={last}), {width}×{height}, intrinsics from {}, \
             mount from {}{}",
            self.path,
            self.frames.len(),
            self.intrinsics_from,
            self.mount_from,
            if self.looping { ", looping" } else { "" },
        );
        if self.seq_from_frame_index > 0 {
            text.push_str(&format!(
                ", header seq = frame index for {} frames (no robot state recorded at their stamp)",
                self.seq_from_frame_index
            ));
        }
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_configured_value_is_used_only_where_the_recording_lacks_one_or_on_override() {
        assert_eq!(pick(Some(1), Some(2), false), Ok((1, false)));
        assert_eq!(pick(None, Some(2), false), Ok((2, true)));
        assert_eq!(pick(Some(1), Some(2), true), Ok((2, true)));
        assert_eq!(pick(Some(1), None::<i32>, true), Err(()));
        assert_eq!(pick(None::<i32>, None, false), Err(()));
    }

    fn replay_of(bases: &[(u64, u64, u64)], looping: bool) -> McapReplay {
        let frames = bases
            .iter()
            .map(|&(seq, frame_index, stamp_ns)| {
                let k = shm_schema::Intrinsics {
                    fx: 615.0,
                    fy: 615.0,
                    cx: 1.0,
                    cy: 0.5,
                };
                let pose = shm_schema::Pose::IDENTITY;
                CameraFrame::new(
                    seq,
                    frame_index,
                    stamp_ns,
                    k,
                    pose,
                    2,
                    1,
                    vec![1; 6],
                    vec![900; 2],
                )
                .expect("a frame")
            })
            .collect();
        McapReplay {
            path: "test.mcap".into(),
            frames,
            bases: bases
                .iter()
                .map(|&(seq, frame_index, stamp_ns)| Base {
                    seq,
                    frame_index,
                    stamp_ns,
                })
                .collect(),
            next: 0,
            pass: 0,
            looping,
            seq_from_frame_index: 0,
            intrinsics_from: "recording",
            mount_from: "recording",
        }
    }

    fn drain(replay: &mut McapReplay, most: usize) -> Vec<(u64, u64, u64)> {
        let mut out = Vec::new();
        while out.len() < most {
            match replay.next_frame().expect("a frame") {
                Some(frame) => out.push((frame.seq, frame.frame_index, frame.stamp_ns)),
                None => break,
            }
        }
        out
    }

    #[test]
    fn a_replay_ends_after_its_frames_and_a_loop_keeps_every_count_rising() {
        // Frames 4 and 5 of states 10 and 13, then frame 7 (6 was lost) of state 20; 1/15 s apart.
        let bases = [(10, 4, 1_000), (13, 5, 67_000), (20, 7, 133_000)];
        let mut once = replay_of(&bases, false);
        assert_eq!(drain(&mut once, 10), bases.to_vec());
        assert!(once.next_frame().expect("end").is_none());

        let mut looping = replay_of(&bases, true);
        let sent = drain(&mut looping, 7);
        // Pass 1 adds the last seq (20), the last index (7) and span + mean period (132 000 +
        // 66 000 ns): the gap before frame 7 stays, and no count steps back at the seam.
        assert_eq!(
            sent[3..6],
            [(30, 11, 199_000), (33, 12, 265_000), (40, 14, 331_000)]
        );
        assert_eq!(sent[6], (50, 18, 397_000));
        assert_eq!(looping.passes(), 2);
        for pair in sent.windows(2) {
            assert!(pair[1].0 > pair[0].0 && pair[1].1 > pair[0].1 && pair[1].2 > pair[0].2);
        }
    }
}
