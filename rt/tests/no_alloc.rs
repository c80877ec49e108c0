//! The real-time loop never touches the heap: a counting global allocator watches the thread
//! that runs the real cycle body (`bdg_rt::driver::drive` → `CycleRunner::run_once` → the real
//! `Executor`, over real iceoryx2 ports) and must see zero allocations, reallocations and frees
//! once the loop is warm.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use bdg_model::sched::RtStatusFields;
use bdg_model::RobotModel;
use bdg_rt::driver::{
    drive, pool_served_on_this_thread, use_pool_on_this_thread, CycleRunner, LoopExit, Pacing,
    RtAllocator, RtPorts,
};
use bdg_rt::executor::{Executor, ExecutorConfig};
use nalgebra::Vector3;
use shm_schema::ports::{open_node, EventQos, Listener, Notifier, Publisher, Subscriber};
use shm_schema::{
    grasp_flags, source, ExecutorState, ExecutorStatus, GraspSet, HandSense, Header, JointCommand,
    JointState, OperatorCommand, OperatorCommandKind, RgbdFrame, ServiceNames, Side, Zeroable, DOF,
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
    // The same box as rt/tests/executor.rs.
    let target =
        ObjectGeometry::upright_box(Vector3::new(0.45, 0.0, 0.125), [0.30, 0.40, 0.25], 0.0)
            .expect("the default box");
    let goal = analytic_grasp(model, &target, &GraspRules::default())
        .expect("the hug is reachable")
        .joints_rad;
    let mut set = GraspSet::zeroed();
    set.count = 1;
    set.candidates[0].joints_rad = goal;
    set.candidates[0].flags = grasp_flags::VALID;
    set.candidates[0].score = 1.0;
    set
}

/// Kinematic robot over real ports: joints go where commanded, a finger closed past 0.6 rad
/// feels a force growing with the overshoot.
struct Robot {
    state: Publisher<JointState>,
    sense: Publisher<HandSense>,
    state_ready: Notifier,
    command_ready: Listener,
    command: Subscriber<JointCommand>,
    status: Subscriber<ExecutorStatus>,
    grasp: Publisher<GraspSet>,
    operator: Publisher<OperatorCommand>,
    position_rad: [f64; DOF],
    seq: u64,
    last_command: JointCommand,
    last_status: ExecutorStatus,
}

impl Robot {
    fn open(node: &shm_schema::ports::Node<shm_schema::ports::Ipc>, names: &ServiceNames) -> Self {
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
            position_rad: [0.0; DOF],
            seq: 0,
            last_command: JointCommand::zeroed(),
            last_status: ExecutorStatus::zeroed(),
        }
    }

    /// Publish the state for this instant (both streams before the event).
    fn publish_state(&mut self) {
        self.seq += 1;
        let (seq, position) = (self.seq, self.position_rad);
        self.state
            .publish_in_place(|state| {
                state.header = Header::now(seq, source::SIMULATOR);
                state.position_rad = position;
            })
            .expect("publish state");
        self.sense
            .publish_in_place(|sense| {
                sense.header = Header::now(seq, source::SIMULATOR);
                for side in Side::BOTH {
                    for actuator in 0..5 {
                        let angle = position[side.hand().start + actuator];
                        sense.force_n[side.index()][actuator] = (20.0 * (angle - 0.6)).max(0.0);
                    }
                }
            })
            .expect("publish sense");
    }

    /// Take the newest command and status; joints follow the command.
    fn follow(&mut self) {
        if self
            .command
            .latest_into(&mut self.last_command)
            .expect("receive command")
        {
            self.position_rad = self.last_command.position_rad;
        }
        self.status
            .latest_into(&mut self.last_status)
            .expect("receive status");
    }
}

#[test]
fn lock_step_cycles_through_a_whole_grasp_allocate_nothing() {
    let names = unique_names("lockstep");
    let model = RobotModel::own().expect("own model");
    let goal = hug_goal(&model);
    let robot_node = open_node("no-alloc-robot").expect("robot node");
    let rt_node = open_node("no-alloc-rt").expect("rt node");
    let mut robot = Robot::open(&robot_node, &names);

    let executor = Executor::new(&model, ExecutorConfig::default()).expect("executor");
    let ports = RtPorts::open(&rt_node, &names, true).expect("rt ports");
    let mut pacing =
        Pacing::lock_step(&rt_node, &names, Duration::from_secs(1)).expect("lock-step wait");
    let mut runner = CycleRunner::new(ports, executor, RtStatusFields::default());
    let stop = AtomicBool::new(false);

    // One lock-step hand-shake, exactly as the simulator and bdg-rt do it.
    let cycle = |robot: &mut Robot, runner: &mut CycleRunner<Executor>, pacing: &mut Pacing| {
        robot.publish_state();
        robot.state_ready.notify().expect("notify state");
        assert_eq!(drive(runner, pacing, &stop, Some(1)), LoopExit::MaxCycles);
        assert!(
            robot
                .command_ready
                .wait_timeout(Duration::from_secs(1))
                .expect("wait for command")
                >= 1
        );
        robot.follow();
    };

    // Warm-up, as bdg-rt does it: connect every port now, pool on; then a few cycles for the
    // first samples and lazily initialised state.
    robot.grasp.update_connections().expect("connect");
    robot.operator.update_connections().expect("connect");
    runner.ports().update_connections().expect("connect");
    use_pool_on_this_thread(true);
    for _ in 0..50 {
        cycle(&mut robot, &mut runner, &mut pacing);
    }
    assert_eq!(
        robot.last_command.state_seq, robot.seq,
        "lock-step command answers the state"
    );

    let mut visited = [false; ExecutorState::ALL.len()];
    let (grasps_sent, measured) = measure(|| {
        let mut grasps_sent = 0u64;
        let mut rearmed = false;
        for i in 0..1500u64 {
            // A goal arrives (planning runs inside the cycle), and again after a re-arm.
            if i == 5 || (rearmed && grasps_sent == 1) {
                grasps_sent += 1;
                let mut set = goal;
                set.header = Header::now(grasps_sent, source::LAUNCHER);
                robot.grasp.publish(&set).expect("publish goal");
            }
            if robot.last_status.state == ExecutorState::Fault as u32 && !rearmed {
                rearmed = true;
                robot
                    .operator
                    .publish_in_place(|command| {
                        command.header = Header::now(1, source::LAUNCHER);
                        command.command = OperatorCommandKind::Rearm as u32;
                    })
                    .expect("publish rearm");
            }
            cycle(&mut robot, &mut runner, &mut pacing);
            if let Some(state) = ExecutorState::from_u32(robot.last_status.state) {
                visited[state as usize] = true;
            }
        }
        (grasps_sent, rearmed)
    });
    let (grasps_sent, rearmed) = grasps_sent;

    assert_eq!(
        measured.heap,
        HeapOps::default(),
        "the measured cycles entered the system allocator; counters {:?}",
        runner.counters()
    );
    // Exactly iceoryx2's one block per loan came from the pool: 2 robot and 2 executor
    // publishes a cycle, the goals and the re-arm. Anything more would be the loop allocating.
    assert_eq!(
        measured.pool_served,
        4 * 1500 + grasps_sent + u64::from(rearmed),
        "{measured:?}"
    );
    // The measured cycles really ran the loop through the grasp.
    let counters = runner.counters();
    assert_eq!(counters.cycles, 1550);
    assert_eq!(counters.commands_published, 1550);
    assert_eq!(counters.port_errors, 0, "{:?}", runner.last_error());
    assert!(grasps_sent >= 1 && counters.grasp_sets_received == grasps_sent);
    for stage in [
        ExecutorState::Approach,
        ExecutorState::Insert,
        ExecutorState::HandPreshape,
        ExecutorState::Squeeze,
    ] {
        assert!(
            visited[stage as usize],
            "never reached {stage:?}: {visited:?}"
        );
    }
    assert_eq!(robot.last_status.cycle, 1550);
    assert_eq!(robot.last_status.lock_step, 1);
    assert_eq!(robot.last_command.state_seq, robot.seq);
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
            let mut robot = Robot::open(&node, &names);
            while !done.load(Ordering::Relaxed) {
                robot.publish_state();
                robot.follow();
                std::thread::sleep(Duration::from_millis(1));
            }
            robot.seq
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
