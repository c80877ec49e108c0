//! `bdg recover`: a file left by a recorder that was killed (no summary, no footer, perhaps a
//! chunk cut off mid-write) → a valid MCAP holding every schema, channel, metadata record and
//! message up to the last complete chunk. Records are read in file order until the first one
//! that is cut off or does not parse; a chunk counts only if all of it decompresses and parses.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use mcap::records::{MessageHeader, Metadata, Record};
use mcap::{Compression, WriteOptions};

use crate::reader::{check_magic, read_file};
use crate::recorder::metadata;
use crate::scan::{scan, ScanEnd};
use crate::{topics, RecordError};

/// What a recovery kept.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecoverReport {
    /// Messages kept, per topic.
    pub messages: BTreeMap<String, u64>,
    /// Complete chunks read before the damage (None: the file was complete).
    pub chunks: Option<usize>,
    /// Last log time kept, ns.
    pub last_log_time: Option<u64>,
    /// Whether the input was already a complete MCAP (it reached its data-end record).
    pub was_complete: bool,
    /// Where and why the scan stopped, when it did not reach the end of the data.
    pub stopped: Option<String>,
}

impl RecoverReport {
    /// All messages kept.
    pub fn total(&self) -> u64 {
        self.messages.values().sum()
    }
}

struct Kept {
    schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    channels: BTreeMap<u16, mcap::records::Channel>,
    messages: Vec<(MessageHeader, Vec<u8>)>,
    metadata: Vec<Metadata>,
}

/// Recover `input` into `output` (never the same file).
pub fn recover(input: &Path, output: &Path) -> Result<RecoverReport, RecordError> {
    let name = input.display().to_string();
    let out_name = output.display().to_string();
    if let (Ok(a), Ok(b)) = (input.canonicalize(), output.canonicalize()) {
        if a == b {
            return Err(RecordError::read(
                &name,
                "is also the output: write the recovered file elsewhere",
            ));
        }
    }
    let bytes = read_file(input)?;
    check_magic(&name, &bytes)?;

    let mut kept = Kept {
        schemas: BTreeMap::new(),
        channels: BTreeMap::new(),
        messages: Vec::new(),
        metadata: Vec::new(),
    };
    let end = scan(&bytes, |record| match record {
        Record::Schema { header, data } => {
            kept.schemas
                .insert(header.id, (header.name, header.encoding, data.into_owned()));
        }
        Record::Channel(channel) => {
            kept.channels.insert(channel.id, channel);
        }
        Record::Message { header, data } => kept.messages.push((header, data.into_owned())),
        Record::Metadata(record) => kept.metadata.push(record),
        _ => {}
    })
    .map_err(|what| RecordError::read(&name, what))?;
    let (chunks, was_complete, stopped) = match end {
        ScanEnd::DataEnd => (None, true, None),
        ScanEnd::Stopped(stopped) => (Some(stopped.chunks), false, Some(stopped.what)),
    };

    let ours = kept.metadata.iter().any(|m| m.name == metadata::RECORDING)
        || kept
            .channels
            .values()
            .any(|channel| topics::spec(&channel.topic).is_some());
    if !ours {
        return Err(RecordError::read(
            &name,
            format!(
                "is not a bdg recording: nothing of one before {} (no {} metadata and none of \
                 its channels in a complete chunk)",
                stopped.as_deref().unwrap_or("its end"),
                metadata::RECORDING
            ),
        ));
    }
    write_recovered(&out_name, output, &kept)?;

    let mut messages: BTreeMap<String, u64> = kept
        .channels
        .values()
        .map(|channel| (channel.topic.clone(), 0))
        .collect();
    for (header, _) in &kept.messages {
        if let Some(channel) = kept.channels.get(&header.channel_id) {
            *messages.entry(channel.topic.clone()).or_insert(0) += 1;
        }
    }
    Ok(RecoverReport {
        messages,
        chunks,
        last_log_time: kept.messages.iter().map(|(h, _)| h.log_time).max(),
        was_complete,
        stopped,
    })
}

fn write_recovered(name: &str, output: &Path, kept: &Kept) -> Result<(), RecordError> {
    let failed = |what: String| RecordError::Write {
        path: name.to_string(),
        what,
    };
    let file = File::create(output).map_err(|e| failed(format!("cannot create it: {e}")))?;
    let mut writer = WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .compression_level(1)
        .compression_threads(0)
        .library(format!("bdg recover {}", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(|e| failed(format!("cannot start the MCAP: {e}")))?;
    for (id, (schema_name, encoding, data)) in &kept.schemas {
        writer
            .add_schema_with_id(*id, schema_name, encoding, data)
            .map_err(|e| failed(format!("schema {schema_name}: {e}")))?;
    }
    for channel in kept.channels.values() {
        let schema_id = if kept.schemas.contains_key(&channel.schema_id) {
            channel.schema_id
        } else {
            0
        };
        writer
            .add_channel_with_id(
                channel.id,
                schema_id,
                &channel.topic,
                &channel.message_encoding,
                &channel.metadata,
            )
            .map_err(|e| failed(format!("channel {}: {e}", channel.topic)))?;
    }
    for record in &kept.metadata {
        writer
            .write_metadata(record)
            .map_err(|e| failed(format!("metadata {}: {e}", record.name)))?;
    }
    for (header, data) in &kept.messages {
        if !kept.channels.contains_key(&header.channel_id) {
            continue;
        }
        writer
            .write_to_known_channel(header, data)
            .map_err(|e| failed(format!("cannot write a message: {e}")))?;
    }
    writer
        .finish()
        .map_err(|e| failed(format!("cannot finish the MCAP: {e}")))?;
    let mut inner = writer.into_inner();
    inner
        .flush()
        .map_err(|e| failed(format!("cannot write: {e}")))?;
    Ok(())
}
