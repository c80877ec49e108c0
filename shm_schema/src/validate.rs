//! Validation every receiver applies before acting on a value from another process: finite,
//! in range, fresh. A bad message is counted and dropped, never acted on.
//!
//! Errors are `Copy` and carry numbers, not text, so the real-time loop can keep them without
//! allocating; `Display` (via thiserror) renders them for people.

use crate::layout::{DOF, HAND_DOF, JOINT_LIMITS, JOINT_NAMES, NEWTON_PER_GRAM_FORCE};
use crate::messages::{
    grasp_flags, CommandMode, GraspSet, GraspSetReason, HandSense, JointCommand, JointState,
    MAX_GRASPS,
};
use crate::reason::{Reason, ReasonCode};
use crate::tactile::{TAXELS_PER_HAND, TAXEL_MAX_RAW};

/// Largest force an RH56DFTP actuator reports (FORCE_ACT range ±4000 gf), N.
pub const HAND_FORCE_RANGE_N: f64 = 4000.0 * NEWTON_PER_GRAM_FORCE;

/// What was wrong with a value.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum ValidationError {
    /// A joint value was NaN or infinite.
    #[error("{field} of joint {} = {value} is not finite", JOINT_NAMES[*.joint])]
    NonFinite {
        /// Which array.
        field: &'static str,
        /// Index in the 26-vector.
        joint: usize,
        /// The value.
        value: f64,
    },
    /// A joint value was below its limit.
    #[error("joint {} = {value:.3} rad is below its limit {limit:.3} rad", JOINT_NAMES[*.joint])]
    BelowLimit {
        /// Index in the 26-vector.
        joint: usize,
        /// The value, rad.
        value: f64,
        /// The limit, rad.
        limit: f64,
    },
    /// A joint value was above its limit.
    #[error("joint {} = {value:.3} rad is above its limit {limit:.3} rad", JOINT_NAMES[*.joint])]
    AboveLimit {
        /// Index in the 26-vector.
        joint: usize,
        /// The value, rad.
        value: f64,
        /// The limit, rad.
        limit: f64,
    },
    /// A hand force was not finite or out of the sensor's range.
    #[error("force of hand {hand} actuator {actuator} = {value} N is outside ±{range:.1} N")]
    ForceOutOfRange {
        /// 0 = left, 1 = right.
        hand: usize,
        /// Actuator index in the hand.
        actuator: usize,
        /// The value, N.
        value: f64,
        /// The range, N.
        range: f64,
    },
    /// A taxel was above the sensor's range.
    #[error("taxel {taxel} of hand {hand} = {value} is above {max}")]
    TaxelOutOfRange {
        /// 0 = left, 1 = right.
        hand: usize,
        /// Taxel index.
        taxel: usize,
        /// Raw value.
        value: u16,
        /// Largest raw value.
        max: u16,
    },
    /// The message's seq did not advance.
    #[error("seq {seq} does not advance past {last_seq}")]
    NotNewer {
        /// Received seq.
        seq: u64,
        /// Last accepted seq.
        last_seq: u64,
    },
    /// A grasp set's count was out of range.
    #[error("grasp set count {count} is outside 1..={max}")]
    BadCount {
        /// Received count.
        count: u32,
        /// Largest allowed.
        max: usize,
    },
    /// A grasp set had no candidate flagged valid.
    #[error("grasp set holds no candidate flagged valid")]
    NoValidCandidate,
    /// The whole set was flagged invalid by its producer ([`GraspSet::invalid_reason`]).
    #[error("grasp set is flagged invalid by its producer: {}", describe_set_reason(*.reason))]
    SetFlaggedInvalid {
        /// The [`GraspSetReason`] as u32.
        reason: u32,
    },
    /// A candidate was not flagged valid by its producer.
    #[error("candidate {candidate} is flagged invalid by its producer")]
    FlaggedInvalid {
        /// Index in the set.
        candidate: usize,
    },
    /// A message was older than allowed.
    #[error("message is {age_ms:.1} ms old, older than the {max_age_ms:.1} ms allowed")]
    Stale {
        /// Its age, ms.
        age_ms: f64,
        /// The most allowed, ms.
        max_age_ms: f64,
    },
    /// A command's mode was not a known [`CommandMode`].
    #[error("command mode {mode} is unknown (1 position, 2 hold)")]
    UnknownMode {
        /// The wire value.
        mode: u32,
    },
    /// A service prefix was malformed.
    #[error("service prefix must be 1-64 characters of letters, digits, '_', '-', '/'")]
    BadServicePrefix,
}

impl ValidationError {
    /// The same fact as a wire [`Reason`] for `ExecutorStatus`.
    pub fn to_reason(&self, cycle: u64) -> Reason {
        let none = Reason::NO_JOINT;
        match *self {
            ValidationError::NonFinite { joint, value, .. } => {
                Reason::new(ReasonCode::NonFinite, joint as u32, value, 0.0, cycle)
            }
            ValidationError::BelowLimit {
                joint,
                value,
                limit,
            } => Reason::new(ReasonCode::BelowLimit, joint as u32, value, limit, cycle),
            ValidationError::AboveLimit {
                joint,
                value,
                limit,
            } => Reason::new(ReasonCode::AboveLimit, joint as u32, value, limit, cycle),
            ValidationError::ForceOutOfRange {
                hand,
                actuator,
                value,
                range,
            } => Reason::new(
                ReasonCode::SensorOutOfRange,
                (14 + hand * HAND_DOF + actuator) as u32,
                value,
                range,
                cycle,
            ),
            ValidationError::TaxelOutOfRange {
                hand, value, max, ..
            } => Reason::new(
                ReasonCode::SensorOutOfRange,
                (14 + hand * HAND_DOF) as u32,
                f64::from(value),
                f64::from(max),
                cycle,
            ),
            ValidationError::NotNewer { seq, last_seq } => Reason::new(
                ReasonCode::SeqRegressed,
                none,
                seq as f64,
                last_seq as f64,
                cycle,
            ),
            ValidationError::BadCount { count, max } => Reason::new(
                ReasonCode::BadCount,
                none,
                f64::from(count),
                max as f64,
                cycle,
            ),
            ValidationError::NoValidCandidate => {
                Reason::new(ReasonCode::NoValidCandidate, none, 0.0, 0.0, cycle)
            }
            ValidationError::SetFlaggedInvalid { reason } => Reason::new(
                ReasonCode::GraspSetFlaggedInvalid,
                none,
                f64::from(reason),
                0.0,
                cycle,
            ),
            ValidationError::FlaggedInvalid { candidate } => Reason::new(
                ReasonCode::CandidateFlaggedInvalid,
                none,
                candidate as f64,
                0.0,
                cycle,
            ),
            ValidationError::Stale { age_ms, max_age_ms } => {
                Reason::new(ReasonCode::StaleRobotState, none, age_ms, max_age_ms, cycle)
            }
            ValidationError::UnknownMode { mode } => {
                Reason::new(ReasonCode::Malformed, none, f64::from(mode), 0.0, cycle)
            }
            ValidationError::BadServicePrefix => {
                Reason::new(ReasonCode::Malformed, none, f64::NAN, 0.0, cycle)
            }
        }
    }
}

/// A [`GraspSetReason`] wire value as words (an unknown value says so).
pub fn describe_set_reason(reason: u32) -> String {
    match GraspSetReason::from_u32(reason) {
        Some(known) => format!("{} (reason {reason})", known.describe()),
        None => format!("unknown reason {reason}"),
    }
}

/// Every value of `values` finite.
pub fn check_finite(field: &'static str, values: &[f64; DOF]) -> Result<(), ValidationError> {
    for (joint, &value) in values.iter().enumerate() {
        if !value.is_finite() {
            return Err(ValidationError::NonFinite {
                field,
                joint,
                value,
            });
        }
    }
    Ok(())
}

/// Every position finite and within its joint limits widened by `tolerance_rad`.
pub fn check_positions(
    field: &'static str,
    positions_rad: &[f64; DOF],
    tolerance_rad: f64,
) -> Result<(), ValidationError> {
    check_finite(field, positions_rad)?;
    for (joint, (&value, limit)) in positions_rad.iter().zip(JOINT_LIMITS.iter()).enumerate() {
        if value < limit.lower_rad - tolerance_rad {
            return Err(ValidationError::BelowLimit {
                joint,
                value,
                limit: limit.lower_rad,
            });
        }
        if value > limit.upper_rad + tolerance_rad {
            return Err(ValidationError::AboveLimit {
                joint,
                value,
                limit: limit.upper_rad,
            });
        }
    }
    Ok(())
}

/// A goal (q*, finger preshape): finite and strictly inside the joint limits.
pub fn validate_goal(joints_rad: &[f64; DOF]) -> Result<(), ValidationError> {
    check_positions("goal", joints_rad, 0.0)
}

/// A measured joint state: finite everywhere, positions within limits widened by
/// `tolerance_rad` (servos overshoot a little; the hardware reports slightly past its stops).
/// Non-finite values are checked first in every field, so an error of kind
/// [`ValidationError::NonFinite`] means "corrupt message" and a limit error means "a finite
/// reading of a joint outside its range" — receivers treat the two differently (drop the
/// message; or act on a robot that is really out of range).
pub fn validate_joint_state(state: &JointState, tolerance_rad: f64) -> Result<(), ValidationError> {
    check_finite("position", &state.position_rad)?;
    check_finite("velocity", &state.velocity_rad_s)?;
    check_finite("effort", &state.effort_nm)?;
    check_positions("position", &state.position_rad, tolerance_rad)
}

/// A joint command: a known mode, and targets finite and within the joint limits. Returns the
/// mode.
pub fn validate_joint_command(command: &JointCommand) -> Result<CommandMode, ValidationError> {
    let mode = CommandMode::from_u32(command.mode)
        .ok_or(ValidationError::UnknownMode { mode: command.mode })?;
    check_positions("command", &command.position_rad, 0.0)?;
    Ok(mode)
}

/// Hand sensing: forces finite and within the sensor's range, taxels within 12 bits.
pub fn validate_hand_sense(sense: &HandSense) -> Result<(), ValidationError> {
    for (hand, forces) in sense.force_n.iter().enumerate() {
        for (actuator, &value) in forces.iter().enumerate() {
            if !value.is_finite() || value.abs() > HAND_FORCE_RANGE_N {
                return Err(ValidationError::ForceOutOfRange {
                    hand,
                    actuator,
                    value,
                    range: HAND_FORCE_RANGE_N,
                });
            }
        }
    }
    for (hand, taxels) in sense.tactile.iter().enumerate() {
        debug_assert_eq!(taxels.len(), TAXELS_PER_HAND);
        if let Some((taxel, &value)) = taxels.iter().enumerate().find(|(_, &v)| v > TAXEL_MAX_RAW) {
            return Err(ValidationError::TaxelOutOfRange {
                hand,
                taxel,
                value,
                max: TAXEL_MAX_RAW,
            });
        }
    }
    Ok(())
}

/// The candidates of a grasp set that may be executed, best score first, and why each of the
/// others may not. Fixed size: the executor builds one inside its cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RankedCandidates {
    order: [u8; MAX_GRASPS],
    executable: usize,
    refusals: [Option<ValidationError>; MAX_GRASPS],
}

impl RankedCandidates {
    /// Indices of the executable candidates, best score first (ties keep the set's order).
    pub fn best_first(&self) -> &[u8] {
        &self.order[..self.executable]
    }

    /// Why candidate `index` may not be executed (None when it may, or is out of range).
    pub fn refusal(&self, index: usize) -> Option<ValidationError> {
        self.refusals.get(index).copied().flatten()
    }
}

/// A grasp set: not flagged invalid by its producer, count in range, and every candidate
/// checked — flagged valid by its producer and its goal passing [`validate_goal`] — the
/// executable ones ranked by score (a non-finite score ranks last). Fails when the set is
/// flagged, the count is out of range or no candidate is executable (then with the first
/// valid-flagged candidate's goal error, or NoValidCandidate).
pub fn validate_grasp_set(set: &GraspSet) -> Result<RankedCandidates, ValidationError> {
    if set.invalid_reason != GraspSetReason::None as u32 {
        return Err(ValidationError::SetFlaggedInvalid {
            reason: set.invalid_reason,
        });
    }
    if set.count == 0 || set.count as usize > MAX_GRASPS {
        return Err(ValidationError::BadCount {
            count: set.count,
            max: MAX_GRASPS,
        });
    }
    let mut ranked = RankedCandidates {
        order: [0; MAX_GRASPS],
        executable: 0,
        refusals: [None; MAX_GRASPS],
    };
    let mut first_goal_error = None;
    let score_of = |index: usize| {
        let score = set.candidates[index].score;
        if score.is_finite() {
            score
        } else {
            f64::NEG_INFINITY
        }
    };
    for (index, candidate) in set.candidates[..set.count as usize].iter().enumerate() {
        if candidate.flags & grasp_flags::VALID == 0 {
            ranked.refusals[index] = Some(ValidationError::FlaggedInvalid { candidate: index });
            continue;
        }
        if let Err(error) = validate_goal(&candidate.joints_rad) {
            ranked.refusals[index] = Some(error);
            first_goal_error.get_or_insert(error);
            continue;
        }
        // Insertion into the ranking: after every candidate scoring at least as high.
        let score = score_of(index);
        let mut slot = ranked.executable;
        while slot > 0 && score_of(usize::from(ranked.order[slot - 1])) < score {
            ranked.order[slot] = ranked.order[slot - 1];
            slot -= 1;
        }
        ranked.order[slot] = index as u8;
        ranked.executable += 1;
    }
    if ranked.executable == 0 {
        return Err(first_goal_error.unwrap_or(ValidationError::NoValidCandidate));
    }
    Ok(ranked)
}

/// Freshness by age: a message stamped at `stamp_ns` (CLOCK_MONOTONIC) is fresh at `now_ns` if
/// it is at most `max_age_ms` old. A stamp from the future counts as age 0.
pub fn check_age(stamp_ns: u64, now_ns: u64, max_age_ms: f64) -> Result<(), ValidationError> {
    let age_ms = now_ns.saturating_sub(stamp_ns) as f64 * 1e-6;
    // NaN allows nothing.
    if age_ms <= max_age_ms {
        Ok(())
    } else {
        Err(ValidationError::Stale { age_ms, max_age_ms })
    }
}

/// Freshness by sequence number: a message is new only if its seq is above the last accepted.
pub fn check_newer(seq: u64, last_seq: u64) -> Result<(), ValidationError> {
    if seq > last_seq {
        Ok(())
    } else {
        Err(ValidationError::NotNewer { seq, last_seq })
    }
}

#[cfg(test)]
mod tests;
