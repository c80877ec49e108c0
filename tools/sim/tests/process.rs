//! The `bdg-sim` process over real shared memory: a stand-in executor drives it in lock-step and
//! checks the hand-shake (one state per command, seqs 1, 2, 3…, the same seq on all three
//! topics), that commands reach the servos, and the clean exit; the camera thread's frames in
//! lock-step (before their state, on schedule, the pixels of their instant) and on the wall clock
//! (a slow camera skips frames, never periods).

use std::hash::{Hash, Hasher};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use bdg_sim::{SceneConfig, SimWorld, CONTROL_PERIOD_S};
use shm_schema::ports::{open_node, EventQos, Listener, Notifier, Publisher, Subscriber};
use shm_schema::{
    source, CommandMode, HandSense, Header, JointCommand, JointState, ObjectTruth, RgbdFrame,
    ServiceNames, Zeroable, DOF,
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

/// Whether the 15 Hz schedule gives state `seq` a frame (the first state gets one, then one
/// whenever 15/50 of a frame per state adds up to another: 3 or 4 states apart).
fn frame_due(seq: u64) -> bool {
    (35 + 15 * seq) / 50 > (20 + 15 * seq) / 50
}

/// One hash of everything a frame shows: image, depth, intrinsics, pose.
fn frame_hash(frame: &RgbdFrame) -> u64 {
    let mut hasher = std::collections::hash_map::DefaultHasher::new();
    (frame.width, frame.height).hash(&mut hasher);
    frame.rgb.hash(&mut hasher);
    frame.depth_mm.hash(&mut hasher);
    let k = &frame.intrinsics;
    for value in [k.fx, k.fy, k.cx, k.cy]
        .iter()
        .chain(&frame.camera_in_torso.translation_m)
        .chain(&frame.camera_in_torso.rotation_xyzw)
    {
        value.to_bits().hash(&mut hasher);
    }
    hasher.finish()
}

/// The arms start forward, over the box, and are driven further in and down: the frames change
/// from one to the next, so a frame of the wrong physics instant cannot pass for the right one.
fn moving_arms_scene() -> (SceneConfig, [f64; DOF]) {
    let scene = SceneConfig {
        initial_joint_positions: [0.0; DOF],
        ..SceneConfig::default()
    };
    let mut targets = scene.initial_joint_positions;
    // Both shoulders pitch forward, both elbows bend.
    for (joint, value) in [(0, -0.5), (7, -0.5), (3, 0.8), (10, 0.8)] {
        targets[joint] = value;
    }
    (scene, targets)
}

#[test]
fn lock_step_frames_come_before_their_state_on_the_15_hz_schedule_with_the_pixels_of_that_instant()
{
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
    let (scene, targets) = moving_arms_scene();
    let scene_path = std::env::temp_dir().join(format!("{prefix}.toml"));
    std::fs::write(&scene_path, scene.to_toml_string()).expect("write the scene");

    let periods = 40u64;
    let sim = Command::new(env!("CARGO_BIN_EXE_bdg-sim"))
        .args(["--lock-step", "--prefix", &prefix, "--max-periods"])
        .arg(periods.to_string())
        .arg("--scene")
        .arg(&scene_path)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("bdg-sim starts");
    let mut sim = KillOnDrop(Some(sim));

    // Lock-step: the simulator waits for each command, so however slowly this test reads, the
    // frame of state N (if one is due) is there when state N is, and nothing is lost.
    let started = Instant::now();
    let mut state = JointState::zeroed();
    let mut seen_states = 0u64;
    // (frame seq, hash)
    let mut seen = Vec::new();
    while seen_states < periods + 1 {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no state {} from the simulator",
            seen_states + 1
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
        seen_states += 1;
        assert_eq!(state.header.seq, seen_states, "states 1, 2, 3, …");
        match frames.latest().expect("receive") {
            Some(frame) => {
                assert_eq!(frame.skipped, 0, "a frame was lost");
                assert_eq!(
                    (frame.header.seq, frame.header.stamp_ns),
                    (state.header.seq, state.header.stamp_ns),
                    "a frame carries the seq and stamp of its state"
                );
                assert_eq!(frame.header.source, source::SIMULATOR);
                assert_eq!(
                    frame.frame_index,
                    seen.len() as u64 + 1,
                    "the camera counts its frames 1, 2, 3, …"
                );
                seen.push((frame.header.seq, frame_hash(&frame)));
            }
            None => assert!(
                !frame_due(state.header.seq),
                "the frame due at state {} is not there with it",
                state.header.seq
            ),
        }
        commands
            .publish(&JointCommand {
                header: Header::now(state.header.seq, source::EXECUTOR),
                state_seq: state.header.seq,
                position_rad: targets,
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
    let _ = std::fs::remove_file(&scene_path);
    let log = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "bdg-sim failed: {log}");
    println!("{seen:?}\n{log}");

    // The same world stepped with the same targets in this process, rendered at the due states.
    let mut world = SimWorld::new(scene).expect("builds");
    let mut slot = Box::new(std::mem::MaybeUninit::<RgbdFrame>::uninit());
    let frame = RgbdFrame::zero_in_place(&mut slot);
    let mut expected = Vec::new();
    let mut robot_pixels = Vec::new();
    for seq in 1..=periods + 1 {
        if frame_due(seq) {
            robot_pixels.push(world.render_camera(frame).robot_pixels);
            expected.push((seq, frame_hash(frame)));
        }
        world.set_targets(&targets).expect("within limits");
        world.step_period(CONTROL_PERIOD_S).expect("whole period");
    }
    // 41 states at 15/50 frames per state: 13 frames, 3 or 4 states apart, from state 1.
    assert_eq!(expected.len(), 13);
    assert!(
        robot_pixels.windows(2).any(|w| w[0] != w[1]),
        "the arms move in view: {robot_pixels:?}"
    );
    assert_eq!(
        seen, expected,
        "frames differ from the reference (seq, hash): the wrong instant, or other pixels"
    );
    assert!(log.contains("camera 13 frames sent, 0 skipped"), "{log}");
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
fn on_the_wall_clock_a_slow_camera_costs_frames_never_periods() {
    if cfg!(debug_assertions) {
        panic!(
            "this wall-clock test needs an optimised bdg-sim: run `cargo build --release \
             --workspace && cargo test --release -p bdg_sim --test process`"
        );
    }
    let prefix = unique_prefix("camera-rt");
    let names = ServiceNames::new(&prefix).expect("valid prefix");
    let node = open_node("sim-test-camera-rt").expect("node");
    let frames = Subscriber::<RgbdFrame>::for_topic(&node, &names).expect("subscriber");
    let truths = Subscriber::<ObjectTruth>::for_topic(&node, &names).expect("subscriber");
    // Every frame holds the render thread 200 ms: a loop that waited for it would need more
    // than 6 s for the 31 frames due in 100 periods; one that does not keeps its 2 s and
    // skips the frames that fall due while the thread is busy.
    let (periods, delay_ms) = (100u64, 200u64);
    let sim = Command::new(env!("CARGO_BIN_EXE_bdg-sim"))
        .args(["--prefix", &prefix, "--max-periods"])
        .arg(periods.to_string())
        .arg("--camera-delay-ms")
        .arg(delay_ms.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("bdg-sim starts");
    let mut sim = KillOnDrop(Some(sim));
    let started = Instant::now();
    let mut state_stamps = std::collections::BTreeMap::new();
    // (seq, stamp) of every frame received.
    let mut received = Vec::new();
    let take = |state_stamps: &mut std::collections::BTreeMap<u64, u64>,
                received: &mut Vec<(u64, u64)>| {
        truths
            .for_each_new(|truth| {
                state_stamps.insert(truth.header.seq, truth.header.stamp_ns);
            })
            .expect("receive");
        if let Some(frame) = frames.latest().expect("receive") {
            received.push((frame.header.seq, frame.header.stamp_ns));
        }
    };
    // Polled every 5 ms against a 64-state and a 3-frame buffer: nothing is missed.
    while started.elapsed() < Duration::from_secs(60) {
        take(&mut state_stamps, &mut received);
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
    take(&mut state_stamps, &mut received);
    let log = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "bdg-sim failed: {log}");
    println!("frames {received:?}\n{log}");

    let seqs: Vec<u64> = state_stamps.keys().copied().collect();
    assert_eq!(seqs, (1..=periods + 1).collect::<Vec<_>>(), "every state");
    let span_s = (state_stamps[&(periods + 1)] - state_stamps[&1]) as f64 / 1e9;
    let period_ms = span_s * 1e3 / periods as f64;
    // Printed, not asserted (wall-clock figures belong in benchmarks): that the loop did not
    // wait for the camera is shown by the frames it skipped, counted below.
    println!("{periods} periods in {span_s:.2} s: {period_ms:.1} ms each");

    let number_before = |text: &str| -> u64 {
        let at = log
            .find(text)
            .unwrap_or_else(|| panic!("no '{text}' in {log}"));
        log[..at]
            .split_whitespace()
            .last()
            .and_then(|n| n.parse().ok())
            .unwrap_or_else(|| panic!("no count before '{text}' in {log}"))
    };
    let sent = number_before("frames sent");
    let skipped = number_before("skipped (render thread busy)");
    let unwatched = number_before("without a subscriber");
    let failed = number_before("failed, of");
    let due = number_before("due;");
    assert_eq!(due, 31, "1 + 100 · 15/50 frames due: {log}");
    assert_eq!(sent + skipped + unwatched + failed, due, "{log}");
    assert_eq!((unwatched, failed), (0, 0), "{log}");
    assert!(sent >= 2, "frames still go out: {log}");
    assert!(
        skipped >= 10,
        "a render of 200 ms must cost frames, not periods (≤ 1 per 200 ms goes out): {log}"
    );
    assert_eq!(received.len() as u64, sent, "every frame sent was received");
    for (seq, stamp) in &received {
        assert!(frame_due(*seq), "frame of state {seq}, which was not due");
        assert_eq!(
            Some(stamp),
            state_stamps.get(seq),
            "frame {seq} is not stamped like its state"
        );
    }
    assert!(received.windows(2).all(|w| w[1].0 > w[0].0));
}
