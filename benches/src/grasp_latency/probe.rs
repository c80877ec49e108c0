//! One shape's requests over the real ports: every frame, cloud, set, command and status is
//! visited (none skipped), the abort / re-arm cycle between requests, and a timeout on every
//! wait that names what did not arrive.

use std::collections::VecDeque;
use std::path::Path;
use std::time::{Duration, Instant};

use shm_schema::ports::{open_node, Ipc, Node, PortError, Publisher, Subscriber};
use shm_schema::{
    source, ExecutorState, ExecutorStatus, GraspSet, GraspSetReason, Header, JointCommand,
    ObjectCloud, OperatorCommand, OperatorCommandKind, RgbdFrame, ServiceNames, LEFT_ARM,
    RIGHT_ARM,
};

use super::{plan_running, GraspLatencySettings, Sample, Shape, ShapeResult, StackStarter};
use crate::peer::unique_tag;

/// Frames and clouds kept to resolve a set's cloud and a cloud's frame (4 s at 15 Hz).
const KEEP: usize = 64;
/// How often the bench looks at its ports; it only reacts (abort, re-arm) at this pace, the
/// figures come from the messages' stamps.
const POLL: Duration = Duration::from_millis(2);
/// Re-send Rearm this often while the executor stays in Fault (a refused Rearm is counted).
const REARM_EVERY: Duration = Duration::from_millis(200);

#[derive(Debug, Clone, Copy)]
struct FrameSeen {
    seq: u64,
    index: u64,
    stamp_ns: u64,
}

#[derive(Debug, Clone, Copy)]
struct CloudSeen {
    seq: u64,
    frame_seq: u64,
    stamp_ns: u64,
}

#[derive(Debug, Clone, Copy)]
struct CommandSeen {
    seq: u64,
    stamp_ns: u64,
    state: Option<ExecutorState>,
    arms_rad: [f64; 14],
}

#[derive(Debug, Clone, Copy)]
struct SetSeen {
    seq: u64,
    stamp_ns: u64,
    cloud_seq: u64,
    flagged: Option<GraspSetReason>,
}

#[derive(Debug, Clone)]
struct StatusSeen {
    stamp_ns: u64,
    state: Option<ExecutorState>,
    goal_seq: u64,
    goal_candidate: u32,
    rejected_goals: u64,
    last_rejection: String,
    /// Why the executor is in Fault or Failed (empty otherwise).
    fault: String,
}

/// A set waiting for its first arm command.
#[derive(Debug, Clone, Copy)]
struct Pending {
    /// The set's cloud and that cloud's frame; or which of them the bench's own subscriber lost
    /// (a stall of the bench longer than the port's buffer): the request is still aborted and
    /// re-armed, but not counted.
    upstream: Result<(FrameSeen, CloudSeen), Lost>,
    set_seq: u64,
    set_cloud_seq: u64,
    set_ns: u64,
    rejected_before: u64,
    /// The plan's first command (its start point: seq, stamp) and the state of the one before
    /// it, once bdg-rt has planned.
    plan: Option<(u64, u64, Option<ExecutorState>)>,
}

/// What the bench's subscriber did not see of a request.
#[derive(Debug, Clone, Copy)]
enum Lost {
    Cloud(u64),
    Frame(u64),
}

impl std::fmt::Display for Lost {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Lost::Cloud(seq) => write!(f, "cloud {seq}"),
            Lost::Frame(seq) => write!(f, "frame {seq}"),
        }
    }
}

/// What the bench waits for.
#[derive(Debug, Clone, Copy)]
enum Phase {
    /// A grasp set from bdg-inference.
    Set,
    /// The first arm command of the plan for that set.
    Command(Pending),
    /// The executor in Fault after the Abort.
    Fault,
    /// The executor Idle after the Rearm.
    Idle { rearm_sent: Instant },
}

struct Ports {
    frames: Subscriber<RgbdFrame>,
    clouds: Subscriber<ObjectCloud>,
    sets: Subscriber<GraspSet>,
    commands: Subscriber<JointCommand>,
    statuses: Subscriber<ExecutorStatus>,
    operator: Publisher<OperatorCommand>,
    operator_seq: u64,
}

impl Ports {
    fn open(node: &Node<Ipc>, names: &ServiceNames) -> Result<Self, PortError> {
        Ok(Ports {
            frames: Subscriber::for_topic(node, names)?,
            clouds: Subscriber::for_topic(node, names)?,
            sets: Subscriber::for_topic(node, names)?,
            commands: Subscriber::for_topic(node, names)?,
            statuses: Subscriber::for_topic(node, names)?,
            operator: Publisher::for_topic(node, names)?,
            operator_seq: 0,
        })
    }

    fn send(&mut self, kind: OperatorCommandKind) -> Result<(), PortError> {
        self.operator_seq += 1;
        self.operator.publish(&OperatorCommand {
            header: Header::now(self.operator_seq, source::LAUNCHER),
            command: kind as u32,
            reserved: 0,
        })
    }
}

/// What the ports delivered so far.
#[derive(Default)]
struct Seen {
    frames: VecDeque<FrameSeen>,
    clouds: VecDeque<CloudSeen>,
    commands: VecDeque<CommandSeen>,
    statuses: Vec<StatusSeen>,
    sets: Vec<SetSeen>,
    last_status: Option<StatusSeen>,
}

fn keep<T>(queue: &mut VecDeque<T>, item: T) {
    if queue.len() == KEEP {
        queue.pop_front();
    }
    queue.push_back(item);
}

impl Seen {
    /// Visit every new message, downstream first: whatever a message names upstream was
    /// published before it, so it is already there when its own port is drained.
    fn drain(&mut self, ports: &Ports) -> Result<(), PortError> {
        let Seen {
            frames,
            clouds,
            commands,
            statuses,
            sets,
            ..
        } = self;
        ports.statuses.for_each_new(|s| {
            statuses.push(StatusSeen {
                stamp_ns: s.header.stamp_ns,
                state: ExecutorState::from_u32(s.state),
                goal_seq: s.goal_seq,
                goal_candidate: s.goal_candidate,
                rejected_goals: s.rejected_goals,
                last_rejection: s.last_rejection.to_string(),
                fault: match ExecutorState::from_u32(s.state) {
                    Some(ExecutorState::Fault | ExecutorState::Failed) => s.fault.to_string(),
                    _ => String::new(),
                },
            })
        })?;
        ports.commands.for_each_new(|c| {
            let mut arms_rad = [0.0; 14];
            arms_rad[..7].copy_from_slice(&c.position_rad[LEFT_ARM]);
            arms_rad[7..].copy_from_slice(&c.position_rad[RIGHT_ARM]);
            keep(
                commands,
                CommandSeen {
                    seq: c.header.seq,
                    stamp_ns: c.header.stamp_ns,
                    state: ExecutorState::from_u32(c.executor_state),
                    arms_rad,
                },
            );
        })?;
        ports.sets.for_each_new(|set| {
            if set.header.source == source::INFERENCE {
                sets.push(SetSeen {
                    seq: set.header.seq,
                    stamp_ns: set.header.stamp_ns,
                    cloud_seq: set.cloud_seq,
                    flagged: set.flagged(),
                });
            }
        })?;
        ports.clouds.for_each_new(|c| {
            keep(
                clouds,
                CloudSeen {
                    seq: c.header.seq,
                    frame_seq: c.frame_seq,
                    stamp_ns: c.header.stamp_ns,
                },
            );
        })?;
        ports.frames.for_each_new(|f| {
            keep(
                frames,
                FrameSeen {
                    seq: f.header.seq,
                    index: f.frame_index,
                    stamp_ns: f.header.stamp_ns,
                },
            );
        })?;
        Ok(())
    }

    /// The executor's last state, with its reason when it is Fault or Failed.
    fn state_line(&self) -> String {
        match &self.last_status {
            None => "no status yet".to_string(),
            Some(status) if !status.fault.is_empty() => format!(
                "{}: {}",
                status.state.map_or("unknown", ExecutorState::name),
                status.fault
            ),
            Some(status) => status
                .state
                .map_or("unknown", ExecutorState::name)
                .to_string(),
        }
    }

    /// The command sent in the cycle of `status` (the newest stamped at or before it: a cycle
    /// publishes its command, then its status) and the one before it.
    fn command_of(&self, status: &StatusSeen) -> Option<(CommandSeen, Option<CommandSeen>)> {
        let at = self
            .commands
            .iter()
            .rposition(|c| c.stamp_ns <= status.stamp_ns)?;
        let before = at.checked_sub(1).map(|i| self.commands[i]);
        Some((self.commands[at], before))
    }
}

/// What one shape's measurement holds between polls.
struct Probe {
    phase: Phase,
    /// When the current wait began.
    since: Instant,
    samples: Vec<Sample>,
    refused: Vec<String>,
}

impl Probe {
    fn wait(&mut self, phase: Phase) {
        self.phase = phase;
        self.since = Instant::now();
    }

    fn on_status(
        &mut self,
        status: &StatusSeen,
        seen: &Seen,
        ports: &mut Ports,
    ) -> Result<(), String> {
        let request = self.samples.len();
        match self.phase {
            Phase::Command(mut pending)
                if status.goal_seq == pending.set_seq && plan_running(status.state) =>
            {
                let Some((command, before)) = seen.command_of(status) else {
                    return Err(format!(
                        "request {request}: bdg-rt runs set {} but the bench saw no command of \
                         that cycle",
                        pending.set_seq
                    ));
                };
                let (plan_command_seq, plan_ns, plan_previous_state) = *pending
                    .plan
                    .get_or_insert((command.seq, command.stamp_ns, before.and_then(|b| b.state)));
                let arm_step_rad = arm_step_rad(before.as_ref(), &command);
                if arm_step_rad == 0.0 {
                    // The plan's start point: the arms move from the next cycle on.
                    self.phase = Phase::Command(pending);
                    return Ok(());
                }
                let (frame, cloud) = match pending.upstream {
                    Ok(upstream) => upstream,
                    Err(lost) => {
                        self.refused.push(format!(
                            "set {} not counted: the bench's subscriber lost its {lost} (a \
                             stall of the bench)",
                            pending.set_seq
                        ));
                        ports
                            .send(OperatorCommandKind::Abort)
                            .map_err(|e| e.to_string())?;
                        self.wait(Phase::Fault);
                        return Ok(());
                    }
                };
                let sample = Sample {
                    request,
                    frame_seq: frame.seq,
                    frame_index: frame.index,
                    capture_ns: frame.stamp_ns,
                    cloud_seq: cloud.seq,
                    cloud_frame_seq: cloud.frame_seq,
                    cloud_ns: cloud.stamp_ns,
                    set_seq: pending.set_seq,
                    set_cloud_seq: pending.set_cloud_seq,
                    set_ns: pending.set_ns,
                    goal_seq: status.goal_seq,
                    goal_candidate: status.goal_candidate,
                    plan_command_seq,
                    plan_previous_state,
                    plan_ns,
                    command_seq: command.seq,
                    command_state: command.state,
                    command_ns: command.stamp_ns,
                    arm_step_rad,
                };
                sample.check(self.samples.last())?;
                self.samples.push(sample);
                ports
                    .send(OperatorCommandKind::Abort)
                    .map_err(|e| e.to_string())?;
                self.wait(Phase::Fault);
            }
            Phase::Set | Phase::Command(_) if status.state == Some(ExecutorState::Fault) => {
                // Not the pipeline's latency: the executor stopped for a reason of its own
                // (on a loaded machine, most often robot state late). Counted apart, with
                // the reason, and the next request starts from a re-arm.
                let what = match self.phase {
                    Phase::Command(pending) => {
                        format!("set {}: before its first arm command", pending.set_seq)
                    }
                    _ => "while the bench waited for a set".to_string(),
                };
                self.refused
                    .push(format!("bdg-rt faulted {what} ({})", status.fault));
                self.wait(Phase::Fault);
                return self.on_status(status, seen, ports);
            }
            Phase::Command(Pending {
                set_seq,
                plan: Some(_),
                ..
            }) => {
                return Err(format!(
                    "request {request}: the plan for set {set_seq} stopped before it moved the \
                     arms (executor {}, running set {})",
                    status.state.map_or("unknown", ExecutorState::name),
                    status.goal_seq
                ));
            }
            Phase::Command(pending)
                if status.rejected_goals > pending.rejected_before
                    && status.state == Some(ExecutorState::Idle) =>
            {
                self.refused.push(format!(
                    "set {} refused by bdg-rt: {}",
                    pending.set_seq, status.last_rejection
                ));
                self.wait(Phase::Set);
            }
            Phase::Fault if status.state == Some(ExecutorState::Fault) => {
                ports
                    .send(OperatorCommandKind::Rearm)
                    .map_err(|e| e.to_string())?;
                self.wait(Phase::Idle {
                    rearm_sent: Instant::now(),
                });
            }
            Phase::Idle { .. } if status.state == Some(ExecutorState::Idle) => {
                self.wait(Phase::Set);
            }
            _ => {}
        }
        Ok(())
    }

    fn on_set(&mut self, set: &SetSeen, seen: &Seen) -> Result<(), String> {
        let Phase::Set = self.phase else {
            // bdg-inference's gate serves only an Idle executor.
            self.refused.push(format!(
                "set {} arrived while the bench waited for the executor",
                set.seq
            ));
            return Ok(());
        };
        if let Some(reason) = set.flagged {
            self.refused.push(format!(
                "set {} for cloud {} flagged by bdg-inference: {}",
                set.seq,
                set.cloud_seq,
                reason.describe()
            ));
            self.wait(Phase::Set);
            return Ok(());
        }
        let upstream = seen
            .clouds
            .iter()
            .rev()
            .find(|c| c.seq == set.cloud_seq)
            .copied()
            .ok_or(Lost::Cloud(set.cloud_seq))
            .and_then(|cloud| {
                seen.frames
                    .iter()
                    .rev()
                    .find(|f| f.seq == cloud.frame_seq)
                    .map(|frame| (*frame, cloud))
                    .ok_or(Lost::Frame(cloud.frame_seq))
            });
        self.wait(Phase::Command(Pending {
            upstream,
            set_seq: set.seq,
            set_cloud_seq: set.cloud_seq,
            set_ns: set.stamp_ns,
            rejected_before: seen.last_status.as_ref().map_or(0, |s| s.rejected_goals),
            plan: None,
        }));
        Ok(())
    }

    /// An error naming what did not arrive when the current wait has run out; a re-sent
    /// Rearm while the executor stays in Fault.
    fn check_waits(
        &mut self,
        settings: &GraspLatencySettings,
        seen: &Seen,
        ports: &mut Ports,
    ) -> Result<(), String> {
        let (what, limit) = match self.phase {
            Phase::Set if self.samples.is_empty() => (
                "no GraspSet came from bdg-inference after the start".to_string(),
                settings.startup_timeout,
            ),
            Phase::Set => (
                "no GraspSet came from bdg-inference after the re-arm".to_string(),
                settings.set_timeout,
            ),
            Phase::Command(pending) => (
                format!(
                    "bdg-rt sent no arm command for grasp set {}",
                    pending.set_seq
                ),
                settings.executor_timeout,
            ),
            Phase::Fault => (
                "bdg-rt did not enter Fault after the Abort".to_string(),
                settings.executor_timeout,
            ),
            Phase::Idle { rearm_sent } => {
                if rearm_sent.elapsed() > REARM_EVERY {
                    ports
                        .send(OperatorCommandKind::Rearm)
                        .map_err(|e| e.to_string())?;
                    self.phase = Phase::Idle {
                        rearm_sent: Instant::now(),
                    };
                }
                (
                    "bdg-rt did not return to Idle after the Rearm".to_string(),
                    settings.executor_timeout,
                )
            }
        };
        if self.since.elapsed() > limit {
            return Err(format!(
                "request {}: {what} within {:.0} s (executor {}; {} frames, {} clouds seen)",
                self.samples.len(),
                limit.as_secs_f64(),
                seen.state_line(),
                seen.frames.len(),
                seen.clouds.len()
            ));
        }
        Ok(())
    }
}

/// Largest arm joint change from `before` to `command`, rad (NaN without a command before).
fn arm_step_rad(before: Option<&CommandSeen>, command: &CommandSeen) -> f64 {
    before.map_or(f64::NAN, |b| {
        b.arms_rad
            .iter()
            .zip(command.arms_rad)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    })
}

/// A status or a set, to be handled in the order of their stamps.
enum Event {
    Status(StatusSeen),
    Set(SetSeen),
}

/// Start `shape`'s stack, take the warm-up and `settings.requests` requests, stop it.
pub(super) fn run_shape(
    shape: Shape,
    settings: &GraspLatencySettings,
    starter: &dyn StackStarter,
    log: &Path,
) -> Result<ShapeResult, String> {
    let prefix = unique_tag("latency");
    let names = ServiceNames::new(&prefix).map_err(|e| format!("bad prefix: {e}"))?;
    // The bench's ports exist before the stack publishes anything.
    let node = open_node(&format!("{prefix}-probe")).map_err(|e| e.to_string())?;
    let port_error = |e: PortError| e.to_string();
    let mut ports = Ports::open(&node, &names).map_err(port_error)?;
    let mut stack = starter.start(shape, &prefix, log)?;
    let in_log = |what: String| format!("{what} (the stack's output: {})", log.display());

    let mut seen = Seen::default();
    let mut probe = Probe {
        phase: Phase::Set,
        since: Instant::now(),
        samples: Vec::new(),
        refused: Vec::new(),
    };
    let wanted = settings.requests + 1;
    let most_refusals = 2 * wanted + 5;
    while probe.samples.len() < wanted {
        if let Some(exited) = stack.exited() {
            return Err(in_log(exited));
        }
        seen.drain(&ports).map_err(port_error)?;
        let mut events: Vec<(u64, Event)> = std::mem::take(&mut seen.statuses)
            .into_iter()
            .map(|s| (s.stamp_ns, Event::Status(s)))
            .chain(
                std::mem::take(&mut seen.sets)
                    .into_iter()
                    .map(|s| (s.stamp_ns, Event::Set(s))),
            )
            .collect();
        // A set and the status of the cycle that took it may arrive in one drain.
        events.sort_by_key(|(stamp_ns, _)| *stamp_ns);
        for (_, event) in events {
            match event {
                Event::Status(status) => {
                    probe
                        .on_status(&status, &seen, &mut ports)
                        .map_err(in_log)?;
                    seen.last_status = Some(status);
                }
                Event::Set(set) => probe.on_set(&set, &seen).map_err(in_log)?,
            }
        }
        if probe.refused.len() > most_refusals {
            return Err(in_log(format!(
                "{} sets gave no arm command; the last: {}",
                probe.refused.len(),
                probe.refused.last().map_or("", String::as_str)
            )));
        }
        probe
            .check_waits(settings, &seen, &mut ports)
            .map_err(in_log)?;
        std::thread::sleep(POLL);
    }
    drop(stack);
    let mut samples = probe.samples.into_iter();
    let warmup = samples
        .next()
        .ok_or_else(|| "no request was measured".to_string())?;
    Ok(ShapeResult {
        warmup,
        samples: samples.collect(),
        refused: probe.refused,
        log: log.to_path_buf(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_schema::{Reason, ReasonCode};

    /// Hand `probe` one status of an executor in Fault for `fault`; what it noted, and the
    /// operator command it sent (kind, header seq).
    fn fault_seen(
        probe: &mut Probe,
        ports: &mut Ports,
        operator: &Subscriber<OperatorCommand>,
        fault: Reason,
    ) -> (String, u32, u64) {
        let status = StatusSeen {
            stamp_ns: 1,
            state: Some(ExecutorState::Fault),
            goal_seq: 0,
            goal_candidate: 0,
            rejected_goals: 0,
            last_rejection: String::new(),
            fault: fault.to_string(),
        };
        probe
            .on_status(&status, &Seen::default(), ports)
            .expect("a fault is not the bench's error");
        assert!(matches!(probe.phase, Phase::Idle { .. }));
        let sent = operator
            .latest()
            .expect("read")
            .expect("a command was sent");
        let noted = probe.refused.last().cloned().unwrap_or_default();
        (noted, sent.command, sent.header.seq)
    }

    #[test]
    fn a_fault_while_waiting_for_a_set_or_its_first_command_is_counted_apart_and_re_armed() {
        let prefix = unique_tag("probe-test");
        let names = ServiceNames::new(&prefix).expect("prefix");
        let node = open_node(&format!("{prefix}-probe")).expect("node");
        let mut ports = Ports::open(&node, &names).expect("ports");
        let operator: Subscriber<OperatorCommand> =
            Subscriber::for_topic(&node, &names).expect("operator subscriber");
        let mut probe = Probe {
            phase: Phase::Command(Pending {
                upstream: Err(Lost::Cloud(7)),
                set_seq: 3,
                set_cloud_seq: 7,
                set_ns: 1,
                rejected_before: 0,
                plan: None,
            }),
            since: Instant::now(),
            samples: Vec::new(),
            refused: Vec::new(),
        };
        let stale = Reason::new(ReasonCode::StaleRobotState, Reason::NO_JOINT, 2.0, 2.0, 40);
        let rearm = OperatorCommandKind::Rearm as u32;

        let (noted, sent, seq) = fault_seen(&mut probe, &mut ports, &operator, stale);
        assert!(
            noted.contains("set 3") && noted.contains("robot state stale"),
            "{noted}"
        );
        assert_eq!((sent, seq), (rearm, 1));

        // Idle again, waiting for the next set: a fault then is counted apart the same way
        // (bdg-inference serves only an Idle executor, so no set would come).
        probe.wait(Phase::Set);
        let (noted, sent, seq) = fault_seen(&mut probe, &mut ports, &operator, stale);
        assert!(noted.contains("waited for a set"), "{noted}");
        assert_eq!((sent, seq), (rearm, 2));
        assert_eq!(probe.refused.len(), 2, "{:?}", probe.refused);
    }
}
