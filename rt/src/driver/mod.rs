//! The 50 Hz real-time driver: affinity, priority, memory locking, absolute-deadline sleep, the
//! lock-step wake-up, timing statistics, and the cycle body shared by `bdg-rt` and the tests.
//!
//! What runs inside the cycle ([`drive`], [`CycleRunner::run_once`], [`bdg_model::timing::PeriodicTimer::wait_next`],
//! [`LatenessStats`]) never allocates, locks or logs; setup and reporting around it may.
//! `rt/tests/no_alloc.rs` checks it with the real executor over real iceoryx2 ports.
//!
//! Lock-step protocol (the robot side sets the pace):
//! 1. the robot publishes `JointState` and `HandSense` with one new seq, then notifies
//!    `robot_state_event`;
//! 2. `bdg-rt` wakes, runs one cycle on the newest state, publishes `JointCommand` (when it has a
//!    valid command; `state_seq` says for which state) and always notifies `command_event`, then
//!    publishes `ExecutorStatus`;
//! 3. the robot takes the newest command and steps. A state or event sent before `bdg-rt`'s ports
//!    exist is lost (services keep no history), so the robot repeats an unanswered step after a
//!    timeout. `bdg-rt` runs no cycle when no event comes (its staleness check cannot fire while
//!    the robot side is paused).
//!
//! Allocation inside iceoryx2 0.10, and how the loop avoids it:
//! - every `Publisher::loan_uninit` allocates one 48-byte `Rc` (freed at `send`): served by
//!   [`RtAllocator`]'s static pool on the loop's thread, so `malloc` is never entered;
//! - a `WaitSet` allocates a vector per wake-up: the lock-step wait uses the listener's own timed
//!   wait instead;
//! - connecting to a port of another process maps shared memory and allocates: done before the
//!   loop by [`RtPorts::update_connections`]; a peer that appears later is connected once, lazily,
//!   inside one cycle;
//! - iceoryx2 warnings are formatted where they happen: `bdg-rt` keeps iceoryx2's log level at
//!   Error.

pub mod alloc;
mod config;
mod cycle;
mod stats;

pub use alloc::{
    pool_served_on_this_thread, pool_stats, use_pool_on_this_thread, PoolStats, RtAllocator,
};
pub use config::{ConfigFileError, RtConfig, RtFileConfig};
pub use cycle::{
    drive, Control, CycleCounters, CycleOutcome, CycleRunner, LockStepWait, LoopExit, Pacing,
    RtPorts, RunSummary, Transition, TRANSITION_LOG,
};
pub use stats::{Histogram, LatenessStats, RunningStats, TimingSummary, HISTOGRAM_BUCKETS};
