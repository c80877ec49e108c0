//! The executor: a pure, deterministic state machine `step(observation) -> command`, with no
//! I/O, no clock and no allocation, so the wall-clock driver, the lock-step driver and replay
//! all run exactly the same code.
//!
//! States follow the paper: Idle → Approach (q0→q1→q2) → Insert (q2→q*) → HandPreshape →
//! Squeeze → FingerClose → Lift → Hold → Done, with Fault reachable from every state, and
//! Failed when the lift or the hold finds that the object is not carried (`load.rs`). In the hold
//! a load that starts to slip is squeezed harder (`slip.rs`, `recovery.rs`).

mod config;
mod goals;
mod ingest;
pub mod load;
mod machine;
mod plan;
mod recovery;
mod safety;
pub mod slip;
mod stages;

pub use config::{ConfigError, ExecutorConfig, HandsInUse, StageSwitches};
pub use machine::Executor;
pub use plan::{plan_grasp, segment_duration, GraspPlan, Segment};
pub use safety::SafetyEnvelope;

use shm_schema::{
    CommandMode, ExecutorState, GraspSet, HandSense, JointState, OperatorCommand, DOF,
};

/// What the executor sees in one cycle. The driver passes the newest copy it holds of each
/// robot-side message every cycle (the executor judges freshness by `header.seq`), and the
/// goal / operator messages only in the cycle they arrive.
#[derive(Clone, Copy, Default)]
pub struct Observation<'a> {
    /// Newest joint state received so far (None until the first one).
    pub joint_state: Option<&'a JointState>,
    /// Newest hand sensing received so far (None until the first one).
    pub hand_sense: Option<&'a HandSense>,
    /// A grasp set that arrived this cycle.
    pub grasp_set: Option<&'a GraspSet>,
    /// An operator command that arrived this cycle.
    pub operator: Option<&'a OperatorCommand>,
}

/// The command for this cycle, already through the safety envelope.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CommandOut {
    /// Position targets, rad.
    pub position_rad: [f64; DOF],
    /// Position tracking or fault hold.
    pub mode: CommandMode,
    /// State that produced it.
    pub state: ExecutorState,
    /// `seq` of the JointState it was computed from.
    pub state_seq: u64,
    /// False until the first valid JointState: the driver publishes nothing before that.
    pub valid: bool,
}
