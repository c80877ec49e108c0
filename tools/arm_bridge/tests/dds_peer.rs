//! `bdg-arm-bridge` against a CycloneDDS peer on 127.0.0.1 (`tests/arm_peer.py`, standing in
//! for the H1-2), with the test standing in for the executor and the hand bridge on shared
//! memory: what the commands carry (CRC checked by the peer, motors, gains, weight), what
//! JointState carries, and how the arms are let go (lost commands, executor Fault, SIGTERM)
//! and the state marked stale. The bridge runs with `--i-know-the-robot-is-live`: its peer is
//! a loopback process. Each test has its own DDS domain; nothing uses multicast.
//!
//! Needs Python with the pinned cyclonedds (`.ci/run` makes `target/py`; BDG_PYTHON
//! overrides); without it every test fails, saying how to install it.

use std::path::Path;
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use bdg_arm_bridge::testkit::{
    domain_for, peer_default_q, Bridge, Peer, Received, PEER_MODE_MACHINE,
};
use bdg_arm_bridge::ARM_JOINTS;
use shm_schema::ports::{open_node, Ipc, Node, Publisher, Subscriber};
use shm_schema::{
    source, CommandMode, ExecutorState, ExecutorStatus, HandState, Header, JointCommand,
    JointState, ServiceNames, Zeroable, JOINT_LIMITS, LEFT_HAND, RIGHT_HAND,
};

const PERIOD: Duration = Duration::from_millis(20);
const SOON: Duration = Duration::from_secs(10);

/// One bridge and its peer at a time: the machine has two cores.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn one_at_a_time() -> MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Arm targets inside every limit, different per joint: a fraction of the way from the lower
/// to the upper limit.
fn targets(fraction: f64) -> [f64; ARM_JOINTS] {
    core::array::from_fn(|j| {
        let limit = JOINT_LIMITS[j];
        let f = (fraction + 0.03 * j as f64).min(0.95);
        limit.lower_rad + f * (limit.upper_rad - limit.lower_rad)
    })
}

/// The test's side of shared memory: the executor's command and status, the hand bridge's
/// HandState, the bridge's JointState.
struct Stack {
    commands: Publisher<JointCommand>,
    status: Publisher<ExecutorStatus>,
    hands: Publisher<HandState>,
    joint_state: Subscriber<JointState>,
    seq: u64,
    _node: Node<Ipc>,
}

const HAND_Q: [f64; 6] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6];

impl Stack {
    fn open(prefix: &str) -> Stack {
        iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
        let names = ServiceNames::new(prefix).expect("prefix");
        let node = open_node(&format!("{prefix}-test")).expect("node");
        Stack {
            commands: Publisher::for_topic(&node, &names).expect("command publisher"),
            status: Publisher::for_topic(&node, &names).expect("status publisher"),
            hands: Publisher::for_topic(&node, &names).expect("hand state publisher"),
            joint_state: Subscriber::for_topic(&node, &names).expect("joint state subscriber"),
            seq: 0,
            _node: node,
        }
    }

    /// One period: fresh HandState, then the executor's status and command with `arms`
    /// (`command` false: status and HandState only).
    fn cycle(&mut self, arms: &[f64; ARM_JOINTS], state: ExecutorState, command: bool) {
        self.seq += 1;
        let header = Header::now(self.seq, source::EXECUTOR);
        let mut hands = HandState::zeroed();
        hands.header = header;
        for hand in &mut hands.hands {
            hand.stamp_ns = header.stamp_ns;
            hand.connected = 1;
            hand.position_rad = HAND_Q;
        }
        self.hands.publish(&hands).expect("publish HandState");
        let mut status = ExecutorStatus::zeroed();
        status.header = header;
        status.state = state as u32;
        status.cycle = self.seq;
        self.status.publish(&status).expect("publish status");
        if command {
            let mut cmd = JointCommand::zeroed();
            cmd.header = header;
            cmd.mode = CommandMode::Position as u32;
            cmd.executor_state = state as u32;
            cmd.position_rad[..ARM_JOINTS].copy_from_slice(arms);
            self.commands.publish(&cmd).expect("publish command");
        }
    }

    fn run_for(
        &mut self,
        arms: &[f64; ARM_JOINTS],
        state: ExecutorState,
        command: bool,
        d: Duration,
    ) {
        let until = Instant::now() + d;
        while Instant::now() < until {
            self.cycle(arms, state, command);
            std::thread::sleep(PERIOD);
        }
    }

    /// Run periods until `done` holds for the peer's received commands (at most `SOON`).
    fn run_until(
        &mut self,
        peer: &Peer,
        arms: &[f64; ARM_JOINTS],
        state: ExecutorState,
        command: bool,
        what: &str,
        done: impl Fn(&[Received]) -> bool,
    ) {
        let until = Instant::now() + SOON;
        loop {
            self.cycle(arms, state, command);
            if done(&peer.received()) {
                return;
            }
            assert!(
                Instant::now() < until,
                "{what} within {SOON:?}; last received {:?}",
                peer.received().last()
            );
            std::thread::sleep(PERIOD);
        }
    }

    /// The newest JointState received since the last call, if any.
    fn latest_joint_state(&self) -> Option<JointState> {
        let mut state = JointState::zeroed();
        let mut got = false;
        while self.joint_state.latest_into(&mut state).expect("receive") {
            got = true;
        }
        got.then_some(state)
    }
}

fn prefix(tag: &str) -> String {
    format!("bdg-ab-{}-{tag}", std::process::id())
}

fn bridge(prefix: &str, domain: u16, extra: &str) -> Bridge {
    let binary = Path::new(env!("CARGO_BIN_EXE_bdg-arm-bridge"));
    Bridge::start(binary, prefix, domain, extra, true)
}

fn f32s(values: &[f64]) -> Vec<f32> {
    values.iter().map(|&v| v as f32).collect()
}

/// Start a peer, the stack and a bridge, and drive until the weight reached 1.
fn driving(slot: u16, tag: &str, extra: &str) -> (Peer, Stack, Bridge, [f64; ARM_JOINTS]) {
    let peer = Peer::start(domain_for(slot));
    let prefix = prefix(tag);
    let mut stack = Stack::open(&prefix);
    let bridge = bridge(&prefix, peer.domain, extra);
    let arms = targets(0.3);
    stack.run_until(
        &peer,
        &arms,
        ExecutorState::Idle,
        true,
        "weight 1 reached",
        |r| r.last().is_some_and(|c| c.weight == 1.0),
    );
    (peer, stack, bridge, arms)
}

/// The weights the peer received after `after`.
fn weights_after(peer: &Peer, after: Instant) -> Vec<f32> {
    peer.received()
        .into_iter()
        .filter(|r| r.at > after)
        .map(|r| r.weight)
        .collect()
}

/// Wait until the peer received weight 0, then check that every weight after `after` fell
/// (never rose), went through intermediate values, ended at 0, with the held targets.
fn assert_ramped_out(peer: &Peer, after: Instant, held: &[f64; ARM_JOINTS]) {
    peer.wait_for_command("weight 0", SOON, |r| r.at > after && r.weight == 0.0);
    let tail: Vec<Received> = peer
        .received()
        .into_iter()
        .filter(|r| r.at > after)
        .collect();
    let weights: Vec<f32> = tail.iter().map(|r| r.weight).collect();
    assert!(
        weights.windows(2).all(|w| w[1] <= w[0]),
        "the weight never rises while releasing: {weights:?}"
    );
    let between = weights.iter().filter(|w| **w > 0.0 && **w < 1.0).count();
    assert!(between >= 5, "a ramp, not a step: {weights:?}");
    for r in &tail {
        assert!(r.crc_ok, "{r:?}");
        assert_eq!(r.q, f32s(held), "the last targets are held while releasing");
    }
}

#[test]
fn commands_carry_a_valid_crc_the_arm_motors_and_gains_and_the_weight_ramps_in() {
    let _one = one_at_a_time();
    let kp = [100.0, 90.0, 80.0, 70.0, 30.0, 25.0, 20.0];
    let kd = [2.0, 1.9, 1.8, 1.7, 0.9, 0.8, 0.7];
    let (peer, mut stack, _bridge, arms) = driving(
        0,
        "ramp",
        &format!("ramp_in_s = 0.5\nkp = {kp:?}\nkd = {kd:?}"),
    );
    let received = peer.received();
    assert!(received.len() >= 10, "{received:?}");
    let weights: Vec<f32> = received.iter().map(|r| r.weight).collect();
    // The first few may go before the peer's reader is matched (best effort).
    assert!(
        weights[0] > 0.0 && weights[0] < 0.5,
        "starts low: {weights:?}"
    );
    assert!(
        weights.windows(2).all(|w| w[1] >= w[0]),
        "never falls: {weights:?}"
    );
    let between = weights.iter().filter(|w| **w > 0.0 && **w < 1.0).count();
    assert!(
        between >= 10,
        "0.5 s of 20 ms steps ramp through many values: {weights:?}"
    );
    let gains_kp: Vec<f32> = kp.iter().chain(kp.iter()).map(|&k| k as f32).collect();
    let gains_kd: Vec<f32> = kd.iter().chain(kd.iter()).map(|&k| k as f32).collect();
    for r in &received {
        assert_eq!(r.topic, "rt/arm_sdk");
        assert!(r.crc_ok, "the peer's own CRC disagrees: {r:?}");
        assert_eq!(r.mode_machine, PEER_MODE_MACHINE, "mode_machine echoed");
        assert_eq!(
            r.enabled,
            (13..27).collect::<Vec<_>>(),
            "only the arm motors"
        );
        assert_eq!(r.q, f32s(&arms));
        assert_eq!(r.kp, gains_kp);
        assert_eq!(r.kd, gains_kd);
    }

    // JointState: the peer's q (motors 13..=26) for the arms, the HandState's for the hands.
    stack.run_for(&arms, ExecutorState::Idle, true, 5 * PERIOD);
    let state = stack.latest_joint_state().expect("JointState published");
    for joint in 0..ARM_JOINTS {
        let motor = 13 + joint;
        assert_eq!(state.position_rad[joint], f64::from(peer_default_q(motor)));
        assert_eq!(
            state.velocity_rad_s[joint],
            f64::from((-0.01 * motor as f64) as f32)
        );
        assert_eq!(
            state.effort_nm[joint],
            f64::from((0.1 * motor as f64) as f32)
        );
    }
    assert_eq!(state.position_rad[LEFT_HAND], HAND_Q);
    assert_eq!(state.position_rad[RIGHT_HAND], HAND_Q);
}

#[test]
fn the_lowcmd_option_writes_rt_lowcmd_without_a_weight() {
    let _one = one_at_a_time();
    let peer = Peer::start(domain_for(1));
    let prefix = prefix("lowcmd");
    let mut stack = Stack::open(&prefix);
    let _bridge = bridge(&prefix, peer.domain, "command_topic = \"rt/lowcmd\"");
    let arms = targets(0.6);
    stack.run_until(
        &peer,
        &arms,
        ExecutorState::Idle,
        true,
        "10 commands",
        |r| r.len() >= 10,
    );
    for r in peer.received() {
        assert_eq!(r.topic, "rt/lowcmd");
        assert!(r.crc_ok, "{r:?}");
        assert_eq!(r.weight, 0.0, "no weight on rt/lowcmd");
        assert_eq!(
            r.enabled,
            (13..27).collect::<Vec<_>>(),
            "the others disabled"
        );
        assert_eq!(r.q, f32s(&arms));
    }
}

#[test]
fn invalid_then_lost_commands_ramp_the_weight_out_holding_the_last_targets() {
    let _one = one_at_a_time();
    let (peer, mut stack, bridge, arms) = driving(2, "lost", "ramp_in_s = 0.2\nramp_out_s = 0.4");
    // NaN in a command: rejected, never sent nor clipped; it counts as no command.
    let mut nan = targets(0.5);
    nan[3] = f64::NAN;
    let from = Instant::now();
    stack.run_for(&nan, ExecutorState::Idle, true, Duration::from_millis(200));
    bridge.wait_for_line(
        "releasing the arms (weight to 0 over 0.40 s, holding the last targets): no new \
         executor command for 2 periods",
        SOON,
    );
    // Then no commands at all.
    stack.run_for(
        &arms,
        ExecutorState::Idle,
        false,
        Duration::from_millis(100),
    );
    assert_ramped_out(&peer, from, &arms);
    assert!(
        peer.received()
            .iter()
            .all(|r| r.q.iter().all(|q| q.is_finite())),
        "no NaN ever reached the robot"
    );
    // Weight 0 goes on being sent; a new valid command drives again.
    let again = targets(0.4);
    let resumed = Instant::now();
    stack.run_until(
        &peer,
        &again,
        ExecutorState::Idle,
        true,
        "driving again",
        |r| {
            r.last()
                .is_some_and(|c| c.at > resumed && c.weight == 1.0 && c.q == f32s(&again))
        },
    );
}

#[test]
fn an_executor_fault_ramps_the_weight_out() {
    let _one = one_at_a_time();
    let (peer, mut stack, bridge, arms) = driving(3, "fault", "ramp_in_s = 0.2\nramp_out_s = 0.4");
    let from = Instant::now();
    // The executor faults and goes on commanding other targets: none is taken.
    let other = targets(0.7);
    stack.run_for(
        &other,
        ExecutorState::Fault,
        true,
        Duration::from_millis(700),
    );
    bridge.wait_for_line("releasing the arms", SOON);
    assert!(
        bridge.text().contains("the executor is in Fault"),
        "{}",
        bridge.text()
    );
    assert_ramped_out(&peer, from, &arms);
}

#[test]
fn sigterm_ramps_the_weight_out_and_exits_cleanly() {
    let _one = one_at_a_time();
    let (peer, mut stack, mut bridge, arms) =
        driving(4, "term", "ramp_in_s = 0.2\nramp_out_s = 0.4");
    stack.cycle(&arms, ExecutorState::Idle, true);
    let from = Instant::now();
    bridge.terminate();
    // A command that arrives while stopping does not keep the arms.
    stack.cycle(&arms, ExecutorState::Idle, true);
    let code = bridge.wait_exit(SOON);
    assert_eq!(code, Some(0), "{}", bridge.text());
    assert_ramped_out(&peer, from, &arms);
    assert_eq!(
        weights_after(&peer, from).last(),
        Some(&0.0),
        "the last weight sent is 0"
    );
    assert!(
        bridge.text().contains("the bridge is stopping"),
        "{}",
        bridge.text()
    );
}

#[test]
fn a_silent_peer_or_a_bad_crc_withholds_joint_state() {
    let _one = one_at_a_time();
    let (mut peer, mut stack, bridge, arms) = driving(5, "stale", "ramp_in_s = 0.2");
    stack.run_for(&arms, ExecutorState::Idle, true, 5 * PERIOD);
    assert!(
        stack.latest_joint_state().is_some(),
        "JointState while the peer publishes"
    );

    peer.send("stop");
    bridge.wait_for_line("JointState withheld (stale)", SOON);
    // That line can come from a hiccup just before the peer stops (CI saw one: "LowState 20 ms
    // old, HandState 57 ms old", the LowState still flowing and JointState published again
    // after it). So the silence is taken once a whole window passes without a JointState; a
    // bridge that kept publishing never gets there.
    let until = Instant::now() + SOON;
    loop {
        stack.latest_joint_state();
        stack.run_for(&arms, ExecutorState::Idle, true, Duration::from_millis(100));
        if stack.latest_joint_state().is_none() {
            break;
        }
        assert!(
            Instant::now() < until,
            "JointState kept coming after the peer stopped"
        );
    }
    stack.run_for(&arms, ExecutorState::Idle, true, Duration::from_millis(300));
    assert!(
        stack.latest_joint_state().is_none(),
        "nothing while the peer is silent"
    );

    peer.send("q 16 0.75");
    peer.send("start");
    let until = Instant::now() + SOON;
    let state = loop {
        stack.cycle(&arms, ExecutorState::Idle, true);
        if let Some(state) = stack.latest_joint_state() {
            break state;
        }
        assert!(
            Instant::now() < until,
            "JointState again after the peer resumed"
        );
        std::thread::sleep(PERIOD);
    };
    assert_eq!(
        state.position_rad[3], 0.75,
        "the peer's new q for motor 16 (left elbow)"
    );

    peer.send("badcrc");
    bridge.wait_for_line("dropped LowState #1: LowState crc", SOON);
    bridge.wait_for_line("JointState withheld (stale)", SOON);
}

#[test]
fn the_bridge_refuses_to_start_without_the_live_flag() {
    let _one = one_at_a_time();
    let peer = Peer::start(domain_for(6));
    let binary = Path::new(env!("CARGO_BIN_EXE_bdg-arm-bridge"));
    let prefix = prefix("refuse");
    let mut stack = Stack::open(&prefix);
    let mut bridge = Bridge::start(binary, &prefix, peer.domain, "", false);
    stack.run_for(
        &targets(0.3),
        ExecutorState::Idle,
        true,
        Duration::from_millis(200),
    );
    assert_eq!(bridge.wait_exit(SOON), Some(2), "{}", bridge.text());
    assert!(
        bridge
            .text()
            .contains("refusing to drive the arms on rt/arm_sdk")
            && bridge.text().contains("--i-know-the-robot-is-live"),
        "{}",
        bridge.text()
    );
    assert!(peer.received().is_empty());
}
