//! The dataset manifest, `manifest.json` in the dataset folder: what was generated (seed,
//! objects file, generator) and one entry per trial (object, split, placement, the grasp tried,
//! the outcome, the trial's recording). Loading checks every field and refuses the whole file
//! with one line naming the file and the field (`manifest.json: trials[3].grasp.joints_rad has
//! 25 values, expected 26`); saving writes a temporary file and renames it over the old one, so
//! a generator killed mid-write leaves the previous manifest whole.

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use serde_json::Value;
use shm_schema::DOF;

use crate::error::DatasetError;

/// The manifest's file name inside a dataset folder.
pub const MANIFEST_FILE: &str = "manifest.json";
/// The manifest format this crate writes and reads.
pub const MANIFEST_VERSION: u64 = 1;

/// Which half of the object-level split a trial's object is in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training objects.
    Train,
    /// Held-out objects.
    Test,
}

impl Split {
    /// As written in the manifest.
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Test => "test",
        }
    }
}

/// Where the object stood: torso-frame x, y of its base and its yaw.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Placement {
    /// Forward, m.
    pub x_m: f64,
    /// Left, m.
    pub y_m: f64,
    /// About the vertical, rad.
    pub yaw_rad: f64,
}

/// The grasp the trial executed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GraspSpec {
    /// Which variant of the demonstrator's grasp (for people and for stratifying).
    pub variant: String,
    /// The goal, 26-DoF layout, rad.
    pub joints_rad: Vec<f64>,
}

/// How the trial ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Outcome {
    /// The object was lifted and held.
    pub success: bool,
    /// Highest lift of the object over its start, m (null: not measured, e.g. teleoperation).
    pub max_lift_m: Option<f64>,
    /// How long it was held, s (null: not measured).
    pub held_s: Option<f64>,
    /// The executor's last state.
    pub executor_state: String,
    /// Why, for people.
    pub reason: String,
}

/// One trial.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trial {
    /// `object/pNN/gK`: object, placement, grasp.
    pub id: String,
    /// The object's name.
    pub object: String,
    /// Its split.
    pub split: Split,
    /// The object's kind (box, ball, …).
    pub kind: String,
    /// Where it stood (null: not known, e.g. a teleoperation episode).
    pub placement: Option<Placement>,
    /// The grasp tried.
    pub grasp: GraspSpec,
    /// How it went.
    pub outcome: Outcome,
    /// The trial's recording, relative to the manifest (null: not kept).
    pub file: Option<String>,
    /// The executor cycle to take the pair's joints at, instead of the automatic one.
    #[serde(default)]
    pub annotation_cycle: Option<u64>,
}

impl Trial {
    /// Kept for the dataset: it succeeded and its recording was kept.
    pub fn is_kept(&self) -> bool {
        self.outcome.success && self.file.is_some()
    }
}

/// The whole manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// [`MANIFEST_VERSION`].
    pub version: u64,
    /// The generator's seed.
    pub seed: u64,
    /// The objects file the generator drew from.
    pub objects_file: String,
    /// What made the trials (program and version, or `avp_teleoperate import`).
    pub generator: String,
    /// Every trial, kept or not.
    pub trials: Vec<Trial>,
}

impl Manifest {
    /// An empty manifest.
    pub fn new(seed: u64, objects_file: &str, generator: &str) -> Self {
        Manifest {
            version: MANIFEST_VERSION,
            seed,
            objects_file: objects_file.to_string(),
            generator: generator.to_string(),
            trials: Vec::new(),
        }
    }

    /// `manifest.json` in `dir`.
    pub fn path_in(dir: &Path) -> PathBuf {
        dir.join(MANIFEST_FILE)
    }

    /// Read and check `path`.
    pub fn load(path: &Path) -> Result<Self, DatasetError> {
        let name = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|error| DatasetError::at(&name, format!("cannot read it: {error}")))?;
        Self::parse(&text, &name)
    }

    /// Parse and check manifest text; `name` is the file for errors.
    pub fn parse(text: &str, name: &str) -> Result<Self, DatasetError> {
        let value: Value = serde_json::from_str(text)
            .map_err(|error| DatasetError::at(name, format!("is not JSON: {error}")))?;
        // Shapes first, with the field's path, before serde's messages (which name no path).
        check_shape(&value).map_err(|what| DatasetError::at(name, what))?;
        let manifest: Manifest = serde_json::from_value(value)
            .map_err(|error| DatasetError::at(name, format!("{error}")))?;
        manifest
            .validate()
            .map_err(|what| DatasetError::at(name, what))?;
        Ok(manifest)
    }

    /// Every rule of the format; the first broken one, naming the field.
    pub fn validate(&self) -> Result<(), String> {
        if self.version != MANIFEST_VERSION {
            return Err(format!(
                "version is {}, this build reads version {MANIFEST_VERSION}",
                self.version
            ));
        }
        let mut ids = HashSet::new();
        let mut split_of: BTreeMap<&str, (Split, usize)> = BTreeMap::new();
        for (index, trial) in self.trials.iter().enumerate() {
            let at = |field: &str| format!("trials[{index}].{field}");
            if trial.id.is_empty() || trial.object.is_empty() {
                return Err(format!(
                    "{} is empty",
                    at(if trial.id.is_empty() { "id" } else { "object" })
                ));
            }
            if !ids.insert(trial.id.as_str()) {
                return Err(format!("{} {:?} is a duplicate", at("id"), trial.id));
            }
            match split_of.get(trial.object.as_str()) {
                Some(&(split, first)) if split != trial.split => {
                    return Err(format!(
                        "{} puts object {:?} in {} but trials[{first}] put it in {}: an object \
                         is in one split only",
                        at("split"),
                        trial.object,
                        trial.split.name(),
                        split.name()
                    ))
                }
                Some(_) => {}
                None => {
                    split_of.insert(trial.object.as_str(), (trial.split, index));
                }
            }
            if let Some(p) = &trial.placement {
                for (field, value) in [("x_m", p.x_m), ("y_m", p.y_m), ("yaw_rad", p.yaw_rad)] {
                    finite(&at(&format!("placement.{field}")), value)?;
                }
            }
            if trial.grasp.joints_rad.len() != DOF {
                return Err(format!(
                    "{} has {} values, expected {DOF}",
                    at("grasp.joints_rad"),
                    trial.grasp.joints_rad.len()
                ));
            }
            for (joint, value) in trial.grasp.joints_rad.iter().enumerate() {
                finite(&at(&format!("grasp.joints_rad[{joint}]")), *value)?;
            }
            for (field, value) in [
                ("outcome.max_lift_m", trial.outcome.max_lift_m),
                ("outcome.held_s", trial.outcome.held_s),
            ] {
                if let Some(value) = value {
                    finite(&at(field), value)?;
                }
            }
            if let Some(file) = &trial.file {
                if file.is_empty() || Path::new(file).is_absolute() {
                    return Err(format!(
                        "{} {file:?} must be a path relative to the manifest",
                        at("file")
                    ));
                }
            }
        }
        Ok(())
    }

    /// Write to `path` atomically: a temporary file beside it, synced, renamed over it.
    pub fn save(&self, path: &Path) -> Result<(), DatasetError> {
        let name = path.display().to_string();
        self.validate()
            .map_err(|what| DatasetError::at(&name, format!("not saved: {what}")))?;
        let text = serde_json::to_string_pretty(self)
            .map_err(|error| DatasetError::at(&name, format!("cannot encode it: {error}")))?;
        let mut temporary = path.as_os_str().to_owned();
        temporary.push(format!(".tmp-{}", std::process::id()));
        let temporary = PathBuf::from(temporary);
        let written = (|| {
            use std::io::Write;
            let mut file = std::fs::File::create(&temporary)?;
            file.write_all(text.as_bytes())?;
            file.write_all(b"\n")?;
            file.sync_all()?;
            std::fs::rename(&temporary, path)
        })();
        written.map_err(|error| {
            let _ = std::fs::remove_file(&temporary);
            DatasetError::at(&name, format!("cannot write it: {error}"))
        })
    }

    /// The trials kept for the dataset, in manifest order.
    pub fn kept(&self) -> impl Iterator<Item = &Trial> {
        self.trials.iter().filter(|trial| trial.is_kept())
    }
}

fn finite(field: &str, value: f64) -> Result<(), String> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(format!("{field} is {value}, not a finite number"))
    }
}

/// JSON has no NaN or infinity: a writer spells them `null` (serde_json) or as strings
/// ("NaN", "Infinity"). Either is refused here with the field's path, which serde's type
/// errors would not name.
fn check_shape(value: &Value) -> Result<(), String> {
    let Some(trials) = value.get("trials").and_then(Value::as_array) else {
        return Ok(());
    };
    let number = |item: &Value, field: String| -> Result<(), String> {
        if item.is_number() {
            Ok(())
        } else {
            Err(format!("{field} is {item}, not a finite number"))
        }
    };
    for (index, trial) in trials.iter().enumerate() {
        for field in ["x_m", "y_m", "yaw_rad"] {
            if let Some(item) = trial.get("placement").and_then(|p| p.get(field)) {
                number(item, format!("trials[{index}].placement.{field}"))?;
            }
        }
        for field in ["max_lift_m", "held_s"] {
            if let Some(item) = trial.get("outcome").and_then(|o| o.get(field)) {
                if !item.is_null() {
                    number(item, format!("trials[{index}].outcome.{field}"))?;
                }
            }
        }
        let Some(joints) = trial.pointer("/grasp/joints_rad").and_then(Value::as_array) else {
            continue;
        };
        for (joint, item) in joints.iter().enumerate() {
            number(item, format!("trials[{index}].grasp.joints_rad[{joint}]"))?;
        }
        if joints.len() != DOF {
            return Err(format!(
                "trials[{index}].grasp.joints_rad has {} values, expected {DOF}",
                joints.len()
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn trial(id: &str, object: &str, split: Split) -> Trial {
        Trial {
            id: id.to_string(),
            object: object.to_string(),
            split,
            kind: "box".to_string(),
            placement: Some(Placement {
                x_m: 0.45,
                y_m: 0.0,
                yaw_rad: 0.1,
            }),
            grasp: GraspSpec {
                variant: "analytic".to_string(),
                joints_rad: vec![0.1; DOF],
            },
            outcome: Outcome {
                success: true,
                max_lift_m: Some(0.08),
                held_s: Some(2.0),
                executor_state: "Done".to_string(),
                reason: String::new(),
            },
            file: Some(format!("trials/{}.mcap", id.replace('/', "_"))),
            annotation_cycle: None,
        }
    }

    fn manifest() -> Manifest {
        let mut manifest = Manifest::new(7, "objects.toml", "test");
        manifest
            .trials
            .push(trial("box_a/p00/g0", "box_a", Split::Train));
        manifest
            .trials
            .push(trial("box_a/p01/g0", "box_a", Split::Train));
        manifest
            .trials
            .push(trial("ball_b/p00/g0", "ball_b", Split::Test));
        manifest
    }

    fn text_of(manifest: &Manifest) -> String {
        serde_json::to_string(manifest).expect("encodes")
    }

    #[test]
    fn a_manifest_round_trips_through_its_file() {
        let dir = tempfile::tempdir().expect("temp dir");
        let path = Manifest::path_in(dir.path());
        let manifest = manifest();
        manifest.save(&path).expect("saves");
        assert_eq!(Manifest::load(&path).expect("loads"), manifest);
        // Saved again over itself: no temporary file left behind.
        manifest.save(&path).expect("saves again");
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .expect("lists")
            .map(|entry| entry.expect("entry").file_name())
            .collect();
        assert_eq!(names, vec![std::ffi::OsString::from(MANIFEST_FILE)]);
    }

    #[test]
    fn a_wrong_joint_count_names_the_trial_and_the_field() {
        let mut manifest = manifest();
        manifest.trials[2].grasp.joints_rad.pop();
        let error = Manifest::parse(&text_of(&manifest), "manifest.json").expect_err("refused");
        assert_eq!(
            error.to_string(),
            "manifest.json: trials[2].grasp.joints_rad has 25 values, expected 26"
        );
    }

    #[test]
    fn nan_and_infinity_are_refused_with_their_field() {
        let mut manifest = manifest();
        manifest.trials[1].grasp.joints_rad[4] = f64::NAN;
        // serde_json writes NaN as null.
        let error = Manifest::parse(&text_of(&manifest), "m.json").expect_err("refused");
        assert_eq!(
            error.to_string(),
            "m.json: trials[1].grasp.joints_rad[4] is null, not a finite number"
        );
        let text = text_of(&self::manifest()).replacen("0.1,", "\"NaN\",", 1);
        let error = Manifest::parse(&text, "m.json").expect_err("refused");
        assert_eq!(
            error.to_string(),
            "m.json: trials[0].grasp.joints_rad[0] is \"NaN\", not a finite number"
        );
        let mut manifest = self::manifest();
        if let Some(placement) = &mut manifest.trials[0].placement {
            placement.yaw_rad = f64::INFINITY;
        }
        assert_eq!(
            manifest.validate().expect_err("refused"),
            "trials[0].placement.yaw_rad is inf, not a finite number"
        );
        let dir = tempfile::tempdir().expect("temp dir");
        let path = dir.path().join(MANIFEST_FILE);
        assert!(
            manifest.save(&path).is_err(),
            "an invalid manifest is not saved"
        );
        assert!(!path.exists());
    }

    #[test]
    fn duplicate_ids_and_objects_in_both_splits_are_refused() {
        let mut manifest = manifest();
        manifest.trials[1].id = "box_a/p00/g0".to_string();
        let error = Manifest::parse(&text_of(&manifest), "manifest.json").expect_err("refused");
        assert_eq!(
            error.to_string(),
            "manifest.json: trials[1].id \"box_a/p00/g0\" is a duplicate"
        );
        let mut manifest = self::manifest();
        manifest.trials[1].split = Split::Test;
        let error = Manifest::parse(&text_of(&manifest), "manifest.json").expect_err("refused");
        assert_eq!(
            error.to_string(),
            "manifest.json: trials[1].split puts object \"box_a\" in test but trials[0] put it \
             in train: an object is in one split only"
        );
    }

    #[test]
    fn malformed_json_and_unknown_fields_are_one_line_errors() {
        let error = Manifest::parse("{\"version\": 1,", "manifest.json").expect_err("refused");
        assert!(
            error.to_string().starts_with("manifest.json: is not JSON"),
            "{error}"
        );
        let text = text_of(&manifest()).replacen("\"seed\"", "\"sede\"", 1);
        let error = Manifest::parse(&text, "manifest.json").expect_err("refused");
        assert!(error.to_string().contains("sede"), "{error}");
        assert!(!error.to_string().contains('\n'));
    }
}
