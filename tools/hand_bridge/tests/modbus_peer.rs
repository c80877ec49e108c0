//! `bdg-hand-bridge` against two pymodbus peers on 127.0.0.1 (`tests/hand_peer.py`), with the
//! test standing in for the executor on shared memory: what lands in which register, what the
//! bridge decodes, how it survives a peer that stalls, refuses or closes, and when it holds the
//! hands. The bridge runs with `--i-know-the-robot-is-live`: its peers are loopback servers.
//!
//! Needs Python with the pinned pymodbus (`.ci/run` makes `target/py`; BDG_PYTHON overrides);
//! without it every test fails, saying how to install it.

use std::path::Path;
use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use bdg_hand_bridge::testkit::{
    expected_byte, expected_taxel, image, Bridge, Peer, ANGLE_ACT_ADDR, ANGLE_SET_ADDR,
    FORCE_SET_ADDR, SPEED_SET_ADDR,
};
use shm_schema::ports::{open_node, Ipc, Node, Publisher, Subscriber};
use shm_schema::{
    source, CommandMode, ExecutorState, ExecutorStatus, HandLinkFailure, HandSense, HandState,
    Header, JointCommand, ServiceNames, Zeroable, HAND_DOF, JOINT_LIMITS, LEFT_HAND,
    NEWTON_PER_GRAM_FORCE, RIGHT_HAND, TAXELS_PER_HAND,
};

const PERIOD: Duration = Duration::from_millis(20);

/// One bridge and its two Python peers at a time: seven of them at once on a 2-core machine
/// push the peers' answers past the 30 ms request timeout, which is not what these tests test.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn one_at_a_time() -> MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}
const SOON: Duration = Duration::from_secs(5);

fn upper(joint: usize) -> f64 {
    JOINT_LIMITS[LEFT_HAND.start + joint].upper_rad
}

/// The test's side of shared memory: the executor's command and status, the bridge's output.
struct Executor {
    commands: Publisher<JointCommand>,
    status: Publisher<ExecutorStatus>,
    sense: Subscriber<HandSense>,
    state: Subscriber<HandState>,
    seq: u64,
    _node: Node<Ipc>,
}

impl Executor {
    fn open(prefix: &str) -> Executor {
        iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
        let names = ServiceNames::new(prefix).expect("prefix");
        let node = open_node(&format!("{prefix}-test")).expect("node");
        Executor {
            commands: Publisher::for_topic(&node, &names).expect("command publisher"),
            status: Publisher::for_topic(&node, &names).expect("status publisher"),
            sense: Subscriber::for_topic(&node, &names).expect("sense subscriber"),
            state: Subscriber::for_topic(&node, &names).expect("state subscriber"),
            seq: 0,
            _node: node,
        }
    }

    /// Publish a Position command with these hand targets (rad), arms at 0 rad.
    fn command(&mut self, hands: [[f64; HAND_DOF]; 2], state: ExecutorState) {
        self.seq += 1;
        let mut command = JointCommand::zeroed();
        command.header = Header::now(self.seq, source::EXECUTOR);
        command.mode = CommandMode::Position as u32;
        command.executor_state = state as u32;
        command.position_rad[LEFT_HAND].copy_from_slice(&hands[0]);
        command.position_rad[RIGHT_HAND].copy_from_slice(&hands[1]);
        // The status first: a bridge that sees this command sees its executor state too.
        let mut status = ExecutorStatus::zeroed();
        status.header = command.header;
        status.state = state as u32;
        status.cycle = self.seq;
        self.status.publish(&status).expect("publish status");
        self.commands.publish(&command).expect("publish command");
    }

    /// Publish `hands` every period for `duration`.
    fn drive_for(&mut self, hands: [[f64; HAND_DOF]; 2], state: ExecutorState, duration: Duration) {
        let until = Instant::now() + duration;
        while Instant::now() < until {
            self.command(hands, state);
            std::thread::sleep(PERIOD);
        }
    }

    /// Publish `hands` every period until `done` holds for the newest HandState (at most 5 s).
    fn drive_until(
        &mut self,
        hands: [[f64; HAND_DOF]; 2],
        what: &str,
        done: impl Fn(&HandState) -> bool,
    ) -> HandState {
        let until = Instant::now() + SOON;
        let mut state = HandState::zeroed();
        loop {
            self.command(hands, ExecutorState::Idle);
            if self.state.latest_into(&mut state).expect("receive") && done(&state) {
                return state;
            }
            assert!(
                Instant::now() < until,
                "{what} within {SOON:?}; last {state:?}"
            );
            std::thread::sleep(PERIOD);
        }
    }

    /// Seq of the newest HandSense received since the last call; 0 when none came.
    fn latest_sense_seq(&self) -> u64 {
        let mut sense = Box::new(HandSense::zeroed());
        let mut seq = 0;
        while self.sense.latest_into(&mut sense).expect("receive") {
            seq = sense.header.seq;
        }
        seq
    }
}

fn prefix(tag: &str) -> String {
    format!("bdg-hb-{}-{tag}", std::process::id())
}

fn bridge(prefix: &str, peers: [&Peer; 2], extra: &str) -> Bridge {
    let binary = Path::new(env!("CARGO_BIN_EXE_bdg-hand-bridge"));
    Bridge::start(binary, prefix, [peers[0].port, peers[1].port], extra, true)
}

fn peers() -> (Peer, Peer) {
    (
        Peer::start(
            "left peer",
            &image(
                0,
                [1000, 750, 500, 250, 0, 100],
                [-1000, 250, 0, -4000, 4000, 1],
            ),
        ),
        Peer::start(
            "right peer",
            &image(1, [0, 0, 0, 0, 0, 0], [-1, -2, -3, -4, -5, -6]),
        ),
    )
}

/// Targets whose registers are exact: fractions of each joint's upper limit.
fn targets(fractions: [f64; HAND_DOF]) -> [f64; HAND_DOF] {
    core::array::from_fn(|j| fractions[j] * upper(j))
}

#[test]
fn writes_land_in_angle_force_and_speed_set_and_reads_decode_every_block() {
    let _one = one_at_a_time();
    let (left, right) = peers();
    let prefix = prefix("rw");
    let mut executor = Executor::open(&prefix);
    let _bridge = bridge(
        &prefix,
        [&left, &right],
        "force_set_gf = [100, 200, 300, 400, 500, 600]\nspeed_set = [1000, 900, 800, 700, 600, 500]",
    );
    for peer in [&left, &right] {
        peer.wait_for_write(FORCE_SET_ADDR, &[100, 200, 300, 400, 500, 600], SOON);
        peer.wait_for_write(SPEED_SET_ADDR, &[1000, 900, 800, 700, 600, 500], SOON);
    }
    let hands = [
        targets([0.0, 0.25, 0.5, 0.75, 1.0, 0.1]),
        targets([1.0; HAND_DOF]),
    ];
    let state = executor.drive_until(hands, "both hands read", |s| {
        s.hands
            .iter()
            .all(|h| h.connected == 1 && h.stamp_ns > 0 && h.stale == 0)
    });
    executor.drive_for(hands, ExecutorState::Idle, 5 * PERIOD);
    left.wait_for_write(ANGLE_SET_ADDR, &[1000, 750, 500, 250, 0, 900], SOON);
    right.wait_for_write(ANGLE_SET_ADDR, &[0; HAND_DOF], SOON);

    // ANGLE_ACT through q = (1 − v)·upper; ERROR, STATUS, TEMP byte for byte.
    let angles = [1000, 750, 500, 250, 0, 100];
    for joint in 0..HAND_DOF {
        let expected = (1.0 - f64::from(angles[joint]) / 1000.0) * upper(joint);
        assert!((state.hands[0].position_rad[joint] - expected).abs() < 1e-12);
        assert!((state.hands[1].position_rad[joint] - upper(joint)).abs() < 1e-12);
        for hand in 0..2 {
            let reading = &state.hands[hand];
            let bytes = [reading.error_bits, reading.status, reading.temperature_c];
            for (block, values) in bytes.iter().enumerate() {
                assert_eq!(
                    u16::from(values[joint]),
                    expected_byte(hand as u16, block, joint)
                );
            }
        }
    }
    for hand in &state.hands {
        assert!(
            hand.age_ns < 40_000_000,
            "reading {} ms old",
            hand.age_ns as f64 * 1e-6
        );
        assert_eq!(hand.failure, HandLinkFailure::None as u32);
    }

    // Signed gram-force → N, and all 1062 taxels of each hand in block order.
    let mut sense = Box::new(HandSense::zeroed());
    assert!(
        executor.sense.latest_into(&mut sense).expect("receive"),
        "HandSense published"
    );
    let forces_gf = [[-1000, 250, 0, -4000, 4000, 1], [-1, -2, -3, -4, -5, -6]];
    for (hand, hand_forces_gf) in forces_gf.iter().enumerate() {
        for (joint, &force_gf) in hand_forces_gf.iter().enumerate() {
            let expected = f64::from(force_gf) * NEWTON_PER_GRAM_FORCE;
            assert!(
                (sense.force_n[hand][joint] - expected).abs() < 1e-9,
                "{hand} {joint}"
            );
        }
        for k in 0..TAXELS_PER_HAND {
            assert_eq!(
                sense.tactile[hand][k],
                expected_taxel(hand as u16, k as u16),
                "taxel {k}"
            );
        }
    }
    assert!(sense.force_n[0][3] < -39.0, "−4000 gf reads as −39.2 N");
}

#[test]
fn a_stalled_hand_goes_stale_with_its_reason_and_never_blocks_the_other() {
    let _one = one_at_a_time();
    let (mut left, right) = peers();
    let prefix = prefix("stall");
    let mut executor = Executor::open(&prefix);
    let bridge = bridge(&prefix, [&left, &right], "");
    let open = [targets([0.0; HAND_DOF]); 2];
    executor.drive_until(open, "both fresh", |s| {
        s.hands.iter().all(|h| h.stamp_ns > 0 && h.stale == 0)
    });

    left.send("stall");
    // How soon it is noticed is in cycles, with the real executor (tests/tests/hand_bridge.rs),
    // not in wall time here.
    // The right hand's readings stay fresh beside the stale left one. Not asserted on the very
    // sample the left turns stale: on a loaded machine one late poll can age both past the
    // 40 ms limit at once (seen beside an evaluation: the right 40.6 ms old). A bridge whose
    // left stall blocked the right would never show this; below, the right hand also follows
    // a new target while the left stays stale.
    executor.drive_until(open, "the left reading stale and the right fresh", |s| {
        s.hands[0].stale == 1 && s.hands[1].stale == 0
    });
    bridge.wait_for_line(
        &format!(
            "left hand 127.0.0.1:{}: a request timed out: ANGLE_ACT got no answer within 30 ms",
            left.port
        ),
        SOON,
    );

    // HandSense is withheld while the left reading is stale; HandState and the right hand go on.
    executor.latest_sense_seq(); // drain what came before the stale mark
    let mut state_then = HandState::zeroed();
    executor
        .state
        .latest_into(&mut state_then)
        .expect("receive");
    let right_target = [targets([0.0; HAND_DOF]), targets([0.5; HAND_DOF])];
    executor.drive_for(
        right_target,
        ExecutorState::Idle,
        Duration::from_millis(300),
    );
    right.wait_for_write(ANGLE_SET_ADDR, &[500; HAND_DOF], SOON);
    assert_eq!(
        executor.latest_sense_seq(),
        0,
        "no HandSense while the left hand is stale"
    );
    // (A sample with the right fresh, as above: one late poll may age it past the limit.)
    let state_now = executor.drive_until(right_target, "the right fresh, the left stale", |s| {
        s.hands[1].stale == 0 && s.hands[0].age_ns > 40_000_000
    });
    assert!(
        state_now.header.seq >= state_then.header.seq + 8,
        "HandState kept its 50 Hz"
    );

    // Answering again: reconnected, fresh, HandSense back.
    left.send("ok");
    executor.drive_until(right_target, "the left hand fresh again", |s| {
        s.hands[0].stale == 0 && s.hands[0].connects >= 2
    });
    executor.drive_for(right_target, ExecutorState::Idle, 3 * PERIOD);
    assert!(executor.latest_sense_seq() > 0, "HandSense published again");
}

#[test]
fn an_exception_and_a_closed_server_are_survived_with_their_reason() {
    let _one = one_at_a_time();
    let (mut left, right) = peers();
    let prefix = prefix("exc");
    let mut executor = Executor::open(&prefix);
    let bridge = bridge(&prefix, [&left, &right], "");
    let open = [targets([0.0; HAND_DOF]); 2];
    executor.drive_until(open, "both fresh", |s| {
        s.hands.iter().all(|h| h.stamp_ns > 0 && h.stale == 0)
    });

    left.send("exception");
    executor.drive_until(open, "the exception reported", |s| {
        s.hands[0].failure == HandLinkFailure::Exception as u32 && s.hands[0].stale == 1
    });
    bridge.wait_for_line(
        "the hand answered with a Modbus exception: reading ANGLE_ACT (6 registers at 1546) was \
         answered with exception",
        SOON,
    );
    left.send("ok");
    executor.drive_until(open, "fresh after the exception", |s| s.hands[0].stale == 0);

    left.send("close");
    executor.drive_until(open, "the closed peer reported", |s| {
        s.hands[0].stale == 1 && s.hands[0].connected == 0
    });
    assert!(
        bridge.text().contains("the connection was closed")
            || bridge.text().contains("cannot connect"),
        "{}",
        bridge.text()
    );
    executor.drive_for(open, ExecutorState::Idle, Duration::from_millis(300));
    left.send("reopen");
    let state = executor.drive_until(open, "reconnected after the close", |s| {
        s.hands[0].stale == 0 && s.hands[0].connected == 1
    });
    assert!(state.hands[0].connects >= 3, "{:?}", state.hands[0]);
    assert_eq!(state.hands[1].failures, 0, "the right hand never failed");
}

#[test]
fn the_bridge_refuses_to_start_without_the_live_flag() {
    let _one = one_at_a_time();
    let (left, right) = peers();
    let binary = Path::new(env!("CARGO_BIN_EXE_bdg-hand-bridge"));
    let mut bridge = Bridge::start(
        binary,
        &prefix("refuse"),
        [left.port, right.port],
        "",
        false,
    );
    assert_eq!(bridge.wait_exit(SOON), Some(2), "{}", bridge.text());
    assert!(
        bridge
            .text()
            .contains("refusing to drive the hands at 127.0.0.1:")
            && bridge.text().contains("--i-know-the-robot-is-live"),
        "{}",
        bridge.text()
    );
    assert!(left.writes().is_empty() && right.writes().is_empty());
}

/// Drive both hands to a target, then let the peers report other angles (the fingers moved).
fn driving(tag: &str) -> (Peer, Peer, Executor, Bridge) {
    let (mut left, mut right) = peers();
    let prefix = prefix(tag);
    let mut executor = Executor::open(&prefix);
    let bridge = bridge(&prefix, [&left, &right], "");
    let half = [targets([0.5; HAND_DOF]); 2];
    executor.drive_until(half, "both fresh", |s| {
        s.hands.iter().all(|h| h.stamp_ns > 0 && h.stale == 0)
    });
    left.wait_for_write(ANGLE_SET_ADDR, &[500; HAND_DOF], SOON);
    left.send(&format!("set {ANGLE_ACT_ADDR} 600 610 620 630 640 650"));
    right.send(&format!("set {ANGLE_ACT_ADDR} 700 710 720 730 740 750"));
    executor.drive_until(half, "the new angles read", |s| {
        s.hands[0].angle_raw[0] == 600 && s.hands[1].angle_raw[0] == 700
    });
    (left, right, executor, bridge)
}

const LEFT_HERE: [u16; 6] = [600, 610, 620, 630, 640, 650];
const RIGHT_HERE: [u16; 6] = [700, 710, 720, 730, 740, 750];

fn angle_writes_after(peer: &Peer, after: Instant) -> Vec<Vec<u16>> {
    peer.writes()
        .into_iter()
        .filter(|(at, addr, _)| *at > after && *addr == ANGLE_SET_ADDR)
        .map(|(_, _, values)| values)
        .collect()
}

#[test]
fn lost_commands_hold_the_hands_where_they_are() {
    let _one = one_at_a_time();
    let (left, right, mut executor, bridge) = driving("lost");
    let last_command = Instant::now();
    let held = left.wait_for_write(ANGLE_SET_ADDR, &LEFT_HERE, SOON);
    right.wait_for_write(ANGLE_SET_ADDR, &RIGHT_HERE, SOON);
    bridge.wait_for_line(
        "holding the hands where they are: no new executor command for 2 periods (limit 2 periods)",
        SOON,
    );
    assert!(
        held - last_command < Duration::from_millis(500),
        "held {:?} after the last command",
        held - last_command
    );
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(
        angle_writes_after(&left, held),
        Vec::<Vec<u16>>::new(),
        "nothing new while holding"
    );
    // A new command drives again.
    executor.drive_for(
        [targets([0.25; HAND_DOF]); 2],
        ExecutorState::Idle,
        5 * PERIOD,
    );
    left.wait_for_write(ANGLE_SET_ADDR, &[750; HAND_DOF], SOON);
}

#[test]
fn an_executor_fault_holds_the_hands_until_it_is_rearmed() {
    let _one = one_at_a_time();
    let (left, right, mut executor, bridge) = driving("fault");
    let other = [targets([0.1; HAND_DOF]); 2];
    let faulted = Instant::now();
    executor.drive_for(other, ExecutorState::Fault, Duration::from_millis(400));
    left.wait_for_write(ANGLE_SET_ADDR, &LEFT_HERE, SOON);
    right.wait_for_write(ANGLE_SET_ADDR, &RIGHT_HERE, SOON);
    bridge.wait_for_line(
        "holding the hands where they are: the executor is in Fault",
        SOON,
    );
    let writes = angle_writes_after(&left, faulted);
    assert_eq!(
        writes,
        vec![LEFT_HERE.to_vec()],
        "only the hold write-back while in Fault"
    );
    executor.drive_for(other, ExecutorState::Idle, 5 * PERIOD);
    left.wait_for_write(ANGLE_SET_ADDR, &[900; HAND_DOF], SOON);
}

#[test]
fn sigterm_holds_the_hands_where_they_are_and_exits_cleanly() {
    let _one = one_at_a_time();
    let (left, right, mut executor, mut bridge) = driving("term");
    executor.command([targets([0.5; HAND_DOF]); 2], ExecutorState::Idle);
    bridge.terminate();
    assert_eq!(bridge.wait_exit(SOON), Some(0), "{}", bridge.text());
    left.wait_for_write(ANGLE_SET_ADDR, &LEFT_HERE, SOON);
    right.wait_for_write(ANGLE_SET_ADDR, &RIGHT_HERE, SOON);
    assert!(
        bridge
            .text()
            .contains("holding the hands where they are: the bridge is stopping")
            && bridge
                .text()
                .contains("hold written back: left yes, right yes"),
        "{}",
        bridge.text()
    );
}
