//! Grasp synthesis cost on this CPU, one thread (as the PyTorch figures it is compared with):
//! the paper's network (2048 points, SA 512×32 and 128×64, 1024-d code, denoiser 4 × 512,
//! T = 200) with untrained weights — the work does not depend on their values.
//!
//! `cargo bench -p bdg_benches --bench synthesis` — criterion's report, then a table of
//! medians and fastest runs beside the PyTorch 2.15 figures measured on this machine
//! (DEVELOPERS.md), what the shipped network costs per cloud (encoder + DDIM-20 + ranking),
//! and how cost grows with K candidates and N points. `BDG_BENCH_THREADS=2` uses both cores.

use std::hint::black_box;
use std::time::{Duration, Instant};

use bdg_inference::checkpoint;
use bdg_inference::config::{ModelConfig, Preset, TrainConfig};
use bdg_inference::model::PreparedCloud;
use bdg_inference::normalise::Normalisation;
use bdg_inference::rank::{refined_samples, RankConfig, Ranker, RefineConfig};
use bdg_inference::serve::Synthesiser;
use bdg_inference::{GraspModel, Sampler, Trainer, TrainingSet};
use bdg_model::RobotModel;
use candle_core::Device;
use criterion::Criterion;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shm_schema::{CloudStatus, ObjectCloud, Zeroable, DOF};

/// A box-like partial cloud of `n` points in front of the robot.
fn cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let face: u8 = rng.random_range(0..3);
            let (u, v): (f32, f32) = (rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0));
            match face {
                0 => [0.3, 0.2 * u, 0.125 + 0.125 * v],
                1 => [0.45 + 0.15 * u, 0.2 * v, 0.25],
                _ => [0.45 + 0.15 * u, -0.2, 0.125 + 0.125 * v],
            }
        })
        .collect()
}

fn normalisation() -> Normalisation {
    Normalisation {
        cloud_centre_m: [0.45, 0.0, 0.12],
        cloud_scale_m: 0.4,
        joint_mean_rad: vec![0.0; DOF],
        joint_std_rad: vec![0.5; DOF],
    }
}

fn model_with_points(points: usize) -> GraspModel {
    let mut config = ModelConfig::paper();
    config.encoder.points = points;
    config.encoder.levels[0].centres = config.encoder.levels[0].centres.min(points);
    GraspModel::new(&config, normalisation(), 1, &Device::Cpu).expect("model")
}

/// Median and fastest of `runs` timed calls after one untimed, ms. On a machine shared with
/// other work the fastest is the closer figure for the code's own cost; both are reported.
fn timed_ms(runs: usize, mut f: impl FnMut()) -> (f64, f64) {
    f();
    let mut times: Vec<f64> = (0..runs)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    times.sort_by(f64::total_cmp);
    (times[times.len() / 2], times[0])
}

fn median_ms(runs: usize, f: impl FnMut()) -> f64 {
    timed_ms(runs, f).0
}

/// What `bdg-inference` runs per cloud with the shipped model (the `cpu` preset) and its
/// defaults: resample + indices, encoder, DDIM-20 of 16 candidates, the refinement of the 16
/// and the ranking of them with their copies; then the whole answer as bdg-inference makes it
/// (`Synthesiser::answer` on the cloud message).
fn shipped_network(rng: &mut ChaCha8Rng) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../inference/models/cpu.safetensors");
    let (model, _) = match checkpoint::load(&path, &Device::Cpu) {
        Ok(loaded) => loaded,
        Err(error) => {
            println!("\n## Shipped network: NOT MEASURED ({error})");
            return;
        }
    };
    let robot = RobotModel::own().expect("robot model");
    let ranker = Ranker::new(&robot, RankConfig::default()).expect("rank config");
    let raw = cloud(1500, 4);
    let prepare = timed_ms(15, || {
        black_box(model.prepare(&raw, rng).expect("prepare"));
    });
    let prepared = model.prepare(&raw, rng).expect("prepare");
    let encode = timed_ms(15, || {
        black_box(model.condition(&[&prepared]).expect("encode"));
    });
    let condition = model.condition(&[&prepared]).expect("condition");
    let ddim = timed_ms(15, || {
        black_box(
            model
                .sample_conditioned(&condition, 16, Sampler::Ddim(20), rng)
                .expect("sample"),
        );
    });
    let samples = model
        .sample(&prepared, 16, Sampler::Ddim(20), rng)
        .expect("sample");
    let rank = timed_ms(15, || {
        black_box(ranker.rank(&raw, &samples));
    });
    let refine_config = RefineConfig::default();
    let refine = timed_ms(15, || {
        black_box(refined_samples(&robot, &raw, &refine_config, &samples));
    });
    let copies = refined_samples(&robot, &raw, &refine_config, &samples);
    let with_copies: Vec<_> = samples
        .iter()
        .cloned()
        .chain(copies.iter().map(|c| c.sample.clone()))
        .collect();
    let rank_all = timed_ms(15, || {
        black_box(ranker.rank(&raw, &with_copies));
    });
    let mut message = Box::new(ObjectCloud::zeroed());
    message.status = CloudStatus::Valid as u32;
    message.count = raw.len() as u32;
    message.points_in_torso[..raw.len()].copy_from_slice(&raw);
    let (served, _) = checkpoint::load(&path, &Device::Cpu).expect("loaded above");
    let mut synthesiser = Synthesiser::new(
        Ok(served),
        Ranker::new(&robot, RankConfig::default()).expect("rank config"),
        Sampler::Ddim(20),
        16,
        ChaCha8Rng::seed_from_u64(5),
    )
    .with_refinement(refine_config.clone());
    let whole = timed_ms(15, || {
        black_box(synthesiser.answer(&message));
    });
    let encoder = &model.config().encoder;
    println!(
        "\n## Shipped network (`cpu` preset: {} points, SA {}×{} and {}×{}), one cloud of 1500 points\n",
        encoder.points,
        encoder.levels[0].centres,
        encoder.levels[0].neighbours,
        encoder.levels[1].centres,
        encoder.levels[1].neighbours,
    );
    let rank_all_label = format!("ranking of 16 + {} refined copies", copies.len());
    println!("| stage | median ms | fastest ms |");
    println!("|---|---:|---:|");
    for (stage, (median, fastest)) in [
        ("resample + FPS + ball query", prepare),
        ("encoder", encode),
        ("DDIM 20 steps × 16", ddim),
        ("ranking of 16", rank),
        ("refinement of 16", refine),
        (rank_all_label.as_str(), rank_all),
        (
            "the whole answer, as bdg-inference makes it (target ≤ 30)",
            whole,
        ),
    ] {
        println!("| {stage} | {median:.1} | {fastest:.1} |");
    }
}

fn paper_trainer() -> Trainer {
    let mut preset = Preset {
        name: "paper".into(),
        model: ModelConfig::paper(),
        train: TrainConfig::paper(),
    };
    preset.train.views_per_cloud = 1;
    let mut set = TrainingSet::default();
    for pair in 0..20 {
        set.clouds.push(cloud(2048, pair));
        set.joints.push([0.05 * (pair % 7) as f64; DOF]);
        set.train.push(pair % 5 != 0);
    }
    Trainer::new(&preset, &set, 1, &Device::Cpu).expect("trainer")
}

fn main() {
    bdg_inference::runtime::keep_freed_memory();
    let threads: usize = match std::env::var("BDG_BENCH_THREADS") {
        Ok(value) => value
            .parse()
            .unwrap_or_else(|_| panic!("BDG_BENCH_THREADS={value} is not a thread count")),
        Err(_) => 1,
    };
    bdg_inference::runtime::set_compute_threads(threads);
    let model = model_with_points(2048);
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let prepared: PreparedCloud = model.prepare(&cloud(2048, 0), &mut rng).expect("prepare");
    let condition = model.condition(&[&prepared]).expect("condition");

    let mut criterion = Criterion::default()
        .configure_from_args()
        .sample_size(10)
        .measurement_time(Duration::from_secs(5));
    criterion.bench_function("prepare (FPS + ball query, 2048 points)", |b| {
        b.iter(|| {
            model
                .prepare(black_box(&cloud(2048, 0)), &mut rng)
                .expect("prepare")
        })
    });
    criterion.bench_function("encoder B=1 (2048 points)", |b| {
        b.iter(|| model.condition(&[black_box(&prepared)]).expect("encode"))
    });
    criterion.bench_function("DDPM 200 steps, K=16", |b| {
        b.iter(|| {
            model
                .sample_conditioned(&condition, 16, Sampler::Ancestral, &mut rng)
                .expect("sample")
        })
    });
    criterion.bench_function("DDIM 20 steps, K=16", |b| {
        b.iter(|| {
            model
                .sample_conditioned(&condition, 16, Sampler::Ddim(20), &mut rng)
                .expect("sample")
        })
    });
    criterion.final_summary();

    // The table: medians of our own loops (criterion's figures above agree within noise).
    let encoder = timed_ms(15, || {
        black_box(model.condition(&[&prepared]).expect("encode"));
    });
    let prepare = timed_ms(15, || {
        black_box(model.prepare(&cloud(2048, 0), &mut rng).expect("prepare"));
    });
    let ddpm = timed_ms(7, || {
        black_box(
            model
                .sample_conditioned(&condition, 16, Sampler::Ancestral, &mut rng)
                .expect("sample"),
        );
    });
    let ddim = timed_ms(15, || {
        black_box(
            model
                .sample_conditioned(&condition, 16, Sampler::Ddim(20), &mut rng)
                .expect("sample"),
        );
    });
    let mut trainer = paper_trainer();
    let step = timed_ms(5, || {
        black_box(trainer.train_step().expect("step"));
    });
    println!("\n## Synthesis cost, paper network, {threads} thread(s)\n");
    println!(
        "| stage | ours, median ms | ours, fastest ms | PyTorch 2.15, ms | ratio (median) | ratio (fastest) |"
    );
    println!("|---|---:|---:|---:|---:|---:|");
    let ratio = |ours: f64, low: f64, high: f64| {
        if low == high {
            format!("{:.2}×", ours / low)
        } else {
            format!("{:.2}–{:.2}×", ours / high, ours / low)
        }
    };
    let row = |name: &str, (median, fastest): (f64, f64), torch: Option<(f64, f64)>| match torch {
        Some((low, high)) => println!(
            "| {name} | {median:.1} | {fastest:.1} | {} | {} | {} |",
            if low == high {
                format!("{low:.0}")
            } else {
                format!("{low:.0}–{high:.0}")
            },
            ratio(median, low, high),
            ratio(fastest, low, high),
        ),
        None => println!("| {name} | {median:.1} | {fastest:.1} | — | — | — |"),
    };
    row("encoder, B = 1", encoder, Some((57.0, 57.0)));
    row("FPS + ball query (one cloud)", prepare, None);
    row("DDPM 200 steps × 16", ddpm, Some((150.0, 240.0)));
    row("DDIM 20 steps × 16", ddim, Some((70.0, 70.0)));
    row("AdamW step, batch 16", step, Some((2600.0, 2600.0)));
    row(
        "DDIM-20 + encoder (16)",
        (ddim.0 + encoder.0, ddim.1 + encoder.1),
        None,
    );
    shipped_network(&mut rng);

    println!("\n## DDIM-20 against K candidates\n");
    println!("| K | ms |");
    println!("|---:|---:|");
    for k in [1, 4, 16, 64] {
        let ms = median_ms(9, || {
            black_box(
                model
                    .sample_conditioned(&condition, k, Sampler::Ddim(20), &mut rng)
                    .expect("sample"),
            );
        });
        println!("| {k} | {ms:.1} |");
    }
    println!("\n## Encoder (B = 1) against points\n");
    println!("| points | encoder ms | FPS + ball query ms |");
    println!("|---:|---:|---:|");
    for points in [512, 1024, 2048, 4096] {
        let model = model_with_points(points);
        let raw = cloud(points, 1);
        let prepared = model.prepare(&raw, &mut rng).expect("prepare");
        let encode = median_ms(9, || {
            black_box(model.condition(&[&prepared]).expect("encode"));
        });
        let index = median_ms(9, || {
            black_box(model.prepare(&raw, &mut rng).expect("prepare"));
        });
        println!("| {points} | {encode:.1} | {index:.1} |");
    }
}
