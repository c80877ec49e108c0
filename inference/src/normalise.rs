//! Input and output normalisation, stored in every checkpoint.
//!
//! The condition must say where the object stands: its 26 joints depend on it. The encoder
//! therefore takes the cloud in the torso frame, shifted by one fixed centre and divided by
//! one fixed scale (both from the training set, the same for every cloud), so that absolute
//! position survives; local groups are expressed relative to their centre and divided by the
//! ball radius. Beside the 1024-d code the denoiser also gets the cloud's centroid and
//! half-extent (normalised the same way): six numbers that a small CPU-trained encoder would
//! otherwise have to learn to recover from max-pooled features.
//! Joints are normalised per dimension with the training set's mean and spread.

use rand::Rng;
use serde::{Deserialize, Serialize};
use shm_schema::DOF;

use crate::error::InferenceError;

/// Numbers of the geometry feature beside the code: centroid (3) and half-extent (3).
pub const GEOMETRY_FEATURES: usize = 6;

/// The smallest spread a joint is divided by, rad: a joint that never moves in the data
/// (a thumb held at one rotation) must not blow up into noise × 1e6.
pub const MIN_JOINT_STD_RAD: f64 = 0.01;

/// The normalisation of a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Normalisation {
    /// Subtracted from every point, m (the training clouds' mean centroid).
    pub cloud_centre_m: [f32; 3],
    /// Every point divided by this after the shift, m.
    pub cloud_scale_m: f32,
    /// Per-joint mean, rad.
    pub joint_mean_rad: Vec<f64>,
    /// Per-joint spread, rad (≥ [`MIN_JOINT_STD_RAD`]).
    pub joint_std_rad: Vec<f64>,
}

/// Centroid and half-extent of the axis-aligned bounds, m.
pub fn centroid_and_half_extent(points: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    let mut sum = [0.0f64; 3];
    let mut low = [f32::INFINITY; 3];
    let mut high = [f32::NEG_INFINITY; 3];
    for p in points {
        for axis in 0..3 {
            sum[axis] += p[axis] as f64;
            low[axis] = low[axis].min(p[axis]);
            high[axis] = high[axis].max(p[axis]);
        }
    }
    let n = points.len().max(1) as f64;
    let centroid = [
        (sum[0] / n) as f32,
        (sum[1] / n) as f32,
        (sum[2] / n) as f32,
    ];
    let half = [
        0.5 * (high[0] - low[0]),
        0.5 * (high[1] - low[1]),
        0.5 * (high[2] - low[2]),
    ];
    (centroid, half)
}

impl Normalisation {
    /// From training clouds (torso frame) and their joints.
    pub fn fit(clouds: &[Vec<[f32; 3]>], joints: &[[f64; DOF]]) -> Result<Self, InferenceError> {
        if clouds.is_empty() || joints.len() != clouds.len() {
            return Err(InferenceError::Data(format!(
                "{} clouds and {} joint vectors: need the same number, at least one",
                clouds.len(),
                joints.len()
            )));
        }
        let mut centre = [0.0f64; 3];
        let mut radius = 0.0f64;
        for cloud in clouds {
            let (c, _) = centroid_and_half_extent(cloud);
            for axis in 0..3 {
                centre[axis] += c[axis] as f64 / clouds.len() as f64;
            }
        }
        for cloud in clouds {
            for p in cloud {
                let d2: f64 = (0..3).map(|a| (p[a] as f64 - centre[a]).powi(2)).sum();
                radius = radius.max(d2.sqrt());
            }
        }
        let mut mean = vec![0.0; DOF];
        let mut std = vec![0.0; DOF];
        for q in joints {
            for j in 0..DOF {
                mean[j] += q[j] / joints.len() as f64;
            }
        }
        for q in joints {
            for j in 0..DOF {
                std[j] += (q[j] - mean[j]).powi(2) / joints.len() as f64;
            }
        }
        for s in &mut std {
            *s = s.sqrt().max(MIN_JOINT_STD_RAD);
        }
        let normalisation = Normalisation {
            cloud_centre_m: centre.map(|c| c as f32),
            cloud_scale_m: (radius as f32).max(0.05),
            joint_mean_rad: mean,
            joint_std_rad: std,
        };
        normalisation.validate()?;
        Ok(normalisation)
    }

    /// Check every number is usable.
    pub fn validate(&self) -> Result<(), InferenceError> {
        let finite = self.cloud_centre_m.iter().all(|v| v.is_finite())
            && self.cloud_scale_m.is_finite()
            && self.cloud_scale_m > 0.0
            && self.joint_mean_rad.iter().all(|v| v.is_finite())
            && self.joint_std_rad.iter().all(|v| v.is_finite() && *v > 0.0);
        if !finite || self.joint_mean_rad.len() != DOF || self.joint_std_rad.len() != DOF {
            return Err(InferenceError::Config(format!(
                "normalisation: {DOF} finite joint means, {DOF} positive spreads, a finite centre \
                 and a positive scale are needed"
            )));
        }
        Ok(())
    }

    /// A point in the encoder's units.
    pub fn point(&self, p: &[f32; 3]) -> [f32; 3] {
        let s = self.cloud_scale_m;
        [
            (p[0] - self.cloud_centre_m[0]) / s,
            (p[1] - self.cloud_centre_m[1]) / s,
            (p[2] - self.cloud_centre_m[2]) / s,
        ]
    }

    /// The geometry feature of a cloud (torso frame, m) in the encoder's units.
    pub fn geometry(&self, points: &[[f32; 3]]) -> [f32; GEOMETRY_FEATURES] {
        let (centroid, half) = centroid_and_half_extent(points);
        let c = self.point(&centroid);
        let s = self.cloud_scale_m;
        [c[0], c[1], c[2], half[0] / s, half[1] / s, half[2] / s]
    }

    /// Joints, rad → normalised.
    pub fn joints_to_unit(&self, q: &[f64; DOF]) -> [f32; DOF] {
        let mut out = [0.0f32; DOF];
        for j in 0..DOF {
            out[j] = ((q[j] - self.joint_mean_rad[j]) / self.joint_std_rad[j]) as f32;
        }
        out
    }

    /// Normalised → joints, rad (not clipped; NaN stays NaN).
    pub fn joints_from_unit(&self, x: &[f32]) -> [f64; DOF] {
        let mut out = [0.0f64; DOF];
        for j in 0..DOF {
            out[j] = x[j] as f64 * self.joint_std_rad[j] + self.joint_mean_rad[j];
        }
        out
    }
}

/// `count` points of `points`: a random subset in index order when there are more, every
/// point plus random repeats when there are fewer.
pub fn resample(points: &[[f32; 3]], count: usize, rng: &mut impl Rng) -> Vec<[f32; 3]> {
    let n = points.len();
    if n == 0 {
        return Vec::new();
    }
    if n == count {
        return points.to_vec();
    }
    let mut chosen: Vec<usize> = if n > count {
        let mut order: Vec<usize> = (0..n).collect();
        for i in 0..count {
            let j = rng.random_range(i..n);
            order.swap(i, j);
        }
        order.truncate(count);
        order
    } else {
        let mut all: Vec<usize> = (0..n).collect();
        all.extend((n..count).map(|_| rng.random_range(0..n)));
        all
    };
    chosen.sort_unstable();
    chosen.into_iter().map(|i| points[i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn joints_round_trip_and_a_constant_joint_keeps_a_floor() {
        let clouds = vec![vec![[0.5, 0.0, 0.1], [0.6, 0.1, 0.2]]; 3];
        let mut joints = [[0.2; DOF]; 3];
        joints[1][0] = 0.4;
        joints[2][0] = 0.6;
        let n = Normalisation::fit(&clouds, &joints).expect("fit");
        assert!((n.joint_mean_rad[0] - 0.4).abs() < 1e-12);
        assert_eq!(n.joint_std_rad[5], MIN_JOINT_STD_RAD);
        let unit = n.joints_to_unit(&joints[2]);
        let back = n.joints_from_unit(&unit);
        assert!((back[0] - 0.6).abs() < 1e-6);
        let geometry = n.geometry(&clouds[0]);
        assert!(geometry.iter().all(|v| v.is_finite()));
        assert!(Normalisation::fit(&clouds, &joints[..2]).is_err());
    }

    #[test]
    fn resampling_keeps_the_count_and_only_given_points() {
        let points: Vec<[f32; 3]> = (0..100).map(|i| [i as f32, 0.0, 0.0]).collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let fewer = resample(&points, 40, &mut rng);
        assert_eq!(fewer.len(), 40);
        let mut xs: Vec<i32> = fewer.iter().map(|p| p[0] as i32).collect();
        xs.dedup();
        assert_eq!(xs.len(), 40, "distinct, in order");
        let more = resample(&points, 150, &mut rng);
        assert_eq!(more.len(), 150);
        assert!(more.iter().all(|p| p[0] >= 0.0 && p[0] < 100.0));
    }
}
