//! `bdg dataset generate`: demonstrations over the catalogue, into a dataset folder.
//!
//! The work is a fixed list of units — (object, placement) in catalogue order, the placements
//! drawn from the seed — so it is deterministic, splits into disjoint shards (`--shard I/N`
//! takes every unit whose index is I mod N) and resumes: after each unit the manifest is saved
//! (atomically), and a restarted run skips the units it already holds. Trials are identified
//! `object/pNN/gK` (placement NN, proposal K) and the manifest is kept sorted by id, so a merge
//! of shards equals an unsharded run. Kept trials are recorded to `trials/<object>/pNN_gK.mcap`.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;

use bdg_model::grasp::ObjectGeometry;
use bdg_model::RobotModel;
use bdg_record::recorder::{RecorderOptions, RecordingInfo};
use bdg_record::trial_writer::TrialWriter;
use bdg_rt::executor::ExecutorConfig;
use bdg_sim::catalogue::{Catalogue, CatalogueObject, Placement as CataloguePlacement};
use bdg_sim::{ObjectShape, SimWorld};
use shm_schema::{ObjectTruth, ServiceNames, Zeroable};

use crate::demonstrator::{demonstrate, propose, AnnotatedGrasp, Demonstration};
use crate::error::DatasetError;
use crate::manifest::{GraspSpec, Manifest, Outcome, Placement, Split, Trial};
use crate::trial::TrialRecording;

mod report;
use report::yields;
pub use report::{GenerateReport, Yield};

/// Placements per object at least (the paper: 6–20). There is no upper bound: a larger
/// `--grasps` takes more placements rather than more grasps per placement, because the
/// demonstrator finds 1.5 distinct successful grasps per placement on average.
pub const MIN_PLACEMENTS: usize = 6;
/// A camera frame every this many cycles after the first (1 s): a dataset stays small.
pub const FRAME_EVERY_CYCLES: u64 = 50;

/// What to generate.
#[derive(Clone, Debug)]
pub struct GenerateSettings {
    /// The objects.
    pub catalogue: Catalogue,
    /// Where the catalogue came from, for the manifest.
    pub objects_file: String,
    /// Plan for up to this many kept grasps (objects × placements × K ≥ it).
    pub target_grasps: usize,
    /// Distinct kept grasps per placement at most.
    pub grasps_per_placement: usize,
    /// Seed of the placements.
    pub seed: u64,
    /// Worker threads.
    pub jobs: usize,
    /// `(I, N)`: only the units whose index is I mod N.
    pub shard: Option<(usize, usize)>,
    /// Three objects of different kinds, two placements each, one grasp per placement.
    pub quick: bool,
    /// The executor's configuration (the stack's `[executor]`).
    pub executor: ExecutorConfig,
    /// The stack configuration as TOML, kept in every recording's metadata.
    pub config_toml: Option<String>,
    /// The dataset folder.
    pub out_dir: PathBuf,
}

/// One unit of work: an object at one placement.
#[derive(Clone, Debug)]
pub struct Unit {
    /// Index in the whole (unsharded) list.
    pub index: usize,
    /// The object.
    pub object: CatalogueObject,
    /// 1-based placement number.
    pub placement_number: usize,
    /// Where the object stands.
    pub placement: CataloguePlacement,
}

/// The plan: objects, placements per object, grasps per placement.
#[derive(Clone, Debug)]
pub struct Plan {
    /// The objects, in catalogue order (three in quick mode).
    pub objects: Vec<CatalogueObject>,
    /// Placements per object.
    pub placements_per_object: usize,
    /// Kept grasps per placement at most.
    pub grasps_per_placement: usize,
    /// Every unit (all shards).
    pub units: Vec<Unit>,
}

impl Plan {
    /// The plan for `settings`: P placements per object and K grasps per placement with
    /// objects × P × K ≥ the target, P at least [`MIN_PLACEMENTS`] and as many as the target
    /// needs at the given K.
    pub fn new(settings: &GenerateSettings) -> Result<Plan, DatasetError> {
        let all = settings.catalogue.objects();
        if all.is_empty() {
            return Err(DatasetError::at(&settings.objects_file, "holds no object"));
        }
        let (objects, placements, grasps) = if settings.quick {
            let mut kinds = BTreeSet::new();
            let objects: Vec<CatalogueObject> = all
                .iter()
                .filter(|object| kinds.insert(kind_name(&object.shape)))
                .take(3)
                .cloned()
                .collect();
            (objects, 2, 1)
        } else {
            let objects = all.to_vec();
            let k = settings.grasps_per_placement.max(1);
            let per_object = settings.target_grasps.div_ceil(objects.len());
            let p = per_object.div_ceil(k).max(MIN_PLACEMENTS);
            (objects, p, k)
        };
        let mut units = Vec::new();
        for object in &objects {
            for (number, placement) in object
                .placements(placements, settings.seed)
                .into_iter()
                .enumerate()
            {
                units.push(Unit {
                    index: units.len(),
                    object: object.clone(),
                    placement_number: number + 1,
                    placement,
                });
            }
        }
        Ok(Plan {
            objects,
            placements_per_object: placements,
            grasps_per_placement: grasps,
            units,
        })
    }

    /// What the manifest's `generator` says: the program and the plan, so that a resumed or
    /// merged run can tell it is the same one.
    pub fn generator(&self, quick: bool) -> String {
        format!(
            "bdg dataset generate {} ({} objects, {} placements each, up to {} grasps per placement{})",
            env!("CARGO_PKG_VERSION"),
            self.objects.len(),
            self.placements_per_object,
            self.grasps_per_placement,
            if quick { ", quick" } else { "" }
        )
    }
}

/// The kind's name, as the scenes write it.
pub fn kind_name(shape: &ObjectShape) -> &'static str {
    match shape {
        ObjectShape::Box { .. } => "box",
        ObjectShape::Ball { .. } => "ball",
        ObjectShape::Barrel { .. } => "barrel",
        ObjectShape::Bucket(_) => "bucket",
        ObjectShape::Basin(_) => "basin",
        ObjectShape::Mesh(_) => "mesh",
    }
}

/// The id of a trial.
pub fn trial_id(object: &str, placement_number: usize, proposal_number: usize) -> String {
    format!("{object}/p{placement_number:02}/g{proposal_number}")
}

/// The id prefix of a unit's trials.
fn unit_prefix(unit: &Unit) -> String {
    format!("{}/p{:02}/", unit.object.name, unit.placement_number)
}

/// What a unit produced.
struct UnitResult {
    unit: Unit,
    trials: Vec<Trial>,
    unreachable: usize,
    similar: usize,
}

fn split_of(object: &CatalogueObject) -> Split {
    match object.split {
        bdg_sim::catalogue::Split::Train => Split::Train,
        bdg_sim::catalogue::Split::Test => Split::Test,
    }
}

/// Surface sample spacing for a mesh object's geometry, m.
const MESH_SAMPLE_SPACING_M: f64 = 0.01;

/// The object's true geometry at the placement, as the simulator builds it: from its truth
/// for the parametric kinds, from points on its surface for a mesh.
fn true_geometry(unit: &Unit) -> Result<ObjectGeometry, String> {
    let scene = unit.object.scene(&unit.placement);
    let world = SimWorld::new(scene).map_err(|error| error.to_string())?;
    if let ObjectShape::Mesh(_) = unit.object.shape {
        let points = world.object_surface_points_in_torso(MESH_SAMPLE_SPACING_M);
        return ObjectGeometry::from_cloud(&points).map_err(|error| error.to_string());
    }
    let mut truth = ObjectTruth::zeroed();
    world.fill_object_truth(&mut truth);
    ObjectGeometry::from_object_truth(&truth).map_err(|error| error.to_string())
}

/// Run one unit: propose, run in order, keep up to K distinct successes.
fn run_unit(
    unit: &Unit,
    plan: &Plan,
    settings: &GenerateSettings,
    model: &RobotModel,
) -> Result<UnitResult, DatasetError> {
    let object = &unit.object;
    let geometry = true_geometry(unit).map_err(|what| {
        DatasetError::at(
            &settings.objects_file,
            format!("object {}: {what}", object.name),
        )
    })?;
    let rules = settings.executor.grasp_rules();
    let (proposals, unreachable) = propose(model, &geometry, &rules);
    let scene = unit.object.scene(&unit.placement);
    let folder = settings.out_dir.join("trials").join(&object.name);
    std::fs::create_dir_all(&folder).map_err(|error| {
        DatasetError::at(folder.display(), format!("cannot create it: {error}"))
    })?;
    let mut kept: Vec<AnnotatedGrasp> = Vec::new();
    let mut kept_goals: Vec<AnnotatedGrasp> = Vec::new();
    let mut trials = Vec::new();
    let mut similar = 0;
    for (index, proposal) in proposals.iter().enumerate() {
        if kept.len() >= plan.grasps_per_placement {
            break;
        }
        // A goal that is not distinct from a kept grasp's goal would end in the same grasp
        // (seen: nine in ten such trials did): not run, counted.
        let goal = AnnotatedGrasp::of_goal(&proposal.grasp);
        if kept_goals.iter().any(|other| !goal.distinct_from(other)) {
            similar += 1;
            continue;
        }
        let number = index + 1;
        let id = trial_id(&object.name, unit.placement_number, number);
        let relative = format!(
            "trials/{}/p{:02}_g{number}.mcap",
            object.name, unit.placement_number
        );
        let path = settings.out_dir.join(&relative);
        let names = ServiceNames::new("bdg-dataset")
            .map_err(|error| DatasetError::at(&id, error.to_string()))?;
        let scene_toml = toml::to_string(&scene)
            .map_err(|error| DatasetError::at(&id, format!("cannot write its scene: {error}")))?;
        let mut options = RecorderOptions::new(
            names,
            path.clone(),
            RecordingInfo {
                prefix: format!("dataset {id}"),
                scene_path: None,
                scene_toml,
                config_path: None,
                config_toml: settings.config_toml.clone(),
                urdf: None,
                seed: Some(settings.seed.to_string()),
                ..RecordingInfo::default()
            },
            model.clone(),
        );
        options.table = Some(scene.table.clone());
        let mut writer = TrialWriter::create(&options)?;
        let demonstration: Demonstration = demonstrate(
            model,
            &scene,
            &settings.executor,
            proposal,
            &id,
            Some(TrialRecording {
                writer: &mut writer,
                frame_every_cycles: FRAME_EVERY_CYCLES,
            }),
        )
        .map_err(|error| DatasetError::at(&id, error.to_string()))?;
        writer.finish()?;
        let distinct = demonstration
            .annotated
            .is_some_and(|grasp| kept.iter().all(|other| grasp.distinct_from(other)));
        let keep = demonstration.outcome.kept() && distinct;
        if keep {
            if let Some(grasp) = demonstration.annotated {
                kept.push(grasp);
                kept_goals.push(goal);
            }
        } else {
            std::fs::remove_file(&path).map_err(|error| {
                DatasetError::at(path.display(), format!("cannot remove it: {error}"))
            })?;
        }
        let outcome = &demonstration.outcome;
        let reason = if keep {
            "lifted and held".to_string()
        } else if outcome.kept() {
            "succeeded, but not distinct from a kept grasp".to_string()
        } else if outcome.reason.is_some() {
            outcome.reason.to_string()
        } else {
            format!(
                "lifted {:.3} m, held {:.2} s (needs {:.2} m for {:.1} s)",
                outcome.max_lift_m,
                outcome.held_s,
                crate::trial::SUCCESS_LIFT_M,
                crate::trial::SUCCESS_HOLD_S
            )
        };
        trials.push(Trial {
            id,
            object: object.name.clone(),
            split: split_of(object),
            kind: kind_name(&object.shape).to_string(),
            placement: Some(Placement {
                x_m: unit.placement.x_m,
                y_m: unit.placement.y_m,
                yaw_rad: unit.placement.yaw_rad,
            }),
            grasp: GraspSpec {
                variant: proposal.variant.clone(),
                joints_rad: proposal.grasp.joints_rad.to_vec(),
            },
            outcome: Outcome {
                success: outcome.lifted_and_held(),
                max_lift_m: Some(outcome.max_lift_m),
                held_s: Some(outcome.held_s),
                executor_state: outcome.state.name().to_string(),
                reason,
            },
            file: keep.then_some(relative),
            annotation_cycle: None,
        });
    }
    Ok(UnitResult {
        unit: unit.clone(),
        trials,
        unreachable: unreachable.len(),
        similar,
    })
}

/// Units done before: the manifest lists them (each unit's trials are saved together).
fn done_units(manifest: &Manifest, done_file: &Path) -> BTreeSet<String> {
    let mut done: BTreeSet<String> = manifest
        .trials
        .iter()
        .filter_map(|t| t.id.rsplit_once('/').map(|(unit, _)| format!("{unit}/")))
        .collect();
    // Units with no trial at all (every proposal unreachable) are listed beside it.
    if let Ok(text) = std::fs::read_to_string(done_file) {
        done.extend(text.lines().map(str::to_string));
    }
    done
}

/// The file listing the units run (with or without trials), for resuming.
pub const UNITS_DONE_FILE: &str = "units_done.txt";

/// Generate into `settings.out_dir`; `progress` is told after every unit (units done, units in
/// all, the last unit's object, kept so far, trials so far); `stop` ends the run after the
/// units in flight (the manifest holds everything finished).
pub fn generate(
    settings: &GenerateSettings,
    stop: &AtomicBool,
    mut progress: impl FnMut(usize, usize, &str, usize, usize),
) -> Result<GenerateReport, DatasetError> {
    let plan = Plan::new(settings)?;
    let generator = plan.generator(settings.quick);
    std::fs::create_dir_all(&settings.out_dir).map_err(|error| {
        DatasetError::at(
            settings.out_dir.display(),
            format!("cannot create it: {error}"),
        )
    })?;
    let manifest_path = Manifest::path_in(&settings.out_dir);
    let done_path = settings.out_dir.join(UNITS_DONE_FILE);
    let mut manifest = if manifest_path.exists() {
        let manifest = Manifest::load(&manifest_path)?;
        if manifest.seed != settings.seed
            || manifest.objects_file != settings.objects_file
            || manifest.generator != generator
        {
            return Err(DatasetError::at(
                manifest_path.display(),
                format!(
                    "was generated with other settings (seed {}, objects {}, {}); this run: seed {}, objects {}, {} — use another folder",
                    manifest.seed,
                    manifest.objects_file,
                    manifest.generator,
                    settings.seed,
                    settings.objects_file,
                    generator
                ),
            ));
        }
        manifest
    } else {
        Manifest::new(settings.seed, &settings.objects_file, &generator)
    };
    let mine: Vec<&Unit> = plan
        .units
        .iter()
        .filter(|unit| match settings.shard {
            Some((index, count)) => unit.index % count == index,
            None => true,
        })
        .collect();
    let done = done_units(&manifest, &done_path);
    let todo: Vec<&Unit> = mine
        .iter()
        .copied()
        .filter(|unit| !done.contains(&unit_prefix(unit)))
        .collect();
    let resumed = mine.len() - todo.len();
    let model =
        RobotModel::own().map_err(|error| DatasetError::at("own URDF", error.to_string()))?;
    let next = AtomicUsize::new(0);
    let (send, receive) = mpsc::channel::<Result<UnitResult, DatasetError>>();
    let mut unreachable = 0;
    let mut similar = 0;
    let mut first_error = None;
    let mut units_run = 0;
    std::thread::scope(|scope| {
        for _ in 0..settings.jobs.max(1).min(todo.len().max(1)) {
            let send = send.clone();
            let (todo, next, model, plan) = (&todo, &next, &model, &plan);
            scope.spawn(move || loop {
                if stop.load(Ordering::Relaxed) {
                    break;
                }
                let index = next.fetch_add(1, Ordering::Relaxed);
                let Some(unit) = todo.get(index) else { break };
                let result = run_unit(unit, plan, settings, model);
                let failed = result.is_err();
                if send.send(result).is_err() || failed {
                    break;
                }
            });
        }
        drop(send);
        let mut kept_total = manifest.kept().count();
        let mut trials_total = manifest.trials.len();
        for result in receive {
            match result {
                Ok(result) => {
                    units_run += 1;
                    unreachable += result.unreachable;
                    similar += result.similar;
                    kept_total += result.trials.iter().filter(|t| t.is_kept()).count();
                    trials_total += result.trials.len();
                    manifest.trials.extend(result.trials);
                    manifest.trials.sort_by(|a, b| a.id.cmp(&b.id));
                    let saved = manifest
                        .save(&manifest_path)
                        .and_then(|()| append_line(&done_path, &unit_prefix(&result.unit)));
                    if let Err(error) = saved {
                        first_error.get_or_insert(error);
                        stop.store(true, Ordering::Relaxed);
                    }
                    progress(
                        resumed + units_run,
                        mine.len(),
                        &result.unit.object.name,
                        kept_total,
                        trials_total,
                    );
                }
                Err(error) => {
                    first_error.get_or_insert(error);
                    stop.store(true, Ordering::Relaxed);
                }
            }
        }
    });
    if let Some(error) = first_error {
        return Err(error);
    }
    Ok(GenerateReport {
        manifest: manifest_path,
        per_object: yields(&mine, &manifest),
        object_order: plan
            .objects
            .iter()
            .map(|o| (o.name.clone(), kind_name(&o.shape).to_string()))
            .collect(),
        units_run,
        units_resumed: resumed,
        unreachable,
        similar,
    })
}

fn append_line(path: &Path, line: &str) -> Result<(), DatasetError> {
    use std::io::Write;
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|error| DatasetError::at(path.display(), format!("cannot open it: {error}")))?;
    writeln!(file, "{line}")
        .and_then(|()| file.sync_data())
        .map_err(|error| DatasetError::at(path.display(), format!("cannot write it: {error}")))
}
