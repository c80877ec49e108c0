//! The recorder: one thread takes every sample of every service of a stack (oldest first,
//! `Subscriber::for_each_new`, never only the newest), counts seq gaps, and hands copies to a
//! writer thread that encodes them (JSON, Foxglove protobuf), computes the link frames by FK and
//! writes a chunked, zstd-compressed MCAP. A chunk is closed at least every `flush_interval`
//! (≤ 1 s), so a recorder killed with SIGKILL loses at most that much; a clean stop (the stop
//! flag: SIGINT/SIGTERM) takes what is still buffered, writes the final counts and the summary.
//!
//! All the work is here, in the recorder's process: bdg-rt only publishes, as it always does.

use std::fs::File;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use shm_schema::ports::{open_node, Subscriber, Topic};
use shm_schema::{
    monotonic_now_ns, ExecutorStatus, GraspSet, HandSense, JointCommand, JointState, ObjectCloud,
    ObjectTruth, OperatorCommand, RgbdFrame, ServiceNames, SimFault,
};

use crate::stats::{ChannelCounts, RecorderStats};
use crate::topics;
use crate::writer::Writer;
use crate::RecordError;
use bdg_model::RobotModel;

/// Metadata record names.
pub mod metadata {
    /// What was recorded and with what: scene, configuration, version, seed.
    pub const RECORDING: &str = "bdg.recording";
    /// The recorder's final counts, written at a clean close only.
    pub const FINAL: &str = "bdg.recorder_final";
}

/// What a recording was made with, written as the `bdg.recording` metadata record.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RecordingInfo {
    /// Service prefix of the stack.
    pub prefix: String,
    /// The scene file, if one was named.
    pub scene_path: Option<String>,
    /// The scene as TOML (the built-in one when none was named).
    pub scene_toml: String,
    /// The stack configuration file, if one was named.
    pub config_path: Option<String>,
    /// The stack configuration (TOML), if known.
    pub config_toml: Option<String>,
    /// The URDF the executor and the recorder's FK use (None: the project's own model).
    pub urdf: Option<String>,
    /// A seed, if the run had one.
    pub seed: Option<String>,
    /// More keys for the record (a recording written by a tool: where its data came from).
    pub extra: std::collections::BTreeMap<String, String>,
}

impl RecordingInfo {
    pub(crate) fn metadata(&self) -> std::collections::BTreeMap<String, String> {
        let mut map = std::collections::BTreeMap::new();
        map.insert("version".into(), env!("CARGO_PKG_VERSION").into());
        map.insert("git_revision".into(), crate::GIT_REVISION.into());
        map.insert("prefix".into(), self.prefix.clone());
        map.insert(
            "scene_path".into(),
            self.scene_path.clone().unwrap_or_else(|| "built-in".into()),
        );
        map.insert("scene".into(), self.scene_toml.clone());
        if let Some(path) = &self.config_path {
            map.insert("config_path".into(), path.clone());
        }
        if let Some(config) = &self.config_toml {
            map.insert("config".into(), config.clone());
        }
        map.insert(
            "urdf".into(),
            self.urdf.clone().unwrap_or_else(|| "own".into()),
        );
        if let Some(seed) = &self.seed {
            map.insert("seed".into(), seed.clone());
        }
        for (key, value) in &self.extra {
            map.entry(key.clone()).or_insert_with(|| value.clone());
        }
        map
    }
}

/// How to record.
#[derive(Debug, Clone)]
pub struct RecorderOptions {
    /// The stack's services.
    pub names: ServiceNames,
    /// The file to write.
    pub out: PathBuf,
    /// The metadata.
    pub info: RecordingInfo,
    /// The model for the link frames and the scene's boxes.
    pub model: RobotModel,
    /// The scene's table, drawn in the 3D panel.
    pub table: Option<bdg_sim::TableSpec>,
    /// A chunk is closed at least this often (≤ 1 s: what a SIGKILL may lose).
    pub flush_interval: Duration,
    /// How often the services are drained.
    pub poll_interval: Duration,
    /// Frames are dropped (and counted) rather than queued beyond this many bytes.
    pub max_queued_bytes: u64,
}

impl RecorderOptions {
    /// Defaults: chunks closed every 0.5 s, services drained every 2 ms (the smallest buffer,
    /// 3 frames, lasts 200 ms at 15 Hz and the 8 states 160 ms at 50 Hz), 1 GiB of queue.
    pub fn new(names: ServiceNames, out: PathBuf, info: RecordingInfo, model: RobotModel) -> Self {
        RecorderOptions {
            names,
            out,
            info,
            model,
            table: None,
            flush_interval: Duration::from_millis(500),
            poll_interval: Duration::from_millis(2),
            max_queued_bytes: 1 << 30,
        }
    }
}

/// What a finished recording holds.
#[derive(Debug, Clone)]
pub struct RecorderReport {
    /// The final counts.
    pub stats: RecorderStats,
    /// Messages written (all channels).
    pub written_messages: u64,
    /// Size of the file, bytes.
    pub file_bytes: u64,
}

/// One sample on its way to the writer.
pub(crate) enum Item {
    Command(JointCommand),
    State(Box<JointState>),
    Sense(Box<HandSense>),
    Status(Box<ExecutorStatus>),
    Truth(Box<ObjectTruth>),
    Grasp(Box<GraspSet>),
    Operator(OperatorCommand),
    Fault(SimFault),
    Frame(Box<RgbdFrame>),
    Cloud(Box<ObjectCloud>),
    Stats(RecorderStats),
}

/// A heap copy of a frame in shared memory, made without the 1.5 MB struct ever being on a stack.
pub(crate) fn boxed_frame(sample: &RgbdFrame) -> Box<RgbdFrame> {
    let mut slot = Box::<RgbdFrame>::new_uninit();
    // SAFETY: `RgbdFrame: Copy` (plain integers and floats); the source is shared memory and the
    // destination a fresh allocation of the same type, so they cannot overlap, and the copy
    // initialises every byte.
    unsafe {
        core::ptr::copy_nonoverlapping(sample as *const RgbdFrame, slot.as_mut_ptr(), 1);
        slot.assume_init()
    }
}

/// Bytes a queued item holds (only frames and clouds matter).
pub(crate) fn item_bytes(item: &Item) -> u64 {
    match item {
        Item::Frame(_) => core::mem::size_of::<RgbdFrame>() as u64,
        Item::Cloud(_) => core::mem::size_of::<ObjectCloud>() as u64,
        _ => 0,
    }
}

/// Every subscriber of the recorder, with its counts.
struct Ports {
    command: Subscriber<JointCommand>,
    state: Subscriber<JointState>,
    sense: Subscriber<HandSense>,
    status: Subscriber<ExecutorStatus>,
    truth: Subscriber<ObjectTruth>,
    grasp: Subscriber<GraspSet>,
    operator: Subscriber<OperatorCommand>,
    fault: Subscriber<SimFault>,
    frame: Subscriber<RgbdFrame>,
    cloud: Subscriber<ObjectCloud>,
}

/// Index of each service's counts in [`RecorderStats::channels`].
const SERVICES: [&str; 10] = [
    topics::JOINT_COMMAND,
    topics::JOINT_STATE,
    topics::HAND_SENSE,
    topics::EXECUTOR_STATUS,
    topics::OBJECT_TRUTH,
    topics::GRASP_SET,
    topics::OPERATOR_COMMAND,
    topics::SIM_FAULT,
    topics::CAMERA_RGB,
    topics::OBJECT_CLOUD,
];

struct Receiver {
    ports: Ports,
    counts: Vec<ChannelCounts>,
    queued_bytes: Arc<AtomicU64>,
    max_queued_bytes: u64,
    to_writer: mpsc::Sender<Item>,
}

impl Receiver {
    /// Take everything waiting on every service; false when the writer has gone.
    fn drain(&mut self) -> Result<bool, RecordError> {
        let mut alive = true;
        let Receiver {
            ports,
            counts,
            queued_bytes,
            max_queued_bytes,
            to_writer,
        } = self;
        let mut send = |index: usize, seq: u64, item: Item| {
            counts[index].take(seq);
            let bytes = item_bytes(&item);
            if bytes > 0 && queued_bytes.load(Ordering::Relaxed) + bytes > *max_queued_bytes {
                counts[index].dropped += 1;
                return;
            }
            queued_bytes.fetch_add(bytes, Ordering::Relaxed);
            if to_writer.send(item).is_err() {
                alive = false;
            }
        };
        fn each<T: Topic>(
            subscriber: &Subscriber<T>,
            visit: impl FnMut(&T),
        ) -> Result<usize, RecordError> {
            subscriber
                .for_each_new(visit)
                .map_err(|error| RecordError::Port(error.to_string()))
        }
        each(&ports.command, |s| send(0, s.header.seq, Item::Command(*s)))?;
        each(&ports.state, |s| {
            send(1, s.header.seq, Item::State(Box::new(*s)))
        })?;
        each(&ports.sense, |s| {
            send(2, s.header.seq, Item::Sense(Box::new(*s)))
        })?;
        each(&ports.status, |s| {
            send(3, s.header.seq, Item::Status(Box::new(*s)))
        })?;
        each(&ports.truth, |s| {
            send(4, s.header.seq, Item::Truth(Box::new(*s)))
        })?;
        each(&ports.grasp, |s| {
            send(5, s.header.seq, Item::Grasp(Box::new(*s)))
        })?;
        each(&ports.operator, |s| {
            send(6, s.header.seq, Item::Operator(*s))
        })?;
        each(&ports.fault, |s| send(7, s.header.seq, Item::Fault(*s)))?;
        each(&ports.frame, |s| {
            send(8, s.frame_index, Item::Frame(boxed_frame(s)))
        })?;
        each(&ports.cloud, |s| {
            send(9, s.header.seq, Item::Cloud(Box::new(*s)))
        })?;
        Ok(alive)
    }

    fn snapshot(&self, started: Instant, clean_close: bool) -> RecorderStats {
        RecorderStats {
            stamp_ns: monotonic_now_ns(),
            elapsed_s: started.elapsed().as_secs_f64(),
            clean_close,
            queued_bytes: self.queued_bytes.load(Ordering::Relaxed),
            written_messages: 0,
            channels: self.counts.clone(),
        }
    }
}

/// Record the stack under `options.names` until `stop` is set. `on_ready` runs once every
/// subscriber exists: a publisher that starts afterwards loses nothing to the recorder.
pub fn record(
    options: RecorderOptions,
    stop: &AtomicBool,
    on_ready: impl FnOnce(),
) -> Result<RecorderReport, RecordError> {
    let file = File::create(&options.out).map_err(|error| RecordError::Write {
        path: options.out.display().to_string(),
        what: format!("cannot create it: {error}"),
    })?;
    let node = open_node(&format!("bdg-record-{}", std::process::id()))
        .map_err(|error| RecordError::Port(error.to_string()))?;
    let names = &options.names;
    let port = |error: shm_schema::ports::PortError| RecordError::Port(error.to_string());
    let ports = Ports {
        command: Subscriber::for_topic(&node, names).map_err(port)?,
        state: Subscriber::for_topic(&node, names).map_err(port)?,
        sense: Subscriber::for_topic(&node, names).map_err(port)?,
        status: Subscriber::for_topic(&node, names).map_err(port)?,
        truth: Subscriber::for_topic(&node, names).map_err(port)?,
        grasp: Subscriber::for_topic(&node, names).map_err(port)?,
        operator: Subscriber::for_topic(&node, names).map_err(port)?,
        fault: Subscriber::for_topic(&node, names).map_err(port)?,
        frame: Subscriber::for_topic(&node, names).map_err(port)?,
        cloud: Subscriber::for_topic(&node, names).map_err(port)?,
    };

    let (to_writer, from_receiver) = mpsc::channel();
    let queued_bytes = Arc::new(AtomicU64::new(0));
    let writer = Writer::open(file, &options, Arc::clone(&queued_bytes))?;
    let writer_thread = std::thread::Builder::new()
        .name("bdg-record-writer".into())
        .spawn(move || writer.run(from_receiver))
        .map_err(|error| RecordError::Write {
            path: options.out.display().to_string(),
            what: format!("cannot start the writer thread: {error}"),
        })?;

    let mut receiver = Receiver {
        ports,
        counts: SERVICES
            .iter()
            .map(|topic| ChannelCounts::new(topic))
            .collect(),
        queued_bytes,
        max_queued_bytes: options.max_queued_bytes,
        to_writer,
    };
    on_ready();
    let started = Instant::now();
    let mut last_stats = Instant::now();
    let mut writer_alive = true;
    while writer_alive && !stop.load(Ordering::Relaxed) {
        writer_alive = receiver.drain()?;
        if last_stats.elapsed() >= Duration::from_secs(1) {
            last_stats = Instant::now();
            let stats = receiver.snapshot(started, false);
            writer_alive &= receiver.to_writer.send(Item::Stats(stats)).is_ok();
        }
        std::thread::sleep(options.poll_interval);
    }
    // Whatever the services still buffer belongs to the recording.
    if writer_alive {
        receiver.drain()?;
        let stats = receiver.snapshot(started, true);
        let _ = receiver.to_writer.send(Item::Stats(stats));
    }
    drop(receiver);
    match writer_thread.join() {
        Ok(result) => result,
        Err(_) => Err(RecordError::Write {
            path: options.out.display().to_string(),
            what: "the writer thread panicked".into(),
        }),
    }
}
