//! What a generation reports: per object and per kind, the placements that yielded a grasp.

use std::collections::BTreeMap;
use std::path::PathBuf;

use super::{unit_prefix, Unit};
use crate::manifest::{Manifest, Trial};

/// Per object: placements tried and how many yielded a kept grasp.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Yield {
    /// Placements of the plan (of this shard).
    pub placements: usize,
    /// Of those, with at least one kept grasp.
    pub yielded: usize,
    /// Kept grasps.
    pub grasps: usize,
    /// Trials run.
    pub trials: usize,
}

impl Yield {
    /// Fraction of placements that yielded a grasp.
    pub fn fraction(&self) -> f64 {
        if self.placements == 0 {
            0.0
        } else {
            self.yielded as f64 / self.placements as f64
        }
    }
}

/// What a generation did.
#[derive(Clone, Debug)]
pub struct GenerateReport {
    /// The manifest's path.
    pub manifest: PathBuf,
    /// Per object (name → yield), catalogue order kept in `object_order`.
    pub per_object: BTreeMap<String, Yield>,
    /// Objects in catalogue order, with their kind.
    pub object_order: Vec<(String, String)>,
    /// Units run now (not resumed).
    pub units_run: usize,
    /// Units already in the manifest.
    pub units_resumed: usize,
    /// Proposals the analytic grasp could not solve (this run).
    pub unreachable: usize,
    /// Proposals not run because their goal was not distinct from a kept grasp's (this run).
    pub similar: usize,
}

impl GenerateReport {
    /// Per kind: (kind, yield summed over its objects).
    pub fn per_kind(&self) -> Vec<(String, Yield)> {
        let mut kinds: BTreeMap<String, Yield> = BTreeMap::new();
        for (name, kind) in &self.object_order {
            if let Some(y) = self.per_object.get(name) {
                let sum = kinds.entry(kind.clone()).or_default();
                sum.placements += y.placements;
                sum.yielded += y.yielded;
                sum.grasps += y.grasps;
                sum.trials += y.trials;
            }
        }
        kinds.into_iter().collect()
    }

    /// The report as Markdown tables: per kind, then per object.
    pub fn markdown(&self) -> String {
        let mut text = String::from(
            "| kind | placements | yielded a grasp | fraction | grasps kept | trials run |\n|---|---:|---:|---:|---:|---:|\n",
        );
        for (kind, y) in self.per_kind() {
            text.push_str(&format!(
                "| {kind} | {} | {} | {:.0} % | {} | {} |\n",
                y.placements,
                y.yielded,
                100.0 * y.fraction(),
                y.grasps,
                y.trials
            ));
        }
        text.push_str(
            "\n| object | kind | placements | yielded | fraction | grasps | trials |\n|---|---|---:|---:|---:|---:|---:|\n",
        );
        for (name, kind) in &self.object_order {
            if let Some(y) = self.per_object.get(name) {
                text.push_str(&format!(
                    "| {name} | {kind} | {} | {} | {:.0} % | {} | {} |\n",
                    y.placements,
                    y.yielded,
                    100.0 * y.fraction(),
                    y.grasps,
                    y.trials
                ));
            }
        }
        text
    }
}

/// The yields of `units` from the manifest's trials.
pub(super) fn yields(units: &[&Unit], manifest: &Manifest) -> BTreeMap<String, Yield> {
    let mut per_object: BTreeMap<String, Yield> = BTreeMap::new();
    for unit in units {
        let prefix = unit_prefix(unit);
        let trials: Vec<&Trial> = manifest
            .trials
            .iter()
            .filter(|t| t.id.starts_with(&prefix))
            .collect();
        let kept = trials.iter().filter(|t| t.is_kept()).count();
        let y = per_object.entry(unit.object.name.clone()).or_default();
        y.placements += 1;
        y.yielded += usize::from(kept > 0);
        y.grasps += kept;
        y.trials += trials.len();
    }
    per_object
}
