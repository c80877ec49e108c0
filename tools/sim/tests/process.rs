//! The `bdg-sim` process over real shared memory: a stand-in executor drives it in lock-step and
//! checks the hand-shake (one state per command, seqs 1, 2, 3…, the same seq on all three
//! topics), that commands reach the servos, and the clean exit.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use shm_schema::ports::{open_node, EventQos, Listener, Notifier, Publisher, Subscriber};
use shm_schema::{
    source, CommandMode, HandSense, Header, JointCommand, JointState, ObjectTruth, RgbdFrame,
    ServiceNames, Zeroable,
};

/// Kills the simulator this test started if the test fails before it exits.
struct KillOnDrop(Option<Child>);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        if let Some(child) = self.0.as_mut() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

fn unique_prefix(tag: &str) -> String {
    format!(
        "test-sim-{tag}-{}-{}",
        std::process::id(),
        shm_schema::monotonic_now_ns() % 1_000_000_000
    )
}

#[test]
fn lock_step_answers_every_command_with_the_next_state() {
    let prefix = unique_prefix("lockstep");
    let names = ServiceNames::new(&prefix).expect("valid prefix");
    // The stand-in executor's ports, opened before the simulator starts (like bdg-rt's).
    let node = open_node("sim-test-executor").expect("node");
    let states = Subscriber::<JointState>::for_topic(&node, &names).expect("subscriber");
    let senses = Subscriber::<HandSense>::for_topic(&node, &names).expect("subscriber");
    let truths = Subscriber::<ObjectTruth>::for_topic(&node, &names).expect("subscriber");
    let commands = Publisher::<JointCommand>::for_topic(&node, &names).expect("publisher");
    let command_ready =
        Notifier::create(&node, &names.command_event(), &EventQos::LOCK_STEP).expect("notifier");
    let state_ready = Listener::create(&node, &names.robot_state_event(), &EventQos::LOCK_STEP)
        .expect("listener");

    let periods = 40u64;
    let sim = Command::new(env!("CARGO_BIN_EXE_bdg-sim"))
        .args(["--lock-step", "--prefix", &prefix, "--max-periods"])
        .arg(periods.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("bdg-sim starts");
    let mut sim = KillOnDrop(Some(sim));

    let started = Instant::now();
    let mut state = JointState::zeroed();
    let mut sense = HandSense::zeroed();
    let mut truth = ObjectTruth::zeroed();
    let mut seen = Vec::new();
    let mut first_elbow = None;
    while seen.len() < periods as usize + 1 {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no state {} from the simulator",
            seen.len() + 1
        );
        if state_ready
            .wait_timeout(Duration::from_millis(200))
            .expect("wait")
            == 0
        {
            continue;
        }
        if !states.latest_into(&mut state).expect("receive") {
            continue;
        }
        assert!(senses.latest_into(&mut sense).expect("receive"));
        assert!(truths.latest_into(&mut truth).expect("receive"));
        let seq = state.header.seq;
        assert_eq!(sense.header.seq, seq, "HandSense seq");
        assert_eq!(truth.header.seq, seq, "ObjectTruth seq");
        assert_eq!(state.header.source, source::SIMULATOR);
        assert_eq!(seq, seen.len() as u64 + 1, "seqs run 1, 2, 3, …");
        seen.push(seq);
        first_elbow.get_or_insert(state.position_rad[3]);
        // Bend the left elbow a little further every cycle.
        let mut target = state.position_rad;
        target[3] = first_elbow.unwrap_or(1.57) - 0.01 * seq as f64;
        for (i, limit) in shm_schema::JOINT_LIMITS.iter().enumerate() {
            target[i] = target[i].clamp(limit.lower_rad, limit.upper_rad);
        }
        commands
            .publish(&JointCommand {
                header: Header::now(seq, source::EXECUTOR),
                state_seq: seq,
                position_rad: target,
                mode: CommandMode::Position as u32,
                executor_state: 0,
            })
            .expect("publish");
        command_ready.notify().expect("notify");
    }
    let output = sim
        .0
        .take()
        .expect("still running")
        .wait_with_output()
        .expect("bdg-sim exits");
    let log = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "bdg-sim failed: {log}");
    assert!(log.contains("lock-step"), "{log}");
    assert!(log.contains(&format!("{periods} periods")), "{log}");
    assert!(log.contains("0 lock-step timeouts"), "{log}");
    // 40 cycles of −0.01 rad: the elbow followed the commands.
    let moved = first_elbow.unwrap_or(0.0) - state.position_rad[3];
    assert!(moved > 0.3, "elbow moved only {moved} rad");
    assert!(truth.sim_time_s > 0.7, "sim time {}", truth.sim_time_s);
    assert_eq!(truth.object_kind, 1);
}

#[test]
fn lock_step_sends_a_frame_every_third_or_fourth_state_stamped_like_it() {
    let prefix = unique_prefix("camera");
    let names = ServiceNames::new(&prefix).expect("valid prefix");
    let node = open_node("sim-test-camera").expect("node");
    let states = Subscriber::<JointState>::for_topic(&node, &names).expect("subscriber");
    let frames = Subscriber::<RgbdFrame>::for_topic(&node, &names).expect("subscriber");
    let commands = Publisher::<JointCommand>::for_topic(&node, &names).expect("publisher");
    let command_ready =
        Notifier::create(&node, &names.command_event(), &EventQos::LOCK_STEP).expect("notifier");
    let state_ready = Listener::create(&node, &names.robot_state_event(), &EventQos::LOCK_STEP)
        .expect("listener");

    let periods = 40u64;
    let sim = Command::new(env!("CARGO_BIN_EXE_bdg-sim"))
        .args(["--lock-step", "--prefix", &prefix, "--max-periods"])
        .arg(periods.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("bdg-sim starts");
    let mut sim = KillOnDrop(Some(sim));

    let started = Instant::now();
    let mut state = JointState::zeroed();
    let mut state_stamps = Vec::new();
    // (frame seq, state seq whose stamp it carries)
    let mut seen = Vec::new();
    let mut centre_depth_mm = Vec::new();
    let mut take_frame = |state_stamps: &[u64]| {
        if let Some(frame) = frames.latest().expect("receive") {
            let state_seq = state_stamps
                .iter()
                .position(|&s| s == frame.header.stamp_ns)
                .map(|k| k as u64 + 1);
            assert_eq!(frame.header.source, source::SIMULATOR);
            assert_eq!((frame.width, frame.height), (640, 480));
            assert_eq!(frame.intrinsics.fx, 615.0);
            assert!((frame.camera_in_torso.translation_m[2] - 0.68789).abs() < 1e-6);
            centre_depth_mm.push(frame.depth_mm[240 * 640 + 320]);
            seen.push((frame.header.seq, state_seq));
        }
    };
    while state_stamps.len() < periods as usize + 1 {
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no state {} from the simulator",
            state_stamps.len() + 1
        );
        if state_ready
            .wait_timeout(Duration::from_millis(200))
            .expect("wait")
            == 0
        {
            continue;
        }
        if !states.latest_into(&mut state).expect("receive") {
            continue;
        }
        // The frame of the previous state went out before the simulator stepped to this one.
        take_frame(&state_stamps);
        state_stamps.push(state.header.stamp_ns);
        let mut hold = state.position_rad;
        for (q, limit) in hold.iter_mut().zip(shm_schema::JOINT_LIMITS.iter()) {
            *q = q.clamp(limit.lower_rad, limit.upper_rad);
        }
        commands
            .publish(&JointCommand {
                header: Header::now(state.header.seq, source::EXECUTOR),
                state_seq: state.header.seq,
                position_rad: hold,
                mode: CommandMode::Position as u32,
                executor_state: 0,
            })
            .expect("publish");
        command_ready.notify().expect("notify");
    }
    let output = sim
        .0
        .take()
        .expect("still running")
        .wait_with_output()
        .expect("bdg-sim exits");
    let log = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "bdg-sim failed: {log}");
    take_frame(&state_stamps);
    println!("{seen:?}\n{log}");

    // 41 states at 15/50 frames per state: 13 frames, seqs 1, 2, 3…, 3 or 4 states apart.
    assert_eq!(seen.len(), 13, "{seen:?}");
    for (k, (frame_seq, state_seq)) in seen.iter().enumerate() {
        assert_eq!(*frame_seq, k as u64 + 1, "{seen:?}");
        assert!(
            state_seq.is_some(),
            "frame {frame_seq} carries no state's stamp"
        );
    }
    assert_eq!(seen[0].1, Some(1), "the first state gets a frame");
    for pair in seen.windows(2) {
        let gap = pair[1].1.unwrap_or(0) - pair[0].1.unwrap_or(0);
        assert!(gap == 3 || gap == 4, "{seen:?}");
    }
    assert!(
        centre_depth_mm.iter().all(|&d| (400..800).contains(&d)),
        "the image centre sees the box top: {centre_depth_mm:?}"
    );
    assert!(log.contains("camera 13 frames sent"), "{log}");
}

#[test]
fn without_the_camera_no_frame_is_sent() {
    let prefix = unique_prefix("nocamera");
    let names = ServiceNames::new(&prefix).expect("valid prefix");
    let node = open_node("sim-test-nocamera").expect("node");
    let frames = Subscriber::<RgbdFrame>::for_topic(&node, &names).expect("subscriber");
    let output = Command::new(env!("CARGO_BIN_EXE_bdg-sim"))
        .args(["--no-camera", "--prefix", &prefix, "--max-periods", "10"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .expect("bdg-sim runs");
    let log = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "bdg-sim failed: {log}");
    assert!(log.contains("camera off"), "{log}");
    assert!(frames.latest().expect("receive").is_none());
}

#[test]
fn in_real_time_frames_come_at_15_hz() {
    if cfg!(debug_assertions) {
        panic!(
            "this wall-clock test needs an optimised bdg-sim (unoptimised it cannot render at 15 \
             Hz): run `cargo build --release --workspace && cargo test --release -p bdg_sim --test \
             process`"
        );
    }
    let prefix = unique_prefix("camera-rt");
    let names = ServiceNames::new(&prefix).expect("valid prefix");
    let node = open_node("sim-test-camera-rt").expect("node");
    let frames = Subscriber::<RgbdFrame>::for_topic(&node, &names).expect("subscriber");
    let periods = 100u64;
    let sim = Command::new(env!("CARGO_BIN_EXE_bdg-sim"))
        .args(["--prefix", &prefix, "--max-periods"])
        .arg(periods.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("bdg-sim starts");
    let mut sim = KillOnDrop(Some(sim));
    let started = Instant::now();
    let mut stamps = Vec::new();
    let mut last_seq = 0;
    // 2 s of frames; polled every 5 ms against a 3-frame buffer, so none is missed.
    while started.elapsed() < Duration::from_secs(30) {
        if let Some(frame) = frames.latest().expect("receive") {
            assert_eq!(frame.header.seq, last_seq + 1, "a frame was skipped");
            last_seq = frame.header.seq;
            stamps.push(frame.header.stamp_ns);
        }
        if sim
            .0
            .as_mut()
            .is_some_and(|c| c.try_wait().ok().flatten().is_some())
        {
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let output = sim
        .0
        .take()
        .expect("still there")
        .wait_with_output()
        .expect("bdg-sim exits");
    let log = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "bdg-sim failed: {log}");
    if let Some(frame) = frames.latest().expect("receive") {
        assert_eq!(frame.header.seq, last_seq + 1, "a frame was skipped");
        stamps.push(frame.header.stamp_ns);
    }
    println!("{} frames\n{log}", stamps.len());
    // 101 states: 1 + 100 · 15/50 = 31 frames.
    assert_eq!(stamps.len(), 31, "{log}");
    let mean_gap_ms =
        (stamps[stamps.len() - 1] - stamps[0]) as f64 / 1e6 / (stamps.len() - 1) as f64;
    assert!(
        (mean_gap_ms - 1000.0 / 15.0).abs() < 7.0,
        "frames {mean_gap_ms} ms apart"
    );
}
