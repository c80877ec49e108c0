//! The recorder's writer thread: encodes each sample (JSON for the stack's messages, Foxglove
//! protobuf for the camera, the cloud and the frames), computes the link frames by FK, writes
//! the MCAP and closes a chunk at least every `flush_interval`, so a killed recorder loses at
//! most that much.

use std::collections::HashMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use foxglove::messages::SceneEntity;
use foxglove::Encode;
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use serde_json::Value;

use crate::recorder::{item_bytes, metadata, Item, RecorderOptions, RecorderReport};
use crate::stats::RecorderStats;
use crate::topics::{self, CHANNELS};
use crate::{json, visual, RecordError};
use bdg_model::RobotModel;

/// The writer side: encodes and writes, closes chunks on time, finishes the file.
pub(crate) struct Writer {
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
    pub(crate) fn open(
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

    pub(crate) fn take(&mut self, item: Item) -> Result<(), RecordError> {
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
                // Sequence: the camera's frame index (the header's seq skips states by design).
                let (stamp, seq) = (frame.header.stamp_ns, frame.frame_index);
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

    pub(crate) fn run(
        mut self,
        items: mpsc::Receiver<Item>,
    ) -> Result<RecorderReport, RecordError> {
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
        self.finish(final_stats)
    }

    /// Write the summary and close the file.
    pub(crate) fn finish(
        mut self,
        mut final_stats: RecorderStats,
    ) -> Result<RecorderReport, RecordError> {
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
