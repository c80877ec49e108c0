//! The trial list of an evaluation, deterministic in the seed: objects × placements (drawn
//! from each object's range) × trials × variants, each trial with its own sampling seed — the
//! same for every variant, so the rows compare the same placements and draws. `--shard I/N`
//! takes every N-th trial from the I-th; a trial's record says everything it was.

use std::str::FromStr;

use anyhow::Result;
use bdg_sim::{CatalogueObject, Placement};
use serde::{Deserialize, Serialize};

use super::variant::Variant;
use crate::outcome::Cause;

/// One part of a sharded evaluation: the `index`-th of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 0-based part.
    pub index: usize,
    /// Number of parts.
    pub count: usize,
}

impl Shard {
    /// Everything.
    pub const WHOLE: Shard = Shard { index: 0, count: 1 };

    /// Whether trial `index` belongs to this part.
    pub fn has(&self, index: usize) -> bool {
        index % self.count == self.index
    }
}

impl FromStr for Shard {
    type Err = anyhow::Error;

    fn from_str(text: &str) -> Result<Self> {
        let (index, count) = crate::dataset_generate::parse_shard(text)?;
        Ok(Shard { index, count })
    }
}

/// One planned trial.
#[derive(Clone, Debug, PartialEq)]
pub struct PlannedTrial {
    /// Position in the whole plan (the same in every shard).
    pub index: usize,
    /// The variant.
    pub variant: Variant,
    /// The object.
    pub object: CatalogueObject,
    /// Which of the object's placements.
    pub placement_index: usize,
    /// Where it stands.
    pub placement: Placement,
    /// Which trial at that placement.
    pub trial: usize,
    /// Seed of the sampler and the camera noise.
    pub seed: u64,
}

impl PlannedTrial {
    /// Its placement as a record states it: x, y (m) and yaw (degrees), torso frame.
    pub fn placement_xy_yaw(&self) -> [f64; 3] {
        [
            self.placement.x_m,
            self.placement.y_m,
            self.placement.yaw_rad.to_degrees(),
        ]
    }
}

/// A 64-bit mix (splitmix64's finaliser): seeds of neighbouring trials share no bits.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The seed of trial `trial` at placement `placement` of `object`: from the evaluation's seed;
/// 63 bits, so that TOML (signed 64-bit integers) holds it.
pub fn trial_seed(seed: u64, object: &str, placement: usize, trial: usize) -> u64 {
    let name = object.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
        (h ^ b as u64).wrapping_mul(0x100_0000_01b3)
    });
    mix(seed ^ mix(name ^ mix(((placement as u64) << 32) | trial as u64))) >> 1
}

/// The whole plan: for each object, placement and trial, every variant.
pub fn plan(
    objects: &[CatalogueObject],
    variants: &[Variant],
    placements: usize,
    trials: usize,
    seed: u64,
) -> Vec<PlannedTrial> {
    let mut all = Vec::new();
    for object in objects {
        for (placement_index, placement) in
            object.placements(placements, seed).into_iter().enumerate()
        {
            for trial in 0..trials {
                let trial_seed = trial_seed(seed, &object.name, placement_index, trial);
                for variant in variants {
                    all.push(PlannedTrial {
                        index: all.len(),
                        variant: *variant,
                        object: object.clone(),
                        placement_index,
                        placement,
                        trial,
                        seed: trial_seed,
                    });
                }
            }
        }
    }
    all
}

/// What one trial gave: everything it was and how it ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    /// Position in the plan.
    pub index: usize,
    /// Variant name.
    pub variant: String,
    /// Object name.
    pub object: String,
    /// Which of the object's placements.
    pub placement_index: usize,
    /// The placement: x, y (m) and yaw (degrees), torso frame.
    pub placement_xy_yaw: [f64; 3],
    /// Which trial at the placement.
    pub trial: usize,
    /// Sampling and camera-noise seed.
    pub seed: u64,
    /// Lifted ≥ 5 cm and held 2 s within 30 s, and the executor reported Done.
    pub success: bool,
    /// Why not (None on success).
    pub cause: Option<Cause>,
    /// The trial's last line.
    pub summary: String,
    /// Highest lift, m.
    pub max_lift_m: f64,
    /// Longest steady hold, s.
    pub hold_s: f64,
    /// Simulated time from the goal to success (or the end), s.
    pub elapsed_s: f64,
    /// Largest drift of the object against the palms within a hold, m.
    pub max_drift_m: f64,
    /// Largest turn of the object within a hold, degrees.
    pub max_rotation_deg: f64,
    /// Wall-clock time of the trial, s (not part of the tables: they are the same for a seed).
    pub wall_s: f64,
    /// The recording, when kept.
    pub recording: Option<String>,
    /// The git revision the trial's `bdg` was built from (empty in records written before it
    /// was kept): a folder grown over several builds says which of its trials each one ran.
    #[serde(default)]
    pub revision: String,
}

impl TrialRecord {
    /// What `trial` is, nothing yet of how it ended (not a success, no cause, nothing
    /// measured): the base every record of it is made from.
    pub fn of(trial: &PlannedTrial) -> TrialRecord {
        TrialRecord {
            index: trial.index,
            variant: trial.variant.name.to_string(),
            object: trial.object.name.clone(),
            placement_index: trial.placement_index,
            placement_xy_yaw: trial.placement_xy_yaw(),
            trial: trial.trial,
            seed: trial.seed,
            success: false,
            cause: None,
            summary: String::new(),
            max_lift_m: 0.0,
            hold_s: 0.0,
            elapsed_s: 0.0,
            max_drift_m: 0.0,
            max_rotation_deg: 0.0,
            wall_s: 0.0,
            recording: None,
            revision: bdg_record::GIT_REVISION.to_string(),
        }
    }

    /// Whether this record is the result of `planned`: the same variant, object, placement,
    /// trial and seed, wherever the trial stood in the plan of the run that made it (a plan
    /// with more trials per placement or more variants holds the same trials at other
    /// positions, so a folder can grow towards the whole protocol).
    pub fn answers(&self, planned: &PlannedTrial) -> bool {
        let same_placement = self
            .placement_xy_yaw
            .iter()
            .zip(planned.placement_xy_yaw())
            .all(|(recorded, planned)| (recorded - planned).abs() <= 1e-9);
        self.variant == planned.variant.name
            && self.object == planned.object.name
            && self.placement_index == planned.placement_index
            && same_placement
            && self.trial == planned.trial
            && self.seed == planned.seed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::variant::select;

    fn objects() -> Vec<CatalogueObject> {
        let (catalogue, _) = crate::dataset_generate::load_catalogue(None).unwrap();
        catalogue
            .split(bdg_sim::Split::Test)
            .into_iter()
            .take(2)
            .cloned()
            .collect()
    }

    #[test]
    fn the_plan_is_the_same_for_a_seed_and_differs_for_another() {
        let variants = select(&["full".into(), "no_squeeze".into()]).unwrap();
        let a = plan(&objects(), &variants, 5, 3, 2026);
        let b = plan(&objects(), &variants, 5, 3, 2026);
        let c = plan(&objects(), &variants, 5, 3, 2027);
        assert_eq!(a.len(), 2 * 5 * 3 * 2);
        assert_eq!(a, b);
        assert_ne!(a, c);
        // Every variant sees the same placement and seed; trials of one placement differ.
        assert_eq!(a[0].seed, a[1].seed);
        assert_eq!(a[0].placement, a[1].placement);
        assert_ne!(a[0].seed, a[2].seed);
        assert_eq!(a[0].placement, a[2].placement);
        for (i, trial) in a.iter().enumerate() {
            assert_eq!(trial.index, i);
            assert!(trial.object.contains(&trial.placement));
        }
    }

    #[test]
    fn shards_are_disjoint_and_cover_the_plan() {
        let shards: Vec<Shard> = (0..3).map(|i| format!("{i}/3").parse().unwrap()).collect();
        for index in 0..50 {
            assert_eq!(shards.iter().filter(|s| s.has(index)).count(), 1);
        }
        for bad in ["3/3", "1", "a/2", "0/0", "-1/2"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
    }
}
