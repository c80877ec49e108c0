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

mod drive;
mod observe;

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
    /// Lock-step: the simulator waits at its camera frames for the first goal
    /// (`bdg-sim --wait-for-goal`, as `bdg demo` and `bdg eval` run it; needs `perception`).
    pub wait_for_goal: bool,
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
        if options.wait_for_goal {
            sim_args.push("--wait-for-goal".to_string());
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
