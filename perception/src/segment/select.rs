//! The paper's selection rule on the segment map, and the reclaiming of the object's base.

use std::collections::VecDeque;

use nalgebra::Vector3;

use super::grow::class;
use super::{Segment, SegmentMap, NO_SEGMENT};
use crate::config::{PerceptionConfig, SelectionConfig};
use crate::error::PerceptionError;
use crate::mask::Mask;

/// Gap between two axis-aligned boxes (0 when they overlap), m.
fn box_gap_m(a: &Segment, b: &Segment) -> f32 {
    let mut squared = 0.0f32;
    for k in 0..3 {
        let gap = (a.min_in_camera[k] - b.max_in_camera[k])
            .max(b.min_in_camera[k] - a.max_in_camera[k])
            .max(0.0);
        squared += gap * gap;
    }
    squared.sqrt()
}

/// The segments that make up the object, by the paper's rule: drop the table (every segment on
/// the table plane: those that belong to the object, such as a basin's inner bottom, come back
/// through [`reclaim_object_base`]'s footprint test, not through a guess here) and the largest
/// segment touching the image border (background), drop noise (`< min_segment_px`) and large
/// segments (`> max_segment_fraction` of the image); the largest remaining segment whose
/// centroid is near the image centre seeds the object, and the others merge into it when their
/// 3-D boxes are within `merge_gap_m` of the seed's (parts split by a depth jump, such as a
/// bucket's inside and its front wall, wherever they lie in the image).
///
/// With a table plane, a segment stands on the table when its lowest pixel is between
/// `below_table_tolerance_m` below and `max_lowest_above_table_m` above it; walls and the floor
/// reach below the table. A standing segment is never background, however large or wherever it
/// touches the border (a big object close to the camera), and only a standing segment seeds.
pub fn select_object(
    map: &SegmentMap,
    config: &SelectionConfig,
) -> Result<Vec<u32>, PerceptionError> {
    let image_px = (map.width * map.height) as f64;
    let has_table = map.table_plane.is_some();
    let stands = |s: &Segment| {
        !has_table
            || (s.lowest_above_table_m >= -(config.below_table_tolerance_m as f32)
                && s.lowest_above_table_m <= config.max_lowest_above_table_m as f32)
    };
    let background = map
        .segments
        .iter()
        .enumerate()
        .filter(|(_, s)| s.touches_border)
        .max_by_key(|(_, s)| s.pixels)
        .filter(|(_, s)| s.is_table || !has_table || !stands(s))
        .map(|(i, _)| i);
    let centre = [
        (map.width as f64 - 1.0) / 2.0,
        (map.height as f64 - 1.0) / 2.0,
    ];
    let semi_axes = [
        config.centre_window_fraction * map.width as f64 / 2.0,
        config.centre_window_fraction * map.height as f64 / 2.0,
    ];
    let near_centre = |s: &Segment| {
        let du = (s.centroid_px[0] - centre[0]) / semi_axes[0];
        let dv = (s.centroid_px[1] - centre[1]) / semi_axes[1];
        du * du + dv * dv <= 1.0
    };
    let eligible: Vec<usize> = map
        .segments
        .iter()
        .enumerate()
        .filter(|&(i, s)| {
            !s.on_table_plane
                && Some(i) != background
                && s.pixels >= config.min_segment_px
                && (s.pixels as f64 <= config.max_segment_fraction * image_px
                    || (has_table && stands(s)))
        })
        .map(|(i, _)| i)
        .collect();
    let Some(&seed) = eligible
        .iter()
        .filter(|&&i| near_centre(&map.segments[i]) && stands(&map.segments[i]))
        .max_by_key(|&&i| map.segments[i].pixels)
    else {
        return Err(PerceptionError::NoObject {
            segments: map.segments.len(),
        });
    };
    let seed_segment = &map.segments[seed];
    Ok(eligible
        .into_iter()
        .filter(|&i| box_gap_m(seed_segment, &map.segments[i]) <= config.merge_gap_m as f32)
        .map(|i| i as u32)
        .collect())
}

/// Convex hull (counter-clockwise, monotone chain) of 2-D points.
fn convex_hull(mut points: Vec<[f32; 2]>) -> Vec<[f32; 2]> {
    points.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    points.dedup();
    if points.len() < 3 {
        return points;
    }
    let cross = |o: [f32; 2], a: [f32; 2], b: [f32; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f32; 2]> = Vec::with_capacity(points.len() + 1);
    for pass in 0..2 {
        let start = hull.len();
        let ordered: Box<dyn Iterator<Item = &[f32; 2]>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for &p in ordered {
            while hull.len() >= start + 2
                && cross(hull[hull.len() - 2], hull[hull.len() - 1], p) <= 0.0
            {
                hull.pop();
            }
            hull.push(p);
        }
        hull.pop();
    }
    hull
}

/// Largest outward distance of `p` past the edges of a counter-clockwise convex polygon (≤ 0
/// inside).
fn outside_distance(hull: &[[f32; 2]], p: [f32; 2]) -> f32 {
    let mut worst = f32::NEG_INFINITY;
    for (k, &a) in hull.iter().enumerate() {
        let b = hull[(k + 1) % hull.len()];
        let (ex, ey) = (b[0] - a[0], b[1] - a[1]);
        let length = (ex * ex + ey * ey).sqrt().max(1e-9);
        // Outward normal of a CCW edge is (ey, −ex).
        let distance = ((p[0] - a[0]) * ey - (p[1] - a[1]) * ex) / length;
        worst = worst.max(distance);
    }
    worst
}

/// Give the object back its plane pixels. Everything of the object within the plane band is
/// classed "plane": the foot of a box or a bucket, a basin's inner bottom. A visible point on the
/// plane inside the object's footprint cannot be table, since the object hides that part of the
/// table. The footprint is the convex hull of the object's points projected onto the plane
/// (widened by `reclaim_margin_m`); the mask grows into plane pixels that are depth-continuous
/// with it and inside the footprint.
pub fn reclaim_object_base(map: &SegmentMap, mask: &mut Mask, config: &PerceptionConfig) {
    /// Footprint grid: the hull is taken over the extreme points of its rows and columns, not
    /// over every point (speed).
    const CELL_M: f32 = 0.002;
    /// Footprint grids larger than this (a huge object) are not worth it.
    const MAX_CELLS: usize = 1 << 22;
    let Some(plane) = map.table_plane else {
        return;
    };
    if mask.width() != map.width || mask.height() != map.height {
        return;
    }
    let normal = plane.normal_in_camera;
    let helper = if normal.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = normal.cross(&helper).normalize().cast::<f32>();
    let e2 = normal.cast::<f32>().cross(&e1);
    let (width, height) = (map.width, map.height);
    let in_plane = |u: usize, v: usize| {
        let p = Vector3::from(map.point_in_camera(u, v));
        [p.dot(&e1), p.dot(&e2)]
    };

    // Every other pixel in u and v: the hull moves by at most a pixel's footprint (~1 mm).
    let mut projected = Vec::new();
    let mut lo = [f32::INFINITY; 2];
    let mut hi = [f32::NEG_INFINITY; 2];
    for v in (0..height).step_by(2) {
        for u in (0..width).step_by(2) {
            if mask.pixels()[v * width + u] {
                let ab = in_plane(u, v);
                for k in 0..2 {
                    lo[k] = lo[k].min(ab[k]);
                    hi[k] = hi[k].max(ab[k]);
                }
                projected.push(ab);
            }
        }
    }
    if projected.len() < 3 {
        return;
    }
    let cells_a = ((hi[0] - lo[0]) / CELL_M) as usize + 1;
    let cells_b = ((hi[1] - lo[1]) / CELL_M) as usize + 1;
    if cells_a.saturating_mul(cells_b) > MAX_CELLS {
        return;
    }
    // The extreme points of each row and each column of the footprint grid carry its hull, to
    // within a cell at the ends.
    let mut row_extremes = vec![(None::<[f32; 2]>, None::<[f32; 2]>); cells_b];
    let mut column_extremes = vec![(None::<[f32; 2]>, None::<[f32; 2]>); cells_a];
    let keep = |slot: &mut (Option<[f32; 2]>, Option<[f32; 2]>), p: [f32; 2], k: usize| {
        if slot.0.is_none_or(|q| p[k] < q[k]) {
            slot.0 = Some(p);
        }
        if slot.1.is_none_or(|q| p[k] > q[k]) {
            slot.1 = Some(p);
        }
    };
    for &ab in &projected {
        let a = (((ab[0] - lo[0]) / CELL_M) as usize).min(cells_a - 1);
        let b = (((ab[1] - lo[1]) / CELL_M) as usize).min(cells_b - 1);
        keep(&mut row_extremes[b], ab, 0);
        keep(&mut column_extremes[a], ab, 1);
    }
    let corners: Vec<[f32; 2]> = row_extremes
        .iter()
        .chain(&column_extremes)
        .flat_map(|&(first, last)| [first, last])
        .flatten()
        .collect();
    let hull = convex_hull(corners);
    if hull.len() < 3 {
        return;
    }
    let margin = config.table.reclaim_margin_m as f32;

    let base = config.growing.depth_jump_base_m as f32;
    let per_m2 = config.growing.depth_jump_per_m2 as f32;
    // Seeds: mask pixels with a plane pixel beside them.
    let mut queue: VecDeque<(usize, usize)> = VecDeque::new();
    for v in 0..height {
        for u in 0..width {
            let i = v * width + u;
            if !mask.pixels()[i] {
                continue;
            }
            let beside_plane = (u > 0 && map.classes[i - 1] == class::PLANE)
                || (u + 1 < width && map.classes[i + 1] == class::PLANE)
                || (v > 0 && map.classes[i - width] == class::PLANE)
                || (v + 1 < height && map.classes[i + width] == class::PLANE);
            if beside_plane {
                queue.push_back((u, v));
            }
        }
    }
    let pixels = mask.pixels_mut();
    while let Some((u, v)) = queue.pop_front() {
        let z = map.depth_m[v * width + u];
        let jump = base + per_m2 * z * z;
        let neighbours = [
            (u > 0).then(|| (u - 1, v)),
            (u + 1 < width).then(|| (u + 1, v)),
            (v > 0).then(|| (u, v - 1)),
            (v + 1 < height).then(|| (u, v + 1)),
        ];
        for (qu, qv) in neighbours.into_iter().flatten() {
            let q = qv * width + qu;
            if pixels[q]
                || map.labels[q] == NO_SEGMENT
                || map.classes[q] != class::PLANE
                || (map.depth_m[q] - z).abs() >= jump
            {
                continue;
            }
            if outside_distance(&hull, in_plane(qu, qv)) <= margin {
                pixels[q] = true;
                queue.push_back((qu, qv));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_a_square_with_inner_points() {
        let mut points = vec![
            [0.0, 0.0],
            [1.0, 0.0],
            [1.0, 1.0],
            [0.0, 1.0],
            [0.5, 0.5],
            [0.2, 0.7],
        ];
        points.push([0.5, 0.0]);
        let hull = convex_hull(points);
        assert_eq!(hull.len(), 4, "{hull:?}");
        assert!(outside_distance(&hull, [0.5, 0.5]) < 0.0);
        assert!((outside_distance(&hull, [1.5, 0.5]) - 0.5).abs() < 1e-6);
        assert!((outside_distance(&hull, [0.5, -0.25]) - 0.25).abs() < 1e-6);
    }
}
