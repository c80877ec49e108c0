//! Opening a recording: the checks `bdg show` and `bdg replay` share, each failure one line
//! naming the file and what is wrong (not an MCAP file, truncated, damaged, not ours).

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use mcap::records::Record;
use mcap::{Summary, MAGIC};
use serde_json::Value;

use crate::recorder::metadata;
use crate::scan::{scan, ScanEnd};
use crate::{topics, RecordError};

/// One message of a recording, copied out.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawMessage {
    /// Log time: the message's header stamp, CLOCK_MONOTONIC ns.
    pub log_time: u64,
    /// MCAP sequence (the header seq, the frame index on camera channels; 32 bits).
    pub sequence: u32,
    /// The encoded message.
    pub data: Vec<u8>,
}

/// A complete MCAP file in memory, its summary and its metadata.
pub struct Recording {
    path: String,
    bytes: Vec<u8>,
    summary: Summary,
    metadata: BTreeMap<String, BTreeMap<String, String>>,
}

/// Why a file is not an MCAP at all, if it is not (shared with recovery).
pub fn check_magic(path: &str, bytes: &[u8]) -> Result<(), RecordError> {
    if bytes.is_empty() {
        return Err(RecordError::read(path, "is empty, not an MCAP file"));
    }
    if !bytes.starts_with(MAGIC) {
        return Err(RecordError::read(
            path,
            "is not an MCAP file (it does not start with the MCAP magic bytes)",
        ));
    }
    Ok(())
}

/// Read the file at `path` whole.
pub fn read_file(path: &Path) -> Result<Vec<u8>, RecordError> {
    let name = path.display().to_string();
    std::fs::read(path)
        .map_err(|error| RecordError::read(&name, format!("cannot read it: {error}")))
}

impl Recording {
    /// Open a complete recording.
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        let name = path.display().to_string();
        let bytes = read_file(path)?;
        check_magic(&name, &bytes)?;
        if bytes.len() < 2 * MAGIC.len() || !bytes.ends_with(MAGIC) {
            return Err(RecordError::read(
                &name,
                format!(
                    "is truncated: it has no MCAP footer (a recorder that was killed leaves such a \
                     file; `bdg recover {name} -o FIXED.mcap` keeps every complete chunk)"
                ),
            ));
        }
        let summary = match Summary::read(&bytes) {
            Ok(Some(summary)) => summary,
            Ok(None) => {
                return Err(RecordError::read(
                    &name,
                    "has no summary section (no channel index to read it by)",
                ))
            }
            Err(error) => {
                return Err(RecordError::read(
                    &name,
                    format!("has a damaged summary section: {error}"),
                ))
            }
        };
        let mut records = BTreeMap::new();
        for index in &summary.metadata_indexes {
            match mcap::read::metadata(&bytes, index) {
                Ok(record) => {
                    records.insert(record.name, record.metadata);
                }
                Err(error) => {
                    return Err(RecordError::read(
                        &name,
                        format!("metadata record {:?} is damaged: {error}", index.name),
                    ))
                }
            }
        }
        Ok(Recording {
            path: name,
            bytes,
            summary,
            metadata: records,
        })
    }

    /// Open a recording made by `bdg-record`: also refuses a foreign MCAP.
    pub fn open_ours(path: &Path) -> Result<Self, RecordError> {
        let recording = Self::open(path)?;
        let ours = recording.metadata.contains_key(metadata::RECORDING)
            || recording
                .summary
                .channels
                .values()
                .any(|channel| topics::spec(&channel.topic).is_some());
        if !ours {
            let mut found: Vec<&str> = recording
                .summary
                .channels
                .values()
                .map(|channel| channel.topic.as_str())
                .collect();
            found.sort();
            found.truncate(5);
            return Err(RecordError::read(
                &recording.path,
                format!(
                    "is an MCAP file but not a bdg recording: no {} metadata and none of its \
                     channels (it has {})",
                    metadata::RECORDING,
                    if found.is_empty() {
                        "no channels".to_string()
                    } else {
                        found.join(", ")
                    }
                ),
            ));
        }
        Ok(recording)
    }

    /// The file's name.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The summary (channels, schemas, statistics, indexes).
    pub fn summary(&self) -> &Summary {
        &self.summary
    }

    /// A metadata record by name.
    pub fn metadata(&self, name: &str) -> Option<&BTreeMap<String, String>> {
        self.metadata.get(name)
    }

    /// The recorder's final counts (None: it did not close cleanly).
    pub fn final_stats(&self) -> Option<Value> {
        let text = self.metadata(metadata::FINAL)?.get("stats")?;
        serde_json::from_str(text).ok()
    }

    /// Messages per topic, from the summary's statistics.
    pub fn message_counts(&self) -> BTreeMap<String, u64> {
        let mut counts = BTreeMap::new();
        for channel in self.summary.channels.values() {
            counts.insert(channel.topic.clone(), 0);
        }
        if let Some(stats) = &self.summary.stats {
            for (id, count) in &stats.channel_message_counts {
                if let Some(channel) = self.summary.channels.get(id) {
                    *counts.entry(channel.topic.clone()).or_insert(0) += count;
                }
            }
        }
        counts
    }

    /// First and last log time of any message, ns.
    pub fn time_range(&self) -> Option<(u64, u64)> {
        self.summary
            .stats
            .as_ref()
            .filter(|stats| stats.message_count > 0)
            .map(|stats| (stats.message_start_time, stats.message_end_time))
    }

    /// Every message of the `topics` asked for, in file order, per topic. One pass over the
    /// file (`crate::scan`: every length checked); a damaged chunk is an error naming the file.
    pub fn collect(
        &self,
        wanted: &[&str],
    ) -> Result<HashMap<String, Vec<RawMessage>>, RecordError> {
        let mut out: HashMap<String, Vec<RawMessage>> = wanted
            .iter()
            .map(|topic| (topic.to_string(), Vec::new()))
            .collect();
        let mut topics_by_id: HashMap<u16, String> = HashMap::new();
        let mut unknown_channel = None;
        let end = scan(&self.bytes, |record| match record {
            Record::Channel(channel) => {
                topics_by_id.insert(channel.id, channel.topic);
            }
            Record::Message { header, data } => match topics_by_id.get(&header.channel_id) {
                Some(topic) => {
                    if let Some(list) = out.get_mut(topic.as_str()) {
                        list.push(RawMessage {
                            log_time: header.log_time,
                            sequence: header.sequence,
                            data: data.into_owned(),
                        });
                    }
                }
                None => unknown_channel = unknown_channel.or(Some(header.channel_id)),
            },
            _ => {}
        })
        .map_err(|what| RecordError::read(&self.path, what))?;
        if let ScanEnd::Stopped(stopped) = end {
            return Err(RecordError::read(
                &self.path,
                format!(
                    "is damaged after {} complete chunks: {}",
                    stopped.chunks, stopped.what
                ),
            ));
        }
        if let Some(id) = unknown_channel {
            return Err(RecordError::read(
                &self.path,
                format!("has a message on channel {id}, which no channel record declares"),
            ));
        }
        Ok(out)
    }
}

/// Decode every message of `topic` in `messages` with `decode`; an undecodable one is an error
/// naming the file, the topic and the field.
pub fn decode_all<T>(
    path: &str,
    topic: &str,
    messages: &HashMap<String, Vec<RawMessage>>,
    decode: impl Fn(&[u8]) -> Result<T, crate::json::DecodeError>,
) -> Result<Vec<T>, RecordError> {
    let Some(list) = messages.get(topic) else {
        return Ok(Vec::new());
    };
    list.iter()
        .enumerate()
        .map(|(index, raw)| {
            decode(&raw.data).map_err(|error| {
                RecordError::read(
                    path,
                    format!("{topic} message {index} is malformed: {error}"),
                )
            })
        })
        .collect()
}
