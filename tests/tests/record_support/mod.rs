//! Helpers of tests/record.rs: this test's own subscribers of a stack, reading a recording back
//! with the mcap crate, running `bdg`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use bdg_tests::run_bdg;
use serde_json::Value;
use shm_schema::ports::{open_node, Subscriber};
use shm_schema::{ExecutorStatus, JointState, RgbdFrame, ServiceNames};

/// The stacks pin processes to the same cores: one at a time.
static ONE_STACK_AT_A_TIME: Mutex<()> = Mutex::new(());

pub fn one_stack() -> std::sync::MutexGuard<'static, ()> {
    ONE_STACK_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

pub fn scratch_dir(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("bdg-record-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch folder");
    dir
}

/// What this test's own subscribers saw of a stack.
#[derive(Default)]
pub struct Observed {
    pub joint_states: Vec<JointState>,
    /// (stamp, cycle, state) of every status.
    pub statuses: Vec<(u64, u64, u32)>,
    /// (frame index, CRC of the RGB bytes, CRC of the depth bytes, little-endian) of every frame.
    pub frames: Vec<(u64, u32, u32)>,
    /// Every byte of frame 2: (rgb, depth little-endian).
    pub frame_2: Option<(Vec<u8>, Vec<u8>)>,
}

pub fn depth_bytes(frame: &RgbdFrame) -> Vec<u8> {
    frame
        .depth_mm
        .iter()
        .flat_map(|d| d.to_le_bytes())
        .collect()
}

/// A thread subscribed to `prefix` (ready when this returns) until `stop`.
pub fn observe(prefix: &str, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<Observed> {
    let names = ServiceNames::new(prefix).expect("prefix");
    let (ready_tx, ready_rx) = mpsc::channel();
    let thread = std::thread::spawn(move || {
        let node = open_node(&format!("record-test-{}", std::process::id())).expect("node");
        let states = Subscriber::<JointState>::for_topic(&node, &names).expect("states");
        let statuses = Subscriber::<ExecutorStatus>::for_topic(&node, &names).expect("status");
        let frames = Subscriber::<RgbdFrame>::for_topic(&node, &names).expect("frames");
        ready_tx.send(()).expect("ready");
        let mut seen = Observed::default();
        loop {
            let stopping = stop.load(Ordering::Relaxed);
            states
                .for_each_new(|s| seen.joint_states.push(*s))
                .expect("states");
            statuses
                .for_each_new(|s| seen.statuses.push((s.header.stamp_ns, s.cycle, s.state)))
                .expect("statuses");
            frames
                .for_each_new(|f| {
                    let depth = depth_bytes(f);
                    seen.frames.push((
                        f.frame_index,
                        crc32fast::hash(&f.rgb),
                        crc32fast::hash(&depth),
                    ));
                    if f.frame_index == 2 {
                        seen.frame_2 = Some((f.rgb.to_vec(), depth));
                    }
                })
                .expect("frames");
            if stopping {
                return seen;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    });
    ready_rx.recv().expect("the observer is subscribed");
    thread
}

/// Every message of `path`, per topic, as (log time, sequence, data), read with the mcap crate.
pub fn read_back(path: &Path) -> BTreeMap<String, Vec<(u64, u32, Vec<u8>)>> {
    let bytes = std::fs::read(path).expect("the recording");
    let summary = mcap::Summary::read(&bytes)
        .expect("a summary")
        .expect("a summary section");
    let mut out: BTreeMap<String, Vec<(u64, u32, Vec<u8>)>> = summary
        .channels
        .values()
        .map(|c| (c.topic.clone(), Vec::new()))
        .collect();
    for message in mcap::MessageStream::new(&bytes).expect("messages") {
        let message = message.expect("a message");
        out.entry(message.channel.topic.clone()).or_default().push((
            message.log_time,
            message.sequence,
            message.data.into_owned(),
        ));
    }
    out
}

pub fn json(data: &[u8]) -> Value {
    serde_json::from_slice(data).expect("JSON")
}

pub fn seqs(messages: &[(u64, u32, Vec<u8>)]) -> Vec<u64> {
    let mut seqs: Vec<u64> = messages
        .iter()
        .map(|m| json(&m.2)["header"]["seq"].as_u64().expect("seq"))
        .collect();
    seqs.sort_unstable();
    seqs
}

/// A number from a line of a process's output, e.g. the 452 of "bdg-rt: stopped: 452 cycles".
pub fn number_after(output: &str, line_start: &str, before: &str) -> u64 {
    output
        .lines()
        .find_map(|line| {
            let rest = &line[line.find(line_start)? + line_start.len()..];
            rest[..rest.find(before)?].trim().parse().ok()
        })
        .unwrap_or_else(|| panic!("no '{line_start} N{before}' in:\n{output}"))
}

/// Run `bdg ARGS`; (exit code, stdout, stderr).
pub fn bdg(args: &[&str]) -> (i32, String, String) {
    let run = run_bdg(args, Duration::from_secs(120));
    (run.code.unwrap_or(-1), run.stdout, run.stderr)
}

pub fn path_str(path: &Path) -> &str {
    path.to_str().expect("a UTF-8 path")
}

/// A valid MCAP that is not a recording of ours.
pub fn foreign_mcap() -> Vec<u8> {
    let mut writer = mcap::WriteOptions::new()
        .create(std::io::Cursor::new(Vec::new()))
        .expect("writer");
    let channel = writer
        .add_channel(0, "/lidar/points", "cbor", &BTreeMap::new())
        .expect("channel");
    let header = mcap::records::MessageHeader {
        channel_id: channel,
        sequence: 1,
        log_time: 1,
        publish_time: 1,
    };
    writer
        .write_to_known_channel(&header, b"\x01")
        .expect("message");
    writer.finish().expect("finish");
    writer.into_inner().into_inner()
}
