//! The rows of the evaluation: each a set of configuration switches on the one pipeline —
//! executor stages off, the sampler or candidate count, the grasp's source, what the camera
//! gives, the object's physics — never a copy of the pipeline.

use std::path::{Path, PathBuf};

use anyhow::{bail, Result};
use bdg_inference::serve::Synthesis;
use bdg_sim::SceneConfig;
use shm_schema::Side;

use crate::config::StackConfig;

/// What a variant changes in the world the robot meets (the scene), never in the robot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Perturbation {
    /// The camera's true mount off its calibrated pose: (translation m, rotation deg).
    pub camera_error: Option<(f64, f64)>,
    /// Depth noise × this.
    pub depth_noise_factor: f64,
    /// Object friction × this.
    pub friction_factor: f64,
    /// Object mass × this.
    pub mass_factor: f64,
}

impl Perturbation {
    /// Nothing changed.
    pub const NONE: Perturbation = Perturbation {
        camera_error: None,
        depth_noise_factor: 1.0,
        friction_factor: 1.0,
        mass_factor: 1.0,
    };
}

/// One row of the evaluation table.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Variant {
    /// Name in tables, JSON and `--variants`.
    pub name: &'static str,
    /// What it is, for `--help` and the README.
    pub about: &'static str,
    /// Executor stages switched off (names of `[executor.stages]`).
    pub stages_off: &'static [&'static str],
    /// Executor switches the shipped configuration leaves off, switched on (`bdg demo --enable`).
    pub stages_on: &'static [&'static str],
    /// Sampler instead of `[inference] sampler`.
    pub sampler: Option<&'static str>,
    /// Candidates per cloud instead of `[inference] candidates`.
    pub candidates: Option<usize>,
    /// Where the grasp comes from instead of `[inference] synthesis`.
    pub synthesis: Option<Synthesis>,
    /// Whether the samples are refined instead of `[inference.refine] enabled`.
    pub refine: Option<bool>,
    /// Another checkpoint shipped beside the default one (a file name in `inference/models/`)
    /// instead of the evaluation's model.
    pub model_file: Option<&'static str>,
    /// The single-hand baseline with this hand ([`StackConfig::use_single_hand`]).
    pub single_hand: Option<Side>,
    /// The cloud is the object's whole surface, published by the evaluator in perception's
    /// place (an oracle: what no single camera view gives).
    pub full_observation: bool,
    /// What changes in the scene.
    pub perturbation: Perturbation,
}

const fn variant(name: &'static str, about: &'static str) -> Variant {
    Variant {
        name,
        about,
        stages_off: &[],
        stages_on: &[],
        sampler: None,
        candidates: None,
        synthesis: None,
        refine: None,
        model_file: None,
        single_hand: None,
        full_observation: false,
        perturbation: Perturbation::NONE,
    }
}

const CAMERA_ERROR: Option<(f64, f64)> = Some((0.01, 1.0));

/// The checkpoint trained by the `cpu` preset on the paper-size dataset, shipped beside the
/// default one (trained on the ≥ 2000-grasp set).
pub const PAPER_SIZE_MODEL: &str = "cpu-paper.safetensors";

/// Every variant, in table order.
pub const VARIANTS: &[Variant] = &[
    variant("full", "the full system: single view, DDIM-20, samples refined, best of 16, every stage"),
    Variant {
        refine: Some(false),
        ..variant(
            "no_refine",
            "without the refinement: the samples ranked as the network made them (palms not moved onto the faces seen)",
        )
    },
    Variant {
        stages_off: &["squeeze"],
        ..variant("no_squeeze", "without arm squeezing")
    },
    Variant {
        stages_off: &["finger_close"],
        ..variant("no_finger_adjust", "without finger adjustment (fingers stay at the preshape)")
    },
    Variant {
        stages_off: &["approach"],
        ..variant("no_planning", "without motion planning (straight from q0 to q*)")
    },
    Variant {
        stages_off: &["slip_recovery", "lift_slip_recovery"],
        ..variant(
            "no_slip_recovery",
            "without the slip recovery, in the lift and the hold (re-squeeze and re-close on a detected slip)",
        )
    },
    Variant {
        stages_off: &["lift_slip_recovery"],
        ..variant(
            "no_lift_slip_recovery",
            "without the slip recovery in the lift, the hold's kept (the lift does not pause to re-squeeze on a slip)",
        )
    },
    Variant {
        synthesis: Some(Synthesis::Analytic),
        ..variant(
            "no_ddpm",
            "without DDPM: palms symmetric about the cloud's centroid, hands open (analytic, from the cloud only)",
        )
    },
    Variant {
        single_hand: Some(Side::Right),
        ..variant(
            "single_hand",
            "single-hand baseline: the right hand pinches the top edge on its own side, thumb opposing the fingers, the left arm at rest; weight-only load check (from the cloud only)",
        )
    },
    Variant {
        model_file: Some(PAPER_SIZE_MODEL),
        ..variant(
            "paper_size_model",
            "the model trained on the paper-size dataset (352 grasps) instead of the ≥ 2000-grasp one",
        )
    },
    Variant {
        full_observation: true,
        ..variant("full_observation", "the cloud sampled from the object's whole surface")
    },
    Variant {
        full_observation: true,
        stages_off: &["approach", "squeeze", "finger_close"],
        ..variant(
            "bimangrasp",
            "BimanGrasp-style: full observation, no motion planning, no squeeze or finger refinement",
        )
    },
    Variant {
        sampler: Some("ddim-10"),
        ..variant("ddim10", "DDIM with 10 steps")
    },
    Variant {
        sampler: Some("ddpm"),
        ..variant("ddpm200", "the 200-step ancestral sampler")
    },
    Variant {
        candidates: Some(1),
        ..variant("best_of_1", "one candidate instead of the best of 16")
    },
    Variant {
        perturbation: Perturbation {
            camera_error: CAMERA_ERROR,
            ..Perturbation::NONE
        },
        ..variant("camera_offset", "the camera's mount off its calibration by 1 cm and 1°")
    },
    Variant {
        perturbation: Perturbation {
            depth_noise_factor: 2.0,
            ..Perturbation::NONE
        },
        ..variant("depth_noise_x2", "depth noise doubled")
    },
    Variant {
        perturbation: Perturbation {
            friction_factor: 0.7,
            ..Perturbation::NONE
        },
        ..variant("friction_x0.7", "object friction × 0.7")
    },
    Variant {
        perturbation: Perturbation {
            mass_factor: 1.5,
            ..Perturbation::NONE
        },
        ..variant("mass_x1.5", "object mass × 1.5")
    },
    Variant {
        perturbation: Perturbation {
            camera_error: CAMERA_ERROR,
            depth_noise_factor: 2.0,
            friction_factor: 0.7,
            mass_factor: 1.5,
        },
        ..variant("all_perturbations", "camera offset, depth noise × 2, friction × 0.7, mass × 1.5 together")
    },
];

/// The variants `bdg eval --quick` runs.
pub const QUICK_VARIANTS: [&str; 3] = ["full", "no_squeeze", "no_planning"];

/// The variants named (all when `names` is empty), in table order; an unknown name is an
/// error listing the known ones.
pub fn select(names: &[String]) -> Result<Vec<Variant>> {
    for name in names {
        if !VARIANTS.iter().any(|v| v.name == name) {
            let known: Vec<&str> = VARIANTS.iter().map(|v| v.name).collect();
            bail!("unknown variant '{name}': use any of {}", known.join(", "));
        }
    }
    Ok(VARIANTS
        .iter()
        .filter(|v| names.is_empty() || names.iter().any(|n| n == v.name))
        .copied()
        .collect())
}

/// A variant by name.
#[cfg(test)]
pub fn by_name(name: &str) -> Option<Variant> {
    VARIANTS.iter().find(|v| v.name == name).copied()
}

impl Variant {
    /// The checkpoint this variant runs: its own shipped file beside `model` (the evaluation's
    /// checkpoint), else `model`.
    pub fn model(&self, model: &Path) -> PathBuf {
        match self.model_file {
            Some(file) => bdg_inference::serve::shipped_model_path().with_file_name(file),
            None => model.to_path_buf(),
        }
    }

    /// The stack configuration of this variant, from the base one; `seed` seeds the sampler.
    pub fn apply_to_config(&self, config: &mut StackConfig, seed: u64) -> Result<()> {
        crate::demo::apply_enabled(config, self.stages_on)?;
        crate::demo::apply_disabled(
            config,
            &self
                .stages_off
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>(),
        )?;
        if let Some(sampler) = self.sampler {
            config.inference.sampler = sampler.to_string();
        }
        if let Some(candidates) = self.candidates {
            config.inference.candidates = candidates;
        }
        if let Some(synthesis) = self.synthesis {
            config.inference.synthesis = synthesis;
        }
        if let Some(refine) = self.refine {
            config.inference.refine.enabled = refine;
        }
        if let Some(side) = self.single_hand {
            config.use_single_hand(side);
        }
        config.inference.seed = seed;
        if self.full_observation {
            // The cloud comes from the evaluator: no perception inside bdg-inference either.
            config.launch.inference_with_perception = false;
        }
        config.executor.validate()?;
        config.check_hands()?;
        Ok(())
    }

    /// The scene of this variant, from the placement's; `seed` seeds the camera's noise.
    pub fn apply_to_scene(&self, scene: &mut SceneConfig, seed: u64) -> Result<()> {
        let p = &self.perturbation;
        scene.camera.noise_seed = seed;
        scene.camera.depth_noise_per_m *= p.depth_noise_factor;
        scene.object.friction *= p.friction_factor;
        scene.object.mass_kg *= p.mass_factor;
        if let Some((offset_m, angle_deg)) = p.camera_error {
            // Along the camera link's left and up axes at once (across the view, not along it),
            // and a turn about both: an error of the stated size that moves the cloud.
            let each_m = offset_m / 2f64.sqrt();
            let each_rad = angle_deg.to_radians() / 2f64.sqrt();
            scene.camera.calibration_error_xyz_m = [0.0, each_m, each_m];
            scene.camera.calibration_error_rpy_rad = [0.0, each_rad, each_rad];
        }
        scene.validate()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_quick_ones_exist() {
        let mut names: Vec<_> = VARIANTS.iter().map(|v| v.name).collect();
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), VARIANTS.len());
        for name in QUICK_VARIANTS {
            assert!(by_name(name).is_some(), "{name}");
        }
    }

    #[test]
    fn unknown_variant_is_an_error_naming_the_known_ones() {
        let error = select(&["fulll".to_string()]).unwrap_err().to_string();
        assert!(
            error.contains("fulll") && error.contains("no_squeeze"),
            "{error}"
        );
        assert_eq!(select(&[]).unwrap().len(), VARIANTS.len());
        let picked = select(&["no_planning".into(), "full".into()]).unwrap();
        // Table order, not the order asked.
        assert_eq!(picked[0].name, "full");
        assert_eq!(picked[1].name, "no_planning");
    }

    #[test]
    fn each_switch_reaches_the_configuration_and_the_scene() {
        let (base, _) = StackConfig::load(None).unwrap();
        let mut config = base.clone();
        by_name("no_squeeze")
            .unwrap()
            .apply_to_config(&mut config, 7)
            .unwrap();
        assert!(!config.executor.stages.squeeze && config.executor.stages.finger_close);
        assert_eq!(config.inference.seed, 7);
        let mut config = base.clone();
        by_name("no_ddpm")
            .unwrap()
            .apply_to_config(&mut config, 7)
            .unwrap();
        assert_eq!(config.inference.synthesis, Synthesis::Analytic);
        assert_eq!(config.executor.hands, bdg_rt::executor::HandsInUse::Both);
        let mut config = base.clone();
        by_name("single_hand")
            .unwrap()
            .apply_to_config(&mut config, 7)
            .unwrap();
        assert_eq!(config.inference.synthesis, Synthesis::SingleHandRight);
        assert_eq!(config.executor.hands, bdg_rt::executor::HandsInUse::Right);
        assert!(!config.executor.stages.squeeze && !config.executor.slip_recovery);
        assert!(config.executor.stages.finger_close && config.executor.stages.lift);
        let default_model = Path::new("/models/mine.safetensors");
        assert_eq!(by_name("full").unwrap().model(default_model), default_model);
        let other = by_name("paper_size_model").unwrap().model(default_model);
        assert_eq!(
            other,
            bdg_inference::serve::shipped_model_path().with_file_name(PAPER_SIZE_MODEL)
        );
        assert!(other.is_file(), "{} is not shipped", other.display());
        let mut config = base.clone();
        by_name("best_of_1")
            .unwrap()
            .apply_to_config(&mut config, 7)
            .unwrap();
        assert_eq!(config.inference.candidates, 1);
        assert!(base.inference.refine.enabled);
        let mut config = base.clone();
        by_name("no_refine")
            .unwrap()
            .apply_to_config(&mut config, 7)
            .unwrap();
        assert!(!config.inference.refine.enabled);
        // The lift's recovery alone off, or both.
        assert!(base.executor.lift_slip_recovery && base.executor.slip_recovery);
        let mut config = base.clone();
        by_name("no_lift_slip_recovery")
            .unwrap()
            .apply_to_config(&mut config, 7)
            .unwrap();
        assert!(!config.executor.lift_slip_recovery && config.executor.slip_recovery);
        let mut config = base.clone();
        by_name("no_slip_recovery")
            .unwrap()
            .apply_to_config(&mut config, 7)
            .unwrap();
        assert!(!config.executor.slip_recovery && !config.executor.lift_slip_recovery);

        let base_scene = SceneConfig::default();
        let mut scene = base_scene.clone();
        by_name("all_perturbations")
            .unwrap()
            .apply_to_scene(&mut scene, 3)
            .unwrap();
        assert!((scene.object.friction - 0.7 * base_scene.object.friction).abs() < 1e-12);
        assert!((scene.object.mass_kg - 1.5 * base_scene.object.mass_kg).abs() < 1e-12);
        assert!(
            (scene.camera.depth_noise_per_m - 2.0 * base_scene.camera.depth_noise_per_m).abs()
                < 1e-12
        );
        let offset: f64 = scene
            .camera
            .calibration_error_xyz_m
            .iter()
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt();
        assert!((offset - 0.01).abs() < 1e-12, "{offset}");
        let mut scene = base_scene.clone();
        by_name("full")
            .unwrap()
            .apply_to_scene(&mut scene, 3)
            .unwrap();
        assert_eq!(scene.camera.noise_seed, 3);
        scene.camera.noise_seed = base_scene.camera.noise_seed;
        assert_eq!(scene, base_scene);
    }
}
