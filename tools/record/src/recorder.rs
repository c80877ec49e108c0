//! The recorder: one thread takes every sample of every service of a stack (oldest first,
//! `Subscriber::for_each_new`, never only the newest), counts seq gaps, and hands copies to a
//! writer thread that encodes them (JSON, Foxglove protobuf), computes the link frames by FK and
//! writes a chunked, zstd-compressed MCAP. A chunk is closed at least every `flush_interval`
//! (≤ 1 s), so a recorder killed with SIGKILL loses at most that much; a clean stop (the stop
//! flag: SIGINT/SIGTERM) takes what is still buffered, writes the final counts and the summary.
//!
//! All the work is here, in the recorder's process: bdg-rt only publishes, as it always does.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use foxglove::messages::SceneEntity;
use foxglove::Encode;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use serde_json::Value;
use shm_schema::ports::{open_node, Subscriber, Topic};
use shm_schema::{
    monotonic_now_ns, ExecutorStatus, GraspSet, HandSense, JointCommand, JointState, ObjectCloud,
    ObjectTruth, OperatorCommand, RgbdFrame, ServiceNames, SimFault,
};

use crate::stats::{ChannelCounts, RecorderStats};
use crate::topics::{self, CHANNELS};
use crate::{json, visual, RecordError};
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
}

impl RecordingInfo {
    fn metadata(&self) -> std::collections::BTreeMap<String, String> {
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
enum Item {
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
fn boxed_frame(sample: &RgbdFrame) -> Box<RgbdFrame> {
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
fn item_bytes(item: &Item) -> u64 {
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
            send(8, s.header.seq, Item::Frame(boxed_frame(s)))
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

/// The writer side: encodes and writes, closes chunks on time, finishes the file.
struct Writer {
    path: String,
    mcap: mcap::Writer<BufWriter<File>>,
    channel_ids: HashMap<&'static str, u16>,
    model: RobotModel,
    static_scene: Vec<SceneEntity>,
    object: Option<SceneEntity>,
    last_state_stamp_ns: Option<u64>,
    flush_interval: Duration,
    last_flush: Instant,
    unflushed: bool,
    written: u64,
    queued_bytes: Arc<AtomicU64>,
    buffer: Vec<u8>,
}

impl Writer {
    fn open(
        file: File,
        options: &RecorderOptions,
        queued_bytes: Arc<AtomicU64>,
    ) -> Result<Self, RecordError> {
        let path = options.out.display().to_string();
        let failed = |what: String| RecordError::Write {
            path: path.clone(),
            what,
        };
        let mut mcap = WriteOptions::new()
            .compression(Some(Compression::Zstd))
            // zstd's fastest levels: a frame is 1.5 MB, and the recorder shares its core.
            .compression_level(1)
            // Compress on this thread: the recorder's CPU stays on its own core.
            .compression_threads(0)
            .chunk_size(Some(8 << 20))
            .library(format!("bdg-record {}", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| failed(format!("cannot start the MCAP: {e}")))?;
        let mut channel_ids = HashMap::new();
        for spec in &CHANNELS {
            let schema_id = mcap
                .add_schema(
                    spec.schema,
                    spec.encoding.schema_encoding(),
                    &topics::schema_data(spec),
                )
                .map_err(|e| failed(format!("cannot add schema {}: {e}", spec.schema)))?;
            let channel_id = mcap
                .add_channel(
                    schema_id,
                    spec.topic,
                    spec.encoding.message_encoding(),
                    &Default::default(),
                )
                .map_err(|e| failed(format!("cannot add channel {}: {e}", spec.topic)))?;
            channel_ids.insert(spec.topic, channel_id);
        }
        mcap.write_metadata(&Metadata {
            name: metadata::RECORDING.into(),
            metadata: options.info.metadata(),
        })
        .map_err(|e| failed(format!("cannot write the metadata: {e}")))?;
        // Schemas, channels and metadata reach the disk before the first message.
        mcap.flush()
            .map_err(|e| failed(format!("cannot write: {e}")))?;
        Ok(Writer {
            path,
            mcap,
            channel_ids,
            static_scene: visual::robot_and_table(&options.model, options.table.as_ref()),
            model: options.model.clone(),
            object: None,
            last_state_stamp_ns: None,
            flush_interval: options.flush_interval,
            last_flush: Instant::now(),
            unflushed: false,
            written: 0,
            queued_bytes,
            buffer: Vec::new(),
        })
    }

    fn failed(&self, what: String) -> RecordError {
        RecordError::Write {
            path: self.path.clone(),
            what,
        }
    }

    fn write(
        &mut self,
        topic: &'static str,
        stamp_ns: u64,
        seq: u64,
        data: &[u8],
    ) -> Result<(), RecordError> {
        let Some(&channel_id) = self.channel_ids.get(topic) else {
            return Err(self.failed(format!("no channel {topic}")));
        };
        let header = MessageHeader {
            channel_id,
            sequence: seq as u32,
            log_time: stamp_ns,
            publish_time: stamp_ns,
        };
        self.mcap
            .write_to_known_channel(&header, data)
            .map_err(|e| self.failed(format!("cannot write a {topic} message: {e}")))?;
        self.written += 1;
        self.unflushed = true;
        Ok(())
    }

    fn write_json(
        &mut self,
        topic: &'static str,
        stamp_ns: u64,
        seq: u64,
        value: &Value,
    ) -> Result<(), RecordError> {
        let bytes = serde_json::to_vec(value)
            .map_err(|e| self.failed(format!("cannot encode a {topic} message: {e}")))?;
        self.write(topic, stamp_ns, seq, &bytes)
    }

    fn write_proto<M: Encode>(
        &mut self,
        topic: &'static str,
        stamp_ns: u64,
        seq: u64,
        message: &M,
    ) -> Result<(), RecordError> {
        let mut buffer = std::mem::take(&mut self.buffer);
        buffer.clear();
        let encoded = message.encode(&mut buffer);
        let result = match encoded {
            Ok(()) => self.write(topic, stamp_ns, seq, &buffer),
            Err(e) => Err(self.failed(format!("cannot encode a {topic} message: {e}"))),
        };
        self.buffer = buffer;
        result
    }

    fn write_scene(&mut self, stamp_ns: u64) -> Result<(), RecordError> {
        let mut entities = self.static_scene.clone();
        entities.extend(self.object.clone());
        let update = visual::scene_update(stamp_ns, &entities);
        self.write_proto(topics::SCENE, stamp_ns, 0, &update)
    }

    fn take(&mut self, item: Item) -> Result<(), RecordError> {
        let bytes = item_bytes(&item);
        match item {
            Item::Command(c) => self.write_json(
                topics::JOINT_COMMAND,
                c.header.stamp_ns,
                c.header.seq,
                &json::joint_command(&c),
            )?,
            Item::State(s) => {
                let (stamp, seq) = (s.header.stamp_ns, s.header.seq);
                self.write_json(topics::JOINT_STATE, stamp, seq, &json::joint_state(&s))?;
                if let Some(frames) = visual::link_transforms(&self.model, &s) {
                    self.write_proto(topics::TF, stamp, seq, &frames)?;
                }
                if self.last_state_stamp_ns.is_none() {
                    self.write_scene(stamp)?;
                }
                self.last_state_stamp_ns = Some(stamp);
            }
            Item::Sense(s) => self.write_json(
                topics::HAND_SENSE,
                s.header.stamp_ns,
                s.header.seq,
                &json::hand_sense(&s),
            )?,
            Item::Status(s) => self.write_json(
                topics::EXECUTOR_STATUS,
                s.header.stamp_ns,
                s.header.seq,
                &json::executor_status(&s),
            )?,
            Item::Truth(t) => {
                let (stamp, seq) = (t.header.stamp_ns, t.header.seq);
                self.write_json(topics::OBJECT_TRUTH, stamp, seq, &json::object_truth(&t))?;
                self.write_proto(topics::TF, stamp, seq, &visual::object_transform(&t))?;
                if self.object.is_none() {
                    self.object = Some(visual::object_entity(&t));
                }
            }
            Item::Grasp(g) => self.write_json(
                topics::GRASP_SET,
                g.header.stamp_ns,
                g.header.seq,
                &json::grasp_set(&g),
            )?,
            Item::Operator(o) => self.write_json(
                topics::OPERATOR_COMMAND,
                o.header.stamp_ns,
                o.header.seq,
                &json::operator_command(&o),
            )?,
            Item::Fault(f) => self.write_json(
                topics::SIM_FAULT,
                f.header.stamp_ns,
                f.header.seq,
                &json::sim_fault(&f),
            )?,
            Item::Frame(frame) => {
                let frame = &*frame;
                let (stamp, seq) = (frame.header.stamp_ns, frame.header.seq);
                self.write_proto(topics::CAMERA_RGB, stamp, seq, &visual::rgb_image(frame))?;
                self.write_proto(
                    topics::CAMERA_DEPTH,
                    stamp,
                    seq,
                    &visual::depth_image(frame),
                )?;
                self.write_proto(
                    topics::CAMERA_CALIBRATION,
                    stamp,
                    seq,
                    &visual::calibration(frame),
                )?;
                self.write_proto(topics::TF, stamp, seq, &visual::camera_transform(frame))?;
            }
            Item::Cloud(c) => {
                let (stamp, seq) = (c.header.stamp_ns, c.header.seq);
                self.write_proto(topics::OBJECT_CLOUD, stamp, seq, &visual::point_cloud(&c))?;
                self.write_json(
                    topics::OBJECT_CLOUD_STATUS,
                    stamp,
                    seq,
                    &json::object_cloud_status(&c),
                )?;
            }
            Item::Stats(mut stats) => {
                stats.written_messages = self.written;
                self.write_json(topics::RECORDER, stats.stamp_ns, 0, &stats.json())?;
                if let Some(stamp) = self.last_state_stamp_ns {
                    self.write_scene(stamp)?;
                }
                if stats.clean_close {
                    self.mcap
                        .write_metadata(&Metadata {
                            name: metadata::FINAL.into(),
                            metadata: [("stats".to_string(), stats.json().to_string())]
                                .into_iter()
                                .collect(),
                        })
                        .map_err(|e| self.failed(format!("cannot write the final counts: {e}")))?;
                }
            }
        }
        self.queued_bytes.fetch_sub(bytes, Ordering::Relaxed);
        Ok(())
    }

    fn flush_if_due(&mut self) -> Result<(), RecordError> {
        if self.unflushed && self.last_flush.elapsed() >= self.flush_interval {
            self.mcap
                .flush()
                .map_err(|e| self.failed(format!("cannot write a chunk: {e}")))?;
            self.unflushed = false;
            self.last_flush = Instant::now();
        }
        Ok(())
    }

    fn run(mut self, items: mpsc::Receiver<Item>) -> Result<RecorderReport, RecordError> {
        let mut final_stats = RecorderStats::default();
        loop {
            match items.recv_timeout(self.flush_interval / 4) {
                Ok(item) => {
                    if let Item::Stats(stats) = &item {
                        final_stats = stats.clone();
                    }
                    self.take(item)?;
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
            self.flush_if_due()?;
        }
        self.mcap
            .finish()
            .map_err(|e| self.failed(format!("cannot finish the MCAP: {e}")))?;
        let path = self.path.clone();
        let mut inner = self.mcap.into_inner();
        let failed = |e: std::io::Error| RecordError::Write {
            path: path.clone(),
            what: format!("cannot write: {e}"),
        };
        inner.flush().map_err(failed)?;
        let file = inner.get_ref();
        file.sync_all().map_err(failed)?;
        let file_bytes = file.metadata().map(|m| m.len()).unwrap_or(0);
        final_stats.written_messages = self.written;
        Ok(RecorderReport {
            stats: final_stats,
            written_messages: self.written,
            file_bytes,
        })
    }
}
