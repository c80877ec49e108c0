//! Compute time of one `Executor::step` per executor state, in-process, over whole grasp
//! episodes: what each stage costs the 50 Hz cycle (the criterion bench `benches/executor.rs`
//! times the same steps with its own statistics).
//!
//! Runs pinned and SCHED_FIFO when permitted, like the real loop, so other work on the machine
//! cannot preempt a timed step. One episode is a hot loop of about a millisecond; a 2 ms sleep
//! after each keeps the thread far below the RT-throttling budget (950 ms per second).

use std::time::Duration;

use bdg_model::timing::sleep_for;
use shm_schema::{monotonic_now_ns, ExecutorState};

use crate::rig::{self, run_episode};
use crate::sched::{Applied, Placement};
use crate::BenchError;

/// Step times of one state.
#[derive(Debug, Clone)]
pub struct StateCost {
    /// The state the step ran in (its output state).
    pub state: ExecutorState,
    /// Step times, ns.
    pub samples_ns: Vec<u64>,
}

/// The whole measurement.
#[derive(Debug, Clone)]
pub struct CycleCost {
    /// Per state, in the order first visited.
    pub states: Vec<StateCost>,
    /// Episodes run.
    pub episodes: usize,
    /// Where it ran.
    pub placement: Applied,
}

/// Sleep after each episode, so a SCHED_FIFO thread never nears RT throttling.
const PAUSE: Duration = Duration::from_millis(2);

/// Run `episodes` grasp episodes on a thread placed at `core`, SCHED_FIFO `fifo_priority`
/// when given.
pub fn measure(
    episodes: usize,
    core: Option<usize>,
    fifo_priority: Option<i32>,
) -> Result<CycleCost, BenchError> {
    std::thread::spawn(move || {
        let placement = Placement {
            core,
            fifo_priority,
        }
        .apply_to_this_thread();
        let model = rig::model()?;
        let goal = rig::goal(&model)?;
        let mut states: Vec<StateCost> = Vec::new();
        for _ in 0..episodes.max(1) {
            run_episode(&model, &goal, |rig, grasp| {
                let start_ns = monotonic_now_ns();
                let out = rig.step(grasp);
                let took_ns = monotonic_now_ns().saturating_sub(start_ns);
                match states.iter_mut().find(|cost| cost.state == out.state) {
                    Some(cost) => cost.samples_ns.push(took_ns),
                    None => states.push(StateCost {
                        state: out.state,
                        samples_ns: vec![took_ns],
                    }),
                }
                out
            })?;
            sleep_for(PAUSE);
        }
        Ok(CycleCost {
            states,
            episodes: episodes.max(1),
            placement,
        })
    })
    .join()
    .map_err(|_| BenchError::Peer("the cycle-cost thread panicked".to_string()))?
}
