//! Watching one grasp trial across the stack's processes until it has a result: the goal sent
//! (scripted) or taken from bdg-inference (learned), every ground-truth sample judged with the
//! palms of its instant, and the end classified by what the processes themselves reported
//! ([`Cause`]). `bdg demo` prints the lines; `bdg eval` keeps them in the trial's log.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use bdg_model::RobotModel;
use shm_schema::ports::{Publisher, Subscriber};
use shm_schema::{
    grasp_flags, source, CloudStatus, ExecutorState, ExecutorStatus, GraspSet, Header, JointState,
    ObjectCloud, ObjectTruth, ServiceNames, Zeroable,
};

use crate::outcome::{cause_of_flagged_set, cause_of_reason, cause_of_timeout, Cause};
use crate::supervisor::Supervisor;
use crate::trial::{Criterion, Judge, PalmHistory, Verdict};

/// What the launcher reads and sends while a trial runs.
pub struct TrialPorts {
    status: Subscriber<ExecutorStatus>,
    truth: Subscriber<ObjectTruth>,
    cloud: Subscriber<ObjectCloud>,
    joints: Subscriber<JointState>,
    grasp: Publisher<GraspSet>,
    grasp_sets: Subscriber<GraspSet>,
    cloud_pub: Option<Publisher<ObjectCloud>>,
}

impl TrialPorts {
    /// The ports on `node` under `names`; `publish_clouds` also opens the cloud publisher (the
    /// full-observation variant publishes the object's whole surface in perception's place).
    pub fn open(
        node: &shm_schema::ports::Node<shm_schema::ports::Ipc>,
        names: &ServiceNames,
        publish_clouds: bool,
    ) -> Result<Self> {
        Ok(TrialPorts {
            status: Subscriber::for_topic(node, names)?,
            truth: Subscriber::for_topic(node, names)?,
            cloud: Subscriber::for_topic(node, names)?,
            joints: Subscriber::for_topic(node, names)?,
            grasp: Publisher::for_topic(node, names)?,
            grasp_sets: Subscriber::for_topic(node, names)?,
            cloud_pub: if publish_clouds {
                Some(Publisher::for_topic(node, names)?)
            } else {
                None
            },
        })
    }
}

/// Start the stack's processes (`stack::processes`' list) with bdg-rt last, once the grasp
/// pipeline listens: perception's cloud publisher and bdg-inference's grasp-set publisher
/// (opened after its model is loaded and warmed up) exist. In lock-step the simulator does not
/// step before bdg-rt appears, so every run sees the first frame's cloud answered — the same
/// cloud, the same seeded samples — instead of whichever cloud was newest when a slower or
/// faster bdg-inference got ready.
pub fn start_stack(
    supervisor: &mut Supervisor,
    ports: &TrialPorts,
    processes: &[(&'static str, Vec<String>)],
    timeout: Duration,
) -> Result<()> {
    let (rt, others): (Vec<_>, Vec<_>) = processes.iter().partition(|(name, _)| *name == "bdg-rt");
    for (binary, args) in &others {
        supervisor.spawn(binary, args)?;
    }
    let own_clouds = usize::from(ports.cloud_pub.is_some());
    let perception = others
        .iter()
        .any(|(name, args)| *name == "bdg-perception" || args.iter().any(|a| a == "--perception"));
    let inference = others.iter().any(|(name, _)| *name == "bdg-inference");
    let wanted_clouds = own_clouds + usize::from(perception);
    // The launcher's own grasp-set publisher is one.
    let wanted_sets = 1 + usize::from(inference);
    let started = Instant::now();
    loop {
        if let Some((name, exit)) = supervisor.exited() {
            anyhow::bail!("{name} exited while starting ({exit})");
        }
        let clouds = ports.cloud.publisher_count();
        let sets = ports.grasp_sets.publisher_count();
        if clouds >= wanted_clouds && sets >= wanted_sets {
            break;
        }
        if started.elapsed() > timeout {
            anyhow::bail!(
                "the grasp pipeline did not come up within {:.0} s ({clouds} of {wanted_clouds} \
                 cloud publishers, {sets} of {wanted_sets} grasp-set publishers)",
                timeout.as_secs_f64()
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    for (binary, args) in &rt {
        supervisor.spawn(binary, args)?;
    }
    Ok(())
}

/// Where the trial's goal comes from.
#[allow(clippy::large_enum_variant)]
pub enum GoalSource {
    /// The launcher's analytic grasp of the object the simulator reports.
    Scripted {
        /// The robot model bdg-rt plans with.
        model: RobotModel,
        /// The executor's grasp rules.
        rules: GraspRules,
    },
    /// bdg-inference's first grasp set.
    Learned,
}

/// What a trial ended with.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Lifted and held, and the executor reports Done.
    Success,
    /// It did not: why, from the processes' reports.
    Failure(Cause),
    /// Ctrl-C.
    Interrupted,
}

/// The end of a trial.
#[derive(Clone, Debug)]
pub struct TrialEnd {
    /// Success, failure or interruption.
    pub outcome: Outcome,
    /// The judge's verdict at the end.
    pub verdict: Verdict,
    /// One line saying what happened (the demo's last line after SUCCESS/FAILURE).
    pub summary: String,
}

/// How the watch reports progress: one line at a time.
pub type Say<'a> = &'a mut dyn FnMut(&str);

/// What `watch` needs besides the ports.
pub struct WatchOptions<'a> {
    /// Goal source.
    pub goals: &'a GoalSource,
    /// The success criterion.
    pub criterion: Criterion,
    /// Give up after this much wall-clock time.
    pub wall_timeout: Duration,
    /// The object's whole surface, torso frame, published as the object cloud (full
    /// observation) until a grasp set answers it; None: perception's cloud.
    pub oracle_cloud: Option<&'a [[f32; 3]]>,
    /// Robot model for the palms' midpoint in the judge.
    pub model: RobotModel,
}

/// One line about a grasp set from bdg-inference.
pub fn describe_set(set: &GraspSet) -> String {
    let count = (set.count as usize).min(set.candidates.len());
    let candidates = &set.candidates[..count];
    let valid = candidates
        .iter()
        .filter(|c| c.flags & grasp_flags::VALID != 0)
        .count();
    let best = candidates
        .first()
        .map_or("-".to_string(), |c| format!("{:.3}", c.score));
    format!(
        "grasp set {} for cloud {}: {count} candidates, {valid} flagged valid, best score {best}",
        set.header.seq, set.cloud_seq
    )
}

/// An object cloud of `points` (at most the message's capacity, evenly thinned), `seq`.
fn oracle_cloud_message(points: &[[f32; 3]], seq: u64) -> Box<ObjectCloud> {
    let mut cloud = Box::new(ObjectCloud::zeroed());
    cloud.header = Header::now(seq, source::LAUNCHER);
    cloud.frame_seq = seq;
    cloud.status = CloudStatus::Valid as u32;
    let capacity = cloud.points_in_torso.len();
    let stride = points.len().div_ceil(capacity).max(1);
    let mut count = 0;
    for point in points.iter().step_by(stride).take(capacity) {
        cloud.points_in_torso[count] = *point;
        count += 1;
    }
    cloud.count = count as u32;
    cloud.mask_pixels = count as u32;
    cloud
}

/// Ground-truth samples kept to start the judge at a goal's own frame (lock-step answers it
/// within a state or two; the wall clock within a second).
const RECENT_TRUTHS: usize = 128;

/// Start `judge` at the truth of state `frame_state` (the frame the goal was computed from)
/// when it is still among `recent`, and judge the samples after it; else at `latest`. The
/// start is then the same state in every run, however late this loop saw the goal. Returns
/// the state it started at.
fn start_judge(
    judge: &mut Judge,
    palms: &PalmHistory,
    recent: &VecDeque<ObjectTruth>,
    frame_state: Option<u64>,
    latest: &ObjectTruth,
) -> u64 {
    let at = frame_state.and_then(|seq| recent.iter().position(|t| t.header.seq == seq));
    match at {
        Some(index) => {
            judge.start(&recent[index]);
            for sample in recent.iter().skip(index + 1) {
                judge.observe(sample, palms.at(sample.header.seq));
            }
            recent[index].header.seq
        }
        None => {
            judge.start(latest);
            latest.header.seq
        }
    }
}

/// Watch the running stack until the trial has a result.
pub fn watch(
    supervisor: &mut Supervisor,
    ports: &TrialPorts,
    options: WatchOptions,
    interrupted: &AtomicBool,
    say: Say,
) -> Result<TrialEnd> {
    let started = Instant::now();
    let mut status = ExecutorStatus::zeroed();
    let mut truth = ObjectTruth::zeroed();
    let mut first_sim_time_s: Option<f64> = None;
    let mut have_status = false;
    let mut judge = Judge::new(options.criterion);
    let mut palms = PalmHistory::new(options.model, 512);
    let mut goal_sent = false;
    let mut last_state = ExecutorState::Idle;
    let mut done_at_sim_s: Option<f64> = None;
    let mut cloud_reported = false;
    let mut valid_cloud_seen = false;
    let mut oracle_seq = 0u64;
    let mut oracle_published_at: Option<Instant> = None;
    let mut recent_truths: VecDeque<ObjectTruth> = VecDeque::with_capacity(RECENT_TRUTHS);
    // (cloud seq, state seq of its frame) of the newest clouds perception published.
    let mut cloud_frames: VecDeque<(u64, u64)> = VecDeque::with_capacity(8);
    let end = |outcome, judge: &Judge, summary: String| TrialEnd {
        outcome,
        verdict: judge.verdict(),
        summary,
    };
    loop {
        let state = ExecutorState::from_u32(status.state).unwrap_or(ExecutorState::Fault);
        if interrupted.load(Ordering::SeqCst) {
            let summary = "interrupted; stopping the processes".to_string();
            return Ok(end(Outcome::Interrupted, &judge, summary));
        }
        if let Some((name, exit)) = supervisor.exited() {
            let summary = format!("{name} exited unexpectedly ({exit})");
            let outcome = Outcome::Failure(Cause::StackBroke);
            return Ok(end(outcome, &judge, summary));
        }
        if started.elapsed() > options.wall_timeout {
            let waiting = match (options.goals, goal_sent) {
                (GoalSource::Learned, false) => "; no grasp set came from bdg-inference",
                _ => "",
            };
            let summary = format!(
                "no result within {:.0} s of wall time (executor {}, lifted {:.3} m){waiting}",
                options.wall_timeout.as_secs_f64(),
                state.name(),
                judge.verdict().max_lift_m
            );
            let cause = cause_of_timeout(
                &judge.verdict(),
                &options.criterion,
                goal_sent,
                valid_cloud_seen,
            );
            return Ok(end(Outcome::Failure(cause), &judge, summary));
        }
        have_status |= ports.status.latest_into(&mut status)?;
        if let Some(cloud) = ports.cloud.latest()? {
            let cloud_status = CloudStatus::from_u32(cloud.status);
            valid_cloud_seen |= cloud_status == Some(CloudStatus::Valid);
            // The launcher's own (oracle) clouds have no frame.
            if cloud.header.source != source::LAUNCHER {
                if cloud_frames.len() == cloud_frames.capacity() {
                    cloud_frames.pop_front();
                }
                cloud_frames.push_back((cloud.header.seq, cloud.frame_seq));
            }
            if !cloud_reported {
                say(&format!(
                    "perception sees the object: {} points from {} mask pixels of frame {} ({cloud_status:?})",
                    cloud.count, cloud.mask_pixels, cloud.frame_seq
                ));
                cloud_reported = true;
            }
        }
        ports.joints.for_each_new(|joints| palms.record(joints))?;
        // Every sample the simulator published since the last poll, not only the newest.
        let received = ports.truth.for_each_new(|sample| {
            judge.observe(sample, palms.at(sample.header.seq));
            truth = *sample;
            if recent_truths.len() == RECENT_TRUTHS {
                recent_truths.pop_front();
            }
            recent_truths.push_back(*sample);
        })?;
        if received > 0 && first_sim_time_s.is_none() {
            first_sim_time_s = Some(truth.sim_time_s);
        }
        let have_truth = first_sim_time_s.is_some();
        let state = ExecutorState::from_u32(status.state).unwrap_or(ExecutorState::Fault);
        if state != last_state && have_status {
            say(&format!(
                "executor {} → {}",
                last_state.name(),
                state.name()
            ));
            if matches!(options.goals, GoalSource::Learned) && last_state == ExecutorState::Idle {
                say(&format!(
                    "the executor runs candidate {} of grasp set {} ({} refused)",
                    status.goal_candidate, status.goal_seq, status.candidates_refused
                ));
            }
            last_state = state;
        }

        if !goal_sent {
            let ready = have_status && have_truth && status.cycle > 0;
            if let (Some(points), Some(publisher), true) =
                (options.oracle_cloud, &ports.cloud_pub, ready)
            {
                // Until bdg-inference answers: it may not have subscribed yet.
                if oracle_published_at.is_none_or(|at| at.elapsed() > Duration::from_millis(200)) {
                    oracle_seq += 1;
                    publisher.publish(&oracle_cloud_message(points, oracle_seq))?;
                    oracle_published_at = Some(Instant::now());
                    valid_cloud_seen = true;
                }
            }
            match options.goals {
                GoalSource::Scripted { model, rules } => {
                    if ready && state == ExecutorState::Idle {
                        let target = ObjectGeometry::from_object_truth(&truth)
                            .context("the simulator reports no object to grasp")?;
                        let goal = analytic_grasp(model, &target, rules)
                            .context("no analytic grasp")?
                            .joints_rad;
                        let set = GraspSet::one_candidate(&goal, Header::now(1, source::LAUNCHER));
                        ports.grasp.publish(&set)?;
                        judge.start(&truth);
                        goal_sent = true;
                        let c = target.centroid_in_torso;
                        say(&format!(
                            "goal sent: {} object at ({:.3}, {:.3}, {:.3}) m, yaw {:.1}°, half extents {:.3} × {:.3} m",
                            target.profile.name(),
                            c.x,
                            c.y,
                            c.z,
                            target.yaw_rad.to_degrees(),
                            target.half_extent_m[0],
                            target.half_extent_m[1]
                        ));
                    }
                }
                // The first set bdg-inference publishes is the trial's goal (it waits for the
                // executor in Idle itself); read only once the judge can start from the truth.
                GoalSource::Learned if ready => {
                    if let Some(set) = ports.grasp_sets.latest()? {
                        if set.header.source == source::INFERENCE {
                            if let Some(reason) = set.flagged() {
                                let summary = format!(
                                    "bdg-inference has no grasp: {}: {}",
                                    describe_set(&set),
                                    reason.describe()
                                );
                                let outcome = Outcome::Failure(cause_of_flagged_set(reason));
                                return Ok(end(outcome, &judge, summary));
                            }
                            let frame_state = cloud_frames
                                .iter()
                                .find(|(cloud, _)| *cloud == set.cloud_seq)
                                .map(|(_, frame)| *frame);
                            let started_at = start_judge(
                                &mut judge,
                                &palms,
                                &recent_truths,
                                frame_state,
                                &truth,
                            );
                            goal_sent = true;
                            // Seen at: how many periods the synthesis took of the simulator's
                            // pace (in lock-step the world waits for it: one or two).
                            say(&format!(
                                "goal from bdg-inference at state {} (judged from state {started_at}): {}",
                                truth.header.seq,
                                describe_set(&set)
                            ));
                        }
                    }
                }
                GoalSource::Learned => {}
            }
        } else {
            if status.rejected_goals > 0 {
                let summary = format!("executor rejected the goal: {}", status.last_rejection);
                let cause = if status.candidates_refused > 0 {
                    Cause::PlanningRefused
                } else {
                    cause_of_reason(&status.last_rejection).unwrap_or(Cause::PlanningRefused)
                };
                return Ok(end(Outcome::Failure(cause), &judge, summary));
            }
            let verdict = judge.verdict();
            let missed = if verdict.missed_samples > 0 {
                format!(
                    " ({} of {} truth samples missed)",
                    verdict.missed_samples,
                    verdict.samples + verdict.missed_samples
                )
            } else {
                String::new()
            };
            let summary = format!(
                "object lifted {:.3} m, held {:.2} s, {:.1} s after the goal (sim time){missed}; \
                 executor {}, {} deadline misses, worst lateness {:.2} ms",
                verdict.max_lift_m,
                verdict.hold_s,
                verdict.elapsed_s,
                state.name(),
                status.deadline_misses,
                status.worst_lateness_ns as f64 / 1e6
            );
            if verdict.success && state == ExecutorState::Done {
                return Ok(end(Outcome::Success, &judge, summary));
            }
            if matches!(state, ExecutorState::Fault | ExecutorState::Failed) {
                let summary = if state == ExecutorState::Fault {
                    format!("{summary}; fault: {}", status.fault)
                } else {
                    format!("{summary}; {}", status.fault)
                };
                let cause = cause_of_reason(&status.fault)
                    .map(|cause| cause.refined_by(&verdict, &options.criterion))
                    .unwrap_or(Cause::ExecutorFault);
                return Ok(end(Outcome::Failure(cause), &judge, summary));
            }
            if state == ExecutorState::Done && done_at_sim_s.is_none() {
                done_at_sim_s = Some(truth.sim_time_s);
            }
            // Once Done, the object has a few more seconds to show it is held.
            let done_long_ago = done_at_sim_s.is_some_and(|at| truth.sim_time_s - at > 3.0);
            if judge.expired() || done_long_ago {
                let cause = cause_of_timeout(&verdict, &options.criterion, true, valid_cloud_seen);
                return Ok(end(Outcome::Failure(cause), &judge, summary));
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}
