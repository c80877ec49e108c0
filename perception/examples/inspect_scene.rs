//! Render a synthetic scene, print its segment map and what the selection rule keeps, and write
//! the labels, the mask and the ground truth as PPM images for a look.
//!
//! `cargo run --release -p bdg_perception --example inspect_scene -- box /tmp/scene 0.6 [noise]`

use std::io::Write;

use bdg_perception::segment::{select_object, NO_SEGMENT};
use bdg_perception::synthetic::{DepthNoise, Shape, SyntheticScene};
use bdg_perception::{FrameView, GeometricSegmenter, PerceptionConfig, Segmenter};

fn write_ppm(path: &str, width: usize, height: usize, rgb: &[[u8; 3]]) -> std::io::Result<()> {
    let mut file = std::io::BufWriter::new(std::fs::File::create(path)?);
    write!(file, "P6\n{width} {height}\n255\n")?;
    for p in rgb {
        file.write_all(p)?;
    }
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let name = args.next().unwrap_or_else(|| "box".to_string());
    let out = args.next().unwrap_or_else(|| "/tmp/scene".to_string());
    let x_m: f64 = args.next().and_then(|a| a.parse().ok()).unwrap_or(0.45);
    let noisy = args.next().is_some_and(|a| a == "noise");
    let shape = match name.as_str() {
        "box" => Some(Shape::Box {
            size_m: [0.30, 0.40, 0.25],
        }),
        "ball" => Some(Shape::Sphere { radius_m: 0.13 }),
        "barrel" => Some(Shape::Cylinder {
            radius_m: 0.15,
            height_m: 0.35,
        }),
        "bucket" => Some(Shape::OpenCylinder {
            radius_m: 0.14,
            height_m: 0.26,
            bottom_thickness_m: 0.01,
        }),
        "basin" => Some(Shape::OpenCylinder {
            radius_m: 0.20,
            height_m: 0.12,
            bottom_thickness_m: 0.008,
        }),
        _ => None,
    };
    let mut scene = SyntheticScene::head_camera(shape);
    if let Some(object) = scene.object.as_mut() {
        object.base_in_torso_m[0] = x_m;
    }
    if noisy {
        scene.noise = DepthNoise::realsense(1);
    }
    let (frame, truth) = scene.render_boxed();
    let view = FrameView::new(&frame)?;
    let config = PerceptionConfig::default();
    let segmenter = GeometricSegmenter::new(config.clone());
    let map = segmenter.segment_map(&view)?;
    println!("plane: {:?}", map.table_plane);
    for (i, s) in map.segments.iter().enumerate() {
        if s.pixels >= 20 {
            println!(
                "segment {i:>4}: {:>7} px plane {} table {} border {} centroid ({:.0}, {:.0}) lowest {:.3} m box {:?}..{:?}",
                s.pixels,
                s.on_table_plane,
                s.is_table,
                s.touches_border,
                s.centroid_px[0],
                s.centroid_px[1],
                s.lowest_above_table_m,
                s.min_in_camera,
                s.max_in_camera
            );
        }
    }
    println!(
        "{} segments, {} with ≥ 20 px",
        map.segments.len(),
        map.segments.iter().filter(|s| s.pixels >= 20).count()
    );
    match select_object(&map, &config.selection) {
        Ok(chosen) => println!("selected {chosen:?}"),
        Err(e) => println!("selection: {e}"),
    }
    let mask = segmenter.segment(&view);
    if let Ok(mask) = &mask {
        println!(
            "mask {} px, truth {} px, IoU {:?}",
            mask.count(),
            truth.count(),
            mask.iou(&truth)
        );
    }

    let colour = |label: u32| -> [u8; 3] {
        if label == NO_SEGMENT {
            return [0, 0, 0];
        }
        let h = (label as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
        [
            (h >> 16) as u8 | 0x40,
            (h >> 32) as u8 | 0x40,
            (h >> 48) as u8 | 0x40,
        ]
    };
    let labels: Vec<[u8; 3]> = map.labels.iter().map(|&l| colour(l)).collect();
    write_ppm(&format!("{out}-labels.ppm"), map.width, map.height, &labels)?;
    if let Ok(mask) = &mask {
        let overlay: Vec<[u8; 3]> = mask
            .pixels()
            .iter()
            .zip(truth.pixels())
            .map(|(&m, &t)| match (m, t) {
                (true, true) => [255, 255, 255],
                (true, false) => [255, 0, 0],
                (false, true) => [0, 255, 0],
                (false, false) => [0, 0, 0],
            })
            .collect();
        write_ppm(&format!("{out}-mask.ppm"), map.width, map.height, &overlay)?;
    }
    Ok(())
}
