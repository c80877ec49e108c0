//! [`Stack`]: the real processes of one grasp stack (`bdg-sim`, `bdg-rt`, optionally
//! `bdg-perception`) under a unique service prefix, driven and watched from the test: goals,
//! operator commands and simulator faults go out; executor status, joint commands, robot state,
//! ground truth and object clouds come back and are kept in full.
//!
//! Children are always reaped (iceoryx2 sees a process as dead, and cleans up after it, only once
//! it is gone); dropping the stack stops every child (SIGTERM, then SIGKILL after a grace period).
//! Each child's stdout and stderr go to a log file, printed when a test fails.

use std::fs::OpenOptions;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use bdg_model::grasp::{analytic_grasp, ObjectGeometry};
use bdg_model::RobotModel;
use bdg_rt::executor::{ExecutorConfig, SafetyEnvelope};
use iceoryx2::node::Node;
use shm_schema::ports::{open_node, Ipc, Publisher, Subscriber, Topic};
use shm_schema::{
    source, CommandMode, ExecutorState, ExecutorStatus, GraspSet, HandSense, Header, JointCommand,
    JointState, ObjectCloud, ObjectTruth, OperatorCommand, OperatorCommandKind, ReasonCode,
    ServiceNames, SimFault, HAND_DOF,
};

use crate::binary;

/// A process of the stack.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Proc {
    /// `bdg-sim`.
    Sim,
    /// `bdg-rt`.
    Rt,
    /// `bdg-perception`.
    Perception,
}

impl Proc {
    const ALL: [Proc; 3] = [Proc::Sim, Proc::Rt, Proc::Perception];

    fn binary_name(self) -> &'static str {
        match self {
            Proc::Sim => "bdg-sim",
            Proc::Rt => "bdg-rt",
            Proc::Perception => "bdg-perception",
        }
    }

    fn slot(self) -> usize {
        self as usize
    }
}

/// How to start a stack.
#[derive(Clone, Debug, Default)]
pub struct StackOptions {
    /// Simulator and executor in lock-step (else both on the wall clock, 50 Hz).
    pub lock_step: bool,
    /// Start `bdg-perception` too (and the simulator's camera; otherwise `--no-camera`).
    pub perception: bool,
    /// Extra lines for bdg-rt's `[executor]` table (TOML).
    pub executor_toml: String,
}

/// One child process and how to start it again.
struct Managed {
    child: Option<Child>,
    args: Vec<String>,
    log: PathBuf,
    starts: u32,
}

/// What [`Stack::hand_senses`] keeps of each HandSense: forces and the largest taxel per digit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SenseSample {
    /// Header seq.
    pub seq: u64,
    /// Actuator forces `[hand][actuator]`, N.
    pub force_n: [[f64; HAND_DOF]; 2],
    /// Largest taxel of each hand, raw.
    pub max_taxel: [u16; 2],
}

/// What [`Stack::clouds`] keeps of each ObjectCloud.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CloudSample {
    /// Header (seq restarts at 1 with each perception process).
    pub header: Header,
    /// The frame it came from.
    pub frame_seq: u64,
    /// A `CloudStatus` as u32.
    pub status: u32,
    /// Points.
    pub count: u32,
}

/// The end of [`Stack::run_grasp`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GraspResult {
    /// State the grasp ended in (Done or Fault; the last state seen on a timeout).
    pub state: ExecutorState,
    /// The executor's fault reason (NONE unless Fault).
    pub fault: shm_schema::Reason,
    /// Highest lift of the object over its start of this grasp, m.
    pub max_lift_m: f64,
    /// Lift when the grasp ended, m.
    pub final_lift_m: f64,
    /// Simulated time from the goal to the end, s.
    pub sim_s: f64,
    /// Wall time from the goal to the end, s.
    pub wall_s: f64,
}

/// The real processes of one stack and the test's ports to them.
pub struct Stack {
    tag: String,
    names: ServiceNames,
    options: StackOptions,
    run_dir: PathBuf,
    model: RobotModel,
    envelope: SafetyEnvelope,
    procs: [Managed; 3],

    status_sub: Subscriber<ExecutorStatus>,
    truth_sub: Subscriber<ObjectTruth>,
    command_sub: Subscriber<JointCommand>,
    joint_sub: Subscriber<JointState>,
    sense_sub: Subscriber<HandSense>,
    cloud_sub: Subscriber<ObjectCloud>,
    grasp_pub: Publisher<GraspSet>,
    operator_pub: Publisher<OperatorCommand>,
    fault_pub: Publisher<SimFault>,
    // Declared last: ports above are dropped before their node.
    _node: Node<Ipc>,

    statuses: Vec<ExecutorStatus>,
    truths: Vec<ObjectTruth>,
    commands: Vec<JointCommand>,
    joint_states: Vec<JointState>,
    hand_senses: Vec<SenseSample>,
    clouds: Vec<CloudSample>,
    goal_seq: u64,
    operator_seq: u64,
    fault_seq: u64,
    started: Instant,
}

/// Copy every waiting sample of `subscriber` into `out` (in order, none dropped).
fn drain<T: Topic, U>(subscriber: &Subscriber<T>, out: &mut Vec<U>, map: impl Fn(&T) -> U) {
    if let Err(error) = subscriber.for_each_new(|sample| out.push(map(sample))) {
        panic!("cannot receive on {}: {error}", subscriber.service());
    }
}

/// Lift of the object over where it started the trial, m.
pub fn lift_m(truth: &ObjectTruth) -> f64 {
    truth.object_in_torso.translation_m[2] - truth.initial_object_in_torso.translation_m[2]
}

/// Retries of a wall-clock grasp that a machine stall ended in StaleRobotState.
pub const STALL_RETRIES: u32 = 2;

fn state_of(status: &ExecutorStatus) -> ExecutorState {
    ExecutorState::from_u32(status.state).unwrap_or(ExecutorState::Fault)
}

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

impl Stack {
    /// Start `bdg-sim` and `bdg-rt` (and `bdg-perception` if asked) under a prefix unique to this
    /// test process and `tag`, and wait until the executor runs, in Idle, on the simulator's
    /// state.
    pub fn start(tag: &str, options: StackOptions) -> Stack {
        let prefix = format!(
            "bdg-faults-{}-{tag}-{}",
            std::process::id(),
            shm_schema::monotonic_now_ns() % 1_000_000
        );
        let names = ServiceNames::new(&prefix).expect("valid prefix");
        let run_dir = std::env::temp_dir().join(&prefix);
        std::fs::create_dir_all(&run_dir).expect("run directory");
        let rt_config = run_dir.join("rt.toml");
        std::fs::write(
            &rt_config,
            format!(
                "[rt]\nfifo_priority = 80\nlock_memory = true\n\n[executor]\n{}\n",
                options.executor_toml
            ),
        )
        .expect("write rt.toml");

        iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
        // Ports first, so nothing the children publish at start is missed.
        let node = open_node(&format!("bdg-test-{tag}")).expect("node");
        let status_sub = Subscriber::for_topic(&node, &names).expect("status subscriber");
        let truth_sub = Subscriber::for_topic(&node, &names).expect("truth subscriber");
        let command_sub = Subscriber::for_topic(&node, &names).expect("command subscriber");
        let joint_sub = Subscriber::for_topic(&node, &names).expect("joint subscriber");
        let sense_sub = Subscriber::for_topic(&node, &names).expect("sense subscriber");
        let cloud_sub = Subscriber::for_topic(&node, &names).expect("cloud subscriber");
        let grasp_pub = Publisher::for_topic(&node, &names).expect("grasp publisher");
        let operator_pub = Publisher::for_topic(&node, &names).expect("operator publisher");
        let fault_pub = Publisher::for_topic(&node, &names).expect("fault publisher");

        let mut sim_args = vec!["--prefix".to_string(), prefix.clone()];
        let mut rt_args = vec![
            "--prefix".to_string(),
            prefix.clone(),
            "--config".to_string(),
            rt_config.display().to_string(),
        ];
        // The placement of config/bdg.toml: simulator on core 0, executor on core 1.
        sim_args.extend(["--core".to_string(), "0".to_string()]);
        rt_args.extend(["--core".to_string(), "1".to_string()]);
        if options.lock_step {
            sim_args.push("--lock-step".to_string());
            rt_args.push("--lock-step".to_string());
        }
        if !options.perception {
            sim_args.push("--no-camera".to_string());
        }
        let perception_args = vec!["--prefix".to_string(), prefix.clone()];
        let managed = |name: &str, args: Vec<String>| Managed {
            child: None,
            args,
            log: run_dir.join(format!("{name}.log")),
            starts: 0,
        };
        let model = RobotModel::own().expect("robot model");
        let envelope = SafetyEnvelope::new(&model.limits_26(), 0.02, 0.5);
        let mut stack = Stack {
            tag: tag.to_string(),
            names,
            options: options.clone(),
            model,
            envelope,
            procs: [
                managed("bdg-sim", sim_args),
                managed("bdg-rt", rt_args),
                managed("bdg-perception", perception_args),
            ],
            run_dir,
            status_sub,
            truth_sub,
            command_sub,
            joint_sub,
            sense_sub,
            cloud_sub,
            grasp_pub,
            operator_pub,
            fault_pub,
            _node: node,
            statuses: Vec::new(),
            truths: Vec::new(),
            commands: Vec::new(),
            joint_states: Vec::new(),
            hand_senses: Vec::new(),
            clouds: Vec::new(),
            goal_seq: 0,
            operator_seq: 0,
            fault_seq: 0,
            started: Instant::now(),
        };
        // The executor first: in lock-step the simulator waits for it anyway.
        stack.spawn(Proc::Rt);
        stack.spawn(Proc::Sim);
        if options.perception {
            stack.spawn(Proc::Perception);
        }
        stack.wait_until(
            "the executor runs in Idle on the simulator's state",
            30.0,
            |s| {
                s.has_status()
                    && !s.truths.is_empty()
                    && s.status().cycle > 0
                    && s.state() == ExecutorState::Idle
                    && !s.commands.is_empty()
            },
        );
        stack
    }

    fn spawn(&mut self, proc: Proc) {
        let managed = &mut self.procs[proc.slot()];
        assert!(managed.child.is_none(), "{proc:?} is already running");
        let log = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&managed.log)
            .expect("log file");
        let err = log.try_clone().expect("log file");
        managed.starts += 1;
        let child = Command::new(binary(proc.binary_name()))
            .args(&managed.args)
            .env("RUST_LOG", "warn")
            .stdin(Stdio::null())
            .stdout(Stdio::from(log))
            .stderr(Stdio::from(err))
            .spawn()
            .unwrap_or_else(|error| panic!("{} does not start: {error}", proc.binary_name()));
        // On the wall clock bdg-sim takes SCHED_FIFO below bdg-rt's itself (its default, as in
        // `bdg demo`), so the test process or perception sharing its core cannot delay a state
        // by two periods (a spurious stale fault).
        managed.child = Some(child);
    }

    /// `kill -9` a child and reap it.
    pub fn kill(&mut self, proc: Proc) {
        let mut child = self.procs[proc.slot()]
            .child
            .take()
            .unwrap_or_else(|| panic!("{proc:?} is not running"));
        let _ = child.kill();
        let _ = child.wait();
    }

    /// Start a child again with the arguments it was first started with.
    pub fn restart(&mut self, proc: Proc) {
        self.spawn(proc);
    }

    /// Whether `proc` is running (not killed, not exited).
    pub fn is_running(&mut self, proc: Proc) -> bool {
        match self.procs[proc.slot()].child.as_mut() {
            Some(child) => matches!(child.try_wait(), Ok(None)),
            None => false,
        }
    }

    /// The process id of a running child.
    pub fn pid(&self, proc: Proc) -> Option<u32> {
        self.procs[proc.slot()].child.as_ref().map(Child::id)
    }

    /// The prefix's names.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// The robot model (for the goal and for tests).
    pub fn model(&self) -> &RobotModel {
        &self.model
    }

    /// The executor's envelope with the default period and step fraction.
    pub fn envelope(&self) -> &SafetyEnvelope {
        &self.envelope
    }

    /// Take everything that arrived; panics if a child exited on its own.
    pub fn poll(&mut self) {
        drain(&self.status_sub, &mut self.statuses, |s| *s);
        drain(&self.truth_sub, &mut self.truths, |s| *s);
        drain(&self.command_sub, &mut self.commands, |s| *s);
        drain(&self.joint_sub, &mut self.joint_states, |s| *s);
        drain(&self.sense_sub, &mut self.hand_senses, |s| SenseSample {
            seq: s.header.seq,
            force_n: s.force_n,
            max_taxel: [0, 1].map(|hand| s.tactile[hand].iter().copied().max().unwrap_or(0)),
        });
        drain(&self.cloud_sub, &mut self.clouds, |c| CloudSample {
            header: c.header,
            frame_seq: c.frame_seq,
            status: c.status,
            count: c.count,
        });
        for proc in Proc::ALL {
            let managed = &mut self.procs[proc.slot()];
            if let Some(child) = managed.child.as_mut() {
                if let Ok(Some(exit)) = child.try_wait() {
                    managed.child = None;
                    panic!(
                        "{} exited on its own ({exit}):\n{}",
                        proc.binary_name(),
                        tail(&managed.log, 30)
                    );
                }
            }
        }
    }

    /// Poll for `duration` of wall time.
    pub fn sleep(&mut self, duration: Duration) {
        let until = Instant::now() + duration;
        while Instant::now() < until {
            self.poll();
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Poll until `done` holds, or panic after `timeout_s` of wall time naming `what`.
    pub fn wait_until(&mut self, what: &str, timeout_s: f64, mut done: impl FnMut(&Stack) -> bool) {
        let deadline = Instant::now() + Duration::from_secs_f64(timeout_s);
        loop {
            self.poll();
            if done(self) {
                return;
            }
            if Instant::now() > deadline {
                let status = self.statuses.last().copied();
                panic!(
                    "[{}] timed out after {timeout_s} s waiting until {what}; executor {}, fault: {}",
                    self.tag,
                    status.map_or("?", |s| state_of(&s).name()),
                    status.map_or("-".to_string(), |s| s.fault.to_string()),
                );
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Poll until the executor is in `state`.
    pub fn wait_state(&mut self, state: ExecutorState, timeout_s: f64) {
        self.wait_until(
            &format!("the executor is in {}", state.name()),
            timeout_s,
            |s| s.state() == state,
        );
    }

    /// Poll until the executor has run `cycles` more cycles.
    pub fn wait_cycles(&mut self, cycles: u64, timeout_s: f64) {
        let until = self.status().cycle + cycles;
        self.wait_until(&format!("executor cycle {until}"), timeout_s, |s| {
            s.status().cycle >= until
        });
    }

    /// Whether any status arrived.
    pub fn has_status(&self) -> bool {
        !self.statuses.is_empty()
    }

    /// The newest status.
    pub fn status(&self) -> &ExecutorStatus {
        self.statuses.last().expect("a status")
    }

    /// The newest status's state.
    pub fn state(&self) -> ExecutorState {
        self.statuses.last().map_or(ExecutorState::Idle, state_of)
    }

    /// The newest ground truth.
    pub fn truth(&self) -> &ObjectTruth {
        self.truths.last().expect("a ground truth")
    }

    /// Every status received, in order.
    pub fn statuses(&self) -> &[ExecutorStatus] {
        &self.statuses
    }

    /// Every ground truth received.
    pub fn truths(&self) -> &[ObjectTruth] {
        &self.truths
    }

    /// Every joint command received.
    pub fn commands(&self) -> &[JointCommand] {
        &self.commands
    }

    /// Every joint state received.
    pub fn joint_states(&self) -> &[JointState] {
        &self.joint_states
    }

    /// Every hand sensing received (forces and largest taxels).
    pub fn hand_senses(&self) -> &[SenseSample] {
        &self.hand_senses
    }

    /// Every object cloud received.
    pub fn clouds(&self) -> &[CloudSample] {
        &self.clouds
    }

    /// The executor's state changes seen in the statuses: (cycle, new state).
    pub fn transitions(&self) -> Vec<(u64, ExecutorState)> {
        let mut out: Vec<(u64, ExecutorState)> = Vec::new();
        for status in &self.statuses {
            let state = state_of(status);
            if out.last().is_none_or(|(_, last)| *last != state) {
                out.push((status.cycle, state));
            }
        }
        out
    }

    /// The transitions as one line, e.g. `1 Idle, 2 Approach, …`.
    pub fn transitions_line(&self) -> String {
        self.transitions()
            .iter()
            .map(|(cycle, state)| format!("{cycle} {}", state.name()))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Wall time since the stack started, s.
    pub fn elapsed_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// Executor cycle minus JointCommand seq: constant once the executor has a state (it
    /// publishes a command every cycle from then on). Taken from commands and statuses of the
    /// same cycle (a cycle publishes its command, then its status).
    pub fn cycle_offset(&self) -> Option<u64> {
        let mut counts: Vec<(u64, usize)> = Vec::new();
        let mut next_status = 0;
        for command in &self.commands {
            while next_status < self.statuses.len()
                && self.statuses[next_status].header.stamp_ns < command.header.stamp_ns
            {
                next_status += 1;
            }
            let Some(status) = self.statuses.get(next_status) else {
                break;
            };
            let Some(offset) = status.cycle.checked_sub(command.header.seq) else {
                continue;
            };
            match counts.iter_mut().find(|(o, _)| *o == offset) {
                Some((_, n)) => *n += 1,
                None => counts.push((offset, 1)),
            }
        }
        counts.into_iter().max_by_key(|(_, n)| *n).map(|(o, _)| o)
    }

    /// Executor cycle of each command received, with the command.
    pub fn commands_by_cycle(&self) -> Vec<(u64, JointCommand)> {
        let offset = self
            .cycle_offset()
            .expect("commands and statuses of the same cycles");
        self.commands
            .iter()
            .map(|c| (c.header.seq + offset, *c))
            .collect()
    }

    /// Largest per-joint change between consecutive commands (consecutive seqs only) among those
    /// received from index `from` on, as a multiple of the envelope's step bound (≤ 1 = no jump).
    pub fn worst_command_step(&self, from: usize) -> f64 {
        let bound = self.envelope.max_step_rad();
        let mut worst: f64 = 0.0;
        for pair in self.commands[from.min(self.commands.len())..].windows(2) {
            if pair[1].header.seq != pair[0].header.seq + 1 {
                continue;
            }
            for ((next, previous), bound) in pair[1]
                .position_rad
                .iter()
                .zip(&pair[0].position_rad)
                .zip(bound)
            {
                worst = worst.max((next - previous).abs() / bound);
            }
        }
        worst
    }

    /// Send the analytic grasp of the object where the simulator reports it now; returns the
    /// goal's seq. The executor takes it only in Idle.
    pub fn send_goal(&mut self) -> u64 {
        self.poll();
        let target = ObjectGeometry::from_object_truth(self.truth()).expect("an object");
        // The fault tests change only timing figures of the executor (`stale_cycles`), never
        // the lift or the pregrasp: the default executor's rules are the ones bdg-rt plans with.
        let rules = ExecutorConfig::default().grasp_rules();
        let goal = analytic_grasp(&self.model, &target, &rules)
            .expect("a grasp")
            .joints_rad;
        self.goal_seq += 1;
        let set = GraspSet::one_candidate(&goal, Header::now(self.goal_seq, source::LAUNCHER));
        self.grasp_pub.publish(&set).expect("publish the goal");
        self.goal_seq
    }

    /// Send a goal and wait until the executor has taken it.
    pub fn send_goal_and_wait(&mut self) -> u64 {
        let seq = self.send_goal();
        self.wait_until("the executor took the goal", 5.0, |s| {
            s.status().goal_seq == seq && s.state() != ExecutorState::Idle
        });
        seq
    }

    fn operator(&mut self, kind: OperatorCommandKind) {
        self.operator_seq += 1;
        let command = OperatorCommand {
            header: Header::now(self.operator_seq, source::LAUNCHER),
            command: kind as u32,
            reserved: 0,
        };
        self.operator_pub
            .publish(&command)
            .expect("publish the operator command");
    }

    /// Send Rearm (no wait).
    pub fn rearm(&mut self) {
        self.operator(OperatorCommandKind::Rearm);
    }

    /// Send Abort (no wait): the executor stops and holds (Fault, OperatorAbort).
    pub fn abort(&mut self) {
        self.operator(OperatorCommandKind::Abort);
    }

    /// Send Rearm and wait for Idle, pressing again every 0.2 s as an operator would: a Rearm
    /// in a cycle without a new robot state is refused (and reported as such).
    pub fn rearm_and_wait(&mut self) {
        let started = Instant::now();
        while started.elapsed() < Duration::from_secs(5) {
            self.rearm();
            let pressed = Instant::now();
            while pressed.elapsed() < Duration::from_millis(200) {
                self.poll();
                if self.state() == ExecutorState::Idle {
                    return;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        self.wait_state(ExecutorState::Idle, 0.1);
    }

    /// Send a fault to the simulator (applied from its next period on).
    pub fn inject(&mut self, fault: SimFault) {
        self.fault_seq += 1;
        let fault = fault.with_seq(self.fault_seq, source::LAUNCHER);
        self.fault_pub.publish(&fault).expect("publish the fault");
    }

    /// Send a goal and run the grasp until Done (and `settle_s` of wall time after it, for the
    /// object to show it is held), Failed or Fault, or `timeout_s`.
    pub fn run_grasp(&mut self, timeout_s: f64, settle_s: f64) -> GraspResult {
        self.wait_state(ExecutorState::Idle, 5.0);
        let wall = Instant::now();
        let seq = self.send_goal();
        let start_truth = *self.truth();
        let start_z = start_truth.object_in_torso.translation_m[2];
        let first = self.truths.len();
        self.wait_until("the grasp ends in Done, Failed or Fault", timeout_s, |s| {
            s.status().goal_seq == seq
                && matches!(
                    s.state(),
                    ExecutorState::Done | ExecutorState::Failed | ExecutorState::Fault
                )
        });
        if self.state() == ExecutorState::Done {
            self.sleep(Duration::from_secs_f64(settle_s));
        }
        let status = *self.status();
        let truth = *self.truth();
        let max_lift_m = self.truths[first..]
            .iter()
            .map(|t| t.object_in_torso.translation_m[2] - start_z)
            .fold(f64::NEG_INFINITY, f64::max);
        GraspResult {
            state: state_of(&status),
            fault: status.fault,
            max_lift_m,
            final_lift_m: truth.object_in_torso.translation_m[2] - start_z,
            sim_s: truth.sim_time_s - start_truth.sim_time_s,
            wall_s: wall.elapsed().as_secs_f64(),
        }
    }

    /// [`Stack::run_grasp`], again after a fresh simulator if a wall-clock grasp ended in
    /// StaleRobotState, up to [`STALL_RETRIES`] times. On a shared 2-core machine a stall can
    /// starve `bdg-sim` and `bdg-rt` together, and the executor's first cycles after it may
    /// find no new state twice: a true stale state, but not the fault a test injected. The
    /// world is then wherever the broken grasp left the box, so a retry restarts the simulator
    /// (a fresh world, the re-attach path `killing_the_simulator_…` proves) and re-arms. Returns
    /// the result and the number of retries; lock-step grasps are never retried.
    pub fn run_grasp_retrying_a_stall(
        &mut self,
        timeout_s: f64,
        settle_s: f64,
    ) -> (GraspResult, u32) {
        if !self.options.lock_step && self.fault_is(ReasonCode::StaleRobotState) {
            self.rearm_and_wait();
        }
        let mut retries = 0;
        loop {
            let result = self.run_grasp(timeout_s, settle_s);
            let stale = result.state == ExecutorState::Fault
                && result.fault.code() == ReasonCode::StaleRobotState;
            if self.options.lock_step || !stale || retries == STALL_RETRIES {
                return (result, retries);
            }
            retries += 1;
            eprintln!(
                "[{}] the grasp faulted on a stale state ({}): restarting the simulator and \
                 retrying ({retries} of {STALL_RETRIES})",
                self.tag, result.fault
            );
            self.kill(Proc::Sim);
            self.restart(Proc::Sim);
            let from = self.joint_states.len();
            self.wait_until("the new simulator's state arrives", 15.0, |s| {
                s.joint_states.len() > from + 25
            });
            self.rearm_and_wait();
        }
    }

    /// The largest force on any closing digit in the newest hand sensing, N.
    pub fn largest_finger_force_n(&self) -> f64 {
        self.hand_senses.last().map_or(0.0, |s| {
            s.force_n
                .iter()
                .flat_map(|hand| hand[..5].iter().copied())
                .fold(f64::NEG_INFINITY, f64::max)
        })
    }

    /// Whether the newest fault is `code`.
    pub fn fault_is(&self, code: ReasonCode) -> bool {
        self.state() == ExecutorState::Fault && self.status().fault.code() == code
    }

    /// The options the stack was started with.
    pub fn options(&self) -> &StackOptions {
        &self.options
    }

    /// The commands whose mode is Hold.
    pub fn hold_commands(&self) -> impl Iterator<Item = &JointCommand> + '_ {
        self.commands
            .iter()
            .filter(|c| c.mode == CommandMode::Hold as u32)
    }

    /// Where the run's logs are.
    pub fn run_dir(&self) -> &Path {
        &self.run_dir
    }

    fn stop_all(&mut self) {
        for managed in &self.procs {
            if let Some(child) = &managed.child {
                // SAFETY: kill(2) on a child we started and have not reaped.
                unsafe {
                    libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
                }
            }
        }
        let deadline = Instant::now() + Duration::from_secs(3);
        for managed in &mut self.procs {
            if let Some(mut child) = managed.child.take() {
                while matches!(child.try_wait(), Ok(None)) && Instant::now() < deadline {
                    std::thread::sleep(Duration::from_millis(10));
                }
                if matches!(child.try_wait(), Ok(None)) {
                    let _ = child.kill();
                }
                let _ = child.wait();
            }
        }
    }
}

impl Drop for Stack {
    fn drop(&mut self) {
        self.stop_all();
        println!("[{}] executor: {}", self.tag, self.transitions_line());
        if std::thread::panicking() {
            for (proc, managed) in Proc::ALL.iter().zip(&self.procs) {
                if managed.starts > 0 {
                    eprintln!(
                        "---- [{}] {} log (last 40 lines, {} start(s)) ----\n{}",
                        self.tag,
                        proc.binary_name(),
                        managed.starts,
                        tail(&managed.log, 40)
                    );
                }
            }
        }
        let _ = std::fs::remove_dir_all(&self.run_dir);
    }
}
