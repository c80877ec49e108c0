//! One control cycle and the loop around it, shared by `bdg-rt` and the tests.
//!
//! Everything here runs inside the 50 Hz cycle and is allocation-free, lock-free and free of
//! blocking I/O other than the pacing wait (checked by `rt/tests/no_alloc.rs`). Setup
//! ([`RtPorts::open`], [`CycleRunner::new`]) and reporting ([`CycleRunner::summary`]) run
//! outside it and may allocate.

use core::fmt;
use core::sync::atomic::{AtomicBool, Ordering};
use core::time::Duration;

use iceoryx2::node::Node;
use shm_schema::ports::{EventQos, Ipc, Listener, Notifier, PortError, Publisher, Subscriber};
use shm_schema::{
    monotonic_now_ns, source, ExecutorState, ExecutorStatus, GraspSet, HandSense, Header,
    JointCommand, JointState, OperatorCommand, Reason, ServiceNames, Zeroable,
};

use super::stats::{LatenessStats, TimingSummary};
use crate::executor::{CommandOut, Executor, Observation};
use bdg_model::sched::RtStatusFields;
use bdg_model::timing::{sleep_for, PeriodicTimer, Wake};

/// The pure controller a cycle runs: the executor, or a stand-in in tests.
pub trait Control {
    /// One control step (no I/O, no allocation).
    fn step(&mut self, observation: &Observation) -> CommandOut;
    /// Write the controller's part of the status.
    fn fill_status(&self, status: &mut ExecutorStatus);
    /// How late the coming cycle's wake-up was (wall clock only).
    fn note_wake_lateness(&mut self, _lateness_ns: i64) {}
    /// Why the controller is in Fault or Failed (`Reason::NONE` otherwise): kept beside the
    /// state change, so a log read after the run still says why.
    fn fault(&self) -> Reason;
}

impl Control for Executor {
    fn step(&mut self, observation: &Observation) -> CommandOut {
        Executor::step(self, observation)
    }

    fn fill_status(&self, status: &mut ExecutorStatus) {
        Executor::fill_status(self, status)
    }

    fn note_wake_lateness(&mut self, lateness_ns: i64) {
        Executor::note_wake_lateness(self, lateness_ns)
    }

    fn fault(&self) -> Reason {
        Executor::fault(self)
    }
}

/// The executor's iceoryx2 ports, opened with the stack-wide QoS of each topic.
#[derive(Debug)]
pub struct RtPorts {
    joint_state: Subscriber<JointState>,
    hand_sense: Subscriber<HandSense>,
    grasp_set: Subscriber<GraspSet>,
    operator: Subscriber<OperatorCommand>,
    command: Publisher<JointCommand>,
    status: Publisher<ExecutorStatus>,
    /// Lock-step only: tells the robot side the command for its latest state is out.
    command_ready: Option<Notifier>,
}

impl RtPorts {
    /// Open every port under `names` (plus the command-ready notifier in lock-step).
    pub fn open(
        node: &Node<Ipc>,
        names: &ServiceNames,
        lock_step: bool,
    ) -> Result<Self, PortError> {
        Ok(RtPorts {
            joint_state: Subscriber::for_topic(node, names)?,
            hand_sense: Subscriber::for_topic(node, names)?,
            grasp_set: Subscriber::for_topic(node, names)?,
            operator: Subscriber::for_topic(node, names)?,
            command: Publisher::for_topic(node, names)?,
            status: Publisher::for_topic(node, names)?,
            command_ready: if lock_step {
                Some(Notifier::create(
                    node,
                    &names.command_event(),
                    &EventQos::LOCK_STEP,
                )?)
            } else {
                None
            },
        })
    }

    /// Connect every port to the peers that exist now, so the loop's first cycles do not map
    /// shared memory (a peer appearing later is connected lazily, once, inside a cycle).
    pub fn update_connections(&self) -> Result<(), PortError> {
        self.joint_state.update_connections()?;
        self.hand_sense.update_connections()?;
        self.grasp_set.update_connections()?;
        self.operator.update_connections()?;
        self.command.update_connections()?;
        self.status.update_connections()?;
        if let Some(notifier) = &self.command_ready {
            notifier.update_connections()?;
        }
        Ok(())
    }

    /// Whether the lock-step notifier is open.
    pub fn lock_step(&self) -> bool {
        self.command_ready.is_some()
    }
}

/// What paces the loop.
#[derive(Debug)]
pub enum Pacing {
    /// The wall clock: absolute deadlines every period.
    WallClock(PeriodicTimer),
    /// The robot side: one cycle per state event (boxed: the listener is large).
    LockStep(Box<LockStepWait>),
}

impl Pacing {
    /// Wall-clock pacing with `period`, first deadline one period from now.
    pub fn wall_clock(period: Duration) -> Self {
        Pacing::WallClock(PeriodicTimer::new(period))
    }

    /// Lock-step pacing on `names`' robot-state event.
    pub fn lock_step(
        node: &Node<Ipc>,
        names: &ServiceNames,
        timeout: Duration,
    ) -> Result<Self, PortError> {
        Ok(Pacing::LockStep(Box::new(LockStepWait::open(
            node, names, timeout,
        )?)))
    }
}

/// Blocks on the robot-state event with a timeout (a socket receive: no polling, no allocation;
/// iceoryx2's `WaitSet` would allocate a vector per wake-up, so it is not used here).
#[derive(Debug)]
pub struct LockStepWait {
    listener: Listener,
    timeout: Duration,
}

impl LockStepWait {
    /// Listen on `names.robot_state_event()`.
    pub fn open(
        node: &Node<Ipc>,
        names: &ServiceNames,
        timeout: Duration,
    ) -> Result<Self, PortError> {
        Ok(LockStepWait {
            listener: Listener::create(node, &names.robot_state_event(), &EventQos::LOCK_STEP)?,
            timeout,
        })
    }

    /// The listener (e.g. to drain stale events before starting).
    pub fn listener(&self) -> &Listener {
        &self.listener
    }
}

/// Counters the loop keeps instead of logging; printed after it ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CycleCounters {
    /// Cycles run.
    pub cycles: u64,
    /// Joint commands published.
    pub commands_published: u64,
    /// Cycles that had no joint state yet (nothing published).
    pub cycles_without_state: u64,
    /// New joint-state messages taken.
    pub joint_states_received: u64,
    /// New hand-sense messages taken.
    pub hand_senses_received: u64,
    /// Grasp sets handed to the controller.
    pub grasp_sets_received: u64,
    /// Operator commands handed to the controller.
    pub operator_commands_received: u64,
    /// Executor state changes.
    pub state_changes: u64,
    /// Lock-step waits that timed out (no cycle run).
    pub lock_step_timeouts: u64,
    /// Port operations that failed (the cycle went on without them).
    pub port_errors: u64,
}

/// One executor state change, kept in a fixed ring for the report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// Cycle of the change.
    pub cycle: u64,
    /// State before.
    pub from: ExecutorState,
    /// State after.
    pub to: ExecutorState,
    /// Why, when the change entered Fault or Failed (`Reason::NONE` otherwise).
    pub reason: Reason,
}

/// Transitions kept for the report (the newest ones).
pub const TRANSITION_LOG: usize = 32;

/// What one cycle did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleOutcome {
    /// The controller's command (published only when `valid`).
    pub command: CommandOut,
    /// A joint command went out.
    pub published_command: bool,
}

/// The real-time loop body: receive the newest inputs, step the controller, publish the command
/// and the status. Holds persistent copies of the robot-side messages, so every cycle the
/// controller sees the newest state received so far.
pub struct CycleRunner<C: Control> {
    ports: RtPorts,
    controller: C,
    joint_state: JointState,
    has_joint_state: bool,
    hand_sense: HandSense,
    has_hand_sense: bool,
    grasp_set: GraspSet,
    operator: OperatorCommand,
    command_seq: u64,
    status_seq: u64,
    stats: LatenessStats,
    rt: RtStatusFields,
    counters: CycleCounters,
    last_error: Option<PortError>,
    last_state: Option<ExecutorState>,
    transitions: [Option<Transition>; TRANSITION_LOG],
    transitions_next: usize,
}

impl<C: Control> fmt::Debug for CycleRunner<C> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("CycleRunner")
            .field("ports", &self.ports)
            .field("counters", &self.counters)
            .finish_non_exhaustive()
    }
}

impl<C: Control> CycleRunner<C> {
    /// A runner over `ports` and `controller`; `rt` are the scheduling facts to publish.
    pub fn new(ports: RtPorts, controller: C, rt: RtStatusFields) -> Self {
        CycleRunner {
            ports,
            controller,
            joint_state: JointState::zeroed(),
            has_joint_state: false,
            hand_sense: HandSense::zeroed(),
            has_hand_sense: false,
            grasp_set: GraspSet::zeroed(),
            operator: OperatorCommand::zeroed(),
            command_seq: 0,
            status_seq: 0,
            stats: LatenessStats::new(),
            rt,
            counters: CycleCounters::default(),
            last_error: None,
            last_state: None,
            transitions: [None; TRANSITION_LOG],
            transitions_next: 0,
        }
    }

    /// Update the scheduling facts (after [`bdg_model::sched::RtSetup::apply`]).
    pub fn set_rt_status(&mut self, rt: RtStatusFields) {
        self.rt = rt;
    }

    /// Record a wall-clock wake-up in the timing statistics.
    pub fn record_wake(&mut self, wake: &Wake) {
        self.stats.record_wake(wake);
        self.controller.note_wake_lateness(wake.lateness_ns);
    }

    fn note<T>(
        counters: &mut CycleCounters,
        last_error: &mut Option<PortError>,
        result: Result<T, PortError>,
    ) -> Option<T> {
        match result {
            Ok(value) => Some(value),
            Err(error) => {
                counters.port_errors += 1;
                *last_error = Some(error);
                None
            }
        }
    }

    /// Count a failure that happened outside the cycle body (e.g. the pacing wait).
    pub fn note_error(&mut self, error: PortError) {
        self.counters.port_errors += 1;
        self.last_error = Some(error);
    }

    /// Run one cycle; `woke_ns` is when the loop woke for it (CLOCK_MONOTONIC), the start of the
    /// compute-time measurement.
    pub fn run_once(&mut self, woke_ns: u64) -> CycleOutcome {
        let CycleRunner {
            ports,
            controller,
            joint_state,
            has_joint_state,
            hand_sense,
            has_hand_sense,
            grasp_set,
            operator,
            command_seq,
            status_seq,
            stats,
            rt,
            counters,
            last_error,
            ..
        } = self;
        counters.cycles += 1;

        // Inputs: newest copy of each robot stream; goals only in the cycle they arrive.
        if Self::note(
            counters,
            last_error,
            ports.joint_state.latest_into(joint_state),
        ) == Some(true)
        {
            *has_joint_state = true;
            counters.joint_states_received += 1;
        }
        if Self::note(
            counters,
            last_error,
            ports.hand_sense.latest_into(hand_sense),
        ) == Some(true)
        {
            *has_hand_sense = true;
            counters.hand_senses_received += 1;
        }
        let new_grasp =
            Self::note(counters, last_error, ports.grasp_set.latest_into(grasp_set)) == Some(true);
        let new_operator =
            Self::note(counters, last_error, ports.operator.latest_into(operator)) == Some(true);
        counters.grasp_sets_received += u64::from(new_grasp);
        counters.operator_commands_received += u64::from(new_operator);

        let observation = Observation {
            joint_state: (*has_joint_state).then_some(&*joint_state),
            hand_sense: (*has_hand_sense).then_some(&*hand_sense),
            grasp_set: new_grasp.then_some(&*grasp_set),
            operator: new_operator.then_some(&*operator),
        };
        let out = controller.step(&observation);

        let mut published_command = false;
        if out.valid {
            *command_seq += 1;
            let seq = *command_seq;
            let sent = ports.command.publish_in_place(|command| {
                command.header = Header::now(seq, source::EXECUTOR);
                command.state_seq = out.state_seq;
                command.position_rad = out.position_rad;
                command.mode = out.mode as u32;
                command.executor_state = out.state as u32;
            });
            published_command = Self::note(counters, last_error, sent).is_some();
            counters.commands_published += u64::from(published_command);
        } else {
            counters.cycles_without_state += 1;
        }
        // Lock-step: always answer, so the robot side never waits for a timeout (it reads
        // JointCommand.state_seq to see whether a command for its state exists).
        if let Some(notifier) = &ports.command_ready {
            Self::note(counters, last_error, notifier.notify());
        }

        *status_seq += 1;
        let seq = *status_seq;
        let lock_step = ports.command_ready.is_some();
        let rt = *rt;
        let sent = ports.status.publish_in_place(|status| {
            controller.fill_status(status);
            status.header = Header::now(seq, source::EXECUTOR);
            status.lock_step = u32::from(lock_step);
            stats.fill_status(status);
            status.rt_priority = rt.rt_priority;
            status.cpu_core = rt.cpu_core;
            status.memory_locked = rt.memory_locked;
        });
        Self::note(counters, last_error, sent);

        if self.last_state != Some(out.state) {
            if let Some(from) = self.last_state {
                self.counters.state_changes += 1;
                self.transitions[self.transitions_next] = Some(Transition {
                    cycle: self.counters.cycles,
                    from,
                    to: out.state,
                    reason: match out.state {
                        ExecutorState::Fault | ExecutorState::Failed => self.controller.fault(),
                        _ => Reason::NONE,
                    },
                });
                self.transitions_next = (self.transitions_next + 1) % TRANSITION_LOG;
            }
            self.last_state = Some(out.state);
        }

        let compute_ns = monotonic_now_ns() as i64 - woke_ns as i64;
        self.stats.record_compute(compute_ns);
        CycleOutcome {
            command: out,
            published_command,
        }
    }

    /// The controller.
    pub fn controller(&self) -> &C {
        &self.controller
    }

    /// The controller, mutably (outside the loop).
    pub fn controller_mut(&mut self) -> &mut C {
        &mut self.controller
    }

    /// The ports.
    pub fn ports(&self) -> &RtPorts {
        &self.ports
    }

    /// Timing statistics.
    pub fn stats(&self) -> &LatenessStats {
        &self.stats
    }

    /// Counters.
    pub fn counters(&self) -> &CycleCounters {
        &self.counters
    }

    /// The most recent port failure.
    pub fn last_error(&self) -> Option<PortError> {
        self.last_error
    }

    /// The newest joint state received (None before the first).
    pub fn joint_state(&self) -> Option<&JointState> {
        self.has_joint_state.then_some(&self.joint_state)
    }

    /// State changes, oldest first (the newest [`TRANSITION_LOG`]).
    pub fn transitions(&self) -> impl Iterator<Item = Transition> + '_ {
        let (newer, older) = self.transitions.split_at(self.transitions_next);
        older.iter().chain(newer.iter()).filter_map(|t| *t)
    }

    /// Digest for the report after the loop.
    pub fn summary(&self) -> RunSummary {
        let mut status = ExecutorStatus::zeroed();
        self.controller.fill_status(&mut status);
        RunSummary {
            counters: self.counters,
            timing: self.stats.summary(),
            final_state: ExecutorState::from_u32(status.state),
            fault: status.fault,
            last_error: self.last_error,
        }
    }

    fn pace_lock_step(&mut self, wait: &LockStepWait) -> bool {
        match wait.listener.wait_timeout(wait.timeout) {
            Ok(0) => {
                self.counters.lock_step_timeouts += 1;
                false
            }
            Ok(_) => true,
            // A signal: let the caller look at its stop flag.
            Err(error) if error.is_interrupt() => false,
            Err(error) => {
                self.note_error(error);
                // Back off instead of spinning on a broken listener.
                sleep_for(wait.timeout);
                false
            }
        }
    }
}

/// Why [`drive`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopExit {
    /// The stop flag was set (SIGINT/SIGTERM).
    Stopped,
    /// `max_cycles` cycles ran.
    MaxCycles,
}

/// Run cycles paced by `pacing` until `stop` is set or `max_cycles` cycles ran (in this call).
/// Allocation-free: the same function serves `bdg-rt` and the allocation test.
pub fn drive<C: Control>(
    runner: &mut CycleRunner<C>,
    pacing: &mut Pacing,
    stop: &AtomicBool,
    max_cycles: Option<u64>,
) -> LoopExit {
    let mut ran = 0u64;
    loop {
        if stop.load(Ordering::Relaxed) {
            return LoopExit::Stopped;
        }
        if max_cycles.is_some_and(|max| ran >= max) {
            return LoopExit::MaxCycles;
        }
        match pacing {
            Pacing::WallClock(timer) => {
                let wake = timer.wait_next();
                runner.record_wake(&wake);
                runner.run_once(wake.woke_ns);
                ran += 1;
            }
            Pacing::LockStep(wait) => {
                if runner.pace_lock_step(wait) {
                    runner.run_once(monotonic_now_ns());
                    ran += 1;
                }
            }
        }
    }
}

/// The report after the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSummary {
    /// Counters.
    pub counters: CycleCounters,
    /// Timing.
    pub timing: TimingSummary,
    /// Executor state at the end.
    pub final_state: Option<ExecutorState>,
    /// Fault reason at the end (NONE when not faulted).
    pub fault: Reason,
    /// Last port failure.
    pub last_error: Option<PortError>,
}

impl fmt::Display for RunSummary {
    /// One line: cycles, misses, worst lateness, and what else went wrong.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let ms = |ns: i64| ns as f64 / 1e6;
        let c = &self.counters;
        let t = &self.timing;
        write!(
            f,
            "{} cycles, {} deadline misses, worst lateness {:.3} ms (p50 {:.3} ms, p99 {:.3} ms), \
             worst compute {:.3} ms, {} commands, {} state changes, final state {}",
            c.cycles,
            t.deadline_misses,
            ms(t.worst_lateness_ns),
            ms(t.p50_lateness_ns),
            ms(t.p99_lateness_ns),
            ms(t.worst_compute_ns),
            c.commands_published,
            c.state_changes,
            self.final_state.map(ExecutorState::name).unwrap_or("?"),
        )?;
        if self.fault.is_some() {
            write!(f, " ({})", self.fault)?;
        }
        if c.lock_step_timeouts > 0 {
            write!(f, ", {} lock-step timeouts", c.lock_step_timeouts)?;
        }
        if c.port_errors > 0 {
            write!(f, ", {} port errors", c.port_errors)?;
            if let Some(error) = &self.last_error {
                write!(f, " (last: {error})")?;
            }
        }
        Ok(())
    }
}
