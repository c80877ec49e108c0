//! The real-time loop never touches the heap: a counting global allocator watches the thread
//! that runs the real cycle body (`bdg_rt::driver::drive` → `CycleRunner::run_once` → the real
//! `Executor`, over real iceoryx2 ports) and must see zero allocations, reallocations and frees
//! once the loop is warm — through every executor state: the stand-in robot
//! (`bdg_rt::testkit`) blocks the palms at the box's faces, raises finger forces and palm
//! contact on touch, carries the box's weight, drops it on request, so the lock-step test runs
//! Idle → … → Hold (where the box drags the fingers: a slip recovery re-squeezes and re-closes)
//! → Done, then Failed (the box slipped out), then a second grasp whose lift is dragged (the
//! lift pauses for a recovery) and Fault (an operator abort in its hold). A one-hand grasp (the
//! single-hand baseline's executor) runs every state but the squeeze and Fault the same way.
//!
//! "Zero allocations" means: no call reaches the system allocator from the loop's thread.
//! iceoryx2 0.10 allocates one 48-byte block per loaned sample; `bdg-rt` (and this test) serve
//! it from `RtAllocator`'s fixed, lock-free pool on the loop's thread, and the test asserts the
//! pool served exactly one block per publish — anything more would be the loop allocating.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use bdg_model::sched::RtStatusFields;
use bdg_model::RobotModel;
use bdg_rt::driver::{
    drive, pool_served_on_this_thread, use_pool_on_this_thread, CycleRunner, LoopExit, Pacing,
    RtAllocator, RtPorts,
};
use bdg_rt::executor::{Executor, ExecutorConfig, HandsInUse};
use bdg_rt::testkit::{default_box_goal, FakeObject, FakeRobot};
use shm_schema::ports::{open_node, EventQos, Listener, Notifier, Publisher, Subscriber};
use shm_schema::{
    source, ExecutorState, ExecutorStatus, GraspSet, HandSense, Header, JointCommand, JointState,
    OperatorCommand, OperatorCommandKind, ReasonCode, RgbdFrame, ServiceNames, Side, Zeroable,
};

/// Counts calls into the system allocator made by one thread (the one under test), by kernel
/// thread id so the allocator itself never allocates. It sits under `RtAllocator`, exactly as
/// `System` does in `bdg-rt`.
struct CountingSystem;

static MEASURED_TID: AtomicI64 = AtomicI64::new(0);
/// `BDG_TRACE_ALLOC=1` prints a backtrace for every counted operation, to find the culprit
/// (symbolising needs a big stack: also set `RUST_MIN_STACK=67108864`).
static TRACE: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static REALLOCATIONS: AtomicU64 = AtomicU64::new(0);
static DEALLOCATIONS: AtomicU64 = AtomicU64::new(0);

fn count(counter: &AtomicU64, size: usize) {
    let measured = MEASURED_TID.load(Ordering::Relaxed);
    // SAFETY: gettid has no preconditions.
    if measured != 0 && i64::from(unsafe { libc::gettid() }) == measured {
        let n = counter.fetch_add(1, Ordering::Relaxed);
        let _ = n;
        if TRACE.load(Ordering::Relaxed) {
            MEASURED_TID.store(0, Ordering::SeqCst);
            let trace = std::backtrace::Backtrace::force_capture();
            eprintln!("heap operation of {size} bytes in the loop:\n{trace}");
            MEASURED_TID.store(measured, Ordering::SeqCst);
        }
    }
}

// SAFETY: forwards every call to the system allocator unchanged.
unsafe impl GlobalAlloc for CountingSystem {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count(&ALLOCATIONS, layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count(&ALLOCATIONS, layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count(&REALLOCATIONS, new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        count(&DEALLOCATIONS, layout.size());
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: RtAllocator<CountingSystem> = RtAllocator::new(CountingSystem);

/// System-allocator operations seen during one measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
struct HeapOps {
    allocations: u64,
    reallocations: u64,
    deallocations: u64,
}

/// What one measurement saw: system-allocator operations (must be none) and small blocks the
/// pool served instead (iceoryx2's per-loan block).
#[derive(Debug, Clone, Copy)]
struct Measured {
    heap: HeapOps,
    pool_served: u64,
}

/// One measurement at a time (the counters are global).
static MEASURING: Mutex<()> = Mutex::new(());

/// Run `body` on this thread, with the pool on as in `bdg-rt`, and count what reaches `System`.
fn measure<R>(body: impl FnOnce() -> R) -> (R, Measured) {
    let _one_at_a_time = MEASURING
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    TRACE.store(
        std::env::var_os("BDG_TRACE_ALLOC").is_some(),
        Ordering::SeqCst,
    );
    ALLOCATIONS.store(0, Ordering::SeqCst);
    REALLOCATIONS.store(0, Ordering::SeqCst);
    DEALLOCATIONS.store(0, Ordering::SeqCst);
    // SAFETY: gettid has no preconditions.
    let served_before = pool_served_on_this_thread();
    MEASURED_TID.store(i64::from(unsafe { libc::gettid() }), Ordering::SeqCst);
    let result = body();
    MEASURED_TID.store(0, Ordering::SeqCst);
    let pool_served = pool_served_on_this_thread() - served_before;
    let ops = HeapOps {
        allocations: ALLOCATIONS.load(Ordering::SeqCst),
        reallocations: REALLOCATIONS.load(Ordering::SeqCst),
        deallocations: DEALLOCATIONS.load(Ordering::SeqCst),
    };
    (
        result,
        Measured {
            heap: ops,
            pool_served,
        },
    )
}

fn unique_names(test: &str) -> ServiceNames {
    let prefix = format!(
        "test-noalloc-{test}-{}-{}",
        std::process::id(),
        shm_schema::monotonic_now_ns() % 1_000_000_000
    );
    ServiceNames::new(&prefix).expect("valid prefix")
}

fn hug_goal(model: &RobotModel) -> GraspSet {
    let goal = default_box_goal(model).expect("the hug is reachable");
    GraspSet::one_candidate(&goal, Header::default())
}

/// The stand-in robot over real ports.
struct Robot {
    state: Publisher<JointState>,
    sense: Publisher<HandSense>,
    state_ready: Notifier,
    command_ready: Listener,
    command: Subscriber<JointCommand>,
    status: Subscriber<ExecutorStatus>,
    grasp: Publisher<GraspSet>,
    operator: Publisher<OperatorCommand>,
    fake: FakeRobot,
    state_message: JointState,
    sense_message: HandSense,
    last_command: JointCommand,
    last_status: ExecutorStatus,
}

impl Robot {
    fn open(
        node: &shm_schema::ports::Node<shm_schema::ports::Ipc>,
        names: &ServiceNames,
        model: &RobotModel,
    ) -> Self {
        Robot {
            state: Publisher::for_topic(node, names).expect("state publisher"),
            sense: Publisher::for_topic(node, names).expect("sense publisher"),
            state_ready: Notifier::create(node, &names.robot_state_event(), &EventQos::LOCK_STEP)
                .expect("notifier"),
            command_ready: Listener::create(node, &names.command_event(), &EventQos::LOCK_STEP)
                .expect("listener"),
            command: Subscriber::for_topic(node, names).expect("command subscriber"),
            status: Subscriber::for_topic(node, names).expect("status subscriber"),
            grasp: Publisher::for_topic(node, names).expect("grasp publisher"),
            operator: Publisher::for_topic(node, names).expect("operator publisher"),
            fake: FakeRobot::with_object(model, FakeObject::DEFAULT_BOX),
            state_message: JointState::zeroed(),
            sense_message: HandSense::zeroed(),
            last_command: JointCommand::zeroed(),
            last_status: ExecutorStatus::zeroed(),
        }
    }

    fn seq(&self) -> u64 {
        self.fake.seq
    }

    /// Publish the state for this instant (both streams before the event).
    fn publish_state(&mut self) {
        self.fake
            .fill(&mut self.state_message, &mut self.sense_message);
        let header = Header::now(self.fake.seq, source::SIMULATOR);
        self.state_message.header = header;
        self.sense_message.header = header;
        self.state
            .publish(&self.state_message)
            .expect("publish state");
        self.sense
            .publish(&self.sense_message)
            .expect("publish sense");
    }

    /// Take the newest command and status; the stand-in follows the command.
    fn follow(&mut self) {
        if self
            .command
            .latest_into(&mut self.last_command)
            .expect("receive command")
        {
            self.fake.follow_rad(&self.last_command.position_rad);
        }
        self.status
            .latest_into(&mut self.last_status)
            .expect("receive status");
    }

    fn send_operator(&mut self, seq: u64, kind: OperatorCommandKind) {
        self.operator
            .publish_in_place(|command| {
                command.header = Header::now(seq, source::LAUNCHER);
                command.command = kind as u32;
            })
            .expect("publish operator command");
    }
}

/// The executor's loop and the stand-in robot over real ports, in lock-step, warm.
struct LockStep {
    robot: Robot,
    runner: CycleRunner<Executor>,
    pacing: Pacing,
    stop: AtomicBool,
    // The nodes outlive the ports opened on them.
    _robot_node: shm_schema::ports::Node<shm_schema::ports::Ipc>,
    _rt_node: shm_schema::ports::Node<shm_schema::ports::Ipc>,
}

/// Cycles run before measuring.
const WARM_UP_CYCLES: u64 = 50;

impl LockStep {
    /// Warm-up, as bdg-rt does it: connect every port now, pool on; then a few cycles for the
    /// first samples and lazily initialised state.
    fn warm(test: &str, model: &RobotModel, config: ExecutorConfig) -> Self {
        let names = unique_names(test);
        let robot_node = open_node(&format!("no-alloc-robot-{test}")).expect("robot node");
        let rt_node = open_node(&format!("no-alloc-rt-{test}")).expect("rt node");
        let robot = Robot::open(&robot_node, &names, model);
        let executor = Executor::new(model, config).expect("executor");
        let ports = RtPorts::open(&rt_node, &names, true).expect("rt ports");
        let pacing =
            Pacing::lock_step(&rt_node, &names, Duration::from_secs(1)).expect("lock-step wait");
        let mut rig = LockStep {
            robot,
            runner: CycleRunner::new(ports, executor, RtStatusFields::default()),
            pacing,
            stop: AtomicBool::new(false),
            _robot_node: robot_node,
            _rt_node: rt_node,
        };
        rig.robot.grasp.update_connections().expect("connect");
        rig.robot.operator.update_connections().expect("connect");
        rig.runner.ports().update_connections().expect("connect");
        use_pool_on_this_thread(true);
        for _ in 0..WARM_UP_CYCLES {
            rig.cycle();
        }
        assert_eq!(
            rig.robot.last_command.state_seq,
            rig.robot.seq(),
            "lock-step command answers the state"
        );
        rig
    }

    /// One lock-step hand-shake, exactly as the simulator and bdg-rt do it.
    fn cycle(&mut self) {
        let robot = &mut self.robot;
        robot.publish_state();
        robot.state_ready.notify().expect("notify state");
        assert_eq!(
            drive(&mut self.runner, &mut self.pacing, &self.stop, Some(1)),
            LoopExit::MaxCycles
        );
        assert!(
            robot
                .command_ready
                .wait_timeout(Duration::from_secs(1))
                .expect("wait for command")
                >= 1
        );
        robot.follow();
    }

    /// The executor's state in the newest status.
    fn state(&self) -> Option<ExecutorState> {
        ExecutorState::from_u32(self.robot.last_status.state)
    }
}

#[test]
fn lock_step_cycles_through_a_whole_grasp_allocate_nothing() {
    let model = RobotModel::own().expect("own model");
    let goal = hug_goal(&model);
    // The lift's slip recovery on (as shipped), so its path is measured too.
    let config = ExecutorConfig {
        lift_slip_recovery: true,
        ..ExecutorConfig::default()
    };
    let mut rig = LockStep::warm("lockstep", &model, config);

    // The script, decided by what the executor reports: a goal; in its hold the box drags the
    // fingers (→ a slip recovery); at Done the box slips out (→ Failed); Rearm; a second goal,
    // whose lift the box drags (→ a recovery in the lift); an operator abort in its hold
    // (→ Fault); Rearm.
    let mut visited = [false; ExecutorState::ALL.len()];
    let (sent, measured) = measure(|| {
        let mut sent = Sent::default();
        for _ in 0..CYCLES {
            let state = rig.state();
            match state {
                Some(ExecutorState::Idle) if sent.goals == sent.rearms && sent.goals < 2 => {
                    sent.goals += 1;
                    let mut set = goal;
                    set.header = Header::now(sent.goals, source::LAUNCHER);
                    rig.robot.grasp.publish(&set).expect("publish goal");
                }
                Some(ExecutorState::Hold) if sent.goals == 1 && sent.drags == 0 => {
                    sent.drags += 1;
                    rig.robot.fake.finger_drag_n = 2.0;
                }
                // A few cycles in, so the slip check has seen the fingers before the drag.
                Some(ExecutorState::Lift)
                    if sent.goals == 2
                        && sent.lift_drags == 0
                        && rig.robot.last_status.cycle
                            > rig.robot.last_status.state_entered_cycle + 5 =>
                {
                    sent.lift_drags += 1;
                    rig.robot.fake.finger_drag_n = 2.0;
                }
                Some(ExecutorState::Done) if sent.drops == 0 => {
                    sent.drops += 1;
                    rig.robot.fake.drop_object();
                }
                Some(ExecutorState::Hold) if sent.goals == 2 && sent.aborts == 0 => {
                    sent.aborts += 1;
                    rig.robot
                        .send_operator(sent.operator_seq(), OperatorCommandKind::Abort);
                }
                Some(ExecutorState::Failed | ExecutorState::Fault) if sent.rearms < sent.goals => {
                    sent.rearms += 1;
                    rig.robot.fake.restore_object();
                    rig.robot.fake.finger_drag_n = 0.0;
                    rig.robot
                        .send_operator(sent.operator_seq(), OperatorCommandKind::Rearm);
                }
                _ => {}
            }
            rig.cycle();
            if let Some(state) = ExecutorState::from_u32(rig.robot.last_status.state) {
                visited[state as usize] = true;
            }
            if sent.goals == 1 {
                sent.recoveries = sent.recoveries.max(rig.robot.last_status.slip_recoveries);
            } else if rig.robot.last_status.state == ExecutorState::Lift as u32 {
                sent.lift_recoveries = rig.robot.last_status.slip_recoveries;
            }
        }
        sent
    });

    assert_eq!(
        measured.heap,
        HeapOps::default(),
        "the measured cycles entered the system allocator; counters {:?}",
        rig.runner.counters()
    );
    // Exactly iceoryx2's one block per loan came from the pool: 2 robot and 2 executor
    // publishes a cycle, the goals and the operator commands. Anything more would be the loop
    // allocating.
    assert_eq!(
        measured.pool_served,
        4 * CYCLES + sent.goals + sent.aborts + sent.rearms,
        "{measured:?} {sent:?}"
    );
    // The measured cycles really ran the loop through every state.
    let counters = rig.runner.counters();
    assert_eq!(counters.cycles, WARM_UP_CYCLES + CYCLES);
    assert_eq!(counters.commands_published, WARM_UP_CYCLES + CYCLES);
    assert_eq!(counters.port_errors, 0, "{:?}", rig.runner.last_error());
    assert_eq!(counters.grasp_sets_received, sent.goals);
    assert_eq!(
        (sent.goals, sent.drops, sent.aborts, sent.rearms),
        (2, 1, 1, 2),
        "{sent:?}"
    );
    assert_eq!((sent.drags, sent.recoveries), (1, 1), "{sent:?}");
    assert_eq!((sent.lift_drags, sent.lift_recoveries), (1, 1), "{sent:?}");
    for state in ExecutorState::ALL {
        assert!(
            visited[state as usize],
            "never reached {state:?}: {visited:?}"
        );
    }
    // The report's state changes keep why the loop stopped: the drop's Failed, the abort's
    // Fault; no other change carries a reason.
    let stops: Vec<_> = rig
        .runner
        .transitions()
        .map(|t| (t.to, t.reason.code()))
        .filter(|(to, _)| matches!(to, ExecutorState::Failed | ExecutorState::Fault))
        .collect();
    assert_eq!(
        stops.last(),
        Some(&(ExecutorState::Fault, ReasonCode::OperatorAbort)),
        "{stops:?}"
    );
    assert!(
        stops
            .iter()
            .any(|(to, code)| *to == ExecutorState::Failed && *code != ReasonCode::None),
        "{stops:?}"
    );
    assert!(rig
        .runner
        .transitions()
        .filter(|t| !matches!(t.to, ExecutorState::Failed | ExecutorState::Fault))
        .all(|t| t.reason.code() == ReasonCode::None));
    assert_eq!(rig.robot.last_status.cycle, WARM_UP_CYCLES + CYCLES);
    assert_eq!(rig.robot.last_status.lock_step, 1);
    assert_eq!(rig.robot.last_command.state_seq, rig.robot.seq());
}

#[test]
fn lock_step_cycles_of_a_one_hand_grasp_allocate_nothing() {
    let model = RobotModel::own().expect("own model");
    let goal = hug_goal(&model);
    // The single-hand baseline's executor: the right hand alone pinches and lifts the box.
    let mut config = ExecutorConfig {
        hands: HandsInUse::Right,
        slip_recovery: false,
        lift_slip_recovery: false,
        ..ExecutorConfig::default()
    };
    config.stages.squeeze = false;
    let mut rig = LockStep::warm("onehand", &model, config);
    rig.robot.fake.pinched_by = Some(Side::Right);
    let resting = rig.robot.last_command.position_rad[Side::Left.arm()].to_vec();

    // A goal; at Done the box slips out (→ Failed); Rearm.
    let mut visited = [false; ExecutorState::ALL.len()];
    let mut resting_moved = false;
    let (sent, measured) = measure(|| {
        let mut sent = Sent::default();
        for _ in 0..ONE_HAND_CYCLES {
            match rig.state() {
                Some(ExecutorState::Idle) if sent.goals == 0 => {
                    sent.goals += 1;
                    let mut set = goal;
                    set.header = Header::now(sent.goals, source::LAUNCHER);
                    rig.robot.grasp.publish(&set).expect("publish goal");
                }
                Some(ExecutorState::Done) if sent.drops == 0 => {
                    sent.drops += 1;
                    rig.robot.fake.drop_object();
                }
                Some(ExecutorState::Failed) if sent.rearms == 0 => {
                    sent.rearms += 1;
                    rig.robot
                        .send_operator(sent.operator_seq(), OperatorCommandKind::Rearm);
                }
                _ => {}
            }
            rig.cycle();
            if let Some(state) = rig.state() {
                visited[state as usize] = true;
            }
            resting_moved |= rig.robot.last_command.position_rad[Side::Left.arm()] != resting[..];
        }
        sent
    });

    assert_eq!(
        measured.heap,
        HeapOps::default(),
        "{:?}",
        rig.runner.counters()
    );
    assert_eq!(
        measured.pool_served,
        4 * ONE_HAND_CYCLES + sent.goals + sent.rearms,
        "{measured:?} {sent:?}"
    );
    assert_eq!((sent.goals, sent.drops, sent.rearms), (1, 1, 1), "{sent:?}");
    assert!(!resting_moved, "the resting arm moved");
    for state in ExecutorState::ALL {
        let expected = !matches!(state, ExecutorState::Squeeze | ExecutorState::Fault);
        assert_eq!(
            visited[state as usize], expected,
            "{state:?} visited: {visited:?}"
        );
    }
    assert_eq!(rig.state(), Some(ExecutorState::Idle));
}

/// Measured lock-step cycles of the one-hand grasp: one grasp, its drop and the re-arm.
const ONE_HAND_CYCLES: u64 = 700;

/// Measured lock-step cycles: enough for two whole grasps and the re-arms.
const CYCLES: u64 = 1500;

/// What the lock-step test sent.
#[derive(Debug, Default, Clone, Copy)]
struct Sent {
    goals: u64,
    drags: u64,
    recoveries: u32,
    lift_drags: u64,
    lift_recoveries: u32,
    drops: u64,
    aborts: u64,
    rearms: u64,
}

impl Sent {
    fn operator_seq(&self) -> u64 {
        self.aborts + self.rearms
    }
}

#[test]
fn wall_clock_cycles_allocate_nothing() {
    let names = unique_names("wallclock");
    let model = RobotModel::own().expect("own model");
    let rt_node = open_node("no-alloc-rt-wall").expect("rt node");
    let executor = Executor::new(&model, ExecutorConfig::default()).expect("executor");
    let ports = RtPorts::open(&rt_node, &names, false).expect("rt ports");
    let mut runner = CycleRunner::new(ports, executor, RtStatusFields::default());
    let stop = AtomicBool::new(false);

    // The robot runs on its own thread at its own pace (not measured).
    let robot_done = Arc::new(AtomicBool::new(false));
    let robot_thread = {
        let names = names.clone();
        let done = Arc::clone(&robot_done);
        std::thread::spawn(move || {
            let node = open_node("no-alloc-robot-wall").expect("robot node");
            let model = RobotModel::own().expect("own model");
            let mut robot = Robot::open(&node, &names, &model);
            while !done.load(Ordering::Relaxed) {
                robot.publish_state();
                robot.follow();
                std::thread::sleep(Duration::from_millis(1));
            }
            robot.seq()
        })
    };

    runner.ports().update_connections().expect("connect");
    use_pool_on_this_thread(true);
    let mut pacing = Pacing::wall_clock(Duration::from_millis(2));
    drive(&mut runner, &mut pacing, &stop, Some(100));
    let commands_before = runner.counters().commands_published;
    let (exit, measured) = measure(|| drive(&mut runner, &mut pacing, &stop, Some(1000)));
    robot_done.store(true, Ordering::Relaxed);
    let robot_states = robot_thread.join().expect("robot thread");

    assert_eq!(exit, LoopExit::MaxCycles);
    assert_eq!(measured.heap, HeapOps::default());
    // One block per loan: the status every cycle, the command once the robot state arrived.
    let commands = runner.counters().commands_published - commands_before;
    assert_eq!(measured.pool_served, 1000 + commands, "{measured:?}");
    assert_eq!(runner.counters().cycles, 1100);
    assert_eq!(runner.stats().lateness().count(), 1100);
    assert!(robot_states > 100, "the robot side ran: {robot_states}");
    assert!(runner.counters().joint_states_received > 100);
    assert_eq!(
        runner.counters().port_errors,
        0,
        "{:?}",
        runner.last_error()
    );
}

#[test]
fn publishing_and_taking_frames_in_place_allocates_nothing() {
    let names = unique_names("frames");
    let node = open_node("no-alloc-frames").expect("node");
    let publisher = Publisher::<RgbdFrame>::for_topic(&node, &names).expect("publisher");
    let subscriber = Subscriber::<RgbdFrame>::for_topic(&node, &names).expect("subscriber");
    let publish = |seq: u64| {
        publisher
            .publish_in_place(|frame| {
                frame.header.seq = seq;
                frame.depth_mm[seq as usize] = 1000;
            })
            .expect("publish frame");
        let frame = subscriber.latest().expect("receive").expect("a frame");
        assert_eq!(frame.header.seq, seq);
    };
    use_pool_on_this_thread(true);
    publish(1);
    let ((), measured) = measure(|| (2..200).for_each(publish));
    assert_eq!(measured.heap, HeapOps::default());
    assert_eq!(
        measured.pool_served, 198,
        "one block per loan: {measured:?}"
    );
}
