//! Checkpoints and training runs: a checkpoint round-trips bit for bit; a run interrupted and
//! resumed from its checkpoint ends bit for bit where an unbroken run ends; a damaged
//! checkpoint is one clear error naming the file.

use bdg_inference::checkpoint::{self, TrainingRecord};
use bdg_inference::config::{ModelConfig, Preset, TrainConfig};
use bdg_inference::{GraspModel, Trainer, TrainingSet};
use candle_core::Device;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shm_schema::DOF;

fn tiny_preset() -> Preset {
    Preset {
        name: "tiny".into(),
        model: ModelConfig::tiny(),
        train: TrainConfig {
            steps: 6,
            batch: 4,
            draws_per_cloud: 3,
            views_per_cloud: 2,
            validate_every: 2,
            checkpoint_every: 3,
            ..TrainConfig::cpu()
        },
    }
}

/// Boxes of several widths at several positions; joints a function of both.
fn data() -> TrainingSet {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut set = TrainingSet::default();
    for pair in 0..12 {
        let width = 0.15 + 0.02 * (pair % 4) as f32;
        let x = 0.4 + 0.01 * pair as f32;
        let cloud = (0..200)
            .map(|_| {
                [
                    x + rng.random_range(-0.1..0.1),
                    rng.random_range(-width..width),
                    rng.random_range(0.0..0.3),
                ]
            })
            .collect();
        let mut joints = [0.0; DOF];
        for (j, q) in joints.iter_mut().enumerate() {
            *q = 0.1 * (j % 3) as f64 + width as f64 - x as f64 * 0.5;
        }
        set.clouds.push(cloud);
        set.joints.push(joints);
        set.train.push(pair % 4 != 3);
    }
    set
}

fn record(trainer: &Trainer) -> TrainingRecord {
    TrainingRecord {
        preset: "tiny".into(),
        train: tiny_preset().train,
        seed: 9,
        step: trainer.step(),
        dataset_sha256: "test".into(),
        dataset_pairs: trainer.pairs(),
        git_revision: "test".into(),
        train_loss: None,
        validation_loss: None,
        elapsed_s: 0.0,
    }
}

fn weights(model: &GraspModel) -> Vec<(String, Vec<u32>)> {
    model
        .params()
        .vars()
        .iter()
        .map(|(name, var)| {
            let values = var
                .as_tensor()
                .flatten_all()
                .and_then(|t| t.to_vec1::<f32>())
                .expect("values");
            (name.clone(), values.iter().map(|v| v.to_bits()).collect())
        })
        .collect()
}

#[test]
fn a_checkpoint_round_trips_bit_for_bit_and_samples_the_same() {
    let preset = tiny_preset();
    let set = data();
    let mut trainer = Trainer::new(&preset, &set, 9, &Device::Cpu).expect("trainer");
    for _ in 0..3 {
        trainer.train_step().expect("step");
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("model.safetensors");
    checkpoint::save(trainer.model(), &record(&trainer), &path).expect("save");
    let (loaded, loaded_record) = checkpoint::load(&path, &Device::Cpu).expect("load");
    assert_eq!(weights(&loaded), weights(trainer.model()));
    assert_eq!(loaded.normalisation(), trainer.model().normalisation());
    assert_eq!(loaded_record, record(&trainer));
    let sample = |model: &GraspModel| {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let cloud = model.prepare(&set.clouds[0], &mut rng).expect("prepare");
        model
            .sample(&cloud, 4, bdg_inference::Sampler::Ddim(5), &mut rng)
            .expect("sample")
    };
    assert_eq!(sample(&loaded), sample(trainer.model()));
}

#[test]
fn a_resumed_run_ends_where_an_unbroken_run_ends() {
    let preset = tiny_preset();
    let set = data();
    let mut unbroken = Trainer::new(&preset, &set, 9, &Device::Cpu).expect("trainer");
    let mut losses = Vec::new();
    while !unbroken.finished() {
        losses.push(unbroken.train_step().expect("step"));
    }
    assert!(losses.iter().all(|l| l.is_finite()));

    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("model.safetensors");
    let state = dir.path().join("train-state.safetensors");
    let mut first = Trainer::new(&preset, &set, 9, &Device::Cpu).expect("trainer");
    for _ in 0..3 {
        first.train_step().expect("step");
    }
    checkpoint::save(first.model(), &record(&first), &path).expect("save");
    first.save_state(&state).expect("state");
    drop(first);
    let (model, saved) = checkpoint::load(&path, &Device::Cpu).expect("load");
    let mut resumed = Trainer::resume(model, &saved, &preset, &set, &state).expect("resume");
    assert_eq!(resumed.step(), 3);
    let mut resumed_losses = Vec::new();
    while !resumed.finished() {
        resumed_losses.push(resumed.train_step().expect("step"));
    }
    assert_eq!(resumed_losses, losses[3..].to_vec());
    assert_eq!(weights(resumed.model()), weights(unbroken.model()));
    // And training moves the weights (a trainer whose update did nothing would pass the
    // comparisons above).
    let fresh = Trainer::new(&preset, &set, 9, &Device::Cpu).expect("trainer");
    assert_ne!(weights(fresh.model()), weights(unbroken.model()));
}

#[test]
fn a_damaged_checkpoint_is_one_error_naming_the_file() {
    let preset = tiny_preset();
    let set = data();
    let trainer = Trainer::new(&preset, &set, 9, &Device::Cpu).expect("trainer");
    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("model.safetensors");
    checkpoint::save(trainer.model(), &record(&trainer), &path).expect("save");
    let bytes = std::fs::read(&path).expect("read");

    std::fs::write(&path, &bytes[..bytes.len() / 2]).expect("truncate");
    let error = checkpoint::load(&path, &Device::Cpu)
        .expect_err("truncated")
        .to_string();
    assert!(error.contains("model.safetensors"), "{error}");

    std::fs::write(&path, &bytes).expect("restore");
    let json = checkpoint::meta_path(&path);
    let text = std::fs::read_to_string(&json).expect("json");
    std::fs::write(&json, text.replace("\"hidden\": 64", "\"hidden\": 65")).expect("edit");
    let error = checkpoint::load(&path, &Device::Cpu)
        .expect_err("shape")
        .to_string();
    assert!(error.contains("shape"), "{error}");

    std::fs::write(&json, text.replace("bdg grasp model v1", "something else")).expect("edit");
    let error = checkpoint::load(&path, &Device::Cpu)
        .expect_err("format")
        .to_string();
    assert!(
        error.contains("model.json") && error.contains("format"),
        "{error}"
    );

    std::fs::remove_file(&json).expect("remove");
    let error = checkpoint::load(&path, &Device::Cpu)
        .expect_err("missing")
        .to_string();
    assert!(error.contains("model.json"), "{error}");
}

#[test]
fn bad_training_data_is_refused() {
    let preset = tiny_preset();
    let mut set = data();
    set.joints[2][4] = f64::NAN;
    let error = Trainer::new(&preset, &set, 1, &Device::Cpu)
        .err()
        .expect("nan");
    assert!(error.to_string().contains("pair 2"), "{error}");
    let mut set = data();
    set.train.pop();
    assert!(Trainer::new(&preset, &set, 1, &Device::Cpu).is_err());
    let mut set = data();
    set.train.iter_mut().for_each(|t| *t = false);
    assert!(Trainer::new(&preset, &set, 1, &Device::Cpu).is_err());
}
