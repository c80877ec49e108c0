//! The diffusion on a distribution whose answer is known: two conditions, each a Gaussian
//! with its own mean and spread per joint. A trained denoiser must reproduce both — a sampler
//! with a wrong coefficient, a schedule off by a step or a condition that does not reach the
//! network gives the wrong mean or spread.

use bdg_inference::config::{
    DenoiserConfig, DiffusionConfig, EncoderConfig, ModelConfig, SetAbstraction,
};
use bdg_inference::model::standard_normals;
use bdg_inference::normalise::Normalisation;
use bdg_inference::train::AdamW;
use bdg_inference::{GraspModel, Sampler, TrainConfig};
use candle_core::{Device, Tensor};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use shm_schema::DOF;

fn small_model() -> GraspModel {
    let config = ModelConfig {
        encoder: EncoderConfig {
            points: 16,
            levels: vec![SetAbstraction {
                centres: 4,
                neighbours: 4,
                radius_m: 0.1,
                mlp: vec![8],
            }],
            global_mlp: vec![8],
        },
        denoiser: DenoiserConfig {
            hidden: 128,
            layers: 4,
            time_embedding: 32,
        },
        diffusion: DiffusionConfig {
            steps: 200,
            beta_start: 1e-4,
            beta_end: 0.02,
        },
    };
    let normalisation = Normalisation {
        cloud_centre_m: [0.0; 3],
        cloud_scale_m: 1.0,
        joint_mean_rad: vec![0.0; DOF],
        joint_std_rad: vec![1.0; DOF],
    };
    GraspModel::new(&config, normalisation, 7, &Device::Cpu).expect("model")
}

/// Condition `c` (0 or 1): one-hot in the first two values.
fn condition(model: &GraspModel, c: usize, rows: usize) -> Tensor {
    let width = model.condition_width();
    let mut values = vec![0.0f32; rows * width];
    for row in 0..rows {
        values[row * width + c] = 1.0;
    }
    Tensor::from_vec(values, (rows, width), &Device::Cpu).expect("condition")
}

const MEAN: [[f32; 2]; 2] = [[1.5, -1.0], [-1.0, 0.5]];
const SPREAD: [f32; 2] = [0.2, 0.5];

fn draw(c: usize, rng: &mut ChaCha8Rng) -> [f32; DOF] {
    let z = standard_normals(DOF, rng);
    let mut x = [0.0f32; DOF];
    for j in 0..DOF {
        x[j] = MEAN[c][j % 2] + SPREAD[c] * z[j];
    }
    x
}

#[test]
fn a_trained_ddpm_reproduces_each_conditions_mean_and_spread() {
    let model = small_model();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut optimiser = AdamW::new(model.params().vars()).expect("optimiser");
    let mut train = TrainConfig::cpu();
    train.learning_rate = 2e-3;
    train.weight_decay = 0.0;
    let steps = 600;
    let mut last = f64::NAN;
    for step in 0..steps {
        let rows = 64;
        let x0: Vec<[f32; DOF]> = (0..rows).map(|r| draw(r % 2, &mut rng)).collect();
        let width = model.condition_width();
        let mut values = vec![0.0f32; rows * width];
        for row in 0..rows {
            values[row * width + row % 2] = 1.0;
        }
        let conditions = Tensor::from_vec(values, (rows, width), &Device::Cpu).expect("c");
        let loss = model
            .loss_conditioned(&conditions, &x0, 4, &mut rng)
            .expect("loss");
        last = loss.to_scalar::<f32>().expect("scalar") as f64;
        let grads = loss.backward().expect("backward");
        optimiser
            .update(
                model.params().vars(),
                &grads,
                step + 1,
                train.learning_rate,
                &train,
            )
            .expect("update");
    }
    println!("final training loss {last:.3}");
    for sampler in [Sampler::Ancestral, Sampler::Ddim(50), Sampler::Ddim(20)] {
        for c in 0..2 {
            let samples = model
                .sample_conditioned(&condition(&model, c, 1), 400, sampler, &mut rng)
                .expect("sample");
            for (parity, &want_mean) in MEAN[c].iter().enumerate() {
                let values: Vec<f32> = samples
                    .chunks(DOF)
                    .flat_map(|row| row.iter().skip(parity).step_by(2).copied())
                    .collect();
                let n = values.len() as f32;
                let mean = values.iter().sum::<f32>() / n;
                let spread = (values.iter().map(|v| (v - mean).powi(2)).sum::<f32>() / n).sqrt();
                println!(
                    "{sampler} condition {c} joints {parity}: mean {mean:.3} (want {want_mean}), \
                     spread {spread:.3} (want {})",
                    SPREAD[c]
                );
                let ratio = spread / SPREAD[c];
                if sampler == Sampler::Ancestral {
                    assert!((mean - want_mean).abs() < 0.12, "{sampler} mean {mean}");
                    assert!((0.7..1.35).contains(&ratio), "{sampler} spread {spread}");
                } else {
                    // DDIM follows the deterministic flow: the mean must be right (its start
                    // is corrected for ᾱ_T ≈ 0.13), its spread widens with the denoiser's
                    // error at low noise, so only a gross error fails it.
                    assert!((mean - want_mean).abs() < 0.15, "{sampler} mean {mean}");
                    assert!((0.5..2.0).contains(&ratio), "{sampler} spread {spread}");
                }
            }
        }
    }
}

#[test]
fn ddim_is_deterministic_and_the_ancestral_sampler_is_seeded() {
    let model = small_model();
    let c = condition(&model, 0, 1);
    let run = |sampler, seed| {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        model
            .sample_conditioned(&c, 3, sampler, &mut rng)
            .expect("sample")
    };
    assert_eq!(run(Sampler::Ddim(10), 1), run(Sampler::Ddim(10), 1));
    assert_eq!(run(Sampler::Ancestral, 1), run(Sampler::Ancestral, 1));
    assert_ne!(run(Sampler::Ancestral, 1), run(Sampler::Ancestral, 2));
}

#[test]
fn samples_are_clipped_inside_the_limits_and_a_non_finite_output_is_invalid_not_clipped() {
    let model = small_model();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let cloud: Vec<[f32; 3]> = (0..200)
        .map(|i| [0.4 + 0.001 * i as f32, 0.1 * (i as f32).sin(), 0.1])
        .collect();
    let prepared = model.prepare(&cloud, &mut rng).expect("prepare");
    // Untrained, with the joints' spread inflated: most values land outside the limits.
    let mut wide = model.normalisation().clone();
    wide.joint_std_rad = vec![10.0; DOF];
    let wide_model = GraspModel::new(model.config(), wide, 7, &Device::Cpu).expect("model");
    let samples = wide_model
        .sample(&prepared, 8, Sampler::Ddim(5), &mut rng)
        .expect("sample");
    assert!(samples.iter().any(|s| s.clipped > 0));
    for sample in &samples {
        assert!(sample.invalid.is_none());
        assert!(shm_schema::validate_goal(&sample.joints_rad).is_ok());
    }
    // A NaN weight in the denoiser's last layer: every output is NaN → every candidate
    // invalid, its values left as sampled (the executor's goal check still refuses them).
    let poisoned = small_model();
    poisoned
        .params()
        .assign(|name| {
            let var = poisoned
                .params()
                .vars()
                .iter()
                .find(|(n, _)| n == name)
                .and_then(|(_, v)| v.as_tensor().copy().ok())?
                .detach();
            if name == "denoiser.3.bias" {
                Some((var.ones_like().ok()? * f64::NAN).ok()?)
            } else {
                Some(var)
            }
        })
        .expect("assign");
    let samples = poisoned
        .sample(&prepared, 4, Sampler::Ddim(5), &mut rng)
        .expect("sample");
    for sample in &samples {
        let reason = sample.invalid.as_deref().expect("invalid");
        assert!(
            reason.contains("not finite") || reason.contains("NaN"),
            "{reason}"
        );
        assert!(sample.joints_rad.iter().any(|v| v.is_nan()));
        assert!(shm_schema::validate_goal(&sample.joints_rad).is_err());
    }
    // A cloud that is too small or holds a NaN is refused before the network runs.
    assert!(model.prepare(&cloud[..50], &mut rng).is_err());
    let mut bad = cloud.clone();
    bad[7][1] = f32::NAN;
    let error = model.prepare(&bad, &mut rng).expect_err("nan").to_string();
    assert!(error.contains("point 7"), "{error}");
}
