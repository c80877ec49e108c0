//! From tens of thousands of masked points to the fixed-size cloud the encoder takes: a voxel
//! grid (evens out the density), statistical outlier removal (flying pixels at silhouettes
//! would otherwise be the first picks of farthest-point sampling), then farthest-point sampling
//! to N. Neighbours come from cubic cells with sorted keys (and the voxels from a dense index or
//! a hash map); no k-d tree, no dependency.

use std::collections::HashMap;
use std::hash::{BuildHasherDefault, Hasher};

use crate::config::DownsampleConfig;

/// How many times the voxel is enlarged at most to bring the candidates under the cap.
const MAX_VOXEL_ROUNDS: usize = 6;

/// A multiplicative hash for packed cell keys (std's SipHash is several times slower here and
/// the keys are not attacker-controlled).
#[derive(Default)]
struct CellHasher(u64);

impl Hasher for CellHasher {
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }

    fn write_u64(&mut self, key: u64) {
        self.0 = (self.0 ^ key).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    }

    fn finish(&self) -> u64 {
        self.0 ^ (self.0 >> 29)
    }
}

type CellMap<V> = HashMap<u64, V, BuildHasherDefault<CellHasher>>;

/// ⌊x⌋ as an integer: `f32::floor` is a libm call on baseline x86-64 (no SSE4.1), three per
/// point in the voxel grid's inner loop.
fn floor_i32(x: f32) -> i32 {
    let t = x as i32;
    t - ((t as f32) > x) as i32
}

/// Integer cell coordinates of `p` for cells of edge `1 / inv_cell`.
fn cell_coords(p: &[f32; 3], inv_cell: f32) -> [i32; 3] {
    [
        floor_i32(p[0] * inv_cell),
        floor_i32(p[1] * inv_cell),
        floor_i32(p[2] * inv_cell),
    ]
}

/// Pack cell coordinates into one key, 21 bits each with z lowest, so that cells stacked in z
/// have consecutive keys (wraps beyond ±2²⁰ cells, kilometres away).
fn cell_key(c: [i32; 3]) -> u64 {
    const MASK: u64 = (1 << 21) - 1;
    const BIAS: i64 = 1 << 20;
    let field = |v: i32| (v as i64 + BIAS) as u64 & MASK;
    (field(c[0]) << 42) | (field(c[1]) << 21) | field(c[2])
}

/// Per occupied voxel of edge `voxel_m`: the weighted sum of its points and their total weight.
/// A dense index over the points' bounding box when it is small enough (an object), a hash map
/// otherwise.
fn accumulate(points: &[[f32; 3]], weights: Option<&[u32]>, voxel_m: f32) -> Vec<([f32; 3], u32)> {
    /// Largest dense index, entries (16 MB).
    const MAX_DENSE: usize = 1 << 22;
    let inv = 1.0 / voxel_m;
    if points.is_empty() {
        return Vec::new();
    }
    let mut lo_m = [f32::INFINITY; 3];
    let mut hi_m = [f32::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo_m[k] = lo_m[k].min(p[k]);
            hi_m[k] = hi_m[k].max(p[k]);
        }
    }
    let (lo, hi) = (cell_coords(&lo_m, inv), cell_coords(&hi_m, inv));
    let dims = [0, 1, 2].map(|k| (hi[k] as i64 - lo[k] as i64 + 1) as usize);
    let weight = |i: usize| weights.map_or(1, |w| w[i]);
    // f32 sums: a voxel holds tens of points of ~1 m, far inside f32's precision.
    let mut sums: Vec<([f32; 3], u32)> = Vec::new();
    let add = |slot: u32, p: &[f32; 3], w: u32, sums: &mut Vec<([f32; 3], u32)>| {
        let (sum, n) = &mut sums[slot as usize];
        let wf = w as f32;
        sum[0] += p[0] * wf;
        sum[1] += p[1] * wf;
        sum[2] += p[2] * wf;
        *n += w;
    };
    let dense = dims[0]
        .checked_mul(dims[1])
        .and_then(|a| a.checked_mul(dims[2]));
    match dense.filter(|&cells| cells <= MAX_DENSE) {
        Some(cells) => {
            let mut index = vec![u32::MAX; cells];
            // Points from an image come row by row and neighbours share a voxel: sum a run of
            // them in registers and write it once.
            let mut run: Option<(usize, [f32; 3], u32)> = None;
            let flush = |run: &(usize, [f32; 3], u32),
                         index: &mut [u32],
                         sums: &mut Vec<([f32; 3], u32)>| {
                let (cell, sum, n) = *run;
                if index[cell] == u32::MAX {
                    index[cell] = sums.len() as u32;
                    sums.push(([0.0; 3], 0));
                }
                let slot = &mut sums[index[cell] as usize];
                for (total, part) in slot.0.iter_mut().zip(sum) {
                    *total += part;
                }
                slot.1 += n;
            };
            for (i, p) in points.iter().enumerate() {
                let c = cell_coords(p, inv);
                // Clamped: a point on the box's upper face may round into the next cell.
                let d = [0, 1, 2].map(|k| ((c[k] - lo[k]).max(0) as usize).min(dims[k] - 1));
                let cell = (d[2] * dims[1] + d[1]) * dims[0] + d[0];
                let w = weight(i);
                let wf = w as f32;
                match &mut run {
                    Some((current, sum, n)) if *current == cell => {
                        for k in 0..3 {
                            sum[k] += p[k] * wf;
                        }
                        *n += w;
                    }
                    _ => {
                        if let Some(previous) = run.take() {
                            flush(&previous, &mut index, &mut sums);
                        }
                        run = Some((cell, [p[0] * wf, p[1] * wf, p[2] * wf], w));
                    }
                }
            }
            if let Some(last) = run {
                flush(&last, &mut index, &mut sums);
            }
        }
        None => {
            let mut index: CellMap<u32> = CellMap::default();
            for (i, p) in points.iter().enumerate() {
                let key = cell_key(cell_coords(p, inv));
                let slot = *index.entry(key).or_insert_with(|| {
                    sums.push(([0.0; 3], 0));
                    (sums.len() - 1) as u32
                });
                add(slot, p, weight(i), &mut sums);
            }
        }
    }
    sums
}

fn centroids(sums: &[([f32; 3], u32)]) -> Vec<[f32; 3]> {
    sums.iter()
        .map(|(sum, n)| {
            let n = *n as f32;
            [sum[0] / n, sum[1] / n, sum[2] / n]
        })
        .collect()
}

/// One point per occupied voxel of edge `voxel_m`: the centroid of its points (closer to the
/// surface than the voxel centre).
pub fn voxel_grid(points: &[[f32; 3]], voxel_m: f32) -> Vec<[f32; 3]> {
    centroids(&accumulate(points, None, voxel_m))
}

/// [`voxel_grid`], enlarging the voxel until at most `max_points` remain. Returns the points
/// and the voxel edge used, m. The larger voxels regroup the smaller voxels' centroids, weighted
/// by their point counts, rather than all the points again (a tenth of the work; a centroid
/// near a voxel face may land in the neighbour of where its points would, a few mm).
pub fn voxel_grid_capped(
    points: &[[f32; 3]],
    voxel_m: f32,
    max_points: usize,
) -> (Vec<[f32; 3]>, f32) {
    let mut voxel = voxel_m;
    let mut sums = accumulate(points, None, voxel);
    for _ in 0..MAX_VOXEL_ROUNDS {
        if sums.len() <= max_points {
            break;
        }
        // Surface points: the count falls with the voxel's area.
        voxel *= (sums.len() as f32 / max_points as f32).sqrt() * 1.05;
        let weights: Vec<u32> = sums.iter().map(|&(_, n)| n).collect();
        sums = accumulate(&centroids(&sums), Some(&weights), voxel);
    }
    (centroids(&sums), voxel)
}

/// Points bucketed by cubic cell, for neighbour queries: cell keys sorted, so the three cells
/// of a z column are one contiguous run, and walking the cells in key order walks every
/// neighbouring column in key order too (one forward cursor per column, no search).
struct SpatialGrid {
    /// Occupied cell keys, ascending.
    keys: Vec<u64>,
    /// `order[starts[c]..starts[c + 1]]` are the points of cell `keys[c]`.
    starts: Vec<u32>,
    /// Point indices sorted by cell key.
    order: Vec<u32>,
}

impl SpatialGrid {
    fn new(points: &[[f32; 3]], cell_m: f32) -> Self {
        let inv_cell = 1.0 / cell_m;
        let mut keyed: Vec<(u64, u32)> = points
            .iter()
            .enumerate()
            .map(|(i, p)| (cell_key(cell_coords(p, inv_cell)), i as u32))
            .collect();
        keyed.sort_unstable();
        let mut keys = Vec::new();
        let mut starts = Vec::new();
        for (position, &(key, _)) in keyed.iter().enumerate() {
            if keys.last() != Some(&key) {
                keys.push(key);
                starts.push(position as u32);
            }
        }
        starts.push(keyed.len() as u32);
        SpatialGrid {
            keys,
            starts,
            order: keyed.into_iter().map(|(_, i)| i).collect(),
        }
    }
}

/// Key offsets from a cell to the lowest cell of each of the 9 z columns around it: the packed
/// fields never overflow, so a neighbour's key is the cell's key plus a constant.
fn column_offsets() -> [u64; 9] {
    let origin = cell_key([0, 0, 0]);
    let mut offsets = [0u64; 9];
    for (slot, (dx, dy)) in (-1..=1)
        .flat_map(|dx| (-1..=1).map(move |dy| (dx, dy)))
        .enumerate()
    {
        offsets[slot] = cell_key([dx, dy, -1]).wrapping_sub(origin);
    }
    offsets
}

/// Mean distance of each point to its `k` nearest neighbours, searched in the 27 cells of edge
/// `cell_m` around it. Exact when the k-th neighbour is within one cell; a point with fewer
/// than k neighbours in reach gets the missing ones at the reach's bound (2·cell), which is what
/// marks an isolated point.
pub fn mean_neighbour_distances(points: &[[f32; 3]], k: usize, cell_m: f32) -> Vec<f32> {
    let grid = SpatialGrid::new(points, cell_m);
    let reach = 2.0 * cell_m;
    // Coordinates in cell order, so a neighbourhood is a few contiguous runs.
    let coordinate = |axis: usize| -> Vec<f32> {
        grid.order
            .iter()
            .map(|&i| points[i as usize][axis])
            .collect()
    };
    let (xs, ys, zs) = (coordinate(0), coordinate(1), coordinate(2));
    let mut means = vec![0.0f32; points.len()];
    // The point itself is among the candidates at distance 0: keep k + 1, drop the first.
    let mut nearest = vec![f32::INFINITY; k + 1];
    let offsets = column_offsets();
    let mut cursors = [0usize; 9];
    // Cell by cell, so the neighbourhood is gathered once for every point of the cell.
    let mut runs = [(0usize, 0usize); 9];
    for c in 0..grid.keys.len() {
        let mut run_count = 0;
        let key = grid.keys[c];
        for (cursor, &offset) in cursors.iter_mut().zip(&offsets) {
            let lowest = key.wrapping_add(offset);
            while *cursor < grid.keys.len() && grid.keys[*cursor] < lowest {
                *cursor += 1;
            }
            let mut end = *cursor;
            while end < grid.keys.len() && end < *cursor + 3 && grid.keys[end] <= lowest + 2 {
                end += 1;
            }
            if end > *cursor {
                runs[run_count] = (grid.starts[*cursor] as usize, grid.starts[end] as usize);
                run_count += 1;
            }
        }
        for a in grid.starts[c] as usize..grid.starts[c + 1] as usize {
            let (px, py, pz) = (xs[a], ys[a], zs[a]);
            nearest.fill(f32::INFINITY);
            for &(start, end) in &runs[..run_count] {
                for j in start..end {
                    let d = (xs[j] - px).powi(2) + (ys[j] - py).powi(2) + (zs[j] - pz).powi(2);
                    // Insertion into the sorted k + 1 smallest.
                    if d < nearest[k] {
                        let mut slot = k;
                        while slot > 0 && nearest[slot - 1] > d {
                            nearest[slot] = nearest[slot - 1];
                            slot -= 1;
                        }
                        nearest[slot] = d;
                    }
                }
            }
            let sum: f32 = nearest[1..].iter().map(|&d| d.sqrt().min(reach)).sum();
            means[grid.order[a] as usize] = sum / k as f32;
        }
    }
    means
}

/// Drop the points whose mean distance to their `k` nearest neighbours exceeds the mean of that
/// statistic by more than `std_ratio` standard deviations. `cell_m` sizes the neighbour search:
/// about twice the point spacing.
pub fn remove_statistical_outliers(
    points: &[[f32; 3]],
    k: usize,
    std_ratio: f32,
    cell_m: f32,
) -> Vec<[f32; 3]> {
    if k == 0 || points.len() <= k {
        return points.to_vec();
    }
    let means = mean_neighbour_distances(points, k, cell_m);
    let n = means.len() as f64;
    let mean = means.iter().map(|&m| m as f64).sum::<f64>() / n;
    let var = means
        .iter()
        .map(|&m| (m as f64 - mean).powi(2))
        .sum::<f64>()
        / n;
    let limit = (mean + std_ratio as f64 * var.sqrt()) as f32;
    points
        .iter()
        .zip(&means)
        .filter(|(_, &m)| m <= limit)
        .map(|(p, _)| *p)
        .collect()
}

/// `n` points spread over `points` by farthest-point sampling: start at the point farthest from
/// the centroid, then repeatedly take the point farthest from all taken so far.
///
/// Exact, but pruned: points are bucketed in a coarse grid, and a cell is skipped when its box
/// is farther from the new pick than the largest distance-to-the-picks among its points (none of
/// them can get closer). As the picks fill the surface, each pick touches only the cells around
/// it, so the cost falls from O(n·m) to about O(m·log n + n·cells).
pub fn farthest_point_sample(points: &[[f32; 3]], n: usize) -> Vec<[f32; 3]> {
    /// Cells along the longest side of the bounding box.
    const CELLS_PER_AXIS: f32 = 8.0;
    let m = points.len();
    if m <= n {
        return points.to_vec();
    }
    if n == 0 {
        return Vec::new();
    }
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    let mut centroid = [0.0f64; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
            centroid[k] += p[k] as f64;
        }
    }
    let centroid = centroid.map(|c| (c / m as f64) as f32);
    let extent = (0..3).map(|k| hi[k] - lo[k]).fold(0.0f32, f32::max);
    let cell = (extent / CELLS_PER_AXIS).max(1e-6);
    let dims = [0, 1, 2].map(|k| ((hi[k] - lo[k]) / cell) as usize + 1);
    let cell_of = |p: &[f32; 3]| {
        let c = [0, 1, 2].map(|k| (((p[k] - lo[k]) / cell) as usize).min(dims[k] - 1));
        (c[2] * dims[1] + c[1]) * dims[0] + c[0]
    };

    // Counting sort by cell, into structure-of-arrays.
    let cell_index: Vec<usize> = points.iter().map(cell_of).collect();
    let mut counts = vec![0u32; dims[0] * dims[1] * dims[2] + 1];
    for &c in &cell_index {
        counts[c + 1] += 1;
    }
    for c in 1..counts.len() {
        counts[c] += counts[c - 1];
    }
    let mut next = counts.clone();
    let mut sorted = vec![0u32; m];
    for (i, &c) in cell_index.iter().enumerate() {
        sorted[next[c] as usize] = i as u32;
        next[c] += 1;
    }
    let xs: Vec<f32> = sorted.iter().map(|&i| points[i as usize][0]).collect();
    let ys: Vec<f32> = sorted.iter().map(|&i| points[i as usize][1]).collect();
    let zs: Vec<f32> = sorted.iter().map(|&i| points[i as usize][2]).collect();

    struct Cell {
        start: usize,
        end: usize,
        lo: [f32; 3],
        hi: [f32; 3],
        /// Largest squared distance to the picks among its points, and where.
        farthest: f32,
        farthest_at: usize,
    }
    let mut cells: Vec<Cell> = Vec::new();
    for c in 0..counts.len() - 1 {
        let (start, end) = (counts[c] as usize, counts[c + 1] as usize);
        if start == end {
            continue;
        }
        let mut cell = Cell {
            start,
            end,
            lo: [f32::INFINITY; 3],
            hi: [f32::NEG_INFINITY; 3],
            farthest: f32::INFINITY,
            farthest_at: start,
        };
        for i in start..end {
            for (k, v) in [xs[i], ys[i], zs[i]].into_iter().enumerate() {
                cell.lo[k] = cell.lo[k].min(v);
                cell.hi[k] = cell.hi[k].max(v);
            }
        }
        cells.push(cell);
    }

    let d2 = |p: &[f32; 3], q: &[f32; 3]| {
        (p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)
    };
    let first = (0..m)
        .max_by(|&a, &b| {
            d2(&[xs[a], ys[a], zs[a]], &centroid).total_cmp(&d2(&[xs[b], ys[b], zs[b]], &centroid))
        })
        .unwrap_or(0);
    let mut nearest = vec![f32::INFINITY; m];
    let mut picked = Vec::with_capacity(n);
    let mut current = first;
    loop {
        let s = [xs[current], ys[current], zs[current]];
        picked.push(s);
        if picked.len() == n {
            break;
        }
        let mut best = (f32::NEG_INFINITY, 0usize);
        for cell in cells.iter_mut() {
            let box_d2: f32 = (0..3)
                .map(|k| {
                    let gap = (cell.lo[k] - s[k]).max(s[k] - cell.hi[k]).max(0.0);
                    gap * gap
                })
                .sum();
            if box_d2 < cell.farthest {
                let (mut farthest, mut at) = (f32::NEG_INFINITY, cell.start);
                for i in cell.start..cell.end {
                    let d =
                        (xs[i] - s[0]).powi(2) + (ys[i] - s[1]).powi(2) + (zs[i] - s[2]).powi(2);
                    let near = nearest[i].min(d);
                    nearest[i] = near;
                    if near > farthest {
                        farthest = near;
                        at = i;
                    }
                }
                cell.farthest = farthest;
                cell.farthest_at = at;
            }
            if cell.farthest > best.0 {
                best = (cell.farthest, cell.farthest_at);
            }
        }
        current = best.1;
    }
    picked
}

/// The whole chain: capped voxel grid, outlier removal, farthest-point sampling.
pub fn downsample(points: &[[f32; 3]], config: &DownsampleConfig) -> Vec<[f32; 3]> {
    /// Neighbour cells of 1.5 voxels: the 8 nearest neighbours on a surface sampled every voxel
    /// lie within ~1.6 voxels, inside the 27 cells around a point.
    const CELLS_PER_VOXEL: f32 = 1.5;
    let (voxels, voxel_m) = voxel_grid_capped(
        points,
        config.voxel_size_m as f32,
        config.max_fps_candidates,
    );
    let kept = remove_statistical_outliers(
        &voxels,
        config.outlier_k,
        config.outlier_std_ratio as f32,
        CELLS_PER_VOXEL * voxel_m,
    );
    farthest_point_sample(&kept, config.target_points)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 0.2 m square of points 1 mm apart at z = 1.
    fn sheet() -> Vec<[f32; 3]> {
        let mut points = Vec::new();
        for i in 0..200 {
            for j in 0..200 {
                points.push([i as f32 * 0.001, j as f32 * 0.001, 1.0]);
            }
        }
        points
    }

    #[test]
    fn voxel_grid_keeps_one_point_per_voxel() {
        let points = sheet();
        let kept = voxel_grid(&points, 0.01);
        // 20 × 20 voxels of 10 × 10 points, all in one z layer.
        assert_eq!(kept.len(), 400);
        let (capped, voxel) = voxel_grid_capped(&points, 0.002, 1000);
        assert!(
            capped.len() <= 1000 && voxel > 0.002,
            "{} {voxel}",
            capped.len()
        );
    }

    #[test]
    fn outlier_removal_drops_a_far_point_and_keeps_the_sheet() {
        let mut points = voxel_grid(&sheet(), 0.005);
        let before = points.len();
        points.push([0.1, 0.1, 1.05]);
        let kept = remove_statistical_outliers(&points, 8, 2.5, 0.01);
        assert!(!kept.contains(&[0.1, 0.1, 1.05]));
        // Only edge and corner points may go with it.
        assert!(kept.len() >= before * 9 / 10, "{} of {before}", kept.len());
    }

    #[test]
    fn farthest_point_sampling_spreads_the_points() {
        let points = sheet();
        let picked = farthest_point_sample(&points, 100);
        assert_eq!(picked.len(), 100);
        // The four corners are among the first picks of FPS on a square.
        for corner in [[0.0, 0.0], [0.199, 0.0], [0.0, 0.199], [0.199, 0.199]] {
            assert!(
                picked[..8]
                    .iter()
                    .any(|p| (p[0] - corner[0]).abs() < 1e-6 && (p[1] - corner[1]).abs() < 1e-6),
                "{corner:?}"
            );
        }
        // Spread: every point of the sheet is within ~ a grid spacing of a pick (10 × 10 grid
        // spacing ≈ 22 mm; allow 20 mm radius).
        for p in points.iter().step_by(97) {
            let nearest = picked
                .iter()
                .map(|q| ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt())
                .fold(f32::INFINITY, f32::min);
            assert!(nearest < 0.02, "{p:?} {nearest}");
        }
        assert_eq!(farthest_point_sample(&points[..10], 100).len(), 10);
    }
}
