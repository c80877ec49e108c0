//! The recorder's command-line inputs, shared by `bdg-record` and `bdg record`: every input is
//! read and checked before a port opens, each failure one line naming the file.

use std::path::{Path, PathBuf};

use bdg_model::RobotModel;
use bdg_rt::driver::RtFileConfig;
use bdg_sim::SceneConfig;
use shm_schema::ServiceNames;

use crate::recorder::{RecorderOptions, RecordingInfo};
use crate::RecordError;

/// What a recording is started with.
#[derive(Debug, Clone, Default)]
pub struct RecordArgs {
    /// Service prefix (None: `$BDG_SERVICE_PREFIX`, else "bdg").
    pub prefix: Option<String>,
    /// The file to write.
    pub out: PathBuf,
    /// The scene file the simulator runs (None: its built-in scene).
    pub scene: Option<PathBuf>,
    /// The stack configuration file.
    pub config: Option<PathBuf>,
    /// A seed to note.
    pub seed: Option<String>,
    /// The URDF bdg-rt plans with.
    pub urdf: Option<PathBuf>,
}

fn read_text(what: &str, path: &Path) -> Result<String, RecordError> {
    std::fs::read_to_string(path).map_err(|error| {
        RecordError::read(
            &path.display().to_string(),
            format!("cannot read the {what}: {error}"),
        )
    })
}

/// Check the inputs and build the recorder's options.
pub fn recorder_options(args: &RecordArgs) -> Result<RecorderOptions, RecordError> {
    let names = match &args.prefix {
        Some(prefix) => ServiceNames::new(prefix),
        None => ServiceNames::from_env(),
    }
    .map_err(|_| {
        RecordError::Port(
            "invalid service prefix (letters, digits, '_', '-', '/'; at most 64)".to_string(),
        )
    })?;
    let (scene, scene_toml) = match &args.scene {
        Some(path) => {
            let text = read_text("scene", path)?;
            let scene = SceneConfig::from_toml_str(&text).map_err(|error| {
                RecordError::read(
                    &path.display().to_string(),
                    error.to_string().replace('\n', "; "),
                )
            })?;
            (scene, text)
        }
        None => {
            let scene = SceneConfig::default();
            let text = scene.to_toml_string();
            (scene, text)
        }
    };
    let config_toml = match &args.config {
        Some(path) => {
            let text = read_text("configuration", path)?;
            // The executor part must be one a replay can run.
            RtFileConfig::from_toml_str(&text, &path.display().to_string())
                .map_err(|error| RecordError::Port(error.to_string().replace('\n', "; ")))?;
            Some(text)
        }
        None => None,
    };
    let model = match &args.urdf {
        Some(path) => RobotModel::from_urdf_path(path),
        None => RobotModel::own(),
    }
    .map_err(|error| RecordError::Port(format!("cannot load the robot model: {error}")))?;
    if let Some(parent) = args.out.parent().filter(|p| !p.as_os_str().is_empty()) {
        if !parent.is_dir() {
            return Err(RecordError::Write {
                path: args.out.display().to_string(),
                what: format!("its folder {} does not exist", parent.display()),
            });
        }
    }
    let info = RecordingInfo {
        prefix: names.prefix().to_string(),
        scene_path: args.scene.as_ref().map(|p| p.display().to_string()),
        scene_toml,
        config_path: args.config.as_ref().map(|p| p.display().to_string()),
        config_toml,
        urdf: args.urdf.as_ref().map(|p| p.display().to_string()),
        seed: args.seed.clone(),
        extra: Default::default(),
    };
    let mut options = RecorderOptions::new(names, args.out.clone(), info, model);
    options.table = Some(scene.table);
    Ok(options)
}
