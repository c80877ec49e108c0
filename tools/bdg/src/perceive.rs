//! `bdg perceive`: one simulated head-camera frame through perception, written out as files a
//! person can open — the object mask and the camera's colour image as PNG, the cloud as PLY.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result};
use bdg_perception::{perceive, Mask, PerceptionConfig};
use bdg_sim::{SceneConfig, SimWorld, CONTROL_PERIOD_S};
use serde::Deserialize;
use shm_schema::{RgbdFrame, Zeroable, IMAGE_HEIGHT, IMAGE_WIDTH};

/// Options of `bdg perceive`.
#[derive(clap::Args, Debug, Clone)]
pub struct PerceiveArgs {
    /// Scene for the simulator (default: its built-in box on a table).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Where to write the cloud (ASCII PLY, torso frame, m); the mask and the colour image go
    /// beside it as `<name>_mask.png` and `<name>_rgb.png`.
    #[arg(long, default_value = "cloud.ply")]
    pub out: PathBuf,
    /// Stack configuration whose `[perception]` table sets the perception parameters.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Physics periods to let the object settle before the frame, 20 ms each.
    #[arg(long, default_value_t = 10)]
    pub settle_periods: u32,
}

#[derive(Default, Deserialize)]
struct PerceptionSection {
    #[serde(default)]
    perception: PerceptionConfig,
}

fn perception_config(path: Option<&Path>) -> Result<PerceptionConfig> {
    let Some(path) = path else {
        return Ok(PerceptionConfig::default());
    };
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read config {}", path.display()))?;
    let section: PerceptionSection =
        toml::from_str(&text).with_context(|| format!("malformed config {}", path.display()))?;
    section
        .perception
        .validate()
        .with_context(|| format!("in config {}", path.display()))?;
    Ok(section.perception)
}

fn sibling(out: &Path, suffix: &str) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "cloud".into());
    out.with_file_name(format!("{stem}{suffix}"))
}

fn write_png(path: &Path, color: png::ColorType, pixels: &[u8]) -> Result<()> {
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut encoder = png::Encoder::new(
        BufWriter::new(file),
        IMAGE_WIDTH as u32,
        IMAGE_HEIGHT as u32,
    );
    encoder.set_color(color);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder
        .write_header()
        .with_context(|| format!("cannot write {}", path.display()))?;
    writer
        .write_image_data(pixels)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

fn write_ply(path: &Path, points: &[[f32; 3]]) -> Result<()> {
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    let mut out = BufWriter::new(file);
    writeln!(
        out,
        "ply\nformat ascii 1.0\ncomment bdg perceive: object cloud, torso frame, metres"
    )?;
    writeln!(out, "element vertex {}", points.len())?;
    writeln!(
        out,
        "property float x\nproperty float y\nproperty float z\nend_header"
    )?;
    for [x, y, z] in points {
        writeln!(out, "{x} {y} {z}")?;
    }
    out.flush()
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Render, perceive, write. Exit 0 when perception produced a valid cloud, 1 otherwise.
pub fn run(args: &PerceiveArgs) -> Result<ExitCode> {
    let scene = match &args.scene {
        Some(path) => SceneConfig::from_toml_file(path)?,
        None => SceneConfig::default(),
    };
    let config = perception_config(args.config.as_deref())?;
    let mut world = SimWorld::new(scene)?;
    for _ in 0..args.settle_periods {
        world.step_period(CONTROL_PERIOD_S)?;
    }
    let mut slot = Box::new(core::mem::MaybeUninit::<RgbdFrame>::uninit());
    let frame = RgbdFrame::zero_in_place(&mut slot);
    world.render_camera(frame);
    frame.header.seq = 1;
    let truth = Mask::from_pixels(
        IMAGE_WIDTH,
        IMAGE_HEIGHT,
        world.camera_object_mask().to_vec(),
    )
    .context("the simulator's mask has the wrong size")?;
    write_png(
        &sibling(&args.out, "_rgb.png"),
        png::ColorType::Rgb,
        &frame.rgb,
    )?;
    match perceive(frame, &config) {
        Ok(perceived) => {
            let mask_bytes: Vec<u8> = perceived
                .mask
                .pixels()
                .iter()
                .map(|&on| if on { 255 } else { 0 })
                .collect();
            let mask_path = sibling(&args.out, "_mask.png");
            write_png(&mask_path, png::ColorType::Grayscale, &mask_bytes)?;
            write_ply(&args.out, &perceived.points_in_torso)?;
            let iou = perceived.mask.iou(&truth).unwrap_or(0.0);
            println!(
                "bdg perceive: {} mask pixels (IoU {iou:.3} against the simulator's truth), {} points; \
                 wrote {}, {} and {}; {:.1} ms",
                perceived.mask_pixels,
                perceived.points_in_torso.len(),
                args.out.display(),
                mask_path.display(),
                sibling(&args.out, "_rgb.png").display(),
                perceived.timings.total().as_secs_f64() * 1e3
            );
            Ok(ExitCode::SUCCESS)
        }
        Err(error) => {
            println!(
                "bdg perceive: no cloud ({:?}): {error}",
                error.cloud_status()
            );
            Ok(ExitCode::from(1))
        }
    }
}
