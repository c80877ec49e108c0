//! `bdg dataset build`: every kept trial of a manifest (succeeded, recording kept) → one pair:
//! its first camera frame through the perception library with the recording's own perception
//! configuration (the code `bdg-perception` runs on a frame: [`bdg_perception::Perception`])
//! → the object cloud (2048 points, torso frame), and the measured joints at the annotated
//! cycle ([`crate::annotate`]). A trial whose cloud is not Valid (or has another number of
//! points) is reported, skipped and counted; a recording that cannot be read or a trial that
//! cannot be annotated stops the build with one line naming it (fix the manifest, or set the
//! trial's `annotation_cycle`).

use std::collections::BTreeMap;
use std::path::Path;

use bdg_perception::{Perceived, Perception};
use shm_schema::CloudStatus;

use crate::annotate::annotate;
use crate::error::DatasetError;
use crate::manifest::{Manifest, Trial};
use crate::pairs::{
    ObjectEntry, PairEntry, Pairs, PairsIndex, SkippedTrial, CLOUD_POINTS, PAIRS_VERSION,
};
use crate::trial_file::TrialRecording;

/// What a build made.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildReport {
    /// Trials in the manifest.
    pub trials: usize,
    /// Trials kept (success, recording kept).
    pub kept: usize,
    /// Pairs written.
    pub pairs: usize,
    /// Pairs of train objects.
    pub train_pairs: usize,
    /// Pairs of test objects.
    pub test_pairs: usize,
    /// Objects with at least one kept trial.
    pub objects: usize,
    /// Kept trials without a pair.
    pub skipped: Vec<SkippedTrial>,
}

impl std::fmt::Display for BuildReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} pairs ({} train, {} test) of {} objects from {} kept trials of {}; {} skipped \
             (their first frame gave no valid 2048-point cloud)",
            self.pairs,
            self.train_pairs,
            self.test_pairs,
            self.objects,
            self.kept,
            self.trials,
            self.skipped.len()
        )
    }
}

/// One trial's pair, or why its cloud gave none.
pub enum TrialPair {
    /// A pair.
    Pair {
        /// The cloud, torso frame.
        cloud: Vec<[f32; 3]>,
        /// The joints.
        joints_rad: Box<[f64; shm_schema::DOF]>,
        /// The annotated cycle.
        cycle: u64,
    },
    /// The cloud was not usable.
    Skipped(String),
}

/// Perceive a recording's first frame with its own configuration (what bdg-perception did).
pub fn perceive_first_frame(recording: &TrialRecording) -> Result<Perceived, String> {
    let perception = Perception::new(recording.perception.clone())
        .map_err(|error| format!("its perception configuration: {error}"))?;
    perception
        .perceive(&recording.first_frame)
        .map_err(|error| format!("{:?}: {error}", error.cloud_status()))
}

/// The pair of one trial whose recording is at `file`.
pub fn trial_pair(trial: &Trial, file: &Path) -> Result<TrialPair, DatasetError> {
    let recording = TrialRecording::open(file)?;
    let annotation = annotate(&trial.id, &recording.cycles, trial.annotation_cycle)?;
    let perceived = match perceive_first_frame(&recording) {
        Ok(perceived) => perceived,
        Err(reason) => return Ok(TrialPair::Skipped(reason)),
    };
    if perceived.status != CloudStatus::Valid {
        return Ok(TrialPair::Skipped(format!("{:?}", perceived.status)));
    }
    if perceived.points_in_torso.len() != CLOUD_POINTS {
        return Ok(TrialPair::Skipped(format!(
            "the cloud has {} points, the dataset's have {CLOUD_POINTS} \
             ([perception.downsample] target_points, or too few voxels)",
            perceived.points_in_torso.len()
        )));
    }
    Ok(TrialPair::Pair {
        cloud: perceived.points_in_torso,
        joints_rad: Box::new(annotation.joints_rad),
        cycle: annotation.cycle,
    })
}

/// Build the pairs of the dataset in `dir` into `out` (and its `.json` index).
pub fn build(dir: &Path, out: &Path, show_progress: bool) -> Result<BuildReport, DatasetError> {
    let manifest = Manifest::load(&Manifest::path_in(dir))?;
    let kept: Vec<&Trial> = manifest.kept().collect();
    let progress = if show_progress {
        indicatif::ProgressBar::new(kept.len() as u64)
    } else {
        indicatif::ProgressBar::hidden()
    };
    progress.set_style(
        indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} trials {msg} ({eta})")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );

    let mut objects: Vec<ObjectEntry> = Vec::new();
    let mut object_of: BTreeMap<String, usize> = BTreeMap::new();
    let mut index = PairsIndex {
        version: PAIRS_VERSION,
        cloud_points: CLOUD_POINTS,
        objects: Vec::new(),
        pairs: Vec::new(),
        skipped: Vec::new(),
    };
    let mut clouds = Vec::new();
    let mut joints_rad = Vec::new();
    for trial in &kept {
        progress.set_message(trial.id.clone());
        let Some(file) = &trial.file else { continue };
        match trial_pair(trial, &dir.join(file))? {
            TrialPair::Skipped(reason) => {
                progress.println(format!(
                    "bdg dataset build: {}: skipped: {reason}",
                    trial.id
                ));
                index.skipped.push(SkippedTrial {
                    trial: trial.id.clone(),
                    reason,
                });
            }
            TrialPair::Pair {
                cloud,
                joints_rad: joints,
                cycle,
            } => {
                let object_index = *object_of.entry(trial.object.clone()).or_insert_with(|| {
                    objects.push(ObjectEntry {
                        name: trial.object.clone(),
                        kind: trial.kind.clone(),
                        split: trial.split,
                    });
                    objects.len() - 1
                });
                clouds.extend(cloud.iter().flatten());
                joints_rad.extend_from_slice(&joints[..]);
                index.pairs.push(PairEntry {
                    trial: trial.id.clone(),
                    object: trial.object.clone(),
                    object_index,
                    split: trial.split,
                    annotation_cycle: cycle,
                    file: file.clone(),
                });
            }
        }
        progress.inc(1);
    }
    progress.finish_and_clear();
    index.objects = objects;
    let count = |split| index.pairs.iter().filter(|p| p.split == split).count();
    let report = BuildReport {
        trials: manifest.trials.len(),
        kept: kept.len(),
        pairs: index.pairs.len(),
        train_pairs: count(crate::manifest::Split::Train),
        test_pairs: count(crate::manifest::Split::Test),
        objects: index.objects.len(),
        skipped: index.skipped.clone(),
    };
    Pairs {
        index,
        clouds,
        joints_rad,
    }
    .save(out)?;
    Ok(report)
}
