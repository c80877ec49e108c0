//! Why the executor faulted, failed or refused something: a code with its evidence (which joint,
//! stage and side, which value against which limit, at which cycle). Plain numbers, so the
//! real-time loop keeps one without formatting text; [`core::fmt::Display`] renders it for people,
//! each code with the unit and meaning of its value and limit.

use iceoryx2::prelude::ZeroCopySend;

use crate::layout::Side;
use crate::messages::ExecutorState;

/// What went wrong. The doc of each variant says what `value` and `limit` hold, with units.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReasonCode {
    /// Nothing wrong.
    None = 0,
    /// The robot's `JointState`/`HandSense` seq stopped advancing (`value` cycles without a new
    /// accepted message, `limit` cycles allowed).
    StaleRobotState = 1,
    /// A joint value was NaN or infinite (`joint`, `value`).
    NonFinite = 2,
    /// A goal joint was below its lower limit (`joint`, `value` rad, `limit` rad).
    BelowLimit = 3,
    /// A goal joint was above its upper limit (`joint`, `value` rad, `limit` rad).
    AboveLimit = 4,
    /// A grasp set held no candidate that is flagged valid with a valid goal.
    NoValidCandidate = 5,
    /// A grasp set's count was out of range (`value` = count, `limit` = most allowed).
    BadCount = 6,
    /// An actuator force passed the ceiling (`joint` = 26-index of the actuator, `value` N,
    /// `limit` N).
    ForceCeiling = 7,
    /// A stage ran past its timeout (`stage`, `value` s, `limit` s).
    StageTimeout = 8,
    /// A measured joint left its limits by more than the tolerance (`joint`, `value` rad,
    /// `limit` = the joint limit it passed, rad).
    MeasuredOutOfLimits = 9,
    /// A candidate's palm poses could not be planned (IK failed; `side`, `value` = residual m,
    /// `limit` = tolerance m).
    PlanningFailed = 10,
    /// A message's seq went backwards (`value` = seq received, `limit` = last seq accepted).
    SeqRegressed = 11,
    /// A force or taxel value was out of the sensor's range (`joint` = 26-index, `value` N or
    /// raw, `limit` = range).
    SensorOutOfRange = 12,
    /// An operator asked to abort.
    OperatorAbort = 13,
    /// A grasp set arrived while the executor was busy (`stage` = the state it was in,
    /// `value` = the set's seq): only Idle takes a goal.
    Busy = 14,
    /// A palm's squeeze command travelled its whole allowance without the palm being blocked
    /// (`side`, `value` m travelled, `limit` m allowed).
    SqueezeOutOfTravel = 15,
    /// After the lift the object does not hold the palms apart: it is not between them, it was
    /// not carried (`value` = how much farther apart the measured palms are than the commanded
    /// ones, m, `limit` = the least that counts, m).
    NoLoad = 16,
    /// After the lift the palms carry no weight (`value` = estimated vertical load N, `limit`
    /// = the least load that counts, N).
    NoLoadWeight = 17,
    /// While holding, the palms closed in: the object is no longer between them (`value`,
    /// `limit` as for NoLoad, m).
    LostLoad = 18,
    /// While holding, the carried weight fell away (`value` = estimated vertical load N,
    /// `limit` = the least load that counts now, N).
    LostLoadWeight = 19,
    /// A candidate was flagged invalid by its producer (`value` = candidate index).
    CandidateFlaggedInvalid = 20,
    /// A message field held a value with no meaning (`value` = the wire value).
    Malformed = 21,
    /// A Rearm was refused: the robot state is not fresh (`value` = cycles without a new state,
    /// `limit` = 0, the most a Rearm accepts) or the executor has nothing to re-arm from
    /// (`value` = NaN; `stage` says where it was).
    RearmRefused = 22,
    /// In the hold the palms' load relaxed: nothing hangs from them, they are held by friction to
    /// an object that stayed down (`value` = load now, N, `limit` = the least allowed, N: a
    /// fraction of the load when the lift ended).
    NoLoadRelaxed = 23,
    /// The grip loosened during the lift: the palms slid along an object that stayed down
    /// (`value` = how far the object holds the palms apart now, m, `limit` = the least allowed,
    /// m: a fraction of that when the lift began).
    NoLoadSlid = 24,
    /// A grasp set was flagged invalid by its producer as a whole (`value` = its
    /// `GraspSetReason` as a number: why the producer has no candidate to offer).
    GraspSetFlaggedInvalid = 25,
    /// In the hold the object kept slipping after the executor's recoveries (re-squeeze and
    /// re-close): it is on its way out (`value` = recoveries made, `limit` = the most allowed).
    LostLoadSlipping = 26,
    /// The lift did not raise the palms: they stayed stuck while their command rose, so
    /// whatever they press on is not carried (`value` = how far the lower grasping palm rose,
    /// m, `limit` = the least allowed, m: a fraction of the lift height).
    NoLoadNotRaised = 27,
}

impl ReasonCode {
    /// Every code, in wire order.
    pub const ALL: [ReasonCode; 28] = {
        use ReasonCode::*;
        [
            None,
            StaleRobotState,
            NonFinite,
            BelowLimit,
            AboveLimit,
            NoValidCandidate,
            BadCount,
            ForceCeiling,
            StageTimeout,
            MeasuredOutOfLimits,
            PlanningFailed,
            SeqRegressed,
            SensorOutOfRange,
            OperatorAbort,
            Busy,
            SqueezeOutOfTravel,
            NoLoad,
            NoLoadWeight,
            LostLoad,
            LostLoadWeight,
            CandidateFlaggedInvalid,
            Malformed,
            RearmRefused,
            NoLoadRelaxed,
            NoLoadSlid,
            GraspSetFlaggedInvalid,
            LostLoadSlipping,
            NoLoadNotRaised,
        ]
    };

    /// Decode the wire value.
    pub fn from_u32(value: u32) -> Option<Self> {
        Self::ALL.get(value as usize).copied()
    }

    /// Whether the code says the grasp ran but did not carry the object.
    pub const fn is_load_failure(self) -> bool {
        matches!(
            self,
            ReasonCode::NoLoad
                | ReasonCode::NoLoadWeight
                | ReasonCode::NoLoadRelaxed
                | ReasonCode::NoLoadSlid
                | ReasonCode::NoLoadNotRaised
                | ReasonCode::LostLoad
                | ReasonCode::LostLoadWeight
                | ReasonCode::LostLoadSlipping
        )
    }
}

/// A reason with its evidence.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct Reason {
    /// A [`ReasonCode`] as u32.
    pub code: u32,
    /// Joint index in the 26-vector; [`Reason::NO_JOINT`] when none.
    pub joint: u32,
    /// The [`ExecutorState`] (as u32) it happened in; [`Reason::NO_STAGE`] when none.
    pub stage: u32,
    /// The side (0 left, 1 right) it concerns; [`Reason::NO_SIDE`] when none.
    pub side: u32,
    /// The offending value (unit by code).
    pub value: f64,
    /// The limit it broke (unit by code).
    pub limit: f64,
    /// Executor cycle at which it happened.
    pub cycle: u64,
}

impl Reason {
    /// `joint` value meaning "no particular joint".
    pub const NO_JOINT: u32 = u32::MAX;
    /// `stage` value meaning "no particular stage".
    pub const NO_STAGE: u32 = u32::MAX;
    /// `side` value meaning "no particular side".
    pub const NO_SIDE: u32 = u32::MAX;

    /// No reason.
    pub const NONE: Reason = Reason {
        code: ReasonCode::None as u32,
        joint: Reason::NO_JOINT,
        stage: Reason::NO_STAGE,
        side: Reason::NO_SIDE,
        value: 0.0,
        limit: 0.0,
        cycle: 0,
    };

    /// A reason about `joint` (or [`Reason::NO_JOINT`]), with no stage or side yet.
    pub const fn new(code: ReasonCode, joint: u32, value: f64, limit: f64, cycle: u64) -> Self {
        Reason {
            code: code as u32,
            joint,
            stage: Reason::NO_STAGE,
            side: Reason::NO_SIDE,
            value,
            limit,
            cycle,
        }
    }

    /// The same reason, noted as happening in `stage`.
    pub const fn in_stage(mut self, stage: ExecutorState) -> Self {
        self.stage = stage as u32;
        self
    }

    /// The same reason, about `side`.
    pub const fn on_side(mut self, side: Side) -> Self {
        self.side = side.index() as u32;
        self
    }

    /// The decoded code (unknown values read as `None`).
    pub fn code(&self) -> ReasonCode {
        ReasonCode::from_u32(self.code).unwrap_or(ReasonCode::None)
    }

    /// The stage it happened in, if known.
    pub fn stage(&self) -> Option<ExecutorState> {
        ExecutorState::from_u32(self.stage)
    }

    /// The side it concerns, if any.
    pub fn side(&self) -> Option<Side> {
        match self.side {
            0 => Some(Side::Left),
            1 => Some(Side::Right),
            _ => None,
        }
    }

    /// Whether there is a reason at all.
    pub fn is_some(&self) -> bool {
        self.code() != ReasonCode::None
    }
}

impl core::fmt::Display for Reason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let joint = crate::layout::JOINT_NAMES
            .get(self.joint as usize)
            .copied()
            .unwrap_or("-");
        let side = match self.side() {
            Some(Side::Left) => "left",
            Some(Side::Right) => "right",
            None => "a",
        };
        let stage = self.stage().map_or("?", ExecutorState::name);
        let (value, limit) = (self.value, self.limit);
        match self.code() {
            ReasonCode::None => return write!(f, "no fault"),
            ReasonCode::StaleRobotState => write!(
                f,
                "robot state stale: no new state for {value:.0} cycles (limit {limit:.0} cycles)"
            ),
            ReasonCode::NonFinite => write!(f, "joint {joint} = {value} is not finite"),
            ReasonCode::BelowLimit => write!(
                f,
                "goal joint {joint} = {value:.3} rad is below its limit {limit:.3} rad"
            ),
            ReasonCode::AboveLimit => write!(
                f,
                "goal joint {joint} = {value:.3} rad is above its limit {limit:.3} rad"
            ),
            ReasonCode::NoValidCandidate => write!(f, "grasp set holds no valid candidate"),
            ReasonCode::BadCount => write!(
                f,
                "grasp set count {value:.0} is outside 1..={limit:.0} candidates"
            ),
            ReasonCode::ForceCeiling => write!(
                f,
                "force on {joint} = {value:.2} N is above the ceiling {limit:.2} N"
            ),
            ReasonCode::StageTimeout => write!(
                f,
                "stage {stage} ran {value:.2} s, past its timeout {limit:.2} s"
            ),
            ReasonCode::MeasuredOutOfLimits => write!(
                f,
                "measured joint {joint} = {value:.3} rad is past its limit {limit:.3} rad by \
                 more than the tolerance"
            ),
            ReasonCode::PlanningFailed => write!(
                f,
                "{side} palm pose could not be planned: IK residual {value:.4} m \
                 (tolerance {limit:.4} m)"
            ),
            ReasonCode::SeqRegressed => {
                write!(f, "message seq went backwards: {value:.0} after {limit:.0}")
            }
            ReasonCode::SensorOutOfRange => write!(
                f,
                "sensor value {value} on {joint} is outside its range ±{limit}"
            ),
            ReasonCode::OperatorAbort => write!(f, "aborted by the operator"),
            ReasonCode::Busy => write!(
                f,
                "grasp set {value:.0} arrived while the executor was in {stage}: only Idle \
                 takes a goal"
            ),
            ReasonCode::SqueezeOutOfTravel => write!(
                f,
                "squeeze: the {side} palm's command travelled {value:.3} m without the palm \
                 being blocked (allowance {limit:.3} m)"
            ),
            ReasonCode::NoLoad => write!(
                f,
                "no load after the lift: the object does not hold the palms apart ({value:.3} m \
                 beyond their command, needs ≥ {limit:.3} m)"
            ),
            ReasonCode::NoLoadWeight => write!(
                f,
                "no load after the lift: the palms carry {value:.1} N (needs ≥ {limit:.1} N)"
            ),
            ReasonCode::NoLoadRelaxed => write!(
                f,
                "no load: in the hold the palms' load relaxed to {value:.1} N, below {limit:.1} N \
                 (a share of the load when the lift ended): the object is not hanging from them"
            ),
            ReasonCode::NoLoadSlid => write!(
                f,
                "no load: the grip loosened during the lift, the palms slid along an object that \
                 stayed down ({value:.3} m beyond their command, needs ≥ {limit:.3} m)"
            ),
            ReasonCode::NoLoadNotRaised => write!(
                f,
                "no load: the lift did not raise the palms, they are stuck on something that \
                 stayed down (rose {value:.3} m, needs ≥ {limit:.3} m)"
            ),
            ReasonCode::LostLoad => write!(
                f,
                "load lost: the palms closed in, the object no longer holds them apart \
                 ({value:.3} m beyond their command, needs ≥ {limit:.3} m)"
            ),
            ReasonCode::LostLoadWeight => write!(
                f,
                "load lost: the palms carry {value:.1} N, below {limit:.1} N"
            ),
            ReasonCode::LostLoadSlipping => write!(
                f,
                "load lost: the object kept slipping after {value:.0} recoveries (at most \
                 {limit:.0} recoveries)"
            ),
            ReasonCode::CandidateFlaggedInvalid => {
                write!(f, "candidate {value:.0} is flagged invalid by its producer")
            }
            ReasonCode::Malformed => {
                write!(f, "a message field holds {value}, which means nothing")
            }
            ReasonCode::GraspSetFlaggedInvalid => write!(
                f,
                "grasp set flagged invalid by its producer: {}",
                crate::validate::describe_set_reason(value as u32)
            ),
            ReasonCode::RearmRefused if value.is_nan() => write!(
                f,
                "rearm refused: only Fault, Failed or Done can be re-armed, not {stage}"
            ),
            ReasonCode::RearmRefused => write!(
                f,
                "rearm refused: the robot state is not fresh ({value:.0} cycles without a new \
                 state; a Rearm needs {limit:.0})"
            ),
        }?;
        if self.stage().is_some() && self.code() != ReasonCode::StageTimeout {
            write!(f, " (in {stage}, cycle {})", self.cycle)
        } else {
            write!(f, " (cycle {})", self.cycle)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip_through_u32() {
        for (index, code) in ReasonCode::ALL.iter().enumerate() {
            assert_eq!(*code as u32, index as u32);
            assert_eq!(ReasonCode::from_u32(index as u32), Some(*code));
        }
        assert_eq!(ReasonCode::from_u32(ReasonCode::ALL.len() as u32), None);
    }

    #[test]
    fn reasons_name_the_joint_value_and_limit() {
        let reason = Reason::new(ReasonCode::AboveLimit, 3, 3.4, 3.18, 12);
        assert_eq!(
            reason.to_string(),
            "goal joint left_elbow_joint = 3.400 rad is above its limit 3.180 rad (cycle 12)"
        );
    }

    #[test]
    fn every_code_states_the_unit_of_its_value() {
        let units = |code: ReasonCode| -> &'static [&'static str] {
            match code {
                ReasonCode::StaleRobotState => &["cycles"],
                ReasonCode::BelowLimit
                | ReasonCode::AboveLimit
                | ReasonCode::MeasuredOutOfLimits => &["rad"],
                ReasonCode::ForceCeiling => &[" N"],
                ReasonCode::StageTimeout => &[" s"],
                ReasonCode::PlanningFailed
                | ReasonCode::SqueezeOutOfTravel
                | ReasonCode::NoLoad
                | ReasonCode::NoLoadSlid
                | ReasonCode::NoLoadNotRaised
                | ReasonCode::LostLoad => &[" m"],
                ReasonCode::NoLoadWeight
                | ReasonCode::LostLoadWeight
                | ReasonCode::NoLoadRelaxed => &[" N"],
                ReasonCode::BadCount => &["candidates"],
                ReasonCode::RearmRefused => &["cycles"],
                ReasonCode::LostLoadSlipping => &["recoveries"],
                _ => &[],
            }
        };
        for code in ReasonCode::ALL {
            let text = Reason::new(code, 3, 0.25, 0.5, 7)
                .in_stage(ExecutorState::Squeeze)
                .on_side(Side::Right)
                .to_string();
            for unit in units(code) {
                assert!(text.contains(unit), "{code:?}: {text}");
            }
        }
        let squeeze = Reason::new(
            ReasonCode::SqueezeOutOfTravel,
            Reason::NO_JOINT,
            0.15,
            0.15,
            9,
        )
        .in_stage(ExecutorState::Squeeze)
        .on_side(Side::Left);
        assert_eq!(
            squeeze.to_string(),
            "squeeze: the left palm's command travelled 0.150 m without the palm being blocked \
             (allowance 0.150 m) (in Squeeze, cycle 9)"
        );
        let timeout = Reason::new(ReasonCode::StageTimeout, Reason::NO_JOINT, 3.02, 3.0, 5)
            .in_stage(ExecutorState::FingerClose);
        assert_eq!(
            timeout.to_string(),
            "stage FingerClose ran 3.02 s, past its timeout 3.00 s (cycle 5)"
        );
    }

    #[test]
    fn the_layout_is_packed() {
        assert_eq!(core::mem::size_of::<Reason>(), 40);
    }
}
