//! A recording written from inside one process, for trials run without the stack's processes
//! (the dataset's demonstrator steps the executor and the simulator in lock-step itself): the
//! same writer, channels, encodings and metadata as `bdg-record`, so every reader — `bdg show`,
//! `bdg replay`, the dataset builder, Python — takes both alike. Messages are written in the
//! order given; the caller chooses which frames to keep. Every stamp is the caller's (the
//! demonstrator's simulated time), so the same trial gives the same bytes.

use std::fs::File;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use shm_schema::{
    ExecutorStatus, GraspSet, HandSense, JointCommand, JointState, ObjectCloud, ObjectTruth,
    RgbdFrame,
};

use crate::recorder::{boxed_frame, item_bytes, Item, RecorderOptions, RecorderReport};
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
    /// The writer's count of bytes handed over and not yet written (kept balanced: it
    /// subtracts what it takes).
    queued_bytes: Arc<AtomicU64>,
    counts: Vec<ChannelCounts>,
    /// Log times of the first and the last message written, ns.
    span_ns: Option<(u64, u64)>,
}

impl TrialWriter {
    /// Create `options.out` (replacing it) and write the schemas, channels and metadata.
    pub fn create(options: &RecorderOptions) -> Result<Self, RecordError> {
        let file = File::create(&options.out).map_err(|error| RecordError::Write {
            path: options.out.display().to_string(),
            what: format!("cannot create it: {error}"),
        })?;
        let queued_bytes = Arc::new(AtomicU64::new(0));
        let writer = Writer::open(file, options, Arc::clone(&queued_bytes))?;
        Ok(TrialWriter {
            writer,
            queued_bytes,
            counts: COUNTED
                .iter()
                .map(|topic| ChannelCounts::new(topic))
                .collect(),
            span_ns: None,
        })
    }

    fn put(
        &mut self,
        topic: &'static str,
        seq: u64,
        stamp_ns: u64,
        item: Item,
    ) -> Result<(), RecordError> {
        let (first, last) = self.span_ns.get_or_insert((stamp_ns, stamp_ns));
        *first = (*first).min(stamp_ns);
        *last = (*last).max(stamp_ns);
        if let Some(index) = COUNTED.iter().position(|t| *t == topic) {
            self.counts[index].take(seq);
        }
        // Chunks close by size only (not on a timer as in `bdg-record`), so the same trial
        // gives the same file; a trial cut short is run again, not recovered.
        self.queued_bytes
            .fetch_add(item_bytes(&item), Ordering::Relaxed);
        self.writer.take(item)
    }

    /// The executor's command of a cycle.
    pub fn command(&mut self, command: &JointCommand) -> Result<(), RecordError> {
        self.put(
            topics::JOINT_COMMAND,
            command.header.seq,
            command.header.stamp_ns,
            Item::Command(*command),
        )
    }

    /// The robot's joint state (also the link transforms, by FK).
    pub fn joint_state(&mut self, state: &JointState) -> Result<(), RecordError> {
        self.put(
            topics::JOINT_STATE,
            state.header.seq,
            state.header.stamp_ns,
            Item::State(Box::new(*state)),
        )
    }

    /// The hands' forces and taxels.
    pub fn hand_sense(&mut self, sense: &HandSense) -> Result<(), RecordError> {
        self.put(
            topics::HAND_SENSE,
            sense.header.seq,
            sense.header.stamp_ns,
            Item::Sense(Box::new(*sense)),
        )
    }

    /// The executor's status of a cycle.
    pub fn status(&mut self, status: &ExecutorStatus) -> Result<(), RecordError> {
        self.put(
            topics::EXECUTOR_STATUS,
            status.header.seq,
            status.header.stamp_ns,
            Item::Status(Box::new(*status)),
        )
    }

    /// The simulator's truth (also the object's transform).
    pub fn truth(&mut self, truth: &ObjectTruth) -> Result<(), RecordError> {
        self.put(
            topics::OBJECT_TRUTH,
            truth.header.seq,
            truth.header.stamp_ns,
            Item::Truth(Box::new(*truth)),
        )
    }

    /// The goal the trial ran.
    pub fn grasp_set(&mut self, set: &GraspSet) -> Result<(), RecordError> {
        self.put(
            topics::GRASP_SET,
            set.header.seq,
            set.header.stamp_ns,
            Item::Grasp(Box::new(*set)),
        )
    }

    /// A camera frame (RGB, depth, calibration, camera pose).
    pub fn frame(&mut self, frame: &RgbdFrame) -> Result<(), RecordError> {
        self.put(
            topics::CAMERA_RGB,
            frame.frame_index,
            frame.header.stamp_ns,
            Item::Frame(boxed_frame(frame)),
        )
    }

    /// An object cloud perception made.
    pub fn cloud(&mut self, cloud: &ObjectCloud) -> Result<(), RecordError> {
        self.put(
            topics::OBJECT_CLOUD,
            cloud.header.seq,
            cloud.header.stamp_ns,
            Item::Cloud(Box::new(*cloud)),
        )
    }

    /// Write the final counts and the summary, and sync the file.
    pub fn finish(mut self) -> Result<RecorderReport, RecordError> {
        // Stamped with the trial's own times, so a trial recorded twice is the same file.
        let (first, last) = self.span_ns.unwrap_or((0, 0));
        let stats = RecorderStats {
            stamp_ns: last,
            elapsed_s: (last - first) as f64 * 1e-9,
            clean_close: true,
            queued_bytes: 0,
            written_messages: 0,
            channels: std::mem::take(&mut self.counts),
        };
        self.writer.take(Item::Stats(stats.clone()))?;
        self.writer.finish(stats)
    }
}
