//! Writing a recording without a running stack: messages handed over one by one (an imported
//! teleoperation episode, a synthesised trial) go through the recorder's own writer, so such a
//! file has exactly the channels, encodings and metadata of one `bdg-record` wrote, and every
//! reader of recordings (`bdg show`, `bdg dataset build`) reads it the same way.

use std::fs::File;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

use bdg_model::RobotModel;
use shm_schema::{
    ExecutorStatus, GraspSet, JointCommand, JointState, ObjectTruth, RgbdFrame, ServiceNames,
};

use crate::recorder::{item_bytes, Item, RecorderOptions, RecorderReport, RecordingInfo};
use crate::stats::RecorderStats;
use crate::writer::Writer;
use crate::RecordError;

/// An MCAP recording written message by message, in the order given.
pub struct TrialWriter {
    writer: Writer,
    queued_bytes: Arc<AtomicU64>,
}

impl TrialWriter {
    /// Create `path` with the `bdg.recording` metadata of `info`; `model` gives the link frames.
    pub fn create(
        path: &Path,
        info: RecordingInfo,
        model: RobotModel,
    ) -> Result<Self, RecordError> {
        let name = path.display().to_string();
        let file = File::create(path).map_err(|error| RecordError::Write {
            path: name.clone(),
            what: format!("cannot create it: {error}"),
        })?;
        let names = ServiceNames::new(&info.prefix).map_err(|error| RecordError::Write {
            path: name,
            what: format!("prefix {:?}: {error}", info.prefix),
        })?;
        let options = RecorderOptions::new(names, path.to_path_buf(), info, model);
        let queued_bytes = Arc::new(AtomicU64::new(0));
        let writer = Writer::open(file, &options, Arc::clone(&queued_bytes))?;
        Ok(TrialWriter {
            writer,
            queued_bytes,
        })
    }

    fn take(&mut self, item: Item) -> Result<(), RecordError> {
        // The writer subtracts what it takes from the queue count; keep the count balanced.
        self.queued_bytes
            .fetch_add(item_bytes(&item), Ordering::Relaxed);
        self.writer.take(item)
    }

    /// A robot state (and the link frames by FK).
    pub fn joint_state(&mut self, state: &JointState) -> Result<(), RecordError> {
        self.take(Item::State(Box::new(*state)))
    }

    /// A joint command.
    pub fn joint_command(&mut self, command: &JointCommand) -> Result<(), RecordError> {
        self.take(Item::Command(*command))
    }

    /// An executor status.
    pub fn executor_status(&mut self, status: &ExecutorStatus) -> Result<(), RecordError> {
        self.take(Item::Status(Box::new(*status)))
    }

    /// The object's ground truth.
    pub fn object_truth(&mut self, truth: &ObjectTruth) -> Result<(), RecordError> {
        self.take(Item::Truth(Box::new(*truth)))
    }

    /// A goal.
    pub fn grasp_set(&mut self, set: Box<GraspSet>) -> Result<(), RecordError> {
        self.take(Item::Grasp(set))
    }

    /// A camera frame (RGB, depth, calibration and the camera's pose on `/tf`).
    pub fn frame(&mut self, frame: Box<RgbdFrame>) -> Result<(), RecordError> {
        self.take(Item::Frame(frame))
    }

    /// Finish the file: the final counts (no services were received: the channels list is
    /// empty), the summary, the footer.
    pub fn finish(mut self, stamp_ns: u64) -> Result<RecorderReport, RecordError> {
        let stats = RecorderStats {
            stamp_ns,
            clean_close: true,
            ..RecorderStats::default()
        };
        self.take(Item::Stats(stats.clone()))?;
        self.writer.finish(stats)
    }
}
