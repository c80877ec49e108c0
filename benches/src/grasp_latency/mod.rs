//! Frame → first arm command through the real learned pipeline, in both of its shapes: the
//! time from a camera frame's capture to the first `JointCommand` bdg-rt streams toward the
//! grasp it planned from that frame's `GraspSet`, split into stages by the messages' own
//! CLOCK_MONOTONIC stamps:
//!
//! - capture → `ObjectCloud` published: the camera render and perception (the frame's stamp is
//!   the physics instant it shows, the `JointState` of that instant);
//! - cloud → `GraspSet` published: bdg-inference's encoder, sampling and ranking;
//! - set → first arm command: bdg-rt's wait for its next 20 ms cycle and its planning.
//!
//! The stack is started by the caller's [`StackStarter`] (`bdg` uses `bdg demo`'s launch
//! code), in real time, as it would run on the robot. Each request is a fresh frame → new set →
//! new plan: once the first arm command is out the bench aborts the grasp and re-arms the
//! executor, and bdg-inference serves the next new cloud when it sees the executor Idle. The
//! first request after start is a warm-up and is reported apart.
//!
//! - [`probe`]: the ports, the abort / re-arm cycle and the waits, each with a timeout;
//! - [`report`]: the table, the report's section and the per-request CSV.

mod probe;
mod report;

pub use report::{failure, markdown, table, CSV_HEADER};

use std::path::{Path, PathBuf};
use std::time::Duration;

use shm_schema::ExecutorState;

use crate::BenchError;

/// The target for frame → first arm command on the 2-core machine, ms.
pub const TARGET_MS: f64 = 150.0;

/// The two shapes of the learned pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// bdg-perception and bdg-inference as separate processes (the shipped configuration).
    TwoProcesses,
    /// bdg-inference with perception on a thread of its own (`bdg-inference --perception`).
    OneProcess,
}

impl Shape {
    /// Both, in the order the bench measures them.
    pub const ALL: [Shape; 2] = [Shape::TwoProcesses, Shape::OneProcess];

    /// Name in the report's table.
    pub fn name(self) -> &'static str {
        match self {
            Shape::TwoProcesses => "two processes",
            Shape::OneProcess => "one process",
        }
    }

    /// The processes that perceive and synthesise.
    pub fn processes(self) -> &'static str {
        match self {
            Shape::TwoProcesses => "bdg-perception + bdg-inference",
            Shape::OneProcess => "bdg-inference --perception",
        }
    }

    /// File-name part of its log.
    fn slug(self) -> &'static str {
        match self {
            Shape::TwoProcesses => "two-processes",
            Shape::OneProcess => "one-process",
        }
    }
}

/// A started stack; dropping it stops every one of its processes.
pub trait RunningStack {
    /// A process that has exited, named with its status (it stopped the measurement).
    fn exited(&mut self) -> Option<String>;
}

/// How the bench starts the learned stack in real time under a service prefix of its own,
/// the processes writing their output to `log`.
pub trait StackStarter: std::fmt::Debug {
    /// Start every process of `shape`.
    fn start(
        &self,
        shape: Shape,
        prefix: &str,
        log: &Path,
    ) -> Result<Box<dyn RunningStack>, String>;
    /// One line for the report: model, sampler, candidates, configuration.
    fn describe(&self) -> String;
}

/// How many requests, with what patience.
#[derive(Debug, Clone)]
pub struct GraspLatencySettings {
    /// Measured requests per shape, after the warm-up (0: the section is not run).
    pub requests: usize,
    /// Folder for the logs and the per-request CSV.
    pub work_dir: PathBuf,
    /// From the start to the first grasp set (model load included).
    pub startup_timeout: Duration,
    /// From a re-arm to the next grasp set.
    pub set_timeout: Duration,
    /// From a grasp set to its first arm command, and for each step of the abort / re-arm.
    pub executor_timeout: Duration,
}

/// One request: the stamps and sequence numbers of every message on its way.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// 0: the warm-up; 1.. the measured requests.
    pub request: usize,
    /// `RgbdFrame` header seq (the seq of the JointState of the instant shown).
    pub frame_seq: u64,
    /// The camera's own frame count.
    pub frame_index: u64,
    /// The frame's stamp: the physics instant it shows, ns CLOCK_MONOTONIC.
    pub capture_ns: u64,
    /// `ObjectCloud` header seq.
    pub cloud_seq: u64,
    /// The cloud's `frame_seq`.
    pub cloud_frame_seq: u64,
    /// The cloud's stamp (published), ns.
    pub cloud_ns: u64,
    /// `GraspSet` header seq.
    pub set_seq: u64,
    /// The set's `cloud_seq`.
    pub set_cloud_seq: u64,
    /// The set's stamp (published), ns.
    pub set_ns: u64,
    /// `ExecutorStatus::goal_seq` of the cycle that sent the command.
    pub goal_seq: u64,
    /// The candidate of the set bdg-rt runs.
    pub goal_candidate: u32,
    /// Seq of the plan's first `JointCommand` (its start point: it repeats the hold).
    pub plan_command_seq: u64,
    /// The state of the command before that one (Idle: the plan is new).
    pub plan_previous_state: Option<ExecutorState>,
    /// Its stamp, ns.
    pub plan_ns: u64,
    /// Seq of the first `JointCommand` of the plan that moves the arms: the first arm command.
    pub command_seq: u64,
    /// The state that sent it (Approach with the shipped stages).
    pub command_state: Option<ExecutorState>,
    /// Its stamp (published), ns.
    pub command_ns: u64,
    /// Its largest arm joint change from the command before it, rad.
    pub arm_step_rad: f64,
}

/// Whether `state` runs a plan (from Approach to Hold): a command sent in it moves toward a
/// grasp.
fn plan_running(state: Option<ExecutorState>) -> bool {
    !matches!(
        state,
        None | Some(
            ExecutorState::Idle
                | ExecutorState::Fault
                | ExecutorState::Failed
                | ExecutorState::Done
        )
    )
}

fn diff_ns(later: u64, earlier: u64) -> i64 {
    later as i64 - earlier as i64
}

impl Sample {
    /// Capture → first arm command, ns.
    pub fn total_ns(&self) -> i64 {
        diff_ns(self.command_ns, self.capture_ns)
    }

    /// Capture → cloud published, ns.
    pub fn perception_ns(&self) -> i64 {
        diff_ns(self.cloud_ns, self.capture_ns)
    }

    /// Cloud → set published, ns.
    pub fn synthesis_ns(&self) -> i64 {
        diff_ns(self.set_ns, self.cloud_ns)
    }

    /// Set → first arm command, ns.
    pub fn planning_ns(&self) -> i64 {
        diff_ns(self.command_ns, self.set_ns)
    }

    /// Set → the plan's first command (its start point), ns: the part of
    /// [`Self::planning_ns`] before the first interpolation step.
    pub fn plan_ready_ns(&self) -> i64 {
        diff_ns(self.plan_ns, self.set_ns)
    }

    /// Whether the messages belong together and the request was fresh (after `previous`):
    /// the set names the cloud, the cloud the frame, the command's cycle runs that set and is
    /// the plan's first, every stamp follows the one before, and every seq is new.
    pub fn check(&self, previous: Option<&Sample>) -> Result<(), String> {
        let fail = |what: String| Err(format!("request {}: {what}", self.request));
        if self.set_cloud_seq != self.cloud_seq {
            return fail(format!(
                "set {} names cloud {}, not cloud {}",
                self.set_seq, self.set_cloud_seq, self.cloud_seq
            ));
        }
        if self.cloud_frame_seq != self.frame_seq {
            return fail(format!(
                "cloud {} names frame {}, not frame {}",
                self.cloud_seq, self.cloud_frame_seq, self.frame_seq
            ));
        }
        if self.goal_seq != self.set_seq {
            return fail(format!(
                "the command's cycle runs set {}, not set {}",
                self.goal_seq, self.set_seq
            ));
        }
        if self.plan_previous_state != Some(ExecutorState::Idle) {
            return fail(format!(
                "command {} does not start a new plan: it follows one sent in {:?}",
                self.plan_command_seq, self.plan_previous_state
            ));
        }
        let moved = self.arm_step_rad > 0.0;
        if !plan_running(self.command_state) || self.command_seq < self.plan_command_seq || !moved {
            return fail(format!(
                "command {} is not the plan's first arm motion: sent in {:?}, arm step {} rad",
                self.command_seq, self.command_state, self.arm_step_rad
            ));
        }
        for (stage, ns) in [
            ("capture → cloud", self.perception_ns()),
            ("cloud → set", self.synthesis_ns()),
            ("set → plan", self.plan_ready_ns()),
            ("plan → arm command", diff_ns(self.command_ns, self.plan_ns)),
        ] {
            if ns < 0 {
                return fail(format!("{stage} is negative ({ns} ns)"));
            }
        }
        if let Some(previous) = previous {
            let fresh = self.frame_seq > previous.frame_seq
                && self.cloud_seq > previous.cloud_seq
                && self.set_seq > previous.set_seq
                && self.command_seq > previous.command_seq;
            if !fresh {
                return fail(format!(
                    "not fresh: frame {} cloud {} set {} command {} after frame {} cloud {} \
                     set {} command {}",
                    self.frame_seq,
                    self.cloud_seq,
                    self.set_seq,
                    self.command_seq,
                    previous.frame_seq,
                    previous.cloud_seq,
                    previous.set_seq,
                    previous.command_seq
                ));
            }
        }
        Ok(())
    }
}

/// One shape's requests.
#[derive(Debug, Clone)]
pub struct ShapeResult {
    /// The first request after start (not in the figures).
    pub warmup: Sample,
    /// The measured requests, in order.
    pub samples: Vec<Sample>,
    /// Sets not counted, why: flagged by bdg-inference, refused by bdg-rt, or a message of
    /// theirs lost by the bench's own subscriber.
    pub refused: Vec<String>,
    /// The stack's output.
    pub log: PathBuf,
}

/// Median / p90 / max of one quantity over the measured requests, ms.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figures {
    /// Median, ms.
    pub median_ms: f64,
    /// 90th percentile (nearest rank), ms.
    pub p90_ms: f64,
    /// Largest, ms.
    pub max_ms: f64,
}

impl Figures {
    /// Of `values` in ns; None when empty. Every sample was checked: none is negative.
    pub fn of(values: impl Iterator<Item = i64>) -> Option<Figures> {
        let values: Vec<u64> = values.map(|ns| ns.max(0) as u64).collect();
        let ms = |q: f64| crate::samples::quantile(&values, q).map(|ns| ns as f64 / 1e6);
        Some(Figures {
            median_ms: ms(0.5)?,
            p90_ms: ms(0.9)?,
            max_ms: ms(1.0)?,
        })
    }
}

impl ShapeResult {
    /// Frame → first arm command.
    pub fn total(&self) -> Option<Figures> {
        Figures::of(self.samples.iter().map(Sample::total_ns))
    }

    /// Per stage: capture → cloud, cloud → set, set → command, and of the last set → the
    /// plan's first command.
    pub fn stages(&self) -> [Option<Figures>; 4] {
        [
            Figures::of(self.samples.iter().map(Sample::perception_ns)),
            Figures::of(self.samples.iter().map(Sample::synthesis_ns)),
            Figures::of(self.samples.iter().map(Sample::planning_ns)),
            Figures::of(self.samples.iter().map(Sample::plan_ready_ns)),
        ]
    }
}

/// The whole section.
#[derive(Debug)]
pub struct GraspLatency {
    /// What ran ([`StackStarter::describe`]).
    pub stack: String,
    /// Each shape, or why it could not be measured.
    pub shapes: Vec<(Shape, Result<ShapeResult, String>)>,
    /// Every request's stamps and seqs.
    pub csv: PathBuf,
}

/// Measure both shapes, one after the other, and write the per-request CSV.
pub fn measure(
    settings: &GraspLatencySettings,
    starter: &dyn StackStarter,
) -> Result<GraspLatency, BenchError> {
    let mut shapes = Vec::new();
    for shape in Shape::ALL {
        eprintln!(
            "bench: frame → first arm command, {} ({}), {} requests",
            shape.name(),
            shape.processes(),
            settings.requests
        );
        let log = settings
            .work_dir
            .join(format!("grasp-latency-{}.log", shape.slug()));
        shapes.push((shape, probe::run_shape(shape, settings, starter, &log)));
    }
    let csv = settings.work_dir.join("grasp-latency.csv");
    std::fs::write(&csv, report::csv_text(&shapes))
        .map_err(|error| BenchError::io(format!("cannot write {}", csv.display()), error))?;
    Ok(GraspLatency {
        stack: starter.describe(),
        shapes,
        csv,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(request: usize, base: u64) -> Sample {
        Sample {
            request,
            frame_seq: 10 + base,
            frame_index: 3 + base,
            capture_ns: 1_000_000_000 + base * 1_000_000_000,
            cloud_seq: 5 + base,
            cloud_frame_seq: 10 + base,
            cloud_ns: 1_030_000_000 + base * 1_000_000_000,
            set_seq: 1 + base,
            set_cloud_seq: 5 + base,
            set_ns: 1_150_000_000 + base * 1_000_000_000,
            goal_seq: 1 + base,
            goal_candidate: 0,
            plan_command_seq: 99 + base,
            plan_previous_state: Some(ExecutorState::Idle),
            plan_ns: 1_160_000_000 + base * 1_000_000_000,
            command_seq: 100 + base,
            command_state: Some(ExecutorState::Approach),
            command_ns: 1_180_000_000 + base * 1_000_000_000,
            arm_step_rad: 0.01,
        }
    }

    #[test]
    fn stages_add_up_to_the_total() {
        let s = sample(1, 0);
        assert_eq!(
            s.perception_ns() + s.synthesis_ns() + s.planning_ns(),
            s.total_ns()
        );
        assert_eq!(s.total_ns(), 180_000_000);
        assert_eq!(s.plan_ready_ns(), 10_000_000);
        assert_eq!(s.check(None), Ok(()));
        assert_eq!(sample(2, 1).check(Some(&s)), Ok(()));
    }

    #[test]
    fn mismatched_or_stale_requests_are_refused() {
        let good = sample(1, 0);
        let mut s = sample(2, 1);
        s.set_cloud_seq = 4;
        assert!(s.check(None).unwrap_err().contains("names cloud 4"));
        let mut s = sample(2, 1);
        s.goal_seq = 7;
        assert!(s.check(None).unwrap_err().contains("runs set 7"));
        let mut s = sample(2, 1);
        s.plan_previous_state = Some(ExecutorState::Approach);
        assert!(s
            .check(None)
            .unwrap_err()
            .contains("does not start a new plan"));
        let mut s = sample(2, 1);
        s.arm_step_rad = 0.0;
        assert!(s.check(None).unwrap_err().contains("first arm motion"));
        let mut s = sample(2, 1);
        s.cloud_ns = s.set_ns + 1;
        assert!(s.check(None).unwrap_err().contains("negative"));
        // The same frame again is a cached answer, not a new request.
        let mut s = sample(2, 1);
        s.frame_seq = good.frame_seq;
        s.cloud_frame_seq = good.frame_seq;
        assert!(s.check(Some(&good)).unwrap_err().contains("not fresh"));
    }

    #[test]
    fn figures_are_nearest_rank_in_ms() {
        let f = Figures::of((1..=10).map(|ms| ms * 1_000_000)).expect("not empty");
        assert_eq!((f.median_ms, f.p90_ms, f.max_ms), (5.0, 9.0, 10.0));
        assert!(Figures::of(std::iter::empty()).is_none());
    }
}
