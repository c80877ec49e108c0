//! `bdg demo`: one grasp trial across real processes. By default the learned pipeline grasps
//! from the camera: `bdg-sim`, `bdg-perception`, `bdg-inference` (or the two in one process,
//! `[launch] inference_with_perception`) and `bdg-rt`; bdg-inference publishes the GraspSet
//! and the launcher only judges. `--scripted`: the launcher sends the analytic grasp of the
//! simulator's object instead, and perception only reports what it sees. `--hands modbus`:
//! the hands go through the real protocol on loopback (`crate::modbus_hands`).

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use bdg_model::RobotModel;
use shm_schema::ports::open_node;
use shm_schema::ServiceNames;

use crate::config::{check_scene, StackConfig};
use crate::modbus_hands::{HandWatch, HandsMode, ModbusHands};
use crate::outcome::Cause;
use crate::record::RecorderChild;
use crate::stack::{self, learned_model, RunDir, StackOptions};
use crate::supervisor::Supervisor;
use crate::trial::Criterion;
use crate::trial_run::{start_stack, watch, GoalSource, Outcome, TrialPorts, WatchOptions};
use crate::DemoArgs;

/// The executor's switch of that name: a stage, or a slip recovery (the hold's, the lift's).
fn switch<'a>(config: &'a mut StackConfig, name: &str) -> Result<&'a mut bool> {
    let executor = &mut config.executor;
    let stages = &mut executor.stages;
    Ok(match name {
        // Not stages but switched the same way.
        "slip_recovery" => &mut executor.slip_recovery,
        "lift_slip_recovery" => &mut executor.lift_slip_recovery,
        "approach" => &mut stages.approach,
        "hand_preshape" => &mut stages.hand_preshape,
        "squeeze" => &mut stages.squeeze,
        "finger_close" => &mut stages.finger_close,
        "lift" => &mut stages.lift,
        "hold" => &mut stages.hold,
        other => bail!(
            "unknown stage '{other}': use approach, hand_preshape, squeeze, finger_close, lift, hold, slip_recovery or lift_slip_recovery"
        ),
    })
}

/// Switch the named stages off (`--disable`, and the evaluation's ablations).
pub(crate) fn apply_disabled(config: &mut StackConfig, disabled: &[String]) -> Result<()> {
    for name in disabled {
        *switch(config, name)? = false;
    }
    Ok(())
}

/// Switch the named ones on (`--enable`, and the evaluation's variants that add something the
/// shipped configuration leaves off).
pub(crate) fn apply_enabled(config: &mut StackConfig, enabled: &[&str]) -> Result<()> {
    for name in enabled {
        *switch(config, name)? = true;
    }
    Ok(())
}

/// One trial. Exit code 0 on success, 1 on failure, 2 when the stack itself broke.
pub fn run(args: &DemoArgs) -> Result<ExitCode> {
    // Every input is checked before any process starts: a bad one is one line, exit 2.
    let (mut config, config_name) = StackConfig::load(args.config.as_deref())?;
    let enabled: Vec<&str> = args.enable.iter().map(String::as_str).collect();
    apply_enabled(&mut config, &enabled)?;
    apply_disabled(&mut config, &args.disable)?;
    if let Some(synthesis) = args.synthesis {
        config.inference.synthesis = synthesis;
    }
    if let Some(side) = args.single_hand {
        config.use_single_hand(side.side());
    }
    config.executor.validate()?;
    config.check_hands()?;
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
        learned_model(args.model.as_deref(), &config)?
    };
    if args.hands == HandsMode::Modbus && args.lock_step {
        bail!(
            "--hands modbus runs on the wall clock only: bdg-hand-bridge polls the hands at its \
             own 50 Hz, which cannot be stepped with the executor; drop --lock-step"
        );
    }
    let pid = std::process::id();
    let prefix = args
        .prefix
        .clone()
        .unwrap_or_else(|| format!("bdg-demo-{pid}"));
    let names = ServiceNames::new(&prefix).context("bad --prefix")?;

    let run_dir = RunDir::create(&format!("bdg-demo-{pid}"), &config)?;
    let modbus = match args.hands {
        HandsMode::Shm => None,
        HandsMode::Modbus => Some(ModbusHands::prepare(&config, run_dir.path())?),
    };

    let interrupted = Arc::new(AtomicBool::new(false));
    {
        let interrupted = interrupted.clone();
        ctrlc::set_handler(move || interrupted.store(true, Ordering::SeqCst))
            .context("cannot install the Ctrl-C handler")?;
    }

    // iceoryx2 formats its own warnings (e.g. "no config file, defaults used"): only errors.
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let node = open_node(&format!("bdg-launcher-{pid}"))?;
    let ports = TrialPorts::open(&node, &names, false)?;
    let hand_watch = match &modbus {
        Some(_) => Some(HandWatch::start(&names, pid)?),
        None => None,
    };

    // The recorder first: its subscribers exist before anything of the stack publishes.
    let recorder = match &args.record {
        Some(out) => Some(RecorderChild::start_for_stack(
            &prefix,
            out,
            &config,
            run_dir.path(),
            args.scene.as_deref(),
            args.urdf.as_deref(),
        )?),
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
        scripted: args.scripted,
        model: model_path.as_deref(),
        sampler: args.sampler.as_deref(),
        scene: args.scene.as_deref(),
        urdf: args.urdf.as_deref(),
        lock_step: args.lock_step,
        frames_until_goal: false,
        no_perception: args.no_perception,
        external_cloud: false,
    };
    let mut processes = stack::processes(&config, &options, &run_dir);
    if let Some(modbus) = &modbus {
        if let Some(at) = processes.iter().position(|(name, _)| *name == "bdg-sim") {
            processes[at].1.extend(modbus.sim_args());
            processes.insert(at + 1, modbus.bridge(&prefix));
        }
    }
    let mut names: Vec<&str> = processes.iter().map(|(name, _)| *name).collect();
    let last = names.pop().unwrap_or("bdg-rt");
    println!(
        "bdg demo: starting {} and {last} ({mode}, services under '{prefix}')",
        names.join(", ")
    );
    if config.launch.inference_with_perception && !args.scripted {
        println!(
            "bdg demo: perception runs inside bdg-inference ([launch] inference_with_perception)"
        );
    }
    if let Some(path) = &model_path {
        println!(
            "bdg demo: the grasp comes from bdg-inference, model {}",
            path.display()
        );
    } else if !args.scripted {
        println!(
            "bdg demo: the grasp comes from bdg-inference, synthesis {} (no DDPM)",
            config.inference.synthesis
        );
    }
    let start_timeout = Duration::from_secs_f64(args.wall_timeout_s.max(1.0));
    match &modbus {
        Some(modbus) => {
            let [left, right] = modbus.addresses();
            println!(
                "bdg demo: the hands go over Modbus TCP: bdg-sim serves them at {left} (left) \
                 and {right} (right), bdg-hand-bridge --simulated-hands drives them and \
                 publishes HandSense"
            );
            // The simulator first, listening, so the bridge's first connect succeeds.
            let (sim, rest): (Vec<_>, Vec<_>) = processes
                .iter()
                .cloned()
                .partition(|(name, _)| *name == "bdg-sim");
            for (binary, args) in &sim {
                supervisor.spawn(binary, args)?;
            }
            modbus.wait_listening(&mut supervisor, start_timeout)?;
            start_stack(&mut supervisor, &ports, &rest, start_timeout)?;
        }
        None => start_stack(&mut supervisor, &ports, &processes, start_timeout)?,
    }

    let model = match &args.urdf {
        Some(path) => RobotModel::from_urdf_path(path)?,
        None => RobotModel::own()?,
    };
    let goals = if args.scripted {
        GoalSource::Scripted {
            model: model.clone(),
            rules: config.executor.grasp_rules(),
        }
    } else {
        GoalSource::Learned
    };
    let options = WatchOptions {
        goals: &goals,
        criterion: Criterion::default(),
        wall_timeout: Duration::from_secs_f64(args.wall_timeout_s.max(1.0)),
        oracle_cloud: None,
        model,
    };
    let mut say = |line: &str| println!("bdg demo: {line}");
    let outcome = watch(&mut supervisor, &ports, options, &interrupted, &mut say).map(|end| {
        match end.outcome {
            Outcome::Success => {
                println!("bdg demo: SUCCESS — {}", end.summary);
                ExitCode::SUCCESS
            }
            Outcome::Failure(Cause::StackBroke) => {
                println!("bdg demo: FAILURE — {}", end.summary);
                ExitCode::from(2)
            }
            Outcome::Failure(cause) => {
                println!("bdg demo: FAILURE — {} [{}]", end.summary, cause.name());
                ExitCode::from(1)
            }
            Outcome::Interrupted => {
                println!("bdg demo: {}", end.summary);
                ExitCode::from(130)
            }
        }
    });
    if let Some(watch) = hand_watch {
        println!("bdg demo: {}", watch.finish()?.line());
    }
    supervisor.shutdown(Duration::from_secs(3));
    // After the stack: the recording holds everything it published.
    let recorded = recorder.map(RecorderChild::stop);
    drop(run_dir);
    recorded.transpose()?;
    outcome
}
