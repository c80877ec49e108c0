//! The `bdg-sim` process over real shared memory: a stand-in executor drives it in lock-step and
//! checks the hand-shake (one state per command, seqs 1, 2, 3…, the same seq on all three
//! topics), that commands reach the servos, and the clean exit.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use shm_schema::ports::{open_node, EventQos, Listener, Notifier, Publisher, Subscriber};
use shm_schema::{
    source, CommandMode, HandSense, Header, JointCommand, JointState, ObjectTruth, ServiceNames,
    Zeroable,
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
