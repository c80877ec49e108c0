//! Depth-discontinuity region growing as one raster pass of union-find labelling: 4-neighbours
//! of the same class join when their depths differ by less than `base + k · z²`.

use crate::config::GrowingConfig;

/// Label of a pixel that belongs to no segment (no valid depth).
pub const NO_SEGMENT: u32 = u32::MAX;

/// Pixel classes the growing keeps apart.
pub(crate) mod class {
    /// No valid depth.
    pub const INVALID: u8 = 0;
    /// Valid depth, off the table plane.
    pub const FREE: u8 = 1;
    /// Valid depth, on the table plane.
    pub const PLANE: u8 = 2;
}

fn find(parent: &mut [u32], mut x: u32) -> u32 {
    while parent[x as usize] != x {
        let grand = parent[parent[x as usize] as usize];
        parent[x as usize] = grand;
        x = grand;
    }
    x
}

/// Join the sets of `a` and `b`; returns the common root (the smaller label).
fn union(parent: &mut [u32], a: u32, b: u32) -> u32 {
    let (ra, rb) = (find(parent, a), find(parent, b));
    let root = ra.min(rb);
    parent[ra.max(rb) as usize] = root;
    root
}

/// Label connected segments; returns per-pixel labels (`0..count`, or [`NO_SEGMENT`]) and the
/// segment count. Labels are numbered in raster order of each segment's first pixel.
pub(crate) fn grow_segments(
    depth_m: &[f32],
    classes: &[u8],
    width: usize,
    height: usize,
    config: &GrowingConfig,
) -> (Vec<u32>, usize) {
    let n = width * height;
    debug_assert!(depth_m.len() == n && classes.len() == n);
    let base = config.depth_jump_base_m as f32;
    let per_m2 = config.depth_jump_per_m2 as f32;
    let mut labels = vec![NO_SEGMENT; n];
    let mut parent: Vec<u32> = Vec::with_capacity(4096);

    for v in 0..height {
        let row = v * width;
        for u in 0..width {
            let i = row + u;
            let c = classes[i];
            if c == class::INVALID {
                continue;
            }
            let z = depth_m[i];
            let jump = base + per_m2 * z * z;
            let left = u > 0 && classes[i - 1] == c && (z - depth_m[i - 1]).abs() < jump;
            let up = v > 0 && classes[i - width] == c && (z - depth_m[i - width]).abs() < jump;
            labels[i] = match (left, up) {
                (true, true) => {
                    let (l, t) = (labels[i - 1], labels[i - width]);
                    // Storing the root keeps the next pixels of the row on the cheap l == t path.
                    if l != t {
                        union(&mut parent, l, t)
                    } else {
                        l
                    }
                }
                (true, false) => labels[i - 1],
                (false, true) => labels[i - width],
                (false, false) => {
                    let id = parent.len() as u32;
                    parent.push(id);
                    id
                }
            };
        }
    }

    // Compact the roots to 0..count in order of first appearance.
    let mut compact = vec![NO_SEGMENT; parent.len()];
    let mut count = 0u32;
    for provisional in 0..parent.len() as u32 {
        let root = find(&mut parent, provisional);
        if compact[root as usize] == NO_SEGMENT {
            compact[root as usize] = count;
            count += 1;
        }
        compact[provisional as usize] = compact[root as usize];
    }
    for label in labels.iter_mut() {
        if *label != NO_SEGMENT {
            *label = compact[*label as usize];
        }
    }
    (labels, count as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_depth_step_splits_and_a_u_shape_joins() {
        // 6×4 image: a U of depth 1.0 around a 2.0 m pocket, with an invalid pixel.
        let (w, h) = (6, 4);
        #[rustfmt::skip]
        let depth: Vec<f32> = vec![
            1.0, 2.0, 2.0, 2.0, 2.0, 1.0,
            1.0, 2.0, 0.0, 2.0, 2.0, 1.0,
            1.0, 2.0, 2.0, 2.0, 2.0, 1.0,
            1.0, 1.0, 1.0, 1.0, 1.0, 1.0,
        ];
        let classes: Vec<u8> = depth
            .iter()
            .map(|&z| if z > 0.0 { class::FREE } else { class::INVALID })
            .collect();
        let (labels, count) = grow_segments(&depth, &classes, w, h, &GrowingConfig::default());
        assert_eq!(count, 2);
        assert_eq!(labels[0], labels[5], "the U is one segment");
        assert_eq!(labels[0], labels[23]);
        assert_ne!(labels[0], labels[1]);
        assert_eq!(labels[8], NO_SEGMENT);
    }

    #[test]
    fn classes_never_mix() {
        let depth = vec![1.0f32; 4];
        let classes = vec![class::FREE, class::PLANE, class::PLANE, class::FREE];
        let (labels, count) = grow_segments(&depth, &classes, 4, 1, &GrowingConfig::default());
        assert_eq!(count, 3);
        assert_eq!(labels[1], labels[2]);
        assert_ne!(labels[0], labels[3]);
    }
}
