//! A recording written from inside one process, for trials run without the stack's processes
//! (the dataset's demonstrator steps the executor and the simulator in lock-step itself): the
//! same writer, channels, encodings and metadata as `bdg-record`, so every reader — `bdg show`,
//! `bdg replay`, the dataset builder, Python — takes both alike. Messages are written in the
//! order given; the caller chooses which frames to keep.

use std::fs::File;
use std::sync::atomic::AtomicU64;
use std::sync::Arc;
use std::time::Instant;

use shm_schema::{
    monotonic_now_ns, ExecutorStatus, GraspSet, HandSense, JointCommand, JointState, ObjectCloud,
    ObjectTruth, RgbdFrame,
};

use crate::recorder::{boxed_frame, Item, RecorderOptions, RecorderReport};
use crate::stats::{ChannelCounts, RecorderStats};
use crate::topics;
use crate::writer::Writer;
use crate::RecordError;

/// Services a trial writer counts, in [`RecorderStats::channels`] order.
const COUNTED: [&str; 8] = [
    topics::JOINT_COMMAND,
    topics::JOINT_STATE,
    topics::HAND_SENSE,
    topics::EXECUTOR_STATUS,
    topics::OBJECT_TRUTH,
    topics::GRASP_SET,
    topics::CAMERA_RGB,
    topics::OBJECT_CLOUD,
];

/// An MCAP recording of one trial, written message by message on the caller's thread.
pub struct TrialWriter {
    writer: Writer,
    counts: Vec<ChannelCounts>,
    started: Instant,
}

impl TrialWriter {
    /// Create `options.out` (replacing it) and write the schemas, channels and metadata.
    pub fn create(options: &RecorderOptions) -> Result<Self, RecordError> {
        let file = File::create(&options.out).map_err(|error| RecordError::Write {
            path: options.out.display().to_string(),
            what: format!("cannot create it: {error}"),
        })?;
        let writer = Writer::open(file, options, Arc::new(AtomicU64::new(0)))?;
        Ok(TrialWriter {
            writer,
            counts: COUNTED.iter().map(|topic| ChannelCounts::new(topic)).collect(),
            started: Instant::now(),
        })
    }

    fn put(&mut self, topic: &'static str, seq: u64, item: Item) -> Result<(), RecordError> {
        if let Some(index) = COUNTED.iter().position(|t| *t == topic) {
            self.counts[index].take(seq);
        }
        self.writer.take(item)?;
        self.writer.flush_if_due()
    }

    /// The executor's command of a cycle.
    pub fn command(&mut self, command: &JointCommand) -> Result<(), RecordError> {
        self.put(
            topics::JOINT_COMMAND,
            command.header.seq,
            Item::Command(*command),
        )
    }

    /// The robot's joint state (also the link transforms, by FK).
    pub fn joint_state(&mut self, state: &JointState) -> Result<(), RecordError> {
        self.put(
            topics::JOINT_STATE,
            state.header.seq,
            Item::State(Box::new(*state)),
        )
    }

    /// The hands' forces and taxels.
    pub fn hand_sense(&mut self, sense: &HandSense) -> Result<(), RecordError> {
        self.put(
            topics::HAND_SENSE,
            sense.header.seq,
            Item::Sense(Box::new(*sense)),
        )
    }

    /// The executor's status of a cycle.
    pub fn status(&mut self, status: &ExecutorStatus) -> Result<(), RecordError> {
        self.put(
            topics::EXECUTOR_STATUS,
            status.header.seq,
            Item::Status(Box::new(*status)),
        )
    }

    /// The simulator's truth (also the object's transform).
    pub fn truth(&mut self, truth: &ObjectTruth) -> Result<(), RecordError> {
        self.put(
            topics::OBJECT_TRUTH,
            truth.header.seq,
            Item::Truth(Box::new(*truth)),
        )
    }

    /// The goal the trial ran.
    pub fn grasp_set(&mut self, set: &GraspSet) -> Result<(), RecordError> {
        self.put(topics::GRASP_SET, set.header.seq, Item::Grasp(Box::new(*set)))
    }

    /// A camera frame (RGB, depth, calibration, camera pose).
    pub fn frame(&mut self, frame: &RgbdFrame) -> Result<(), RecordError> {
        self.put(topics::CAMERA_RGB, frame.frame_index, Item::Frame(boxed_frame(frame)))
    }

    /// An object cloud perception made.
    pub fn cloud(&mut self, cloud: &ObjectCloud) -> Result<(), RecordError> {
        self.put(
            topics::OBJECT_CLOUD,
            cloud.header.seq,
            Item::Cloud(Box::new(*cloud)),
        )
    }

    /// Write the final counts and the summary, and sync the file.
    pub fn finish(mut self) -> Result<RecorderReport, RecordError> {
        let stats = RecorderStats {
            stamp_ns: monotonic_now_ns(),
            elapsed_s: self.started.elapsed().as_secs_f64(),
            clean_close: true,
            queued_bytes: 0,
            written_messages: 0,
            channels: std::mem::take(&mut self.counts),
        };
        self.writer.take(Item::Stats(stats.clone()))?;
        self.writer.finish(stats)
    }
}
