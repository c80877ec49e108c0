//! The processes of the stack on the robot, built once from the configuration: `bdg up` starts
//! exactly these, and `bdg up --print-systemd` writes a unit for each of them.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::config::{CameraChoice, StackConfig};
use crate::stack::{self, RunDir, StackOptions};

/// How the stack treats a process that exits.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The executor and the bridges: the robot's motion depends on them, so one that exits
    /// stops the stack (the bridges release the arms and hold the hands on their own) and a
    /// person looks before anything starts again.
    Critical,
    /// Camera, perception and inference: soft real time, may crash without harm; started again.
    Restartable,
}

/// One process of the stack.
#[derive(Clone, Debug, PartialEq)]
pub struct Planned {
    /// The binary, a file next to `bdg`.
    pub binary: &'static str,
    /// Its arguments.
    pub args: Vec<String>,
    /// The core the launcher pins it to (None: the process pins itself from `args`, or runs
    /// wherever the scheduler puts it).
    pub pin_to: Option<usize>,
    /// The core it ends up on, whoever pins it (for systemd's CPUAffinity).
    pub core: Option<usize>,
    /// What its exit means.
    pub role: Role,
}

/// The per-process configuration files a launch hands out.
pub struct ConfigFiles {
    /// bdg-rt's (`[rt]`, `[executor]`).
    pub rt: PathBuf,
    /// bdg-perception's.
    pub perception: PathBuf,
    /// bdg-inference's.
    pub inference: PathBuf,
    /// The bridges' and bdg-camera's (`[hand_bridge]`, `[arm_bridge]`, `[camera]`).
    pub bridges: PathBuf,
}

impl ConfigFiles {
    /// The files of a run directory.
    pub fn of(run_dir: &RunDir) -> Self {
        ConfigFiles {
            rt: run_dir.rt_path().to_path_buf(),
            perception: run_dir.perception_path().to_path_buf(),
            inference: run_dir.inference_path().to_path_buf(),
            bridges: run_dir.path().join(BRIDGES_TOML),
        }
    }

    /// The same names in `dir` (where systemd's units expect them once installed).
    pub fn in_dir(dir: &Path) -> Self {
        ConfigFiles {
            rt: dir.join("rt.toml"),
            perception: dir.join("perception.toml"),
            inference: dir.join("inference.toml"),
            bridges: dir.join(BRIDGES_TOML),
        }
    }
}

/// File name of the bridges' and the camera's configuration.
pub const BRIDGES_TOML: &str = "bridges.toml";

/// The TOML handed to the bridges and bdg-camera: their three tables, as in the stack's file.
pub fn bridges_toml(config: &StackConfig) -> Result<String> {
    let mut table = toml::Table::new();
    for (name, value) in [
        ("hand_bridge", &config.hand_bridge),
        ("arm_bridge", &config.arm_bridge),
        ("camera", &config.camera),
    ] {
        table.insert(name.into(), toml::Value::Table(value.clone()));
    }
    toml::to_string(&table).context("cannot write the bridges' config")
}

/// What varies beyond the configuration.
pub struct PlanOptions<'a> {
    /// Service prefix of every process.
    pub prefix: &'a str,
    /// The checkpoint bdg-inference loads (None: the analytic synthesis, no model).
    pub model: Option<&'a Path>,
    /// Vendor URDF for bdg-rt and the ranking (None: the project's model).
    pub urdf: Option<&'a Path>,
    /// Pass `--i-know-the-robot-is-live` to the bridges.
    pub robot_is_live: bool,
}

/// Every process in start order: the bridges and the camera (the robot-side streams), then
/// bdg-rt, then perception and inference.
pub fn processes(
    config: &StackConfig,
    options: &PlanOptions,
    files: &ConfigFiles,
    run_dir: &RunDir,
) -> Vec<Planned> {
    let launch = &config.launch;
    let up = &config.up;
    let common = |config_file: &Path| {
        vec![
            "--prefix".to_string(),
            options.prefix.to_string(),
            "--config".to_string(),
            config_file.display().to_string(),
        ]
    };
    let bridge = |binary: &'static str, core: Option<usize>| {
        let mut args = common(&files.bridges);
        if options.robot_is_live {
            args.push("--i-know-the-robot-is-live".to_string());
        }
        Planned {
            binary,
            args,
            pin_to: core,
            core,
            role: Role::Critical,
        }
    };
    let mut all = vec![
        bridge("bdg-hand-bridge", launch.hand_bridge_core),
        bridge("bdg-arm-bridge", launch.arm_bridge_core),
    ];
    let mut camera = common(&files.bridges);
    match (up.camera, &up.camera_replay) {
        (CameraChoice::Replay, Some(file)) => {
            camera.extend(["--from".to_string(), file.display().to_string()]);
            camera.push("--loop".to_string());
        }
        _ => camera.push("--realsense".to_string()),
    }
    all.push(Planned {
        binary: "bdg-camera",
        args: camera,
        pin_to: launch.camera_source_core,
        core: launch.camera_source_core,
        role: Role::Restartable,
    });
    let mut rt = common(&files.rt);
    if let Some(core) = launch.rt_core {
        rt.extend(["--core".to_string(), core.to_string()]);
    }
    if let Some(urdf) = options.urdf {
        rt.extend(["--urdf".to_string(), urdf.display().to_string()]);
    }
    all.push(Planned {
        binary: "bdg-rt",
        args: rt,
        pin_to: None,
        core: launch.rt_core,
        role: Role::Critical,
    });
    let pipeline_options = StackOptions {
        prefix: options.prefix,
        scripted: false,
        model: options.model,
        sampler: None,
        scene: None,
        urdf: options.urdf,
        lock_step: false,
        frames_until_goal: false,
        no_perception: false,
        external_cloud: false,
    };
    for (binary, mut args) in stack::pipeline(config, &pipeline_options, run_dir) {
        // The pipeline's arguments name the run directory's files; systemd's name the
        // installed ones.
        for arg in &mut args {
            if Path::new(arg.as_str()) == run_dir.perception_path() {
                *arg = files.perception.display().to_string();
            } else if Path::new(arg.as_str()) == run_dir.inference_path() {
                *arg = files.inference.display().to_string();
            }
        }
        let core = if binary == "bdg-perception" {
            launch.perception_core
        } else {
            launch.inference_core
        };
        all.push(Planned {
            binary,
            args,
            pin_to: None,
            core,
            role: Role::Restartable,
        });
    }
    all
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot_config() -> StackConfig {
        StackConfig::parse_named(
            include_str!("../../../../config/robot.toml"),
            "config/robot.toml",
        )
        .expect("config/robot.toml is valid")
    }

    #[test]
    fn the_robot_stack_starts_the_robot_side_streams_before_the_executor_and_pins_each() {
        let config = robot_config();
        let run_dir = RunDir::create(&format!("bdg-up-plan-test-{}", std::process::id()), &config)
            .expect("run dir");
        let files = ConfigFiles::of(&run_dir);
        let options = PlanOptions {
            prefix: "bdg",
            model: Some(Path::new("/opt/bdg/models/cpu.safetensors")),
            urdf: None,
            robot_is_live: false,
        };
        let planned = processes(&config, &options, &files, &run_dir);
        let names: Vec<&str> = planned.iter().map(|p| p.binary).collect();
        assert_eq!(
            names,
            [
                "bdg-hand-bridge",
                "bdg-arm-bridge",
                "bdg-camera",
                "bdg-rt",
                "bdg-perception",
                "bdg-inference"
            ]
        );
        let by_name = |name: &str| planned.iter().find(|p| p.binary == name).expect(name);
        let rt = by_name("bdg-rt");
        assert_eq!(rt.role, Role::Critical);
        assert_eq!(rt.core, config.launch.rt_core);
        assert!(rt.args.windows(2).any(|w| w[0] == "--core"));
        assert_eq!(rt.pin_to, None, "bdg-rt pins itself");
        for bridge in ["bdg-hand-bridge", "bdg-arm-bridge"] {
            let planned = by_name(bridge);
            assert_eq!(planned.role, Role::Critical);
            assert!(
                planned.pin_to.is_some(),
                "{bridge} is pinned by the launcher"
            );
            assert!(
                !planned.args.iter().any(|a| a.contains("robot-is-live")),
                "the live flag only when asked for"
            );
        }
        for soft in ["bdg-camera", "bdg-perception", "bdg-inference"] {
            assert_eq!(by_name(soft).role, Role::Restartable, "{soft}");
        }
        assert!(by_name("bdg-camera")
            .args
            .contains(&"--realsense".to_string()));
        // No process may share bdg-rt's core.
        for other in planned.iter().filter(|p| p.binary != "bdg-rt") {
            assert_ne!(other.core, rt.core, "{} on bdg-rt's core", other.binary);
        }
        let live = PlanOptions {
            robot_is_live: true,
            ..options
        };
        let planned = processes(&config, &live, &files, &run_dir);
        assert!(planned
            .iter()
            .filter(|p| p.role == Role::Critical && p.binary != "bdg-rt")
            .all(|p| p.args.contains(&"--i-know-the-robot-is-live".to_string())));
    }

    #[test]
    fn the_installed_files_replace_the_run_directorys_in_every_argument() {
        let config = robot_config();
        let run_dir = RunDir::create(
            &format!("bdg-up-files-test-{}", std::process::id()),
            &config,
        )
        .expect("run dir");
        let files = ConfigFiles::in_dir(Path::new("/etc/bdg"));
        let options = PlanOptions {
            prefix: "bdg",
            model: None,
            urdf: None,
            robot_is_live: false,
        };
        for planned in processes(&config, &options, &files, &run_dir) {
            for arg in &planned.args {
                assert!(
                    !arg.starts_with(&run_dir.path().display().to_string()),
                    "{} still names the run directory: {arg}",
                    planned.binary
                );
            }
            assert!(
                planned.args.iter().any(|a| a.starts_with("/etc/bdg/")),
                "{}: {:?}",
                planned.binary,
                planned.args
            );
        }
    }
}
