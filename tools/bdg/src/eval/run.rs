//! One evaluation trial through the real processes: the placement's scene (with the variant's
//! perturbation) for bdg-sim, the variant's configuration for bdg-rt, bdg-perception and
//! bdg-inference, all in lock-step; judged and classified by the same watch as `bdg demo`.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use bdg_model::RobotModel;
use bdg_sim::SimWorld;
use shm_schema::ports::open_node;
use shm_schema::ServiceNames;

use super::plan::{PlannedTrial, TrialRecord};
use crate::config::StackConfig;
use crate::record::RecorderChild;
use crate::stack::{self, RunDir, StackOptions};
use crate::supervisor::Supervisor;
use crate::trial::Criterion;
use crate::trial_run::{start_stack, watch, GoalSource, Outcome, TrialPorts, WatchOptions};

/// Spacing of the full-observation cloud's surface samples, m (thinned to the message's
/// capacity after).
const ORACLE_SPACING_M: f64 = 0.01;

/// What every trial of one evaluation shares.
pub struct TrialContext<'a> {
    /// The stack configuration before the variant's switches.
    pub config: &'a StackConfig,
    /// The learned pipeline's checkpoint.
    pub model: &'a Path,
    /// The evaluation's folder (logs/ goes inside).
    pub out: &'a Path,
    /// Keep an MCAP of each trial here: all of them, or only the failures.
    pub record: Option<(&'a Path, bool)>,
    /// Give up on a trial after this much wall time.
    pub wall_timeout: Duration,
    /// Unpin the processes (several trials at once share the cores).
    pub unpinned: bool,
    /// Render the camera through the whole trial, not only until its goal has gone out.
    pub every_frame: bool,
    /// Set by Ctrl-C.
    pub interrupted: &'a AtomicBool,
}

fn trial_name(trial: &PlannedTrial) -> String {
    format!(
        "{:05}-{}-{}-p{}-t{}",
        trial.index, trial.variant.name, trial.object.name, trial.placement_index, trial.trial
    )
}

/// Run one trial; an error means the trial could not be set up (not that it failed).
pub fn run_trial(trial: &PlannedTrial, context: &TrialContext) -> Result<TrialRecord> {
    let started = Instant::now();
    let name = trial_name(trial);
    let mut config = context.config.clone();
    trial.variant.apply_to_config(&mut config, trial.seed)?;
    if context.unpinned {
        let launch = &mut config.launch;
        launch.sim_core = None;
        launch.camera_core = None;
        launch.rt_core = None;
        launch.perception_core = None;
        launch.inference_core = None;
    }
    let mut scene = trial.object.scene(&trial.placement);
    trial.variant.apply_to_scene(&mut scene, trial.seed)?;

    let pid = std::process::id();
    let prefix = format!("bdg-eval-{pid}-{}", trial.index);
    let names = ServiceNames::new(&prefix)?;
    let run_dir = RunDir::create(&prefix, &config)?;
    let scene_path = run_dir.path().join("scene.toml");
    let scene_toml = toml::to_string(&scene).context("scene as TOML")?;
    std::fs::write(&scene_path, &scene_toml)
        .with_context(|| format!("cannot write {}", scene_path.display()))?;
    let oracle = if trial.variant.full_observation {
        let world = SimWorld::new(scene.clone())?;
        Some(world.object_surface_points_in_torso(ORACLE_SPACING_M))
    } else {
        None
    };

    let logs = context.out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    let log_path = logs.join(format!("{name}.log"));
    let mut log =
        File::create(&log_path).with_context(|| format!("cannot create {}", log_path.display()))?;
    writeln!(log, "# {name}: seed {}; scene:\n{scene_toml}", trial.seed)?;

    let node = open_node(&format!("bdg-eval-{pid}-{}", trial.index))?;
    let ports = TrialPorts::open(&node, &names, oracle.is_some())?;
    let recording: Option<PathBuf> = context
        .record
        .map(|(dir, _)| dir.join(format!("{name}.mcap")));
    let recorder = match &recording {
        Some(out) => Some(RecorderChild::start_for_stack(
            &prefix,
            out,
            &config,
            run_dir.path(),
            Some(&scene_path),
            None,
        )?),
        None => None,
    };

    let model = trial.variant.model(context.model);
    let options = StackOptions {
        prefix: &prefix,
        scripted: false,
        // The baselines without DDPM load no checkpoint.
        model: config
            .inference
            .synthesis
            .needs_model()
            .then_some(model.as_path()),
        sampler: None,
        scene: Some(&scene_path),
        urdf: None,
        lock_step: true,
        // The goal is the first grasp set (`watch`); a recording keeps every frame.
        frames_until_goal: !context.every_frame && context.record.is_none(),
        no_perception: false,
        external_cloud: oracle.is_some(),
    };
    let mut supervisor = Supervisor::logging_to(log.try_clone().context("cannot share the log")?);
    let processes = stack::processes(&config, &options, &run_dir);
    start_stack(&mut supervisor, &ports, &processes, context.wall_timeout)?;
    let watch_options = WatchOptions {
        goals: &GoalSource::Learned,
        criterion: Criterion::default(),
        wall_timeout: context.wall_timeout,
        oracle_cloud: oracle.as_deref(),
        model: RobotModel::own()?,
    };
    let mut lines = Vec::new();
    let mut say = |line: &str| lines.push(line.to_string());
    let end = watch(
        &mut supervisor,
        &ports,
        watch_options,
        context.interrupted,
        &mut say,
    );
    supervisor.shutdown(Duration::from_secs(3));
    let recorded = recorder.map(RecorderChild::stop).transpose();
    for line in &lines {
        writeln!(log, "bdg eval: {line}")?;
    }
    let end = end?;
    let success = end.outcome == Outcome::Success;
    let cause = match end.outcome {
        Outcome::Failure(cause) => Some(cause),
        Outcome::Success | Outcome::Interrupted => None,
    };
    writeln!(
        log,
        "bdg eval: {} — {}",
        match &end.outcome {
            Outcome::Success => "SUCCESS".to_string(),
            Outcome::Failure(cause) => format!("FAILURE [{}]", cause.name()),
            Outcome::Interrupted => "INTERRUPTED".to_string(),
        },
        end.summary
    )?;
    if end.outcome == Outcome::Interrupted {
        anyhow::bail!("interrupted");
    }
    let keep_all = context.record.is_some_and(|(_, all)| all);
    let recording = match (recording, recorded) {
        (Some(path), Ok(_)) if success && !keep_all => {
            let _ = std::fs::remove_file(&path);
            None
        }
        (Some(path), Ok(_)) => Some(path.display().to_string()),
        (Some(path), Err(error)) => {
            writeln!(log, "bdg eval: recording {}: {error:#}", path.display())?;
            Some(path.display().to_string())
        }
        (None, _) => None,
    };
    drop(run_dir);
    Ok(TrialRecord {
        success,
        cause,
        summary: end.summary,
        max_lift_m: end.verdict.max_lift_m,
        hold_s: end.verdict.hold_s,
        elapsed_s: end.verdict.elapsed_s,
        max_drift_m: end.verdict.max_drift_m,
        max_rotation_deg: end.verdict.max_rotation_deg,
        wall_s: started.elapsed().as_secs_f64(),
        recording,
        ..TrialRecord::of(trial)
    })
}
