//! `bdg show`: one screen about a recording — what it holds, what the recorder lost, the
//! executor's states with their times, the trial's result judged from the ground truth with the
//! launcher's own rule (`trial::Judge`) — and, with `--png`, a strip of camera frames and a plot
//! of palm distance, finger forces and object height over time.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use bdg_model::{arm_q, RobotModel};
use bdg_record::reader::{decode_all, Recording};
use bdg_record::recorder::metadata;
use bdg_record::replay::{recorded_config, recorded_model};
use bdg_record::stats::loss_rows;
use bdg_record::{json, topics};
use shm_schema::{ExecutorState, ExecutorStatus, Side};

use crate::show_png;
use crate::trial::{Criterion, Judge, PalmHistory};

/// Options of `bdg show`.
#[derive(clap::Args, Debug, Clone)]
pub struct ShowArgs {
    /// The recording.
    pub file: PathBuf,
    /// Also write `frames.png` (camera frames) and `trial.png` (palms, forces, object height)
    /// into this folder.
    #[arg(long, value_name = "DIR")]
    pub png: Option<PathBuf>,
}

/// A state the executor entered, and when.
#[derive(Debug, Clone)]
pub struct StateSpan {
    /// Executor time it was entered at, s ((cycle − 1) × period).
    pub t_s: f64,
    /// The executor cycle it was entered in.
    pub cycle: u64,
    /// The state.
    pub state: ExecutorState,
    /// Why, for Fault and Failed.
    pub reason: Option<String>,
}

/// Time series for the plot, in executor time (s).
#[derive(Debug, Clone, Default)]
pub struct Series {
    /// (t, distance between the palms from FK of the measured joints, m).
    pub palm_distance_m: Vec<(f64, f64)>,
    /// (t, largest force on a closing digit of each hand, N).
    pub finger_force_n: [Vec<(f64, f64)>; 2],
    /// (t, object height over where it started, m).
    pub lift_m: Vec<(f64, f64)>,
    /// State changes.
    pub states: Vec<StateSpan>,
    /// The finger stage's force threshold, N.
    pub contact_force_n: f64,
    /// The success criterion's lift, m.
    pub criterion_lift_m: f64,
}

/// Executor time of a stamp: (cycle − 1) × period of the newest cycle whose status was stamped
/// at or before it, so lock-step and wall-clock recordings share one time axis (in lock-step
/// the log time runs faster than the robot's).
struct Clock {
    stamps_ns: Vec<u64>,
    period_s: f64,
}

impl Clock {
    fn new(statuses: &[ExecutorStatus], period_s: f64) -> Self {
        Clock {
            stamps_ns: statuses.iter().map(|s| s.header.stamp_ns).collect(),
            period_s,
        }
    }

    /// Seconds of executor time at `stamp_ns` (0 before the first cycle).
    fn at(&self, stamp_ns: u64) -> f64 {
        let cycles = self.stamps_ns.partition_point(|&s| s <= stamp_ns);
        cycles.saturating_sub(1) as f64 * self.period_s
    }
}

fn state_spans(statuses: &[ExecutorStatus], period_s: f64) -> Vec<StateSpan> {
    let mut spans: Vec<StateSpan> = Vec::new();
    for status in statuses {
        let state = ExecutorState::from_u32(status.state).unwrap_or(ExecutorState::Fault);
        if spans.last().is_none_or(|span| span.state != state) {
            let reason = matches!(state, ExecutorState::Fault | ExecutorState::Failed)
                .then(|| status.fault.to_string());
            spans.push(StateSpan {
                t_s: status.cycle.saturating_sub(1) as f64 * period_s,
                cycle: status.cycle,
                state,
                reason,
            });
        }
    }
    spans
}

fn seconds(stamp_ns: u64, t0: u64) -> f64 {
    (stamp_ns as f64 - t0 as f64) / 1e9
}

/// Print the summary; write the PNGs when asked.
pub fn run(args: &ShowArgs) -> Result<ExitCode> {
    let recording = Recording::open_ours(&args.file)?;
    let path = recording.path().to_string();
    let mut wanted = vec![
        topics::EXECUTOR_STATUS,
        topics::OBJECT_TRUTH,
        topics::GRASP_SET,
        topics::JOINT_STATE,
        topics::HAND_SENSE,
        topics::RECORDER,
    ];
    if args.png.is_some() {
        wanted.push(topics::CAMERA_RGB);
    }
    let raw = recording.collect(&wanted)?;
    let mut statuses = decode_all(
        &path,
        topics::EXECUTOR_STATUS,
        &raw,
        json::decode_executor_status,
    )?;
    statuses.sort_by_key(|s| s.header.stamp_ns);
    let mut truths = decode_all(&path, topics::OBJECT_TRUTH, &raw, json::decode_object_truth)?;
    truths.sort_by_key(|t| t.header.stamp_ns);
    let goals = decode_all(&path, topics::GRASP_SET, &raw, json::decode_grasp_set)?;
    let mut joint_states = decode_all(&path, topics::JOINT_STATE, &raw, json::decode_joint_state)?;
    joint_states.sort_by_key(|j| j.header.seq);
    let mut palms = PalmHistory::new(bdg_model::RobotModel::own()?, joint_states.len());
    for joints in &joint_states {
        palms.record(joints);
    }

    let info = recording.metadata(metadata::RECORDING);
    let field = |key: &str| {
        info.and_then(|map| map.get(key))
            .map_or("-".to_string(), |value| value.clone())
    };
    let bytes = std::fs::metadata(&args.file).map(|m| m.len()).unwrap_or(0);
    println!(
        "{path}: {:.1} MB, bdg-record {} (git {}), prefix '{}'",
        bytes as f64 / 1e6,
        field("version"),
        field("git_revision").chars().take(12).collect::<String>(),
        field("prefix")
    );
    let (start, end) = recording.time_range().unwrap_or((0, 0));
    let lock_step = statuses.iter().all(|s| s.lock_step == 1) && !statuses.is_empty();
    println!(
        "duration {:.2} s of log time, {} executor cycles ({}); scene {}, config {}, urdf {}, seed {}",
        seconds(end, start),
        statuses.last().map_or(0, |s| s.cycle),
        if statuses.is_empty() {
            "no executor"
        } else if lock_step {
            "lock-step"
        } else {
            "wall clock"
        },
        field("scene_path"),
        field("config_path"),
        field("urdf"),
        field("seed"),
    );

    println!("channels:");
    let counts = recording.message_counts();
    let mut channels: Vec<_> = recording.summary().channels.values().collect();
    channels.sort_by_key(|c| {
        topics::CHANNELS
            .iter()
            .position(|spec| spec.topic == c.topic)
            .unwrap_or(usize::MAX)
    });
    for channel in channels {
        let schema = channel.schema.as_ref().map_or("-", |s| s.name.as_str());
        println!(
            "  {:<34} {:<28} {:<9} {:>7}",
            channel.topic,
            schema,
            channel.message_encoding,
            counts.get(&channel.topic).copied().unwrap_or(0)
        );
    }

    let (stats, source) = match recording.final_stats() {
        Some(stats) => (Some(stats), "final counts of a clean close".to_string()),
        None => {
            let last = raw
                .get(topics::RECORDER)
                .and_then(|list| list.last())
                .and_then(|m| serde_json::from_slice::<serde_json::Value>(&m.data).ok());
            let when = last
                .as_ref()
                .and_then(|s| s["elapsed_s"].as_f64())
                .map_or("?".to_string(), |t| format!("{t:.1}"));
            (
                last,
                format!(
                    "the recorder did not close cleanly: counts of its last once-a-second \
                     report, {when} s in"
                ),
            )
        }
    };
    match stats.as_ref().and_then(loss_rows) {
        Some(rows) => {
            let lossy: Vec<_> = rows.iter().filter(|r| r.lost + r.dropped > 0).collect();
            if lossy.is_empty() {
                println!("lost: none ({source})");
            } else {
                println!("lost ({source}):");
                for row in lossy {
                    println!(
                        "  {:<34} {} lost (seq gaps), {} dropped (writer behind) of {} received",
                        row.topic, row.lost, row.dropped, row.received
                    );
                }
            }
        }
        None => println!("lost: unknown (no recorder counts in the file)"),
    }

    let config = recorded_config(&recording).ok().flatten();
    let period_s = config.map_or(0.02, |c| c.period_s);
    let clock = Clock::new(&statuses, period_s);
    let spans = state_spans(&statuses, period_s);
    if spans.is_empty() {
        println!("executor: no status recorded");
    } else {
        println!("executor (time = (cycle - 1) x {:.0} ms):", period_s * 1e3);
        for span in &spans {
            match &span.reason {
                Some(reason) => println!(
                    "  {:>7.2} s  cycle {:>5}  {} — {reason}",
                    span.t_s,
                    span.cycle,
                    span.state.name()
                ),
                None => println!(
                    "  {:>7.2} s  cycle {:>5}  {}",
                    span.t_s,
                    span.cycle,
                    span.state.name()
                ),
            }
        }
    }

    let criterion = Criterion::default();
    match goals.iter().map(|g| g.header.stamp_ns).min() {
        Some(goal_ns) if !truths.is_empty() => {
            let start_at = truths
                .partition_point(|t| t.header.stamp_ns <= goal_ns)
                .saturating_sub(1);
            let mut judge = Judge::new(criterion);
            judge.start(&truths[start_at]);
            for truth in &truths[start_at + 1..] {
                judge.observe(truth, palms.at(truth.header.seq));
            }
            let verdict = judge.verdict();
            println!(
                "trial: {} — object lifted {:.3} m, held {:.2} s, {:.1} s after the goal (sim \
                 time); criterion: ≥ {:.2} m for {:.1} s within {:.0} s",
                if verdict.success {
                    "SUCCESS"
                } else {
                    "FAILURE"
                },
                verdict.max_lift_m,
                verdict.hold_s,
                verdict.elapsed_s,
                criterion.lift_m,
                criterion.hold_s,
                criterion.deadline_s
            );
        }
        Some(_) => println!("trial: no ground truth recorded: cannot judge"),
        None => println!("trial: no goal in the recording"),
    }

    if let Some(dir) = &args.png {
        let model = recorded_model(&recording)?;
        let contact_force_n = recorded_config(&recording).ok().flatten().map_or(
            bdg_rt::executor::ExecutorConfig::default().contact_force_n,
            |c| c.contact_force_n,
        );
        let states = decode_all(&path, topics::JOINT_STATE, &raw, json::decode_joint_state)?;
        let senses = decode_all(&path, topics::HAND_SENSE, &raw, json::decode_hand_sense)?;
        let mut series = Series {
            states: spans,
            contact_force_n,
            criterion_lift_m: criterion.lift_m,
            ..Series::default()
        };
        for state in &states {
            series.palm_distance_m.push((
                clock.at(state.header.stamp_ns),
                palm_distance_m(&model, &state.position_rad),
            ));
        }
        for sense in &senses {
            for hand in 0..2 {
                let force = sense.force_n[hand][..5]
                    .iter()
                    .copied()
                    .fold(f64::NEG_INFINITY, f64::max);
                series.finger_force_n[hand].push((clock.at(sense.header.stamp_ns), force));
            }
        }
        for truth in &truths {
            let lift = truth.object_in_torso.translation_m[2]
                - truth.initial_object_in_torso.translation_m[2];
            series.lift_m.push((clock.at(truth.header.stamp_ns), lift));
        }
        let frames = raw
            .get(topics::CAMERA_RGB)
            .map(Vec::as_slice)
            .unwrap_or(&[]);
        let frame_times: Vec<f64> = frames.iter().map(|f| clock.at(f.log_time)).collect();
        let written = show_png::write(dir, &path, &series, frames, &frame_times)?;
        for file in written {
            println!("wrote {}", file.display());
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// Distance between the two palm frames, m.
fn palm_distance_m(model: &RobotModel, q: &[f64; shm_schema::DOF]) -> f64 {
    let [left, right] = Side::BOTH.map(|side| {
        model
            .arm(side)
            .palm_pose(&arm_q(side, q))
            .translation
            .vector
    });
    (left - right).norm()
}
