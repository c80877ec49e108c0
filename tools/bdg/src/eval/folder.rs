//! The evaluation's folder: the settings its trials depend on and the records of the trials
//! finished, kept across runs (resumed, grown to more trials or variants) and taken back by
//! any plan that holds them.

use std::io::{BufRead, BufReader};
use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use super::plan::{PlannedTrial, TrialRecord};

/// What a run's trials depend on. A folder resumed with other objects, placements, seed,
/// model or configuration is refused; more (or fewer) trials per placement or other variants
/// are the same trials at other positions of the plan, so the folder grows
/// ([`adopt_records`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub(super) struct Settings {
    pub(super) objects_file: String,
    pub(super) objects: Vec<String>,
    pub(super) variants: Vec<String>,
    pub(super) placements: usize,
    pub(super) trials: usize,
    pub(super) seed: u64,
    pub(super) model: String,
    pub(super) config: String,
}

impl Settings {
    /// What in `self` differs from `earlier` such that their trials are not the same ones
    /// (None when a run with `self` may take over `earlier`'s records).
    pub(super) fn differs_from(&self, earlier: &Settings) -> Option<&'static str> {
        [
            (self.objects_file != earlier.objects_file, "objects file"),
            (self.objects != earlier.objects, "objects"),
            (self.placements != earlier.placements, "placements"),
            (self.seed != earlier.seed, "seed"),
            (self.model != earlier.model, "model"),
            (self.config != earlier.config, "configuration"),
        ]
        .into_iter()
        .find_map(|(differs, what)| differs.then_some(what))
    }
}

/// The file beside trials.jsonl that keeps the records of trials the folder's current plan
/// does not hold (a variant not asked for this time), until a plan holds them again.
pub(super) const SET_ASIDE_RECORDS: &str = "trials-earlier.jsonl";

/// The records in `out` (trials.jsonl and [`SET_ASIDE_RECORDS`]) of trials in `plan`, each
/// re-indexed to its position there. trials.jsonl is rewritten with just those and the others
/// are kept aside, so trials.jsonl only ever holds trials of the settings beside it (what
/// `bdg eval merge` relies on) and nothing finished is lost. A repeated trial keeps its first
/// record.
pub(super) fn adopt_records(out: &Path, plan: &[PlannedTrial]) -> Result<Vec<TrialRecord>> {
    let current = out.join("trials.jsonl");
    let aside = out.join(SET_ASIDE_RECORDS);
    let mut adopted: Vec<TrialRecord> = Vec::new();
    let mut others: Vec<TrialRecord> = Vec::new();
    for mut record in read_records(&current)?
        .into_iter()
        .chain(read_records(&aside)?)
    {
        match plan.iter().find(|planned| record.answers(planned)) {
            Some(planned) if adopted.iter().all(|r| r.index != planned.index) => {
                record.index = planned.index;
                adopted.push(record);
            }
            Some(_) => {}
            None => others.push(record),
        }
    }
    if !others.is_empty() {
        println!(
            "bdg eval: {} records of trials this plan does not hold are kept in {}",
            others.len(),
            aside.display()
        );
    }
    for (records, path) in [(&adopted, &current), (&others, &aside)] {
        if records.is_empty() && !path.exists() {
            continue;
        }
        let mut lines = String::new();
        for record in records {
            lines.push_str(&serde_json::to_string(record)?);
            lines.push('\n');
        }
        let fresh = path.with_extension("jsonl.new");
        std::fs::write(&fresh, lines)
            .with_context(|| format!("cannot write {}", fresh.display()))?;
        std::fs::rename(&fresh, path)
            .with_context(|| format!("cannot replace {}", path.display()))?;
    }
    Ok(adopted)
}

pub(super) fn read_records(path: &Path) -> Result<Vec<TrialRecord>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let file =
        std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut records = Vec::new();
    for (number, line) in BufReader::new(file).lines().enumerate() {
        let line = line.with_context(|| format!("cannot read {}", path.display()))?;
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str(&line) {
            Ok(record) => records.push(record),
            // A line cut short by a kill is the last one: that trial is run again.
            Err(_) if line.ends_with('}') => {
                bail!("{} line {}: not a trial record", path.display(), number + 1)
            }
            Err(_) => {}
        }
    }
    Ok(records)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset_generate::load_catalogue;
    use crate::eval::{plan, variant};
    use bdg_sim::Split;

    fn held_out() -> Vec<bdg_sim::CatalogueObject> {
        let (catalogue, _) = load_catalogue(None).expect("the shipped catalogue");
        catalogue.split(Split::Test).into_iter().cloned().collect()
    }

    fn record_of(trial: &PlannedTrial) -> TrialRecord {
        TrialRecord {
            success: true,
            summary: format!("trial {}", trial.index),
            max_lift_m: 0.1,
            hold_s: 2.0,
            ..TrialRecord::of(trial)
        }
    }

    fn write_records(path: &Path, records: &[TrialRecord]) {
        let lines: String = records
            .iter()
            .map(|r| serde_json::to_string(r).expect("json") + "\n")
            .collect();
        std::fs::write(path, lines).expect("records written");
    }

    #[test]
    fn a_folder_grows_to_more_trials_and_variants_and_sets_aside_what_a_plan_does_not_hold() {
        let objects = held_out()[..2].to_vec();
        let names = |list: &[&str]| -> Vec<String> { list.iter().map(|s| s.to_string()).collect() };
        let full = variant::select(&names(&["full"])).expect("full");
        let both = variant::select(&names(&["full", "no_squeeze"])).expect("both");
        let squeeze_off = variant::select(&names(&["no_squeeze"])).expect("no_squeeze");
        let dir = std::env::temp_dir().join(format!("bdg-eval-adopt-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("folder");
        let current = dir.join("trials.jsonl");
        let aside = dir.join(SET_ASIDE_RECORDS);

        // One trial per placement of one variant, finished.
        let small = plan::plan(&objects, &full, 2, 1, 7);
        let finished: Vec<TrialRecord> = small.iter().map(record_of).collect();
        write_records(&current, &finished);

        // Three trials of two variants: the finished ones are its trial 0 of `full`, elsewhere.
        let big = plan::plan(&objects, &both, 2, 3, 7);
        let adopted = adopt_records(&dir, &big).expect("adopted");
        assert_eq!(adopted.len(), finished.len());
        for record in &adopted {
            let planned = &big[record.index];
            assert!(
                record.answers(planned),
                "{record:?} re-indexed to {planned:?}"
            );
            assert_eq!((planned.variant.name, planned.trial), ("full", 0));
        }
        assert!(
            finished
                .iter()
                .zip(&adopted)
                .any(|(a, b)| a.index != b.index),
            "the test must move some trial"
        );
        assert_eq!(read_records(&current).expect("read"), adopted);
        // The same seed of a trial of another seed's plan answers nothing.
        let other_seed = plan::plan(&objects, &full, 2, 1, 8);
        assert!(finished
            .iter()
            .all(|r| other_seed.iter().all(|t| !r.answers(t))));

        // A plan without `full` holds none of them: set aside, not lost …
        let kept = adopt_records(&dir, &plan::plan(&objects, &squeeze_off, 2, 3, 7))
            .expect("none adopted");
        assert!(kept.is_empty());
        assert!(read_records(&current).expect("read").is_empty());
        assert_eq!(read_records(&aside).expect("read").len(), finished.len());
        // … and taken back by a plan that holds them.
        assert_eq!(adopt_records(&dir, &big).expect("adopted again"), adopted);
        assert!(read_records(&aside).expect("read").is_empty());
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_resumed_folder_may_differ_in_trials_and_variants_only() {
        let base = Settings {
            objects_file: "objects/catalogue.toml".into(),
            objects: vec!["bucket".into(), "basin".into()],
            variants: vec!["full".into()],
            placements: 5,
            trials: 1,
            seed: 2026,
            model: "inference/models/cpu.safetensors".into(),
            config: "config/bdg.toml".into(),
        };
        let mut grown = base.clone();
        grown.trials = 3;
        grown.variants.push("no_squeeze".into());
        assert_eq!(grown.differs_from(&base), None);
        type Change = fn(&mut Settings);
        let changes: [(&str, Change); 6] = [
            ("objects file", |s| s.objects_file = "mine.toml".into()),
            ("objects", |s| drop(s.objects.pop())),
            ("placements", |s| s.placements = 4),
            ("seed", |s| s.seed = 1),
            ("model", |s| s.model = "other.safetensors".into()),
            ("configuration", |s| s.config = "other.toml".into()),
        ];
        for (what, change) in changes {
            let mut other = base.clone();
            change(&mut other);
            assert_eq!(other.differs_from(&base), Some(what));
        }
    }
}
