//! 10⁶ lock-step cycles of the executor against the kinematic robot, with random goals, random
//! faults on every input and objects that slip out: no panic, no command outside the safety
//! envelope, and memory flat — after warm-up the executor allocates nothing at all.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use bdg_model::RobotModel;
use bdg_rt::executor::{Executor, ExecutorConfig, Observation};
use common::{goal, grasp_set, rearm, FakeObject, FakeRobot};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shm_schema::{ExecutorState, GraspSet, DOF, JOINT_LIMITS};

/// Counts allocations made on the soak's own thread while `COUNTING` is on there (not the
/// test harness's: its "running for over 60 seconds" notice allocates, in a slow debug run).
struct CountingAllocator;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

fn counting() -> bool {
    // A const-initialised Cell<bool> has no destructor: reading it never allocates.
    COUNTING.try_with(Cell::get).unwrap_or(false)
}

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if counting() {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if counting() {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

const CYCLES: u64 = 1_000_000;

#[test]
fn a_million_cycles_of_random_goals_and_faults_stay_in_the_envelope_without_allocating() {
    let model = RobotModel::own().expect("own model");
    let mut executor = Executor::new(&model, ExecutorConfig::default()).expect("config");
    let mut robot = FakeRobot::with_object(&model, FakeObject::DEFAULT_BOX);
    let good_goal = goal();
    let mut rng = ChaCha8Rng::seed_from_u64(0x50A4);
    let rearm = rearm();
    let mut goal_seq = 0u64;
    let mut previous: Option<[f64; DOF]> = None;
    let mut done = 0u64;
    let mut faults = 0u64;
    let mut failed = 0u64;
    let mut last_state = ExecutorState::Idle;
    // Built once: the loop below must not allocate.
    let mut set: GraspSet = grasp_set(&good_goal, 0);
    for cycle in 0..CYCLES {
        if cycle == 10_000 {
            COUNTING.with(|on| on.set(true));
        }
        let (mut state, mut sense) = robot.state();
        match rng.random_range(0..1000) {
            0..=3 => {
                // Frozen: the same seq again.
                robot.seq -= 1;
                state.header.seq -= 1;
                sense.header.seq -= 1;
            }
            4 => state.position_rad[rng.random_range(0..DOF)] = f64::NAN,
            5 => state.velocity_rad_s[rng.random_range(0..DOF)] = f64::INFINITY,
            6 => sense.force_n[rng.random_range(0..2)][rng.random_range(0..6)] = f64::NAN,
            7 => sense.force_n[rng.random_range(0..2)][rng.random_range(0..5)] = 30.0,
            8 => sense.tactile[rng.random_range(0..2)][rng.random_range(0..1062)] = 9999,
            9 => state.position_rad[rng.random_range(0..DOF)] = rng.random_range(-6.0..6.0),
            10 => robot.drop_object(),
            _ => {}
        }
        let mut goal_now = None;
        let mut operator = None;
        match rng.random_range(0..2000) {
            0 => {
                goal_seq += 1;
                set.header.seq = goal_seq;
                set.candidates[0].joints_rad = good_goal;
                goal_now = Some(&set);
            }
            1 => {
                goal_seq += 1;
                set.header.seq = goal_seq;
                for (value, limit) in set.candidates[0].joints_rad.iter_mut().zip(JOINT_LIMITS) {
                    *value = rng.random_range(limit.lower_rad - 0.5..limit.upper_rad + 0.5);
                }
                goal_now = Some(&set);
            }
            2..=4 => {
                operator = Some(&rearm);
                robot.restore_object();
            }
            _ => {}
        }
        let out = executor.step(&Observation {
            joint_state: Some(&state),
            hand_sense: Some(&sense),
            grasp_set: goal_now,
            operator,
        });
        assert!(out.valid);
        if let Some(previous) = previous {
            assert!(
                executor.envelope().admits(&previous, &out.position_rad),
                "cycle {cycle}: command left the envelope in {:?}",
                out.state
            );
        }
        previous = Some(out.position_rad);
        if out.state != last_state {
            match out.state {
                ExecutorState::Done => done += 1,
                ExecutorState::Fault => faults += 1,
                ExecutorState::Failed => failed += 1,
                _ => {}
            }
            last_state = out.state;
        }
        robot.follow(&out);
    }
    COUNTING.with(|on| on.set(false));
    let allocations = ALLOCATIONS.load(Ordering::SeqCst);
    println!(
        "{CYCLES} cycles: {done} grasps done, {failed} failed (load lost or never carried), \
         {faults} faults, {allocations} allocations"
    );
    assert_eq!(allocations, 0, "the executor allocated during the soak");
    assert!(
        done > 0,
        "no grasp completed: the soak only exercised faults"
    );
    assert!(faults > 0, "no fault was provoked");
    assert!(failed > 0, "no grasp lost its load");
}
