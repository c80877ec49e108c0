//! Executor parameters: the paper's figures named once, with units in the names.

use bdg_model::grasp::GraspRules;
use serde::{Deserialize, Serialize};

use shm_schema::Side;

use super::slip::MAX_WINDOW_CYCLES;

/// Which hands grasp. Both is the system; one is the single-hand baseline: that arm alone
/// approaches, closes its fingers (thumb opposing them) and lifts, while the other arm and hand
/// are held where they started. There is then no squeeze (it presses two palms together) and
/// no slip recovery (it re-squeezes), and the load is checked by its weight alone (the grip
/// evidence is two palms held apart).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum HandsInUse {
    /// Both arms and hands.
    #[default]
    Both,
    /// The left arm and hand only.
    Left,
    /// The right arm and hand only.
    Right,
}

impl HandsInUse {
    /// The name in the TOML.
    pub const fn name(self) -> &'static str {
        match self {
            HandsInUse::Both => "both",
            HandsInUse::Left => "left",
            HandsInUse::Right => "right",
        }
    }

    /// Whether `side` takes part in the grasp.
    pub fn grasps_with(self, side: Side) -> bool {
        match self {
            HandsInUse::Both => true,
            HandsInUse::Left => side == Side::Left,
            HandsInUse::Right => side == Side::Right,
        }
    }

    /// The side held at rest, if one is.
    pub fn resting(self) -> Option<Side> {
        match self {
            HandsInUse::Both => None,
            HandsInUse::Left => Some(Side::Right),
            HandsInUse::Right => Some(Side::Left),
        }
    }

    /// The one grasping side, if only one grasps.
    pub fn single(self) -> Option<Side> {
        match self {
            HandsInUse::Both => None,
            HandsInUse::Left => Some(Side::Left),
            HandsInUse::Right => Some(Side::Right),
        }
    }
}

/// Which stages run. Switching one off is how the ablations are run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct StageSwitches {
    /// q0 → q1 → q2 waypoints; off = straight from q0 to q* ("no motion planning").
    pub approach: bool,
    /// Fingers to the goal's preshape after the insertion.
    pub hand_preshape: bool,
    /// Palms toward their midpoint until blocked.
    pub squeeze: bool,
    /// Each finger closes until force or touch.
    pub finger_close: bool,
    /// Palms up after the grasp.
    pub lift: bool,
    /// Keep still after the lift.
    pub hold: bool,
}

impl Default for StageSwitches {
    fn default() -> Self {
        StageSwitches {
            approach: true,
            hand_preshape: true,
            squeeze: true,
            finger_close: true,
            lift: true,
            hold: true,
        }
    }
}

/// Everything the executor's behaviour depends on.
#[derive(Clone, Copy, Debug, PartialEq, Deserialize, Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExecutorConfig {
    /// Control period, s (50 Hz).
    pub period_s: f64,
    /// Palm speed of the approach segments, m/s.
    pub palm_speed_fast_mps: f64,
    /// Palm speed of the insertion q2 → q*, m/s.
    pub palm_speed_slow_mps: f64,
    /// Shortest duration of any interpolated segment, s.
    pub min_segment_s: f64,
    /// Fraction of each joint's velocity limit a planned segment may use.
    pub planning_velocity_fraction: f64,
    /// q2: q* backed off along each palm normal by this, m.
    pub pregrasp_backoff_m: f64,
    /// q1: shoulder roll (abduction, left positive, right mirrored) of the arms lifted
    /// laterally, rad; the other joints keep their rest values.
    pub lateral_shoulder_roll_rad: f64,
    /// Duration of the hand preshape, s (fingers also obey their speed limit).
    pub preshape_s: f64,
    /// Palm speed toward the midpoint during the squeeze, m/s.
    pub squeeze_speed_mps: f64,
    /// A palm counts as not moving when its measured motion in one cycle is below this, m.
    pub squeeze_still_motion_m: f64,
    /// ... for this many consecutive cycles ...
    pub squeeze_still_cycles: u32,
    /// ... while its command is at least this far ahead of it along the squeeze, m (so that a
    /// palm still starting to move is not taken as blocked, and the servo presses).
    pub squeeze_min_gap_m: f64,
    /// A palm whose command is this far ahead of it along the squeeze stops advancing until it
    /// catches up, m. It presses (the servo's spring) but pushes no further: an object that
    /// slides or an arm that yields would otherwise be chased until the travel runs out. Then
    /// the other palm closes in and the pair comes to rest. At least `squeeze_min_gap_m`.
    pub squeeze_max_gap_m: f64,
    /// The squeeze gives up (fault) when a palm's command travelled this far unblocked, m.
    pub squeeze_max_travel_m: f64,
    /// Finger closing speed, rad/s (Δθ per cycle = this × period).
    pub finger_speed_rad_s: f64,
    /// A finger stops when its actuator force exceeds this, N.
    pub contact_force_n: f64,
    /// ... or when a taxel on it exceeds this (δ), raw units.
    pub tactile_threshold_raw: u16,
    /// A finger that reached its closed limit counts as done when measured within this, rad.
    pub finger_closed_tolerance_rad: f64,
    /// The finger stage faults when it lasts longer than this, s.
    pub finger_timeout_s: f64,
    /// Palms rise by this in the lift, m.
    pub lift_height_m: f64,
    /// Palm speed of the lift, m/s.
    pub lift_speed_mps: f64,
    /// At the top of the lift the load is judged once neither measured palm moves more than
    /// this in a cycle, m (palms that lag a harder squeeze's lift were still rising 2.5 cm/s
    /// at `squeeze_still_motion_m`, and were judged 3–4 cm short of the top).
    pub lift_settle_motion_m: f64,
    /// Duration of the hold, s.
    pub hold_s: f64,
    /// Any finger force above this faults the executor, N.
    pub force_ceiling_n: f64,
    /// Load check: the palms must carry at least this vertical load, N (a floor: the estimate
    /// from the joint torques is biased by the squeeze by several N).
    pub load_min_n: f64,
    /// Load check: in the hold the carried load may fall to this fraction of what was carried
    /// when it was confirmed.
    pub load_lost_fraction: f64,
    /// Load check: consecutive cycles of the same evidence before a load is confirmed, refused
    /// or declared lost.
    pub load_check_cycles: u32,
    /// Load check: the object between the palms must hold them at least this much farther
    /// apart than they are commanded, m.
    pub load_min_held_apart_m: f64,
    /// Load check: in the hold the carried load must stay above this fraction of the load when
    /// the lift ended (a pull that relaxes is friction on an object that stayed down).
    pub load_relax_fraction: f64,
    /// Load check: at the top of the lift the object must still hold the palms apart by this
    /// fraction of how far it did when the lift began (palms that slid along an object that
    /// stayed down lose their grip).
    pub load_grip_kept_fraction: f64,
    /// Load check: at the top of the lift the measured palms must have risen by at least this
    /// fraction of `lift_height_m` (palms stuck under or against something that stays down
    /// feel a load and stay held apart, but do not rise all the way: see `load.rs`).
    pub load_min_rise_fraction: f64,
    /// Slip recovery in the hold (`slip.rs`): on a detected slip the palms squeeze further in
    /// and the fingers close harder, at most `slip_max_recoveries` times; off, the hold only
    /// watches the load (the ablation `--disable slip_recovery`).
    pub slip_recovery: bool,
    /// Slip recovery in the lift (`recovery.rs`): a slip on the way up pauses the lift for the
    /// same re-squeeze and re-close, at most `slip_max_recoveries` times; off, the lift only
    /// rises (`bdg demo --disable lift_slip_recovery`). On since stop 27: on the training split
    /// 227 of 260 against 217 without it, once a re-squeeze an arm cannot reach no longer
    /// stalls the lift and the load is judged with the palms at rest.
    pub lift_slip_recovery: bool,
    /// Slip: a hand's closing-finger forces (sum of the five) rising by more than this over
    /// `slip_window_cycles` is the object dragging the fingers down, N.
    pub slip_finger_rise_n: f64,
    /// Slip: the window of that rise, cycles (at most [`MAX_WINDOW_CYCLES`]).
    pub slip_window_cycles: u32,
    /// Slip: the palms held apart this much less than when the hold (or the last recovery)
    /// began is the object sliding out from between them, m.
    pub slip_grip_loss_m: f64,
    /// Slip: consecutive cycles of a cue before it counts.
    pub slip_check_cycles: u32,
    /// Recovery: each palm's command moves this much further toward the other one, m (within
    /// what the squeeze left of `squeeze_max_travel_m`).
    pub slip_resqueeze_m: f64,
    /// The same for a recovery in the lift, m: shallower, since the arms pressing harder still
    /// have to raise the load (a 15 mm re-squeeze left boxes' palms 3–4 cm under the top).
    pub lift_slip_resqueeze_m: f64,
    /// Recovery: palm speed of that re-squeeze, m/s.
    pub slip_resqueeze_speed_mps: f64,
    /// Recovery: each closing finger closes further until its force exceeds this, N (below
    /// `force_ceiling_n`).
    pub slip_regrip_force_n: f64,
    /// Recovery: at most this many per grasp; a load lost after them is reported as lost.
    pub slip_max_recoveries: u32,
    /// Robot state whose seq has not advanced for this many cycles is stale (fault).
    pub stale_cycles: u32,
    /// Measured joints may exceed their limits by this before the executor faults, rad.
    pub measured_limit_tolerance_rad: f64,
    /// Per-cycle step bound of every command = this fraction × velocity limit × period.
    pub step_bound_fraction: f64,
    /// Damping of the differential IK in squeeze and lift (m, rad).
    pub differential_ik_damping: f64,
    /// Any stage other than Done/Idle/Fault faults after this long, s.
    pub stage_timeout_s: f64,
    /// Which stages run.
    pub stages: StageSwitches,
    /// Which hands grasp (`both`, or `left` / `right` for the single-hand baseline).
    pub hands: HandsInUse,
}

impl Default for ExecutorConfig {
    fn default() -> Self {
        ExecutorConfig {
            period_s: 0.02,
            palm_speed_fast_mps: 0.5,
            palm_speed_slow_mps: 0.15,
            min_segment_s: 0.4,
            planning_velocity_fraction: 0.25,
            pregrasp_backoff_m: 0.08,
            lateral_shoulder_roll_rad: 1.0,
            preshape_s: 0.5,
            squeeze_speed_mps: 0.05,
            squeeze_still_motion_m: 0.0005,
            squeeze_still_cycles: 5,
            squeeze_min_gap_m: 0.02,
            squeeze_max_gap_m: 0.04,
            squeeze_max_travel_m: 0.15,
            finger_speed_rad_s: 1.57,
            contact_force_n: 2.9,
            tactile_threshold_raw: 300,
            finger_closed_tolerance_rad: 0.15,
            finger_timeout_s: 3.0,
            lift_height_m: 0.10,
            lift_speed_mps: 0.05,
            lift_settle_motion_m: 0.0001,
            hold_s: 2.0,
            force_ceiling_n: 25.0,
            load_min_n: 1.0,
            load_lost_fraction: 0.5,
            load_check_cycles: 3,
            load_min_held_apart_m: 0.015,
            load_relax_fraction: 0.85,
            load_grip_kept_fraction: 0.7,
            load_min_rise_fraction: 0.68,
            slip_recovery: true,
            lift_slip_recovery: true,
            slip_finger_rise_n: 0.6,
            slip_window_cycles: 3,
            slip_grip_loss_m: 0.002,
            slip_check_cycles: 1,
            slip_resqueeze_m: 0.015,
            lift_slip_resqueeze_m: 0.01,
            slip_resqueeze_speed_mps: 0.15,
            slip_regrip_force_n: 6.0,
            slip_max_recoveries: 2,
            stale_cycles: 2,
            measured_limit_tolerance_rad: 0.1,
            step_bound_fraction: 0.5,
            differential_ik_damping: 0.02,
            stage_timeout_s: 20.0,
            stages: StageSwitches::default(),
            hands: HandsInUse::Both,
        }
    }
}

/// A configuration value that makes no sense.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("executor config {name} = {value} is invalid: must be {expected}")]
pub struct ConfigError {
    /// The field.
    pub name: &'static str,
    /// Its value.
    pub value: f64,
    /// What it must be.
    pub expected: &'static str,
}

impl ExecutorConfig {
    /// The analytic grasp's rules for an executor with this configuration: the pregrasp
    /// back-off, the lift height and the approach's start posture (its shoulder abduction) are
    /// this executor's own, so a goal the grasp picks is one this executor can plan and lift.
    pub fn grasp_rules(&self) -> GraspRules {
        GraspRules::for_executor(
            self.pregrasp_backoff_m,
            self.lift_height_m,
            self.lateral_shoulder_roll_rad,
        )
    }

    /// Every number finite and in its range.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive: [(&'static str, f64); 23] = [
            ("period_s", self.period_s),
            ("palm_speed_fast_mps", self.palm_speed_fast_mps),
            ("palm_speed_slow_mps", self.palm_speed_slow_mps),
            ("min_segment_s", self.min_segment_s),
            (
                "planning_velocity_fraction",
                self.planning_velocity_fraction,
            ),
            ("preshape_s", self.preshape_s),
            ("squeeze_speed_mps", self.squeeze_speed_mps),
            ("squeeze_still_motion_m", self.squeeze_still_motion_m),
            ("squeeze_max_travel_m", self.squeeze_max_travel_m),
            ("squeeze_max_gap_m", self.squeeze_max_gap_m),
            ("finger_speed_rad_s", self.finger_speed_rad_s),
            ("contact_force_n", self.contact_force_n),
            ("finger_timeout_s", self.finger_timeout_s),
            ("lift_speed_mps", self.lift_speed_mps),
            ("lift_settle_motion_m", self.lift_settle_motion_m),
            ("force_ceiling_n", self.force_ceiling_n),
            ("step_bound_fraction", self.step_bound_fraction),
            ("differential_ik_damping", self.differential_ik_damping),
            ("stage_timeout_s", self.stage_timeout_s),
            ("slip_finger_rise_n", self.slip_finger_rise_n),
            ("slip_grip_loss_m", self.slip_grip_loss_m),
            ("slip_resqueeze_speed_mps", self.slip_resqueeze_speed_mps),
            ("slip_regrip_force_n", self.slip_regrip_force_n),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(ConfigError {
                    name,
                    value,
                    expected: "finite and > 0",
                });
            }
        }
        let non_negative: [(&'static str, f64); 10] = [
            ("lateral_shoulder_roll_rad", self.lateral_shoulder_roll_rad),
            ("pregrasp_backoff_m", self.pregrasp_backoff_m),
            ("squeeze_min_gap_m", self.squeeze_min_gap_m),
            (
                "finger_closed_tolerance_rad",
                self.finger_closed_tolerance_rad,
            ),
            ("lift_height_m", self.lift_height_m),
            ("hold_s", self.hold_s),
            ("load_min_n", self.load_min_n),
            ("load_min_held_apart_m", self.load_min_held_apart_m),
            ("slip_resqueeze_m", self.slip_resqueeze_m),
            ("lift_slip_resqueeze_m", self.lift_slip_resqueeze_m),
        ];
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(ConfigError {
                    name,
                    value,
                    expected: "finite and >= 0",
                });
            }
        }
        if !(self.measured_limit_tolerance_rad.is_finite()
            && self.measured_limit_tolerance_rad >= 0.0)
        {
            return Err(ConfigError {
                name: "measured_limit_tolerance_rad",
                value: self.measured_limit_tolerance_rad,
                expected: "finite and >= 0",
            });
        }
        if self.step_bound_fraction > 1.0 || self.planning_velocity_fraction > 1.0 {
            return Err(ConfigError {
                name: "step_bound_fraction / planning_velocity_fraction",
                value: self
                    .step_bound_fraction
                    .max(self.planning_velocity_fraction),
                expected: "at most 1 (a fraction of the joint velocity limit)",
            });
        }
        if self.squeeze_max_gap_m < self.squeeze_min_gap_m {
            return Err(ConfigError {
                name: "squeeze_max_gap_m",
                value: self.squeeze_max_gap_m,
                expected: "at least squeeze_min_gap_m (m), or no palm could ever count as blocked",
            });
        }
        if self.planning_velocity_fraction > self.step_bound_fraction {
            return Err(ConfigError {
                name: "planning_velocity_fraction",
                value: self.planning_velocity_fraction,
                expected: "at most step_bound_fraction, or planned motion would be clipped",
            });
        }
        for (name, value) in [
            ("stale_cycles", self.stale_cycles),
            ("squeeze_still_cycles", self.squeeze_still_cycles),
            ("load_check_cycles", self.load_check_cycles),
            ("slip_window_cycles", self.slip_window_cycles),
            ("slip_check_cycles", self.slip_check_cycles),
        ] {
            if value == 0 {
                return Err(ConfigError {
                    name,
                    value: 0.0,
                    expected: "at least 1",
                });
            }
        }
        if self.slip_window_cycles > MAX_WINDOW_CYCLES {
            return Err(ConfigError {
                name: "slip_window_cycles",
                value: f64::from(self.slip_window_cycles),
                expected: "at most 8 cycles (the history the slip check keeps)",
            });
        }
        if self.slip_regrip_force_n >= self.force_ceiling_n {
            return Err(ConfigError {
                name: "slip_regrip_force_n",
                value: self.slip_regrip_force_n,
                expected: "below force_ceiling_n, or a recovery would fault on the ceiling",
            });
        }
        if self.hands != HandsInUse::Both {
            // What presses two palms together has nothing to press with one hand.
            for (name, on) in [
                ("stages.squeeze", self.stages.squeeze),
                ("slip_recovery", self.slip_recovery),
                ("lift_slip_recovery", self.lift_slip_recovery),
            ] {
                if on {
                    return Err(ConfigError {
                        name,
                        value: 1.0,
                        expected: "off when one hand grasps (hands = left or right): it presses \
                                   two palms together",
                    });
                }
            }
        }
        for (name, value) in [
            ("load_lost_fraction", self.load_lost_fraction),
            ("load_relax_fraction", self.load_relax_fraction),
            ("load_grip_kept_fraction", self.load_grip_kept_fraction),
            ("load_min_rise_fraction", self.load_min_rise_fraction),
        ] {
            if !(0.0..=1.0).contains(&value) {
                return Err(ConfigError {
                    name,
                    value,
                    expected: "within 0..=1",
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_figures_and_valid() {
        let config = ExecutorConfig::default();
        assert_eq!(config.palm_speed_fast_mps, 0.5);
        assert_eq!(config.palm_speed_slow_mps, 0.15);
        assert_eq!(config.finger_speed_rad_s, 1.57);
        assert_eq!(config.contact_force_n, 2.9);
        assert_eq!(config.hold_s, 2.0);
        assert!(config.lift_height_m >= 0.05);
        assert_eq!(config.validate(), Ok(()));
    }

    #[test]
    fn the_grasp_plans_with_the_executors_own_figures() {
        let config = ExecutorConfig {
            pregrasp_backoff_m: 0.06,
            lift_height_m: 0.12,
            lateral_shoulder_roll_rad: 0.9,
            ..ExecutorConfig::default()
        };
        let rules = config.grasp_rules();
        assert_eq!(rules.pregrasp_backoff_m, 0.06);
        assert_eq!(rules.lift_height_m, 0.12);
        assert_eq!(rules.approach_start_rad[1], 0.9);
        // The defaults agree, so the grasp's own default rules describe the default executor.
        let defaults = ExecutorConfig::default().grasp_rules();
        assert_eq!(defaults, GraspRules::default());
    }

    #[test]
    fn nan_or_negative_values_are_rejected_by_name() {
        let config = ExecutorConfig {
            squeeze_speed_mps: f64::NAN,
            ..ExecutorConfig::default()
        };
        let error = config.validate().expect_err("NaN speed");
        assert_eq!(error.name, "squeeze_speed_mps");
        let config = ExecutorConfig {
            hold_s: -1.0,
            ..ExecutorConfig::default()
        };
        assert_eq!(config.validate().expect_err("negative").name, "hold_s");
    }

    #[test]
    fn one_hand_refuses_what_needs_two_palms_and_reads_from_toml() {
        let one_hand = ExecutorConfig {
            hands: HandsInUse::Right,
            ..ExecutorConfig::default()
        };
        let error = one_hand.validate().expect_err("squeeze with one hand");
        assert_eq!(error.name, "stages.squeeze");
        let mut one_hand = one_hand;
        one_hand.stages.squeeze = false;
        assert_eq!(
            one_hand.validate().expect_err("recovery").name,
            "slip_recovery"
        );
        one_hand.slip_recovery = false;
        assert_eq!(
            one_hand.validate().expect_err("lift recovery").name,
            "lift_slip_recovery"
        );
        one_hand.lift_slip_recovery = false;
        assert_eq!(one_hand.validate(), Ok(()));
        let read: ExecutorConfig = toml::from_str("hands = \"left\"").unwrap();
        assert_eq!(read.hands, HandsInUse::Left);
        assert_eq!(read.hands.resting(), Some(Side::Right));
        assert_eq!(read.hands.single(), Some(Side::Left));
        assert!(toml::from_str::<ExecutorConfig>("hands = \"one\"").is_err());
        assert_eq!(ExecutorConfig::default().hands.resting(), None);
    }

    #[test]
    fn a_regrip_at_the_ceiling_or_a_window_past_the_history_is_rejected() {
        let config = ExecutorConfig {
            slip_regrip_force_n: 25.0,
            ..ExecutorConfig::default()
        };
        let error = config.validate().expect_err("regrip at the ceiling");
        assert_eq!(error.name, "slip_regrip_force_n");
        let config = ExecutorConfig {
            slip_window_cycles: MAX_WINDOW_CYCLES + 1,
            ..ExecutorConfig::default()
        };
        let error = config.validate().expect_err("window too long");
        assert_eq!(error.name, "slip_window_cycles");
        assert!(error.to_string().contains("at most 8"), "{error}");
    }
}
