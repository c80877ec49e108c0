//! Real-time side of the bimanual grasp stack: the planner, the executor state machine, the
//! safety envelope and the 50 Hz driver, on the robot model of `bdg_model`. The executor core
//! is pure (no I/O), so the same code runs on the wall clock, in lock-step with the simulator
//! and in replay. [`testkit`] is the kinematic stand-in robot the tests and benches drive it
//! with.

pub mod driver;
pub mod executor;
pub mod testkit;
