//! The `[inference]` table of the stack's TOML: how `bdg-inference` synthesises, samples, ranks
//! and gates. Command-line options override it.

use std::fmt;
use std::path::PathBuf;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use shm_schema::{Side, MAX_GRASPS};

use crate::error::InferenceError;
use crate::model::Sampler;
use crate::rank::{RankConfig, RefineConfig};

/// Most candidates sampled per cloud: the ranking's best [`MAX_GRASPS`] of them go into the
/// set. Sampling and ranking cost grows with the count (DDIM-20: 12 ms for 16, 47 ms for 64 on
/// this project's 2-core machine, README).
pub const MAX_SAMPLES: usize = 4 * MAX_GRASPS;

/// What makes a cloud's candidates: one switch, so the baseline is the same serving pipeline
/// (gate, cloud checks, ranking, GraspSet) with only the synthesis swapped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Synthesis {
    /// The learned model: PointNet++ encoder and the DDPM's sampler (needs a checkpoint).
    #[default]
    Ddpm,
    /// The "without DDPM" baseline: one candidate, the analytic grasp of the cloud's geometry
    /// (`bdg_model::grasp::analytic_grasp` on `ObjectGeometry::from_cloud`, palms symmetric
    /// about its centre) with both hands fully open. No checkpoint is loaded.
    Analytic,
    /// The single-hand baseline with the left hand: one candidate, the left hand pinching the
    /// cloud's top edge on its own side, thumb opposing the fingers
    /// (`bdg_model::grasp::one_hand_grasp`), for an executor with `hands = "left"`. No
    /// checkpoint, and not the bimanual ranking (it scores two palms facing each other).
    #[serde(rename = "single_hand_left")]
    SingleHandLeft,
    /// The same with the right hand (`hands = "right"`).
    #[serde(rename = "single_hand_right")]
    SingleHandRight,
}

impl Synthesis {
    /// Its name in the TOML and on the command line.
    pub const fn name(self) -> &'static str {
        match self {
            Synthesis::Ddpm => "ddpm",
            Synthesis::Analytic => "analytic",
            Synthesis::SingleHandLeft => "single_hand_left",
            Synthesis::SingleHandRight => "single_hand_right",
        }
    }

    /// Whether it samples the learned model (the others load no checkpoint).
    pub const fn needs_model(self) -> bool {
        matches!(self, Synthesis::Ddpm)
    }

    /// The one hand a single-hand synthesis grasps with (None: both).
    pub const fn single_hand(self) -> Option<Side> {
        match self {
            Synthesis::SingleHandLeft => Some(Side::Left),
            Synthesis::SingleHandRight => Some(Side::Right),
            Synthesis::Ddpm | Synthesis::Analytic => None,
        }
    }
}

impl fmt::Display for Synthesis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Synthesis {
    type Err = InferenceError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        match text {
            "ddpm" => Ok(Synthesis::Ddpm),
            "analytic" => Ok(Synthesis::Analytic),
            "single_hand_left" => Ok(Synthesis::SingleHandLeft),
            "single_hand_right" => Ok(Synthesis::SingleHandRight),
            other => Err(InferenceError::Config(format!(
                "synthesis = \"{other}\" is none of \"ddpm\" (the learned model), \"analytic\" \
                 (the model-free baseline), \"single_hand_left\" or \"single_hand_right\" (the \
                 single-hand baseline)"
            ))),
        }
    }
}

/// How `bdg-inference` serves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ServeConfig {
    /// `ddpm` (the learned model) or `analytic` (the baseline without DDPM; `model`, `sampler`,
    /// `candidates` and `seed` are then unused).
    pub synthesis: Synthesis,
    /// Checkpoint (`NAME.safetensors`, `NAME.json` beside it); absent: the shipped one
    /// ([`super::shipped_model_path`]).
    pub model: Option<PathBuf>,
    /// `ddim-S` (deterministic, S steps) or `ddpm` (ancestral, every step).
    pub sampler: String,
    /// Candidates sampled and ranked per cloud, 1..=[`MAX_SAMPLES`]; the best
    /// [`MAX_GRASPS`] go into the set (a GraspSet holds 16).
    pub candidates: usize,
    /// Seed of the sampler's noise and the cloud's resampling (one generator per process).
    pub seed: u64,
    /// An executor status older than this is no executor: nothing is served, ms.
    pub max_status_age_ms: f64,
    /// Executor cycles to wait for its answer to a published set (a goal taken, a rejection
    /// counted) before serving again regardless.
    pub response_cycles: u64,
    /// The ranking.
    pub rank: RankConfig,
    /// The refinement of the network's samples before the ranking (`[inference.refine]`).
    pub refine: RefineConfig,
}

impl Default for ServeConfig {
    fn default() -> Self {
        ServeConfig {
            synthesis: Synthesis::Ddpm,
            model: None,
            sampler: "ddim-20".into(),
            candidates: MAX_GRASPS,
            seed: 0,
            max_status_age_ms: 500.0,
            response_cycles: 50,
            rank: RankConfig::default(),
            refine: RefineConfig::default(),
        }
    }
}

impl ServeConfig {
    /// The sampler, parsed.
    pub fn sampler(&self) -> Result<Sampler, InferenceError> {
        self.sampler.parse()
    }

    /// Every value usable.
    pub fn validate(&self) -> Result<(), InferenceError> {
        self.sampler()?;
        if !(1..=MAX_SAMPLES).contains(&self.candidates) {
            return Err(InferenceError::Config(format!(
                "candidates = {} is outside 1..={MAX_SAMPLES} (sampled per cloud; the best \
                 {MAX_GRASPS} go into the set)",
                self.candidates
            )));
        }
        if !(self.max_status_age_ms.is_finite() && self.max_status_age_ms > 0.0) {
            return Err(InferenceError::Config(format!(
                "max_status_age_ms = {} ms must be finite and positive",
                self.max_status_age_ms
            )));
        }
        if self.response_cycles == 0 {
            return Err(InferenceError::Config(
                "response_cycles = 0: the executor needs at least one cycle to answer".into(),
            ));
        }
        self.rank.validate()?;
        self.refine.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid_and_a_table_round_trips() {
        let config = ServeConfig::default();
        config.validate().expect("defaults");
        assert_eq!(config.sampler().expect("sampler"), Sampler::Ddim(20));
        let text = "sampler = \"ddpm\"\ncandidates = 4\n[rank]\nmin_facing_cos = 0.7\n\
                    [refine]\nenabled = false\nbelow_top_m = 0.02\n";
        let read: ServeConfig = toml::from_str(text).expect("parses");
        assert_eq!(read.candidates, 4);
        assert_eq!(read.rank.min_facing_cos, 0.7);
        assert!(config.refine.enabled && !read.refine.enabled);
        assert_eq!(read.refine.below_top_m, 0.02);
        read.validate().expect("valid");
        assert_eq!(read.sampler().expect("sampler"), Sampler::Ancestral);
        let back: ServeConfig =
            toml::from_str(&toml::to_string(&read).expect("writes")).expect("reads back");
        assert_eq!(back, read);
    }

    #[test]
    fn bad_values_are_refused_naming_the_field() {
        for (config, field) in [
            (
                ServeConfig {
                    candidates: MAX_SAMPLES + 1,
                    ..ServeConfig::default()
                },
                "candidates",
            ),
            (
                ServeConfig {
                    sampler: "ddim-0".into(),
                    ..ServeConfig::default()
                },
                "sampler",
            ),
            (
                ServeConfig {
                    max_status_age_ms: f64::NAN,
                    ..ServeConfig::default()
                },
                "max_status_age_ms",
            ),
            (
                ServeConfig {
                    refine: RefineConfig {
                        max_turn_rad: f64::NAN,
                        ..RefineConfig::default()
                    },
                    ..ServeConfig::default()
                },
                "max_turn_rad",
            ),
        ] {
            let error = config.validate().expect_err(field);
            assert!(error.to_string().contains(field), "{error}");
        }
        assert!(toml::from_str::<ServeConfig>("candidate = 3\n").is_err());
    }

    #[test]
    fn the_synthesis_switch_reads_ddpm_by_default_analytic_when_named_and_refuses_others() {
        assert_eq!(ServeConfig::default().synthesis, Synthesis::Ddpm);
        let read: ServeConfig = toml::from_str("synthesis = \"analytic\"\n").expect("parses");
        assert_eq!(read.synthesis, Synthesis::Analytic);
        let text = toml::to_string(&read).expect("writes");
        assert!(text.contains("synthesis = \"analytic\""), "{text}");
        assert!(toml::from_str::<ServeConfig>("synthesis = \"ddim\"\n").is_err());
        let read: ServeConfig =
            toml::from_str("synthesis = \"single_hand_right\"\n").expect("parses");
        assert_eq!(read.synthesis.single_hand(), Some(Side::Right));
        assert!(!read.synthesis.needs_model());
        for synthesis in [
            Synthesis::Ddpm,
            Synthesis::Analytic,
            Synthesis::SingleHandLeft,
            Synthesis::SingleHandRight,
        ] {
            assert_eq!(
                synthesis.name().parse::<Synthesis>().expect("parses"),
                synthesis
            );
        }
        let error = "none".parse::<Synthesis>().expect_err("unknown");
        assert!(
            error.to_string().contains("synthesis = \"none\""),
            "{error}"
        );
    }
}
