//! `bdg dataset show`: trials, kept trials and pairs per object and split, and a contact sheet
//! (PNG): each pair's first camera frame at half size, the object mask perception found tinted
//! and outlined yellow, and the annotated grasp: both palm centres from FK of the pair's joints, projected
//! with the frame's intrinsics and camera pose (left palm green, right palm magenta, joined).

use std::collections::BTreeMap;
use std::path::Path;

use bdg_model::{hand_base_link, palm_in_hand_base, RobotModel};
use image::{Rgb, RgbImage};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use shm_schema::{layout::Side, RgbdFrame, DOF};

use crate::build::perceive_first_frame;
use crate::error::DatasetError;
use crate::manifest::{Manifest, Split};
use crate::pairs::Pairs;
use crate::trial_file::TrialRecording;

/// Tiles per row of the contact sheet.
pub const SHEET_COLUMNS: usize = 4;
const LEFT_PALM: Rgb<u8> = Rgb([40, 220, 60]);
const RIGHT_PALM: Rgb<u8> = Rgb([230, 40, 220]);
const MASK_EDGE: [u8; 3] = [255, 220, 0];

/// Counts of one object.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ObjectCounts {
    /// Its split (the first trial's; the manifest refuses objects in both).
    pub split: Option<Split>,
    /// Trials in the manifest.
    pub trials: usize,
    /// Kept trials.
    pub kept: usize,
    /// Pairs built.
    pub pairs: usize,
}

/// Counts per object, from the manifest and the pairs (if built).
pub fn counts(manifest: &Manifest, pairs: Option<&Pairs>) -> BTreeMap<String, ObjectCounts> {
    let mut counts: BTreeMap<String, ObjectCounts> = BTreeMap::new();
    for trial in &manifest.trials {
        let entry = counts.entry(trial.object.clone()).or_default();
        entry.split.get_or_insert(trial.split);
        entry.trials += 1;
        entry.kept += usize::from(trial.is_kept());
    }
    for pair in pairs.into_iter().flat_map(|p| &p.index.pairs) {
        counts.entry(pair.object.clone()).or_default().pairs += 1;
    }
    counts
}

/// The counts as a table, one object a line, and a total per split.
pub fn counts_table(counts: &BTreeMap<String, ObjectCounts>) -> String {
    let mut text = format!(
        "{:<24} {:<5} {:>6} {:>6} {:>6}\n",
        "object", "split", "trials", "kept", "pairs"
    );
    let mut totals: BTreeMap<&str, ObjectCounts> = BTreeMap::new();
    for (name, c) in counts {
        let split = c.split.map_or("?", Split::name);
        text.push_str(&format!(
            "{name:<24} {split:<5} {:>6} {:>6} {:>6}\n",
            c.trials, c.kept, c.pairs
        ));
        let total = totals.entry(split).or_default();
        total.trials += c.trials;
        total.kept += c.kept;
        total.pairs += c.pairs;
    }
    for (split, c) in totals {
        text.push_str(&format!(
            "{:<24} {split:<5} {:>6} {:>6} {:>6}\n",
            "(all)", c.trials, c.kept, c.pairs
        ));
    }
    text
}

/// Where a torso-frame point lands in the image, px (None: behind the camera).
pub fn project(frame: &RgbdFrame, point_in_torso: [f64; 3]) -> Option<(f64, f64)> {
    let p = frame.camera_in_torso;
    let [x, y, z, w] = p.rotation_xyzw;
    let camera = Isometry3::from_parts(
        Translation3::new(p.translation_m[0], p.translation_m[1], p.translation_m[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    );
    let c = camera.inverse_transform_point(&Point3::from(point_in_torso));
    if c.z <= 1e-6 {
        return None;
    }
    let k = &frame.intrinsics;
    Some((k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy))
}

/// Both palm centres (left, right) in the torso frame from FK of `joints_rad`.
pub fn palm_positions(model: &RobotModel, joints_rad: &[f64; DOF]) -> Option<[[f64; 3]; 2]> {
    let poses = model.all_link_poses(&RobotModel::joint_map_26(joints_rad));
    let mut out = [[0.0; 3]; 2];
    for side in Side::BOTH {
        let palm = poses.get(hand_base_link(side))? * palm_in_hand_base(side);
        let t = palm.translation.vector;
        out[side.index()] = [t.x, t.y, t.z];
    }
    Some(out)
}

fn disc(image: &mut RgbImage, centre: (f64, f64), radius: f64, colour: Rgb<u8>) {
    let (w, h) = (image.width() as i64, image.height() as i64);
    let r = radius.ceil() as i64;
    let (cx, cy) = (centre.0.round() as i64, centre.1.round() as i64);
    for y in cy - r..=cy + r {
        for x in cx - r..=cx + r {
            let inside = ((x - cx).pow(2) + (y - cy).pow(2)) as f64 <= radius * radius;
            if inside && (0..w).contains(&x) && (0..h).contains(&y) {
                image.put_pixel(x as u32, y as u32, colour);
            }
        }
    }
}

fn line(image: &mut RgbImage, from: (f64, f64), to: (f64, f64), colour: Rgb<u8>) {
    let steps = ((to.0 - from.0).abs().max((to.1 - from.1).abs()).ceil() as usize).clamp(1, 4000);
    for s in 0..=steps {
        let f = s as f64 / steps as f64;
        disc(
            image,
            (from.0 + f * (to.0 - from.0), from.1 + f * (to.1 - from.1)),
            1.0,
            colour,
        );
    }
}

/// One tile: the frame at half size, the mask tinted and outlined, the palms drawn.
fn tile(frame: &RgbdFrame, mask: &bdg_perception::Mask, palms: Option<[[f64; 3]; 2]>) -> RgbImage {
    let (w, h) = (frame.width as usize, frame.height as usize);
    let mut tile = RgbImage::new((w / 2) as u32, (h / 2) as u32);
    let masked = |u: usize, v: usize| mask.width() == w && mask.height() == h && mask.get(u, v);
    let (tw, th) = (w / 2, h / 2);
    // A tile pixel is in the mask when most of its 2×2 source pixels are.
    let in_mask: Vec<bool> = (0..tw * th)
        .map(|k| {
            let (x, y) = (k % tw, k / tw);
            [(0, 0), (1, 0), (0, 1), (1, 1)]
                .iter()
                .filter(|(du, dv)| masked(2 * x + du, 2 * y + dv))
                .count()
                >= 2
        })
        .collect();
    let at = |x: i64, y: i64| {
        x >= 0
            && y >= 0
            && (x as usize) < tw
            && (y as usize) < th
            && in_mask[y as usize * tw + x as usize]
    };
    for (x, y, pixel) in tile.enumerate_pixels_mut() {
        let mut sum = [0u32; 3];
        for (du, dv) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
            let (u, v) = (2 * x as usize + du, 2 * y as usize + dv);
            let index = (v * w + u) * 3;
            for (c, total) in sum.iter_mut().enumerate() {
                *total += u32::from(frame.rgb[index + c]);
            }
        }
        let mut rgb = sum.map(|s| (s / 4) as u8);
        let (x, y) = (i64::from(x), i64::from(y));
        if at(x, y) {
            let edge = !(at(x - 1, y) && at(x + 1, y) && at(x, y - 1) && at(x, y + 1));
            rgb = if edge {
                MASK_EDGE
            } else {
                [0, 1, 2].map(|c| ((u16::from(rgb[c]) * 2 + u16::from(MASK_EDGE[c])) / 3) as u8)
            };
        }
        *pixel = Rgb(rgb);
    }
    if let Some(palms) = palms {
        let points: Vec<Option<(f64, f64)>> = palms
            .iter()
            .map(|p| project(frame, *p).map(|(u, v)| (u / 2.0, v / 2.0)))
            .collect();
        if let (Some(left), Some(right)) = (points[0], points[1]) {
            line(&mut tile, left, right, Rgb([255, 255, 255]));
        }
        for (point, colour) in points.iter().zip([LEFT_PALM, RIGHT_PALM]) {
            if let Some(point) = point {
                disc(&mut tile, *point, 5.0, colour);
            }
        }
    }
    tile
}

/// Write the contact sheet of the pairs of the dataset in `dir` to `png`; returns the tile
/// order (trial ids, row by row).
pub fn contact_sheet(dir: &Path, pairs: &Pairs, png: &Path) -> Result<Vec<String>, DatasetError> {
    if pairs.is_empty() {
        return Err(DatasetError::at(
            png.display(),
            "not written: the dataset has no pairs",
        ));
    }
    let model =
        RobotModel::own().map_err(|error| DatasetError::at("robot model", error.to_string()))?;
    let mut tiles = Vec::new();
    let mut order = Vec::new();
    for (n, pair) in pairs.index.pairs.iter().enumerate() {
        let recording = TrialRecording::open(&dir.join(&pair.file))?;
        let mask = perceive_first_frame(&recording)
            .map(|perceived| perceived.mask)
            .unwrap_or_default();
        let mut joints = [0.0; DOF];
        joints.copy_from_slice(pairs.joints(n));
        tiles.push(tile(
            &recording.first_frame,
            &mask,
            palm_positions(&model, &joints),
        ));
        order.push(pair.trial.clone());
    }
    let (tw, th) = (
        tiles.iter().map(RgbImage::width).max().unwrap_or(1),
        tiles.iter().map(RgbImage::height).max().unwrap_or(1),
    );
    let columns = SHEET_COLUMNS.min(tiles.len());
    let rows = tiles.len().div_ceil(columns);
    let gap = 4;
    let mut sheet = RgbImage::from_pixel(
        columns as u32 * (tw + gap) + gap,
        rows as u32 * (th + gap) + gap,
        Rgb([20, 20, 20]),
    );
    for (k, tile) in tiles.iter().enumerate() {
        let (col, row) = ((k % columns) as u32, (k / columns) as u32);
        image::imageops::replace(
            &mut sheet,
            tile,
            i64::from(gap + col * (tw + gap)),
            i64::from(gap + row * (th + gap)),
        );
    }
    sheet
        .save(png)
        .map_err(|error| DatasetError::at(png.display(), format!("cannot write it: {error}")))?;
    Ok(order)
}
