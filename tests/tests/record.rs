//! Recording and replay across the real processes, in lock-step: `bdg demo --scripted --record`
//! holds one message per executor cycle on every 50 Hz channel and one per rendered camera
//! frame, equal to what the processes published (a second subscriber of this test watches the
//! same services); Python's `mcap` decodes every channel with the same counts; a recorder
//! killed with SIGKILL leaves a file `bdg recover` makes whole up to its last chunk, at most 1 s
//! short; `bdg replay` reproduces every command bit for bit, and under a slower squeeze
//! diverges at the first cycle run in Squeeze; damaged, truncated and foreign files get one
//! line, never a panic.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};
use std::time::{Duration, Instant};

mod record_support;

use bdg_tests::{binary, recorded_demo_command, repo_root, run_with_deadline, unique_prefix};
use record_support::{
    bdg, foreign_mcap, json, number_after, observe, one_stack, path_str, read_back, scratch_dir,
    seqs, Observed,
};
use serde_json::Value;
use shm_schema::ports::{open_node, Subscriber};
use shm_schema::{ExecutorState, ExecutorStatus, JointState, ServiceNames};

/// One recorded lock-step trial, shared by the tests that read it.
struct Trial {
    file: PathBuf,
    observed: Observed,
    output: String,
}

fn trial() -> &'static Trial {
    static TRIAL: OnceLock<Trial> = OnceLock::new();
    TRIAL.get_or_init(|| {
        let _guard = one_stack();
        let dir = scratch_dir("trial");
        let file = dir.join("trial.mcap");
        let prefix = unique_prefix("record-trial");
        let stop = Arc::new(AtomicBool::new(false));
        let observer = observe(&prefix, Arc::clone(&stop));
        let mut command = recorded_demo_command(&prefix, &file);
        let output = run_with_deadline(&mut command, Duration::from_secs(240))
            .unwrap_or_else(|timed_out| panic!("bdg demo --record: {timed_out}"));
        stop.store(true, Ordering::Relaxed);
        let observed = observer.join().expect("observer");
        let text = format!(
            "{}\n{}",
            String::from_utf8_lossy(&output.stdout),
            String::from_utf8_lossy(&output.stderr)
        );
        println!("{text}");
        assert_eq!(output.status.code(), Some(0), "the recorded trial failed");
        Trial {
            file,
            observed,
            output: text,
        }
    })
}

fn assert_same_joint_state(recorded: &Value, published: &JointState) {
    assert_eq!(recorded["header"]["seq"], published.header.seq);
    assert_eq!(recorded["header"]["stamp_ns"], published.header.stamp_ns);
    assert_eq!(recorded["header"]["source"], published.header.source);
    for (field, values) in [
        ("position_rad", &published.position_rad),
        ("velocity_rad_s", &published.velocity_rad_s),
        ("effort_nm", &published.effort_nm),
    ] {
        for (joint, value) in values.iter().enumerate() {
            let read = recorded[field][joint].as_f64().expect("a finite float");
            assert_eq!(
                read.to_bits(),
                value.to_bits(),
                "{field}[{joint}] of state {}",
                published.header.seq
            );
        }
    }
    assert_eq!(recorded["name"][7], "right_shoulder_pitch_joint");
}

#[test]
fn a_recorded_trial_holds_every_cycle_every_frame_and_what_was_published() {
    let trial = trial();
    let cycles = number_after(&trial.output, "bdg-rt: stopped: ", " cycles");
    let frames_sent = number_after(&trial.output, "bdg-sim: camera ", " frames sent");
    assert!(
        cycles > 300 && frames_sent > 50,
        "{cycles} cycles, {frames_sent} frames"
    );
    let recording = read_back(&trial.file);

    // One status and one command per executor cycle; in lock-step cycle n answers state n.
    let statuses = &recording["/executor/status"];
    let mut status_cycles: Vec<u64> = statuses
        .iter()
        .map(|m| json(&m.2)["cycle"].as_u64().expect("cycle"))
        .collect();
    status_cycles.sort_unstable();
    assert_eq!(status_cycles, (1..=cycles).collect::<Vec<_>>());
    let commands = &recording["/robot/joint_command"];
    assert_eq!(seqs(commands), (1..=cycles).collect::<Vec<_>>());
    for (_, _, data) in commands {
        let command = json(data);
        assert_eq!(command["state_seq"], command["header"]["seq"], "{command}");
    }
    // The robot's streams: states 1..=n, n = the cycles or one more (a state sent as bdg-rt
    // stopped), the same seqs on each.
    let states = seqs(&recording["/robot/joint_state"]);
    assert!(
        states.len() as u64 == cycles || states.len() as u64 == cycles + 1,
        "{} states for {cycles} cycles",
        states.len()
    );
    assert_eq!(states, (1..=states.len() as u64).collect::<Vec<_>>());
    assert_eq!(seqs(&recording["/robot/hand_sense"]), states);
    assert_eq!(seqs(&recording["/sim/object_truth"]), states);

    // One RGB image, depth image and calibration per rendered frame.
    for topic in ["/camera/rgb", "/camera/depth", "/camera/calibration"] {
        let mut frame_seqs: Vec<u64> = recording[topic].iter().map(|m| u64::from(m.1)).collect();
        frame_seqs.sort_unstable();
        assert_eq!(frame_seqs, (1..=frames_sent).collect::<Vec<_>>(), "{topic}");
    }

    // Contents: the first and last state as this test received them, field by field.
    let observed = &trial.observed;
    let by_seq = |seq: u64| {
        recording["/robot/joint_state"]
            .iter()
            .map(|m| json(&m.2))
            .find(|v| v["header"]["seq"] == seq)
            .unwrap_or_else(|| panic!("state {seq} is not in the recording"))
    };
    let first = observed.joint_states.first().expect("states observed");
    let last = observed.joint_states.last().expect("states observed");
    assert_eq!(first.header.seq, 1);
    assert_same_joint_state(&by_seq(first.header.seq), first);
    assert_same_joint_state(&by_seq(last.header.seq), last);
    // Every frame this test saw has the recorded pixels; frame 2 byte for byte.
    let rgb: BTreeMap<u64, Vec<u8>> = recording["/camera/rgb"]
        .iter()
        .map(|m| (u64::from(m.1), m.2.clone()))
        .collect();
    let depth: BTreeMap<u64, Vec<u8>> = recording["/camera/depth"]
        .iter()
        .map(|m| (u64::from(m.1), m.2.clone()))
        .collect();
    let decode = |data: &[u8]| {
        <foxglove::messages::RawImage as prost::Message>::decode(data).expect("a RawImage")
    };
    assert!(
        observed.frames.len() as u64 > frames_sent / 2,
        "the test saw few frames"
    );
    for (seq, rgb_crc, depth_crc) in &observed.frames {
        let image = decode(&rgb[seq]);
        assert_eq!(
            (image.width, image.height, image.encoding.as_str()),
            (640, 480, "rgb8")
        );
        assert_eq!(crc32fast::hash(&image.data), *rgb_crc, "rgb of frame {seq}");
        let image = decode(&depth[seq]);
        assert_eq!(image.encoding, "16UC1");
        assert_eq!(
            crc32fast::hash(&image.data),
            *depth_crc,
            "depth of frame {seq}"
        );
    }
    let (frame_rgb, frame_depth) = observed.frame_2.as_ref().expect("frame 2 observed");
    assert!(decode(&rgb[&2]).data == frame_rgb[..], "frame 2 rgb bytes");
    assert!(
        decode(&depth[&2]).data == frame_depth[..],
        "frame 2 depth bytes"
    );
    assert!(frame_rgb.iter().any(|&b| b != 0), "a frame with pixels");

    // The recorder says it lost nothing, and closed cleanly.
    let bytes = std::fs::read(&trial.file).expect("file");
    let summary = mcap::Summary::read(&bytes)
        .expect("summary")
        .expect("summary");
    let final_stats = summary
        .metadata_indexes
        .iter()
        .find(|index| index.name == "bdg.recorder_final")
        .map(|index| mcap::read::metadata(&bytes, index).expect("metadata"))
        .expect("final counts");
    let stats = json(final_stats.metadata["stats"].as_bytes());
    for channel in stats["channels"].as_array().expect("channels") {
        assert_eq!(channel["lost"], 0, "{channel}");
        assert_eq!(channel["dropped"], 0, "{channel}");
    }
    let info = summary
        .metadata_indexes
        .iter()
        .find(|index| index.name == "bdg.recording")
        .map(|index| mcap::read::metadata(&bytes, index).expect("metadata"))
        .expect("recording metadata");
    for key in ["version", "git_revision", "scene", "config", "prefix"] {
        assert!(info.metadata.contains_key(key), "metadata lacks {key}");
    }
}

#[test]
fn replaying_a_recorded_trial_reproduces_every_command_bit_for_bit() {
    let trial = trial();
    let cycles = number_after(&trial.output, "bdg-rt: stopped: ", " cycles");
    let (code, stdout, _) = bdg(&["replay", path_str(&trial.file)]);
    assert_eq!(code, 0, "{stdout}");
    assert!(
        stdout.contains(&format!("identical, {cycles} commands")),
        "{stdout}"
    );
}

#[test]
fn a_slower_squeeze_diverges_at_the_first_cycle_run_in_squeeze() {
    let trial = trial();
    // The cycle whose status first says Squeeze entered it at its end; the next one is the
    // first whose command the squeeze speed shapes.
    let entered = trial
        .observed
        .statuses
        .iter()
        .find(|s| s.2 == ExecutorState::Squeeze as u32)
        .map(|s| s.1)
        .expect("the trial squeezed");
    let dir = scratch_dir("slow-squeeze");
    let config = std::fs::read_to_string(repo_root().join("config/bdg.toml")).expect("config");
    assert!(!config.contains("squeeze_speed_mps"), "edit the test");
    let slow = config.replace("[executor]\n", "[executor]\nsqueeze_speed_mps = 0.03\n");
    let slow_path = dir.join("slow.toml");
    std::fs::write(&slow_path, slow).expect("write");
    let (code, stdout, _) = bdg(&[
        "replay",
        path_str(&trial.file),
        "--config",
        path_str(&slow_path),
    ]);
    assert_eq!(code, 1, "{stdout}");
    let line = stdout
        .lines()
        .find(|l| l.contains("diverged at cycle"))
        .unwrap_or_else(|| panic!("no divergence reported:\n{stdout}"));
    let cycle = number_after(line, "diverged at cycle ", ":");
    assert_eq!(cycle, entered + 1, "{line}");
    assert!(line.contains("_joint recorded "), "{line}");
    assert!(line.contains(", replayed "), "{line}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn python_mcap_decodes_every_channel_with_the_rust_readers_counts() {
    let trial = trial();
    let python = std::env::var("BDG_PYTHON").unwrap_or_else(|_| "python3".to_string());
    let install = "python3 -m venv target/py && target/py/bin/pip install mcap \
                   mcap-protobuf-support, then run with BDG_PYTHON=target/py/bin/python (.ci/run \
                   does both)";
    let probe = Command::new(&python)
        .args(["-c", "import mcap, mcap_protobuf"])
        .output();
    match probe {
        Ok(output) if output.status.success() => {}
        _ => panic!("no Python with the mcap packages at BDG_PYTHON={python}: {install}"),
    }
    let script = repo_root().join("tools/record/python/check_recording.py");
    let output = Command::new(&python)
        .arg(&script)
        .arg(&trial.file)
        .stdin(Stdio::null())
        .output()
        .expect("python runs");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "check_recording.py failed: {stderr}"
    );
    let report = json(&output.stdout);
    let recording = read_back(&trial.file);
    let channels = report["channels"].as_object().expect("channels");
    assert_eq!(channels.len(), recording.len(), "{report}");
    for (topic, messages) in &recording {
        let channel = &channels[topic];
        assert_eq!(
            channel["count"],
            messages.len() as u64,
            "{topic}: {channel}"
        );
        assert!(
            channel["schema"].is_string(),
            "{topic} has no schema in Python"
        );
    }
    assert!(report["metadata"]
        .as_array()
        .expect("metadata")
        .contains(&Value::from("bdg.recording")));
}

#[test]
fn a_sigkilled_recorder_leaves_a_file_bdg_recover_restores_to_its_last_chunk() {
    let _guard = one_stack();
    let dir = scratch_dir("killed");
    let broken = dir.join("broken.mcap");
    let fixed = dir.join("fixed.mcap");
    let prefix = unique_prefix("record-killed");
    let mut recorder = Command::new(binary("bdg-record"))
        .args([
            "--prefix",
            &prefix,
            "--core",
            "0",
            "--out",
            path_str(&broken),
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .spawn()
        .expect("bdg-record starts");
    let mut lines = BufReader::new(recorder.stdout.take().expect("stdout")).lines();
    let ready = lines.next().expect("a line").expect("text");
    assert!(ready.starts_with("bdg-record: ready"), "{ready}");
    let stop = Arc::new(AtomicBool::new(false));
    let observer = observe(&prefix, Arc::clone(&stop));
    let mut demo = Command::new(binary("bdg"))
        .args(["demo", "--scripted", "--lock-step", "--prefix", &prefix])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("bdg demo starts");
    // Kill it mid-trial: 1.5 s after the stack's first cycle.
    let started = Instant::now();
    let names = ServiceNames::new(&prefix).expect("prefix");
    let node = open_node("record-test-kill").expect("node");
    let status = Subscriber::<ExecutorStatus>::for_topic(&node, &names).expect("status");
    while status.latest().expect("receive").is_none() {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "the stack never ran"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(1500));
    let _ = recorder.kill();
    let killed_ns = shm_schema::monotonic_now_ns();
    let _ = recorder.wait();
    let demo_status = demo.wait().expect("demo ends");
    stop.store(true, Ordering::Relaxed);
    let observed = observer.join().expect("observer");
    assert!(
        demo_status.success(),
        "the trial itself failed: {demo_status}"
    );

    let (code, _, stderr) = bdg(&["show", path_str(&broken)]);
    assert_eq!(code, 2);
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(
        stderr.contains(path_str(&broken)) && stderr.contains("truncated"),
        "{stderr}"
    );

    let (code, stdout, stderr) = bdg(&["recover", path_str(&broken), "-o", path_str(&fixed)]);
    assert_eq!(code, 0, "{stdout}{stderr}");
    let recovered = read_back(&fixed);
    // Every message up to the last complete chunk: each stream without a hole from its first
    // message on, and at most 1 s of log time short of the kill.
    let last_state_ns = observed
        .joint_states
        .iter()
        .filter(|s| s.header.stamp_ns <= killed_ns)
        .map(|s| s.header.stamp_ns)
        .max()
        .expect("states before the kill");
    for topic in [
        "/robot/joint_state",
        "/robot/joint_command",
        "/executor/status",
    ] {
        let messages = &recovered[topic];
        let got = seqs(messages);
        assert_eq!(got, (1..=got.len() as u64).collect::<Vec<_>>(), "{topic}");
        let last_ns = messages.iter().map(|m| m.0).max().expect("messages");
        assert!(
            last_state_ns.saturating_sub(last_ns) <= 1_000_000_000,
            "{topic}: recovered up to {:.3} s before the last state published before the kill",
            (last_state_ns - last_ns) as f64 / 1e9
        );
    }
    // What the test saw is what was recovered, up to the recovered end.
    let recovered_states = seqs(&recovered["/robot/joint_state"]);
    let expected: Vec<u64> = observed
        .joint_states
        .iter()
        .map(|s| s.header.seq)
        .filter(|seq| seq <= recovered_states.last().expect("states"))
        .collect();
    assert_eq!(recovered_states, expected);
    assert!(
        !recovered["/bdg/recorder"].is_empty(),
        "the once-a-second counts survive"
    );
    let published = observed
        .joint_states
        .iter()
        .filter(|s| s.header.stamp_ns <= killed_ns)
        .count();
    let last_recovered_ns = recovered["/robot/joint_state"].iter().map(|m| m.0).max();
    println!(
        "recovered {} of the {published} states published before the kill, the last {:.0} ms \
         before it",
        recovered_states.len(),
        last_recovered_ns.map_or(f64::NAN, |ns| (killed_ns - ns) as f64 / 1e6)
    );

    let (code, stdout, _) = bdg(&["replay", path_str(&fixed)]);
    assert_eq!(code, 0, "the recovered prefix replays: {stdout}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn damaged_truncated_and_foreign_files_get_one_line_naming_the_file() {
    let trial = trial();
    let dir = scratch_dir("malformed");
    let bytes = std::fs::read(&trial.file).expect("the recording");
    let mut damaged = bytes.clone();
    // The middle of the file is inside a chunk of camera frames: its data no longer checks.
    for byte in &mut damaged[bytes.len() / 2..bytes.len() / 2 + 64] {
        *byte ^= 0x5a;
    }
    let files = [
        (
            "notes.mcap",
            b"just some text\n".to_vec(),
            "is not an MCAP file",
        ),
        ("empty.mcap", Vec::new(), "is empty"),
        (
            "truncated.mcap",
            bytes[..bytes.len() * 3 / 5].to_vec(),
            "is truncated",
        ),
        ("damaged.mcap", damaged, "is damaged"),
        ("foreign.mcap", foreign_mcap(), "not a bdg recording"),
    ];
    for (name, content, what) in &files {
        let path = dir.join(name);
        std::fs::write(&path, content).expect("write");
        let path = path_str(&path);
        let recoverable = matches!(*name, "truncated.mcap" | "damaged.mcap");
        let mut runs = vec![vec!["show", path], vec!["replay", path]];
        if !recoverable {
            runs.push(vec!["recover", path, "-o", "/dev/null"]);
        }
        for args in runs {
            let (code, _, stderr) = bdg(&args);
            let stderr = stderr.trim();
            assert_eq!(code, 2, "bdg {args:?}: {stderr}");
            assert_eq!(stderr.lines().count(), 1, "bdg {args:?}: {stderr}");
            assert!(
                stderr.starts_with(&format!("bdg: error: {path}: ")) && stderr.contains(what),
                "bdg {args:?}: {stderr}"
            );
        }
        if recoverable {
            // What a recovery is for: the complete chunks before the cut or the damage.
            let fixed = dir.join(format!("fixed-{name}"));
            let (code, stdout, stderr) = bdg(&["recover", path, "-o", path_str(&fixed)]);
            assert_eq!(code, 0, "{stdout}{stderr}");
            assert!(stdout.contains("dropped the rest"), "{stdout}");
            let (code, stdout, _) = bdg(&["show", path_str(&fixed)]);
            assert_eq!(code, 0, "{stdout}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
