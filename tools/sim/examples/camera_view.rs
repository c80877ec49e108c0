//! Renders the head camera of a scene, prints what it sees and how long a frame takes, and
//! writes the RGB (PPM) and depth (16-bit PGM, mm) images: a tool for looking, not part of the
//! stack.
//!
//! `cargo run --release -p bdg_sim --example camera_view -- [SCENE.toml] [--out DIR]
//! [--frames N] [--q-zero]`

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use bdg_sim::{SceneConfig, SimWorld, CONTROL_PERIOD_S};
use shm_schema::{RgbdFrame, Zeroable, DOF, IMAGE_HEIGHT, IMAGE_PIXELS, IMAGE_WIDTH};

fn main() -> Result<()> {
    let mut scene_path = None;
    let mut out = None;
    let mut frames = 30usize;
    let mut q_zero = false;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--out" => out = Some(PathBuf::from(args.next().context("--out DIR")?)),
            "--frames" => frames = args.next().context("--frames N")?.parse()?,
            "--q-zero" => q_zero = true,
            path => scene_path = Some(PathBuf::from(path)),
        }
    }
    let mut scene = match &scene_path {
        Some(path) => SceneConfig::from_toml_file(path)?,
        None => SceneConfig::default(),
    };
    if q_zero {
        scene.initial_joint_positions = [0.0; DOF];
    }
    let mut world = SimWorld::new(scene)?;
    if !q_zero {
        world.step_period(CONTROL_PERIOD_S)?;
    }
    let mut slot = Box::new(std::mem::MaybeUninit::<RgbdFrame>::uninit());
    let frame = RgbdFrame::zero_in_place(&mut slot);
    let mut stats = world.render_camera(frame);
    let (mut total_ms, mut best_ms) = (0.0, f64::INFINITY);
    for _ in 0..frames {
        let started = Instant::now();
        stats = world.render_camera(frame);
        let ms = started.elapsed().as_secs_f64() * 1e3;
        total_ms += ms;
        best_ms = best_ms.min(ms);
    }
    let mean_ms = total_ms / frames.max(1) as f64;

    let pose = world.camera_in_torso();
    println!(
        "camera (optical) at {:.4?} m, looking along {:.3?} (torso frame)",
        pose.translation.vector.as_slice(),
        (pose.rotation * nalgebra::Vector3::z()).as_slice()
    );
    println!("{stats:?}");
    println!("render: {mean_ms:.2} ms/frame mean, {best_ms:.2} ms best, over {frames} frames");
    let mask = world.camera_object_mask();
    let (mut u_min, mut u_max, mut v_min, mut v_max) = (usize::MAX, 0, usize::MAX, 0);
    let (mut u_sum, mut v_sum, mut n) = (0.0, 0.0, 0.0);
    for (i, _) in mask.iter().enumerate().filter(|(_, &m)| m) {
        let (u, v) = (i % IMAGE_WIDTH, i / IMAGE_WIDTH);
        u_min = u_min.min(u);
        u_max = u_max.max(u);
        v_min = v_min.min(v);
        v_max = v_max.max(v);
        u_sum += u as f64;
        v_sum += v as f64;
        n += 1.0;
    }
    if n > 0.0 {
        println!(
            "object: {} px, u {u_min}..={u_max}, v {v_min}..={v_max}, centroid ({:.1}, {:.1})",
            n,
            u_sum / n,
            v_sum / n
        );
    }
    let invalid_object = mask
        .iter()
        .zip(frame.depth_mm.iter())
        .filter(|(&m, &d)| m && d == 0)
        .count();
    println!("object pixels without depth: {invalid_object}");
    for (label, v) in [
        ("top", 0usize),
        ("middle", IMAGE_HEIGHT / 2),
        ("bottom", IMAGE_HEIGHT - 1),
    ] {
        let i = v * IMAGE_WIDTH + IMAGE_WIDTH / 2;
        println!("{label} row centre pixel: depth {} mm", frame.depth_mm[i]);
    }

    if let Some(dir) = out {
        std::fs::create_dir_all(&dir)?;
        let mut rgb = std::fs::File::create(dir.join("rgb.ppm"))?;
        write!(rgb, "P6\n{IMAGE_WIDTH} {IMAGE_HEIGHT}\n255\n")?;
        rgb.write_all(&frame.rgb)?;
        let mut depth = std::fs::File::create(dir.join("depth.pgm"))?;
        write!(depth, "P5\n{IMAGE_WIDTH} {IMAGE_HEIGHT}\n65535\n")?;
        let bytes: Vec<u8> = frame.depth_mm[..IMAGE_PIXELS]
            .iter()
            .flat_map(|d| d.to_be_bytes())
            .collect();
        depth.write_all(&bytes)?;
        println!("wrote {}", dir.display());
    }
    Ok(())
}
