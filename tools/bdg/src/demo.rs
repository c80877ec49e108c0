//! `bdg demo`: one grasp trial across real processes. By default the learned pipeline grasps
//! from the camera: `bdg-sim`, `bdg-perception`, `bdg-inference` (or the two in one process,
//! `[launch] inference_with_perception`) and `bdg-rt`; bdg-inference publishes the GraspSet
//! and the launcher only judges. `--scripted`: the launcher sends the analytic grasp of the
//! simulator's object instead, and perception only reports what it sees.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use bdg_model::RobotModel;
use shm_schema::ports::{open_node, Publisher, Subscriber};
use shm_schema::{
    grasp_flags, source, CloudStatus, ExecutorState, ExecutorStatus, GraspSet, Header, ObjectCloud,
    ObjectTruth, ServiceNames, Zeroable,
};

use crate::config::{check_scene, StackConfig};
use crate::record::RecorderChild;
use crate::stack::{self, checked_model, RunDir, StackOptions};
use crate::supervisor::Supervisor;
use crate::trial::{Criterion, Judge};
use crate::DemoArgs;

fn apply_disabled(config: &mut StackConfig, disabled: &[String]) -> Result<()> {
    let executor = &mut config.executor;
    let stages = &mut executor.stages;
    for name in disabled {
        let switch = match name.as_str() {
            // Not a stage but switched the same way: the hold without its slip recovery.
            "slip_recovery" => &mut executor.slip_recovery,
            "approach" => &mut stages.approach,
            "hand_preshape" => &mut stages.hand_preshape,
            "squeeze" => &mut stages.squeeze,
            "finger_close" => &mut stages.finger_close,
            "lift" => &mut stages.lift,
            "hold" => &mut stages.hold,
            other => bail!(
                "unknown stage '{other}': use approach, hand_preshape, squeeze, finger_close, lift, hold or slip_recovery"
            ),
        };
        *switch = false;
    }
    Ok(())
}

/// One trial. Exit code 0 on success, 1 on failure, 2 when the stack itself broke.
pub fn run(args: &DemoArgs) -> Result<ExitCode> {
    // Every input is checked before any process starts: a bad one is one line, exit 2.
    let (mut config, config_name) = StackConfig::load(args.config.as_deref())?;
    apply_disabled(&mut config, &args.disable)?;
    config.executor.validate()?;
    if let Some(scene) = &args.scene {
        check_scene(scene)?;
    }
    let model_path = if args.scripted {
        if args.model.is_some() || args.sampler.is_some() {
            bail!("--model and --sampler choose the learned pipeline's model: drop --scripted");
        }
        None
    } else {
        if args.no_perception {
            bail!("--no-perception needs --scripted: the learned pipeline grasps from the camera");
        }
        if let Some(sampler) = &args.sampler {
            sampler
                .parse::<bdg_inference::Sampler>()
                .context("bad --sampler")?;
        }
        Some(checked_model(args.model.as_deref(), &config)?)
    };
    let pid = std::process::id();
    let prefix = args
        .prefix
        .clone()
        .unwrap_or_else(|| format!("bdg-demo-{pid}"));
    let names = ServiceNames::new(&prefix).context("bad --prefix")?;

    let run_dir = RunDir::create(&format!("bdg-demo-{pid}"), &config)?;

    let interrupted = Arc::new(AtomicBool::new(false));
    {
        let interrupted = interrupted.clone();
        ctrlc::set_handler(move || interrupted.store(true, Ordering::SeqCst))
            .context("cannot install the Ctrl-C handler")?;
    }

    // iceoryx2 formats its own warnings (e.g. "no config file, defaults used"): only errors.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let node = open_node(&format!("bdg-launcher-{pid}"))?;
    let status_sub = Subscriber::<ExecutorStatus>::for_topic(&node, &names)?;
    let truth_sub = Subscriber::<ObjectTruth>::for_topic(&node, &names)?;
    let grasp_pub = Publisher::<GraspSet>::for_topic(&node, &names)?;
    let grasp_sub = Subscriber::<GraspSet>::for_topic(&node, &names)?;
    let cloud_sub = Subscriber::<ObjectCloud>::for_topic(&node, &names)?;

    // The recorder first: its subscribers exist before anything of the stack publishes.
    let recorder = match &args.record {
        Some(out) => {
            let stack_config = run_dir.path().join("stack.toml");
            std::fs::write(&stack_config, config.stack_toml()?)
                .with_context(|| format!("cannot write {}", stack_config.display()))?;
            Some(RecorderChild::start(
                &prefix,
                out,
                config.launch.record_core.unwrap_or(0),
                Some(&stack_config),
                args.scene.as_deref(),
                args.urdf.as_deref(),
            )?)
        }
        None => None,
    };

    let mut supervisor = Supervisor::default();
    let mode = if args.lock_step {
        "lock-step"
    } else {
        "real time"
    };
    println!("bdg demo: configuration: {config_name}");
    let options = StackOptions {
        prefix: &prefix,
        model: model_path.as_deref(),
        sampler: args.sampler.as_deref(),
        scene: args.scene.as_deref(),
        urdf: args.urdf.as_deref(),
        lock_step: args.lock_step,
        no_perception: args.no_perception,
    };
    let processes = stack::processes(&config, &options, &run_dir);
    let mut names: Vec<&str> = processes.iter().map(|(name, _)| *name).collect();
    let last = names.pop().unwrap_or("bdg-rt");
    println!(
        "bdg demo: starting {} and {last} ({mode}, services under '{prefix}')",
        names.join(", ")
    );
    if config.launch.inference_with_perception && model_path.is_some() {
        println!(
            "bdg demo: perception runs inside bdg-inference ([launch] inference_with_perception)"
        );
    }
    if let Some(path) = &model_path {
        println!(
            "bdg demo: the grasp comes from bdg-inference, model {}",
            path.display()
        );
    }
    for (binary, binary_args) in &processes {
        supervisor.spawn(binary, binary_args)?;
    }

    let model = match &args.urdf {
        Some(path) => RobotModel::from_urdf_path(path)?,
        None => RobotModel::own()?,
    };
    let ports = LauncherPorts {
        status: status_sub,
        truth: truth_sub,
        cloud: cloud_sub,
        grasp: grasp_pub,
        grasp_sets: grasp_sub,
    };
    let goals = if args.scripted {
        GoalSource::Scripted {
            model,
            rules: config.executor.grasp_rules(),
        }
    } else {
        GoalSource::Learned
    };
    let outcome = supervise(&mut supervisor, &ports, &goals, args, &interrupted);
    supervisor.shutdown(Duration::from_secs(3));
    // After the stack: the recording holds everything it published.
    let recorded = recorder.map(RecorderChild::stop);
    drop(run_dir);
    recorded.transpose()?;
    outcome
}

/// What the launcher reads and sends while a trial runs.
struct LauncherPorts {
    status: Subscriber<ExecutorStatus>,
    truth: Subscriber<ObjectTruth>,
    cloud: Subscriber<ObjectCloud>,
    grasp: Publisher<GraspSet>,
    grasp_sets: Subscriber<GraspSet>,
}

/// Where the trial's goal comes from (made once per trial: its size does not matter).
#[allow(clippy::large_enum_variant)]
enum GoalSource {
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

/// One line about a grasp set from bdg-inference.
fn describe_set(set: &GraspSet) -> String {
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

fn supervise(
    supervisor: &mut Supervisor,
    ports: &LauncherPorts,
    goals: &GoalSource,
    args: &DemoArgs,
    interrupted: &AtomicBool,
) -> Result<ExitCode> {
    let (status_sub, truth_sub, cloud_sub, grasp_pub) =
        (&ports.status, &ports.truth, &ports.cloud, &ports.grasp);
    let started = Instant::now();
    let wall_timeout = Duration::from_secs_f64(args.wall_timeout_s.max(1.0));
    let mut status = ExecutorStatus::zeroed();
    let mut truth = ObjectTruth::zeroed();
    let mut have_status = false;
    let mut have_truth = false;
    let mut judge = Judge::new(Criterion::default());
    let mut goal_sent_at: Option<Instant> = None;
    let mut last_state = ExecutorState::Idle;
    let mut done_at_sim_s: Option<f64> = None;
    let mut cloud_reported = false;
    loop {
        if interrupted.load(Ordering::SeqCst) {
            println!("bdg demo: interrupted; stopping the processes");
            return Ok(ExitCode::from(130));
        }
        if let Some((name, exit)) = supervisor.exited() {
            println!("bdg demo: FAILURE — {name} exited unexpectedly ({exit})");
            return Ok(ExitCode::from(2));
        }
        if started.elapsed() > wall_timeout {
            let verdict = judge.verdict();
            let waiting = match (goals, goal_sent_at) {
                (GoalSource::Learned, None) => "; no grasp set came from bdg-inference",
                _ => "",
            };
            println!(
                "bdg demo: FAILURE — no result within {:.0} s of wall time (executor {}, lifted {:.3} m){waiting}",
                wall_timeout.as_secs_f64(),
                ExecutorState::from_u32(status.state).map_or("?", ExecutorState::name),
                verdict.max_lift_m
            );
            return Ok(ExitCode::from(1));
        }
        have_status |= status_sub.latest_into(&mut status)?;
        if !cloud_reported {
            if let Some(cloud) = cloud_sub.latest()? {
                let status = CloudStatus::from_u32(cloud.status);
                println!(
                    "bdg demo: perception sees the object: {} points from {} mask pixels of frame {} ({:?})",
                    cloud.count, cloud.mask_pixels, cloud.frame_seq, status
                );
                cloud_reported = true;
            }
        }
        // Every sample the simulator published since the last poll, not only the newest.
        let received = truth_sub.for_each_new(|sample| {
            judge.observe(sample);
            truth = *sample;
        })?;
        have_truth |= received > 0;
        let state = ExecutorState::from_u32(status.state).unwrap_or(ExecutorState::Fault);
        if state != last_state && have_status {
            println!(
                "bdg demo: executor {} → {}",
                last_state.name(),
                state.name()
            );
            if matches!(goals, GoalSource::Learned) && last_state == ExecutorState::Idle {
                println!(
                    "bdg demo: the executor runs candidate {} of grasp set {} ({} refused)",
                    status.goal_candidate, status.goal_seq, status.candidates_refused
                );
            }
            last_state = state;
        }

        if goal_sent_at.is_none() {
            let ready = have_status && have_truth && status.cycle > 0;
            match goals {
                GoalSource::Scripted { model, rules } => {
                    if ready && state == ExecutorState::Idle {
                        let target = ObjectGeometry::from_object_truth(&truth)
                            .context("the simulator reports no object to grasp")?;
                        let goal = analytic_grasp(model, &target, rules)
                            .context("no analytic grasp")?
                            .joints_rad;
                        let set = GraspSet::one_candidate(&goal, Header::now(1, source::LAUNCHER));
                        grasp_pub.publish(&set)?;
                        judge.start(&truth);
                        goal_sent_at = Some(Instant::now());
                        let c = target.centroid_in_torso;
                        println!(
                            "bdg demo: goal sent: {} object at ({:.3}, {:.3}, {:.3}) m, yaw {:.1}°, half extents {:.3} × {:.3} m",
                            target.profile.name(),
                            c.x,
                            c.y,
                            c.z,
                            target.yaw_rad.to_degrees(),
                            target.half_extent_m[0],
                            target.half_extent_m[1]
                        );
                    }
                }
                // The first set bdg-inference publishes is the trial's goal (it waits for the
                // executor in Idle itself); read only once the judge can start from the truth.
                GoalSource::Learned if ready => {
                    if let Some(set) = ports.grasp_sets.latest()? {
                        if set.header.source == source::INFERENCE {
                            if let Some(reason) = set.flagged() {
                                println!(
                                    "bdg demo: FAILURE — bdg-inference has no grasp: {}: {}",
                                    describe_set(&set),
                                    reason.describe()
                                );
                                return Ok(ExitCode::from(1));
                            }
                            judge.start(&truth);
                            goal_sent_at = Some(Instant::now());
                            println!("bdg demo: goal from bdg-inference: {}", describe_set(&set));
                        }
                    }
                }
                GoalSource::Learned => {}
            }
        } else {
            if status.rejected_goals > 0 {
                println!(
                    "bdg demo: FAILURE — executor rejected the goal: {}",
                    status.last_rejection
                );
                return Ok(ExitCode::from(1));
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
                println!("bdg demo: SUCCESS — {summary}");
                return Ok(ExitCode::SUCCESS);
            }
            if state == ExecutorState::Fault {
                println!("bdg demo: FAILURE — {summary}; fault: {}", status.fault);
                return Ok(ExitCode::from(1));
            }
            if state == ExecutorState::Failed {
                println!("bdg demo: FAILURE — {summary}; {}", status.fault);
                return Ok(ExitCode::from(1));
            }
            if state == ExecutorState::Done && done_at_sim_s.is_none() {
                done_at_sim_s = Some(truth.sim_time_s);
            }
            // Once Done, the object has a few more seconds to show it is held.
            let done_long_ago = done_at_sim_s.is_some_and(|at| truth.sim_time_s - at > 3.0);
            if judge.expired() || done_long_ago {
                println!("bdg demo: FAILURE — {summary}");
                return Ok(ExitCode::from(1));
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}
