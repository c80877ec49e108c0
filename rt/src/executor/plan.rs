//! Waypoints of the approach and the timing of each interpolated segment.
//!
//! q0 (where the arms are) → q1 (palms raised, out to the side and close to the torso, clear of
//! the table)
//! → q2 (q* with each palm backed off along its normal) → q* (the goal). Segments are linear in
//! joint space; each lasts long enough that neither palm's straight-line displacement exceeds
//! the stage's palm speed and no joint exceeds its share of the velocity limit.

use nalgebra::Isometry3;
use shm_schema::{JointLimit, Reason, ReasonCode, Side, DOF};

use super::config::ExecutorConfig;
use bdg_model::{arm_q, with_fingers_open, ArmChain, IkError, IkParams, ARM_JOINTS};

/// A linear joint-space segment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Start, rad.
    pub from_rad: [f64; DOF],
    /// End, rad.
    pub to_rad: [f64; DOF],
    /// Duration, s.
    pub duration_s: f64,
}

impl Segment {
    /// Position `elapsed_s` into the segment (held at the end afterwards).
    pub fn at(&self, elapsed_s: f64) -> [f64; DOF] {
        let fraction = if self.duration_s > 0.0 {
            (elapsed_s / self.duration_s).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let mut q = [0.0; DOF];
        for (index, value) in q.iter_mut().enumerate() {
            *value = self.from_rad[index] + fraction * (self.to_rad[index] - self.from_rad[index]);
        }
        q
    }

    /// Whether `elapsed_s` has reached the end.
    pub fn finished(&self, elapsed_s: f64) -> bool {
        elapsed_s >= self.duration_s
    }
}

/// The approach and insertion, as up to three segments.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GraspPlan {
    /// q0 → q1 → q2, fast; empty when the approach stage is off.
    pub approach: [Segment; 2],
    /// Number of approach segments in use (0 or 2).
    pub approach_segments: usize,
    /// q2 → q* (or q0 → q* without approach), slow.
    pub insert: Segment,
    /// The goal q*, hands at the goal preshape.
    pub goal_rad: [f64; DOF],
}

/// Duration of a segment from `from` to `to` for the given palm speed.
pub fn segment_duration(
    arms: &[ArmChain; 2],
    limits: &[JointLimit; DOF],
    from_rad: &[f64; DOF],
    to_rad: &[f64; DOF],
    palm_speed_mps: f64,
    config: &ExecutorConfig,
) -> f64 {
    let mut duration = config.min_segment_s;
    for arm in arms {
        let side = arm.side();
        let start = arm.palm_pose(&arm_q(side, from_rad)).translation.vector;
        let end = arm.palm_pose(&arm_q(side, to_rad)).translation.vector;
        duration = duration.max((end - start).norm() / palm_speed_mps);
    }
    for index in 0..DOF {
        let speed = limits[index].velocity_rad_s * config.planning_velocity_fraction;
        duration = duration.max((to_rad[index] - from_rad[index]).abs() / speed);
    }
    duration
}

fn solve(
    arm: &ArmChain,
    target: &Isometry3<f64>,
    seed: &[f64; ARM_JOINTS],
    cycle: u64,
) -> Result<[f64; ARM_JOINTS], Reason> {
    // The model crate owns this rule (inference's ranking predicts plannability with it).
    solve_with(arm, target, seed, &IkParams::pregrasp(), cycle)
}

fn solve_with(
    arm: &ArmChain,
    target: &Isometry3<f64>,
    seed: &[f64; ARM_JOINTS],
    params: &IkParams,
    cycle: u64,
) -> Result<[f64; ARM_JOINTS], Reason> {
    match arm.ik(target, seed, params) {
        Ok(solution) => Ok(solution.q),
        Err(error) => Err(Reason::new(
            ReasonCode::PlanningFailed,
            Reason::NO_JOINT,
            match error {
                IkError::Unreachable {
                    position_error_m, ..
                } => position_error_m,
                _ => f64::NAN,
            },
            params.position_tolerance_m,
            cycle,
        )
        .on_side(arm.side())),
    }
}

/// Plan the approach from `start` to the validated `goal`. With one hand grasping
/// (`ExecutorConfig::hands`) the other arm and hand stay at `start` in every segment.
pub fn plan_grasp(
    arms: &[ArmChain; 2],
    limits: &[JointLimit; DOF],
    config: &ExecutorConfig,
    start_rad: &[f64; DOF],
    goal_rad: &[f64; DOF],
    cycle: u64,
) -> Result<GraspPlan, Reason> {
    // One hand grasping: the resting arm and hand keep where they start, whatever the goal
    // says for them.
    let mut goal_rad = *goal_rad;
    if let Some(resting) = config.hands.resting() {
        goal_rad[resting.arm()].copy_from_slice(&start_rad[resting.arm()]);
        goal_rad[resting.hand()].copy_from_slice(&start_rad[resting.hand()]);
    }
    // During the approach the fingers stay open and the thumbs already turn to the goal.
    let mut open_hands = with_fingers_open(&goal_rad);
    if let Some(resting) = config.hands.resting() {
        open_hands[resting.hand()].copy_from_slice(&start_rad[resting.hand()]);
    }
    let mut q2 = open_hands;
    let mut q1 = open_hands;
    if config.stages.approach {
        for arm in arms {
            let side = arm.side();
            if !config.hands.grasps_with(side) {
                continue;
            }
            let goal_arm = arm_q(side, &goal_rad);
            let pregrasp = arm.pregrasp_pose(&goal_arm, config.pregrasp_backoff_m);
            let q2_arm = solve(arm, &pregrasp, &goal_arm, cycle)?;
            // q1: the arms lifted laterally — the rest pose with the shoulders abducted —
            // so the hands rise beside the body, never forward under the table's edge.
            let mut q1_arm = arm_q(side, start_rad);
            let abduction = match side {
                Side::Left => config.lateral_shoulder_roll_rad,
                Side::Right => -config.lateral_shoulder_roll_rad,
            };
            let roll = arm.joints()[1].limit;
            q1_arm[1] = abduction.clamp(roll.lower_rad, roll.upper_rad);
            q2[side.arm()].copy_from_slice(&q2_arm);
            q1[side.arm()].copy_from_slice(&q1_arm);
        }
    }
    let fast = config.palm_speed_fast_mps;
    let slow = config.palm_speed_slow_mps;
    let approach = [
        Segment {
            from_rad: *start_rad,
            to_rad: q1,
            duration_s: segment_duration(arms, limits, start_rad, &q1, fast, config),
        },
        Segment {
            from_rad: q1,
            to_rad: q2,
            duration_s: segment_duration(arms, limits, &q1, &q2, fast, config),
        },
    ];
    let insert_from = if config.stages.approach {
        q2
    } else {
        *start_rad
    };
    let insert = Segment {
        from_rad: insert_from,
        to_rad: open_hands,
        duration_s: segment_duration(arms, limits, &insert_from, &open_hands, slow, config),
    };
    Ok(GraspPlan {
        approach,
        approach_segments: if config.stages.approach { 2 } else { 0 },
        insert,
        goal_rad,
    })
}
