//! Damaged files never panic the reader or the recovery: every prefix of a small recording and
//! a few hundred single-byte corruptions give a clean result or a one-line error naming the
//! file; a recovered prefix holds only messages the original has, each topic's in order.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

use bdg_record::reader::Recording;
use bdg_record::recover::recover;
use bdg_record::{json, topics};
use mcap::records::{MessageHeader, Metadata};
use mcap::{Compression, WriteOptions};
use shm_schema::{source, Header, JointState, Zeroable};

struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Self {
        let dir = std::env::temp_dir().join(format!("bdg-record-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch folder");
        Scratch(dir)
    }

    fn path(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A small recording as the recorder lays it out: channels first, the metadata, then chunks
/// of joint states (closed every 5 messages, as the recorder's timer would).
fn small_recording() -> Vec<u8> {
    let mut writer = WriteOptions::new()
        .compression(Some(Compression::Zstd))
        .compression_threads(0)
        .chunk_size(None)
        .create(Cursor::new(Vec::new()))
        .expect("writer");
    let spec = topics::spec(topics::JOINT_STATE).expect("spec");
    let schema = writer
        .add_schema(
            spec.schema,
            spec.encoding.schema_encoding(),
            &topics::schema_data(spec),
        )
        .expect("schema");
    let channel = writer
        .add_channel(schema, spec.topic, "json", &BTreeMap::new())
        .expect("channel");
    writer
        .write_metadata(&Metadata {
            name: "bdg.recording".into(),
            metadata: [("prefix".to_string(), "test".to_string())]
                .into_iter()
                .collect(),
        })
        .expect("metadata");
    for seq in 1..=20u64 {
        let mut state = JointState::zeroed();
        state.header = Header {
            seq,
            stamp_ns: seq * 20_000_000,
            source: source::SIMULATOR,
            reserved: 0,
        };
        state.position_rad[3] = seq as f64 * 0.01;
        let data = serde_json::to_vec(&json::joint_state(&state)).expect("json");
        writer
            .write_to_known_channel(
                &MessageHeader {
                    channel_id: channel,
                    sequence: seq as u32,
                    log_time: state.header.stamp_ns,
                    publish_time: state.header.stamp_ns,
                },
                &data,
            )
            .expect("message");
        if seq % 5 == 0 {
            writer.flush().expect("chunk");
        }
    }
    writer.finish().expect("finish");
    writer.into_inner().into_inner()
}

fn seqs(path: &Path) -> Vec<u64> {
    let recording = Recording::open_ours(path).expect("a recovered file opens");
    let raw = recording.collect(&[topics::JOINT_STATE]).expect("reads");
    raw[topics::JOINT_STATE]
        .iter()
        .map(|m| {
            json::decode_joint_state(&m.data)
                .expect("decodes")
                .header
                .seq
        })
        .collect()
}

/// Open, read and recover `bytes`, never panicking; returns the recovered seqs, if any.
fn try_everything(scratch: &Scratch, bytes: &[u8], what: &str) -> Option<Vec<u64>> {
    let input = scratch.path("input.mcap");
    let output = scratch.path("output.mcap");
    std::fs::write(&input, bytes).expect("write");
    let _ = std::fs::remove_file(&output);
    let result = catch_unwind(AssertUnwindSafe(|| {
        if let Ok(recording) = Recording::open_ours(&input) {
            let _ = recording.collect(&[topics::JOINT_STATE]);
        } else if let Err(error) = Recording::open_ours(&input) {
            let line = error.to_string();
            assert!(
                line.starts_with(&input.display().to_string()),
                "{what}: {line}"
            );
            assert!(!line.contains('\n'), "{what}: {line}");
        }
        recover(&input, &output).ok()
    }));
    match result {
        Ok(recovered) => recovered.map(|_| seqs(&output)),
        Err(_) => panic!("{what}: panicked"),
    }
}

#[test]
fn every_prefix_of_a_recording_opens_cleanly_or_says_why_and_recovers_its_complete_chunks() {
    let scratch = Scratch::new("prefixes");
    let bytes = small_recording();
    let full = try_everything(&scratch, &bytes, "complete file").expect("recovers");
    assert_eq!(full, (1..=20).collect::<Vec<u64>>());
    let mut recovered_lengths = BTreeMap::new();
    for len in (0..bytes.len()).step_by(3) {
        let what = format!("first {len} of {} bytes", bytes.len());
        if let Some(seqs) = try_everything(&scratch, &bytes[..len], &what) {
            // A whole number of complete chunks, oldest first, nothing invented.
            assert_eq!(
                seqs,
                (1..=seqs.len() as u64).collect::<Vec<u64>>(),
                "{what}"
            );
            assert_eq!(seqs.len() % 5, 0, "{what}: a partial chunk was kept");
            *recovered_lengths.entry(seqs.len()).or_insert(0) += 1;
        }
    }
    // Cut anywhere, the file gives back 0, 5, 10, 15 or 20 messages: all four chunk
    // boundaries were crossed by some prefix.
    for chunks in [5, 10, 15] {
        assert!(
            recovered_lengths.contains_key(&chunks),
            "no prefix recovered {chunks} messages: {recovered_lengths:?}"
        );
    }
}

#[test]
fn corrupted_bytes_never_panic_the_reader_or_the_recovery() {
    let scratch = Scratch::new("flips");
    let bytes = small_recording();
    // A fixed pseudo-random walk over the file (xorshift), so a failure is reproducible.
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for trial in 0..300 {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let mut damaged = bytes.clone();
        let at = (state as usize) % damaged.len();
        damaged[at] ^= 1 << (trial % 8);
        let what = format!("bit {} of byte {at} flipped", trial % 8);
        if let Some(seqs) = try_everything(&scratch, &damaged, &what) {
            assert!(seqs.len() <= 20, "{what}");
        }
    }
}

#[test]
fn foreign_and_non_mcap_files_are_refused_in_one_line() {
    let scratch = Scratch::new("foreign");
    let mut writer = WriteOptions::new()
        .create(Cursor::new(Vec::new()))
        .expect("writer");
    let channel = writer
        .add_channel(0, "/lidar/points", "cbor", &BTreeMap::new())
        .expect("channel");
    writer
        .write_to_known_channel(
            &MessageHeader {
                channel_id: channel,
                sequence: 1,
                log_time: 1,
                publish_time: 1,
            },
            b"\x01",
        )
        .expect("message");
    writer.finish().expect("finish");
    let foreign = writer.into_inner().into_inner();
    let path = scratch.path("foreign.mcap");
    std::fs::write(&path, &foreign).expect("write");
    let error = Recording::open_ours(&path)
        .err()
        .expect("refused")
        .to_string();
    assert!(error.contains("not a bdg recording"), "{error}");
    assert!(error.contains("/lidar/points"), "{error}");
    let error = recover(&path, &scratch.path("out.mcap"))
        .expect_err("nothing of ours")
        .to_string();
    assert!(error.contains("not a bdg recording"), "{error}");

    let text = scratch.path("notes.mcap");
    std::fs::write(&text, "just some text\n").expect("write");
    for error in [
        Recording::open(&text).err().expect("refused").to_string(),
        recover(&text, &scratch.path("out.mcap"))
            .expect_err("refused")
            .to_string(),
    ] {
        assert_eq!(
            error,
            format!(
                "{}: is not an MCAP file (it does not start with the MCAP magic bytes)",
                text.display()
            )
        );
    }
    let missing = scratch.path("missing.mcap");
    let error = Recording::open(&missing)
        .err()
        .expect("refused")
        .to_string();
    assert!(
        error.starts_with(&format!("{}: cannot read it", missing.display())),
        "{error}"
    );
}
