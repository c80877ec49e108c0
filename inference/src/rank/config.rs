//! The ranking's thresholds and weights, the `[inference.rank]` table.

use bdg_model::grasp::GraspRules;
use serde::{Deserialize, Serialize};
use shm_schema::JOINT_LIMITS;

use crate::error::InferenceError;

/// Thresholds and weights of the ranking. Defaults are the executor's own figures where it has
/// one (the pregrasp back-off), and otherwise chosen so that the analytic grasp of each of the
/// 14 shipped scenes passes on the cloud bdg-perception makes of it (measured: facing ≥ 0.77,
/// surface distance ≤ 0.11 m, nearest point ≥ 1 mm in front of the palm, palms ≥ 0.09 m and
/// hands ≥ −0.011 m over the table seen).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RankConfig {
    /// The executor's pregrasp back-off along each palm normal, m
    /// (`ExecutorConfig::pregrasp_backoff_m`, 0.08 as shipped).
    pub pregrasp_backoff_m: f64,
    /// The executor's lift height, m (`ExecutorConfig::lift_height_m`, 0.10 as shipped): each
    /// arm must be able to follow the squeeze and then this lift from the goal.
    pub lift_height_m: f64,
    /// How far past the first contact the squeeze drives each palm's command before it counts
    /// as blocked, m (`GraspRules::squeeze_depth_m`: measured 2–4 cm, 5 cm allowed).
    pub squeeze_depth_m: f64,
    /// The executor's squeeze travel, m (`ExecutorConfig::squeeze_max_travel_m`): a hand that
    /// meets nothing squeezes this far.
    pub squeeze_max_travel_m: f64,
    /// The executor's shoulder roll of its q1, the left arm's approach start, rad
    /// (`ExecutorConfig::lateral_shoulder_roll_rad`, 1.0 as shipped): the analytic synthesis
    /// picks the arm posture that this executor's approach reaches ([`Self::grasp_rules`]).
    pub lateral_shoulder_roll_rad: f64,
    /// Least −(n_left · n_right): the palm normals must be this close to opposed (0.5: within
    /// 60°).
    pub min_opposition_cos: f64,
    /// Least cosine between each palm normal and the direction from the palm to the cloud's
    /// centroid (0.5: within 60°).
    pub min_facing_cos: f64,
    /// Farthest a palm may be from the nearest cloud point, m (a partial cloud: a palm on the
    /// side of a ball the camera does not see is 11 cm from the nearest point seen).
    pub max_surface_distance_m: f64,
    /// Farthest the nearest cloud point may lie behind a palm, along its normal, m: more, and
    /// the palm has passed through the surface into the object.
    pub max_penetration_m: f64,
    /// Table height in the torso frame, m; absent: the support of the object seen
    /// (`ObjectGeometry::from_cloud`; its lowest points, a ball's sphere bottom).
    pub table_z_m: Option<f64>,
    /// Least height of each palm origin above the table, m.
    pub min_palm_clearance_m: f64,
    /// Least height of the lowest corner of each hand's collision boxes (fingers included)
    /// above the table, m. −2 cm: the analytic grasp lets a fingertip graze 1 cm under the
    /// support beside a low basin, and the support seen in a cloud sits up to 1 cm above the
    /// true table top (its foot band).
    pub min_hand_clearance_m: f64,
    /// Least distance of every arm joint to its limits, rad (0: at a limit is executable).
    pub min_joint_margin_rad: f64,
    /// Score per metre of the palms' mean distance to the surface (subtracted).
    pub surface_weight_per_m: f64,
    /// Score per radian of joint margin, counted up to [`RankConfig::margin_cap_rad`].
    pub margin_weight_per_rad: f64,
    /// Joint margin beyond which more margin scores nothing, rad.
    pub margin_cap_rad: f64,
    /// Score per metre of hand clearance above the table, counted up to
    /// [`RankConfig::clearance_cap_m`].
    pub clearance_weight_per_m: f64,
    /// Hand clearance beyond which more scores nothing, m.
    pub clearance_cap_m: f64,
    /// Score per unit of the steeper palm normal's vertical component (subtracted; 0 as
    /// shipped). The squeeze presses along the normals, and on the training split the
    /// in-process trials of sampled grasps that slid had palms tilted 0.09 (median) against
    /// 0.06 for those held — but picking by it lost trials through the real processes
    /// (README, "Ranking level palms at one height").
    pub tilt_weight: f64,
    /// Score per metre of height between the two palm origins (subtracted; 0 as shipped, for
    /// the same reason): palms at different heights squeeze along a slanted line.
    pub height_gap_weight_per_m: f64,
}

impl Default for RankConfig {
    fn default() -> Self {
        RankConfig {
            pregrasp_backoff_m: 0.08,
            lift_height_m: 0.10,
            squeeze_depth_m: 0.05,
            squeeze_max_travel_m: 0.15,
            lateral_shoulder_roll_rad: 1.0,
            min_opposition_cos: 0.5,
            min_facing_cos: 0.5,
            max_surface_distance_m: 0.15,
            max_penetration_m: 0.02,
            table_z_m: None,
            min_palm_clearance_m: 0.03,
            min_hand_clearance_m: -0.02,
            min_joint_margin_rad: 0.0,
            surface_weight_per_m: 10.0,
            margin_weight_per_rad: 1.0,
            margin_cap_rad: 0.2,
            clearance_weight_per_m: 4.0,
            clearance_cap_m: 0.05,
            tilt_weight: 0.0,
            height_gap_weight_per_m: 0.0,
        }
    }
}

impl RankConfig {
    /// Every value finite and in its range.
    pub fn validate(&self) -> Result<(), InferenceError> {
        let named = [
            ("pregrasp_backoff_m", self.pregrasp_backoff_m, 0.0, 1.0),
            ("lift_height_m", self.lift_height_m, 0.0, 1.0),
            ("squeeze_depth_m", self.squeeze_depth_m, 0.0, 1.0),
            ("squeeze_max_travel_m", self.squeeze_max_travel_m, 0.0, 1.0),
            ("min_opposition_cos", self.min_opposition_cos, -1.0, 1.0),
            ("min_facing_cos", self.min_facing_cos, -1.0, 1.0),
            (
                "max_surface_distance_m",
                self.max_surface_distance_m,
                0.0,
                10.0,
            ),
            ("max_penetration_m", self.max_penetration_m, 0.0, 1.0),
            ("min_palm_clearance_m", self.min_palm_clearance_m, -1.0, 1.0),
            ("min_hand_clearance_m", self.min_hand_clearance_m, -1.0, 1.0),
            ("min_joint_margin_rad", self.min_joint_margin_rad, 0.0, 1.0),
            ("surface_weight_per_m", self.surface_weight_per_m, 0.0, 1e3),
            (
                "margin_weight_per_rad",
                self.margin_weight_per_rad,
                0.0,
                1e3,
            ),
            ("margin_cap_rad", self.margin_cap_rad, 0.0, 1.0),
            (
                "clearance_weight_per_m",
                self.clearance_weight_per_m,
                0.0,
                1e3,
            ),
            ("clearance_cap_m", self.clearance_cap_m, 0.0, 1.0),
            ("tilt_weight", self.tilt_weight, 0.0, 1e3),
            (
                "height_gap_weight_per_m",
                self.height_gap_weight_per_m,
                0.0,
                1e3,
            ),
        ];
        for (name, value, low, high) in named {
            // NaN fails both comparisons.
            if !(value >= low && value <= high) {
                return Err(InferenceError::Config(format!(
                    "rank {name} = {value} is outside [{low}, {high}]"
                )));
            }
        }
        let roll = &JOINT_LIMITS[1];
        let value = self.lateral_shoulder_roll_rad;
        if !(value >= roll.lower_rad && value <= roll.upper_rad) {
            return Err(InferenceError::Config(format!(
                "rank lateral_shoulder_roll_rad = {value} rad is outside the left shoulder \
                 roll's limits [{}, {}]",
                roll.lower_rad, roll.upper_rad
            )));
        }
        if let Some(z) = self.table_z_m {
            if !z.is_finite() {
                return Err(InferenceError::Config(format!(
                    "rank table_z_m = {z} m is not finite"
                )));
            }
        }
        Ok(())
    }

    /// The analytic grasp's rules as this executor runs them: its pregrasp back-off, lift
    /// height, squeeze depth and approach start are the ones this ranking predicts, as
    /// `ExecutorConfig::grasp_rules` makes them from `[executor]`; the rest are the defaults.
    pub fn grasp_rules(&self) -> GraspRules {
        GraspRules {
            squeeze_depth_m: self.squeeze_depth_m,
            ..GraspRules::for_executor(
                self.pregrasp_backoff_m,
                self.lift_height_m,
                self.lateral_shoulder_roll_rad,
            )
        }
    }
}
