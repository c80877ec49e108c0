//! RANSAC fit of the table plane, with an orientation prior from the camera pose: the table's
//! normal points up in the torso frame, which keeps walls out and steadies the fit.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use crate::config::TableConfig;
use crate::rng::SplitMix64;

/// RANSAC stops once the best plane would have been found with this probability.
const RANSAC_CONFIDENCE: f64 = 0.999;
/// Hypotheses always tried before stopping early.
const RANSAC_MIN_ITERATIONS: u32 = 16;
/// Least-squares refinements of the best hypothesis on its inliers.
const REFINEMENTS: usize = 2;
/// Hypotheses are scored on at most about this many samples.
const SCORING_SAMPLES: usize = 1024;

/// A plane in the camera optical frame: `normal · p + offset_m` is the signed distance of p, m,
/// positive on the camera's side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TablePlane {
    /// Unit normal, camera frame, pointing to the camera's side.
    pub normal_in_camera: Vector3<f64>,
    /// Distance of the camera from the plane, m (> 0).
    pub offset_m: f64,
}

impl TablePlane {
    /// Signed distance of a camera-frame point, m.
    pub fn signed_distance_m(&self, point_in_camera: &Vector3<f64>) -> f64 {
        self.normal_in_camera.dot(point_in_camera) + self.offset_m
    }
}

/// A camera-frame sample with its inlier threshold.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Sample {
    pub point: Vector3<f64>,
    pub threshold_m: f64,
}

/// Inlier threshold at depth `z_m`.
pub(crate) fn inlier_threshold_m(config: &TableConfig, z_m: f64) -> f64 {
    config.inlier_base_m + config.inlier_per_m2 * z_m * z_m
}

fn count_inliers(samples: &[Sample], normal: &Vector3<f64>, offset: f64) -> usize {
    samples
        .iter()
        .filter(|s| (normal.dot(&s.point) + offset).abs() < s.threshold_m)
        .count()
}

/// Orient the plane toward the camera (at the origin) and check the tilt prior.
fn oriented(
    normal: Vector3<f64>,
    offset: f64,
    up_in_camera: &Vector3<f64>,
    min_cos: f64,
) -> Option<(Vector3<f64>, f64)> {
    let (normal, offset) = if offset < 0.0 {
        (-normal, -offset)
    } else {
        (normal, offset)
    };
    (normal.dot(up_in_camera) >= min_cos).then_some((normal, offset))
}

/// Least-squares plane through `points` (centroid and smallest principal axis).
fn least_squares(points: impl Iterator<Item = Vector3<f64>>) -> Option<(Vector3<f64>, f64)> {
    let mut n = 0usize;
    let mut sum = Vector3::zeros();
    let mut outer = Matrix3::zeros();
    for p in points {
        n += 1;
        sum += p;
        outer += p * p.transpose();
    }
    if n < 3 {
        return None;
    }
    let centroid = sum / n as f64;
    let covariance = outer / n as f64 - centroid * centroid.transpose();
    let eigen = SymmetricEigen::new(covariance);
    let smallest = eigen.eigenvalues.imin();
    let normal = eigen.eigenvectors.column(smallest).into_owned();
    let norm = normal.norm();
    if !norm.is_finite() || norm < 1e-9 {
        return None;
    }
    let normal = normal / norm;
    Some((normal, -normal.dot(&centroid)))
}

/// The table among the horizontal planes of the scene. Planes are found one after the other
/// (each fit on the samples the previous ones left), up to `max_planes`, each with at least
/// `min_inlier_fraction` of all samples; the table is the lowest of those whose distance below
/// the camera is inside `distance_below_camera_m`. Lowest, because an object stands on the
/// table: the top of a large box can hold more pixels than the table, but never lies below it;
/// the window keeps the floor out. `up_in_camera` is the torso's +z in the camera frame.
pub(crate) fn find_table_plane(
    samples: &[Sample],
    up_in_camera: &Vector3<f64>,
    config: &TableConfig,
) -> Option<TablePlane> {
    let min_support = (config.min_inlier_fraction * samples.len() as f64).ceil() as usize;
    let [nearest_m, farthest_m] = config.distance_below_camera_m;
    let mut remaining = samples.to_vec();
    let mut table: Option<TablePlane> = None;
    for round in 0..config.max_planes {
        if remaining.len() < min_support.max(3) {
            break;
        }
        let seed = config.seed.wrapping_add(round as u64);
        let Some((plane, support)) = fit_plane(&remaining, up_in_camera, config, seed) else {
            break;
        };
        if support < min_support.max(3) {
            break;
        }
        if (nearest_m..=farthest_m).contains(&plane.offset_m)
            && table.is_none_or(|t| plane.offset_m > t.offset_m)
        {
            table = Some(plane);
        }
        remaining.retain(|s| {
            (plane.normal_in_camera.dot(&s.point) + plane.offset_m).abs() >= s.threshold_m
        });
    }
    table
}

/// RANSAC fit of the best plane of `samples` satisfying the tilt prior, refined by least
/// squares; returns it with its inlier count.
fn fit_plane(
    samples: &[Sample],
    up_in_camera: &Vector3<f64>,
    config: &TableConfig,
    seed: u64,
) -> Option<(TablePlane, usize)> {
    if samples.len() < 3 {
        return None;
    }
    let min_cos = if config.max_tilt_deg < 0.0 {
        -1.0
    } else {
        config.max_tilt_deg.to_radians().cos()
    };
    let mut rng = SplitMix64::new(seed);
    // Hypotheses are drawn from and scored on a thinned set (speed); the refinement and the
    // support use every sample.
    let step = samples.len().div_ceil(SCORING_SAMPLES);
    let scoring: Vec<Sample> = samples.iter().step_by(step).copied().collect();
    let mut best: Option<(Vector3<f64>, f64)> = None;
    let mut best_count = 0usize;
    let n = scoring.len();
    for iteration in 0..config.ransac_iterations {
        if iteration >= RANSAC_MIN_ITERATIONS && best_count > 0 {
            let w = best_count as f64 / n as f64;
            let needed = (1.0 - RANSAC_CONFIDENCE).ln() / (1.0 - w * w * w).max(1e-12).ln();
            if iteration as f64 >= needed {
                break;
            }
        }
        let (i, j, k) = (rng.below(n), rng.below(n), rng.below(n));
        if i == j || j == k || i == k {
            continue;
        }
        let (a, b, c) = (scoring[i].point, scoring[j].point, scoring[k].point);
        let cross = (b - a).cross(&(c - a));
        let norm = cross.norm();
        if norm < 1e-9 {
            continue;
        }
        let normal = cross / norm;
        let Some((normal, offset)) = oriented(normal, -normal.dot(&a), up_in_camera, min_cos)
        else {
            continue;
        };
        let count = count_inliers(&scoring, &normal, offset);
        if count > best_count {
            best_count = count;
            best = Some((normal, offset));
        }
    }
    let (mut normal, mut offset) = best?;
    let mut best_count = count_inliers(samples, &normal, offset);
    for _ in 0..REFINEMENTS {
        let inliers = samples
            .iter()
            .filter(|s| (normal.dot(&s.point) + offset).abs() < s.threshold_m)
            .map(|s| s.point);
        let Some((n_ls, d_ls)) = least_squares(inliers) else {
            break;
        };
        let Some((n_ls, d_ls)) = oriented(n_ls, d_ls, up_in_camera, min_cos) else {
            break;
        };
        let count = count_inliers(samples, &n_ls, d_ls);
        if count + count / 100 < best_count {
            break;
        }
        best_count = count;
        (normal, offset) = (n_ls, d_ls);
    }
    Some((
        TablePlane {
            normal_in_camera: normal,
            offset_m: offset,
        },
        best_count,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(normal: Vector3<f64>, offset: f64) -> Vec<Sample> {
        // Points of the plane z = (−offset − nx x − ny y) / nz in front of the camera.
        let mut samples = Vec::new();
        for i in 0..40 {
            for j in 0..30 {
                let (x, y) = (-0.4 + i as f64 * 0.02, -0.3 + j as f64 * 0.02);
                let z = (-offset - normal.x * x - normal.y * y) / normal.z;
                samples.push(Sample {
                    point: Vector3::new(x, y, z),
                    threshold_m: 0.005,
                });
            }
        }
        samples
    }

    #[test]
    fn recovers_a_tilted_plane_among_outliers() {
        let normal = Vector3::new(0.0, -0.7, -0.714).normalize();
        let mut samples = grid(normal, 0.6);
        let mut rng = SplitMix64::new(3);
        for _ in 0..800 {
            let p = Vector3::new(rng.unit() - 0.5, rng.unit() - 0.5, 0.3 + rng.unit());
            samples.push(Sample {
                point: p,
                threshold_m: 0.005,
            });
        }
        let config = TableConfig {
            max_tilt_deg: -1.0,
            ..TableConfig::default()
        };
        let plane = find_table_plane(&samples, &Vector3::y(), &config).expect("a plane");
        // The camera (origin) is on the positive side already, so the normal keeps its sign.
        assert!(plane.normal_in_camera.dot(&normal) > 0.9999, "{plane:?}");
        // Outliers inside the 5 mm band pull the least-squares fit a little.
        assert!((plane.offset_m - 0.6).abs() < 1e-3, "{plane:?}");
    }

    #[test]
    fn the_tilt_prior_rejects_a_wall() {
        // A fronto-parallel wall (normal along the optical axis) while "up" is −y.
        let samples = grid(Vector3::new(0.0, 0.0, 1.0), -1.0);
        let up = Vector3::new(0.0, -1.0, 0.0);
        assert!(find_table_plane(&samples, &up, &TableConfig::default()).is_none());
    }

    #[test]
    fn the_table_is_the_lowest_plane_not_the_largest() {
        // "Up" is −y (camera looking straight ahead, level). A large box top 0.3 m below the
        // camera and a smaller table 0.55 m below it.
        let up = Vector3::new(0.0, -1.0, 0.0);
        let mut samples = Vec::new();
        for i in 0..60 {
            for j in 0..40 {
                let (x, z) = (-0.3 + i as f64 * 0.01, 0.5 + j as f64 * 0.01);
                samples.push(Sample {
                    point: Vector3::new(x, 0.3, z),
                    threshold_m: 0.005,
                });
                if j % 2 == 0 {
                    samples.push(Sample {
                        point: Vector3::new(x, 0.55, z + 0.5),
                        threshold_m: 0.005,
                    });
                }
            }
        }
        let plane = find_table_plane(&samples, &up, &TableConfig::default()).expect("a table");
        assert!((plane.offset_m - 0.55).abs() < 1e-6, "{plane:?}");
        assert!(plane.normal_in_camera.dot(&up) > 0.9999, "{plane:?}");
    }
}
