//! Perception cost per 640×480 frame (segmentation + back-projection + downsampling to 2048
//! points), on one pinned core, for ray-cast synthetic scenes. Target: ≤ 15 ms per frame.
//!
//! `cargo bench -p bdg_benches --bench perception` (criterion's report, then a per-stage table
//! with the median wall and CPU time per frame).

use std::hint::black_box;
use std::time::{Duration, Instant};

use bdg_perception::synthetic::{DepthNoise, SceneObject, Shape, SyntheticScene};
use bdg_perception::{Perception, PerceptionConfig, StageTimings};
use criterion::Criterion;
use shm_schema::RgbdFrame;

/// The per-frame budget the issue sets, ms.
const TARGET_MS: f64 = 15.0;
/// Frames timed per scene for the stage table.
const TABLE_FRAMES: usize = 40;

fn scene(shape: Shape, x_m: f64, noise: DepthNoise) -> SyntheticScene {
    SyntheticScene {
        object: Some(SceneObject {
            shape,
            base_in_torso_m: [x_m, 0.0, 0.0],
            yaw_rad: 0.3,
        }),
        noise,
        ..SyntheticScene::head_camera(None)
    }
}

fn scenes() -> Vec<(&'static str, Box<RgbdFrame>)> {
    let big_box = Shape::Box {
        size_m: [0.30, 0.40, 0.25],
    };
    let bucket = Shape::OpenCylinder {
        radius_m: 0.14,
        height_m: 0.26,
        bottom_thickness_m: 0.01,
    };
    [
        ("box", scene(big_box, 0.62, DepthNoise::NONE)),
        ("box_noisy", scene(big_box, 0.62, DepthNoise::realsense(1))),
        (
            "box_near_noisy",
            scene(big_box, 0.45, DepthNoise::realsense(2)),
        ),
        (
            "ball_noisy",
            scene(
                Shape::Sphere { radius_m: 0.13 },
                0.58,
                DepthNoise::realsense(3),
            ),
        ),
        (
            "bucket_noisy",
            scene(bucket, 0.58, DepthNoise::realsense(4)),
        ),
    ]
    .into_iter()
    .map(|(name, scene)| (name, scene.render_boxed().0))
    .collect()
}

fn pin_to_one_core() -> String {
    match core_affinity::get_core_ids().and_then(|ids| ids.last().copied()) {
        Some(id) if core_affinity::set_for_current(id) => format!("pinned to core {}", id.id),
        _ => "unpinned".to_string(),
    }
}

/// CPU time of this thread, ms: unlike wall time it does not count the time another process
/// holds the core (the development machine has two cores shared by several builds).
fn thread_cpu_ms() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, exclusively borrowed timespec.
    unsafe {
        libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts);
    }
    ts.tv_sec as f64 * 1e3 + ts.tv_nsec as f64 * 1e-6
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let core = pin_to_one_core();
    let perception = Perception::new(PerceptionConfig::default()).expect("default config");
    let frames = scenes();

    let mut criterion = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    {
        let mut group = criterion.benchmark_group("perceive_640x480");
        for (name, frame) in &frames {
            group.bench_function(*name, |b| {
                b.iter(|| perception.perceive(black_box(frame)).expect("a cloud"))
            });
        }
        group.finish();
    }
    criterion.final_summary();

    println!("\nperception per 640×480 frame, {core}, target ≤ {TARGET_MS} ms:");
    println!(
        "{:>15} {:>9} {:>9} {:>9} {:>9} {:>10} {:>10} {:>11} {:>7}",
        "scene", "mask px", "median", "p95", "cpu", "segment", "back-proj", "downsample", "points"
    );
    let (mut worst_median, mut worst_cpu) = (0.0f64, 0.0f64);
    for (name, frame) in &frames {
        let mut totals = Vec::with_capacity(TABLE_FRAMES);
        let mut cpu = Vec::with_capacity(TABLE_FRAMES);
        let mut stages = Vec::with_capacity(TABLE_FRAMES);
        let mut last = None;
        for _ in 0..TABLE_FRAMES {
            let (start, start_cpu) = (Instant::now(), thread_cpu_ms());
            let perceived = perception.perceive(frame).expect("a cloud");
            totals.push(ms(start.elapsed()));
            cpu.push(thread_cpu_ms() - start_cpu);
            stages.push(perceived.timings);
            last = Some(perceived);
        }
        totals.sort_by(f64::total_cmp);
        cpu.sort_by(f64::total_cmp);
        let median_of = |f: fn(&StageTimings) -> Duration| {
            let mut v: Vec<f64> = stages.iter().map(|t| ms(f(t))).collect();
            v.sort_by(f64::total_cmp);
            percentile(&v, 0.5)
        };
        let perceived = last.expect("at least one frame");
        let median = percentile(&totals, 0.5);
        worst_median = worst_median.max(median);
        worst_cpu = worst_cpu.max(percentile(&cpu, 0.5));
        println!(
            "{:>15} {:>9} {:>6.2} ms {:>6.2} ms {:>6.2} ms {:>7.2} ms {:>7.2} ms {:>8.2} ms {:>7}",
            name,
            perceived.mask_pixels,
            median,
            percentile(&totals, 0.95),
            percentile(&cpu, 0.5),
            median_of(|t| t.segment),
            median_of(|t| t.back_project),
            median_of(|t| t.downsample),
            perceived.points_in_torso.len(),
        );
    }
    println!(
        "worst median {worst_median:.2} ms/frame wall, {worst_cpu:.2} ms/frame CPU: {}",
        if worst_median <= TARGET_MS {
            "within the target"
        } else {
            "OVER the target"
        }
    );
}
