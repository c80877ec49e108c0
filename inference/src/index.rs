//! The index computations of PointNet++ — farthest-point sampling and ball query — on the CPU,
//! once per cloud: they are integers, so no gradient passes through them, and a training cloud
//! keeps its indices for every epoch.

use crate::config::EncoderConfig;

/// Squared distance.
fn distance2(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    dx * dx + dy * dy + dz * dz
}

/// `count` indices of `points`, each the farthest from those already chosen, starting at
/// `first`. Fewer points than `count` repeat the sequence from the start.
pub fn farthest_point_sample(points: &[[f32; 3]], count: usize, first: usize) -> Vec<u32> {
    let n = points.len();
    if n == 0 || count == 0 {
        return Vec::new();
    }
    let mut chosen = Vec::with_capacity(count);
    let mut nearest = vec![f32::INFINITY; n];
    let mut current = first.min(n - 1);
    for _ in 0..count.min(n) {
        chosen.push(current as u32);
        let centre = points[current];
        let mut farthest = current;
        let mut farthest_d = -1.0f32;
        for (index, point) in points.iter().enumerate() {
            let d = distance2(point, &centre);
            if d < nearest[index] {
                nearest[index] = d;
            }
            if nearest[index] > farthest_d {
                farthest_d = nearest[index];
                farthest = index;
            }
        }
        current = farthest;
    }
    while chosen.len() < count {
        chosen.push(chosen[chosen.len() % n.min(count)]);
    }
    chosen
}

/// For each centre, the first `neighbours` point indices within `radius` of it (in index
/// order), padded with the first one found. The centre is one of `points`, so every ball
/// holds at least it.
pub fn ball_query(
    points: &[[f32; 3]],
    centres: &[u32],
    radius: f32,
    neighbours: usize,
) -> Vec<u32> {
    let radius2 = radius * radius;
    let mut groups = Vec::with_capacity(centres.len() * neighbours);
    for &centre in centres {
        let c = points[centre as usize];
        let start = groups.len();
        for (index, point) in points.iter().enumerate() {
            if distance2(point, &c) <= radius2 {
                groups.push(index as u32);
                if groups.len() - start == neighbours {
                    break;
                }
            }
        }
        if groups.len() == start {
            groups.push(centre);
        }
        let first = groups[start];
        while groups.len() - start < neighbours {
            groups.push(first);
        }
    }
    groups
}

/// One level's indices: the centres (into the level's input points) and their groups.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LevelIndex {
    /// [centres], into the level's input.
    pub centres: Vec<u32>,
    /// [centres × neighbours], into the level's input.
    pub groups: Vec<u32>,
}

/// Every level's indices for one cloud (already resampled to the encoder's point count).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CloudIndex {
    /// Finest first.
    pub levels: Vec<LevelIndex>,
}

impl CloudIndex {
    /// The indices of `points` (m, torso frame) for `config`'s levels.
    pub fn compute(points: &[[f32; 3]], config: &EncoderConfig) -> Self {
        let mut level_points: Vec<[f32; 3]> = points.to_vec();
        let mut levels = Vec::with_capacity(config.levels.len());
        for level in &config.levels {
            let centres = farthest_point_sample(&level_points, level.centres, 0);
            let groups = ball_query(&level_points, &centres, level.radius_m, level.neighbours);
            let next: Vec<[f32; 3]> = centres.iter().map(|&i| level_points[i as usize]).collect();
            levels.push(LevelIndex { centres, groups });
            level_points = next;
        }
        CloudIndex { levels }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn farthest_point_sampling_spreads_over_the_cloud() {
        // Two tight clusters 1 m apart: two samples must take one from each.
        let mut points = vec![[0.0, 0.0, 0.0]; 10];
        for (i, p) in points.iter_mut().enumerate().skip(5) {
            *p = [1.0 + i as f32 * 1e-3, 0.0, 0.0];
        }
        let chosen = farthest_point_sample(&points, 2, 0);
        assert_eq!(chosen[0], 0);
        assert!(chosen[1] >= 5, "{chosen:?}");
        // On a line, the third sample is the middle.
        let line: Vec<[f32; 3]> = (0..11).map(|i| [i as f32, 0.0, 0.0]).collect();
        assert_eq!(farthest_point_sample(&line, 3, 0), vec![0, 10, 5]);
        // More samples than points repeat.
        assert_eq!(farthest_point_sample(&line[..2], 4, 0), vec![0, 1, 0, 1]);
    }

    #[test]
    fn ball_query_keeps_points_within_the_radius_and_pads() {
        let line: Vec<[f32; 3]> = (0..11).map(|i| [i as f32 * 0.1, 0.0, 0.0]).collect();
        let groups = ball_query(&line, &[5, 0], 0.15, 4);
        // Around x = 0.5: 0.4, 0.5, 0.6 and a pad with the first.
        assert_eq!(&groups[..4], &[4, 5, 6, 4]);
        assert_eq!(&groups[4..], &[0, 1, 0, 0]);
        for &g in &groups[..4] {
            assert!((line[g as usize][0] - 0.5).abs() <= 0.15 + 1e-6);
        }
    }

    #[test]
    fn a_cloud_index_has_every_level_inside_its_input() {
        let config = crate::config::ModelConfig::cpu().encoder;
        let points: Vec<[f32; 3]> = (0..config.points)
            .map(|i| {
                let a = i as f32 * 0.37;
                [
                    0.5 + 0.2 * a.cos(),
                    0.2 * a.sin(),
                    0.1 + (i % 17) as f32 * 0.01,
                ]
            })
            .collect();
        let index = CloudIndex::compute(&points, &config);
        let mut inputs = config.points;
        for (level, cfg) in index.levels.iter().zip(&config.levels) {
            assert_eq!(level.centres.len(), cfg.centres);
            assert_eq!(level.groups.len(), cfg.centres * cfg.neighbours);
            assert!(level.groups.iter().all(|&g| (g as usize) < inputs));
            inputs = cfg.centres;
        }
    }
}
