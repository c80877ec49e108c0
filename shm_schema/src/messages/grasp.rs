//! Grasp candidates and the set a producer offers the executor (inference, or the launcher's
//! analytic grasp).

use iceoryx2::prelude::ZeroCopySend;

use super::{Header, Zeroable};
use crate::layout::DOF;

/// Most grasp candidates in one set.
pub const MAX_GRASPS: usize = 16;

/// Flags of a [`GraspCandidate`].
pub mod grasp_flags {
    /// The candidate may be executed.
    pub const VALID: u32 = 1;
    /// The producer clipped it to the joint limits.
    pub const CLIPPED: u32 = 2;
}

/// One candidate grasp: the 26 goal joint values h*.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct GraspCandidate {
    /// Goal joint values q* (arms) and finger preshape (hands), rad.
    pub joints_rad: [f64; DOF],
    /// Producer's score, higher is better.
    pub score: f64,
    /// [`grasp_flags`].
    pub flags: u32,
    /// Keeps the layout explicit; always 0.
    pub reserved: u32,
}

/// Why a producer offers no candidate to execute: the [`GraspSet::invalid_reason`] of a set
/// flagged invalid. A receiver refuses such a set whatever its candidates say.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GraspSetReason {
    /// The set is not flagged: its candidates' flags say which may run.
    None = 0,
    /// The producer has no model (its checkpoint failed to load).
    ModelUnavailable = 1,
    /// The cloud was flagged by perception (its status is not Valid).
    CloudFlagged = 2,
    /// The cloud had fewer points than the model needs.
    CloudTooSmall = 3,
    /// A point of the cloud was NaN or infinite.
    CloudNonFinite = 4,
    /// Every sampled candidate held a non-finite value.
    NonFiniteOutput = 5,
    /// Every candidate was rejected by the producer's ranking (unreachable, colliding, …).
    NoFeasibleCandidate = 6,
    /// Synthesis itself failed (a tensor operation).
    SynthesisFailed = 7,
}

impl GraspSetReason {
    /// Every reason, in wire order.
    pub const ALL: [GraspSetReason; 8] = [
        GraspSetReason::None,
        GraspSetReason::ModelUnavailable,
        GraspSetReason::CloudFlagged,
        GraspSetReason::CloudTooSmall,
        GraspSetReason::CloudNonFinite,
        GraspSetReason::NonFiniteOutput,
        GraspSetReason::NoFeasibleCandidate,
        GraspSetReason::SynthesisFailed,
    ];

    /// Decode the wire value.
    pub fn from_u32(value: u32) -> Option<Self> {
        Self::ALL.get(value as usize).copied()
    }

    /// What it means, for people.
    pub const fn describe(self) -> &'static str {
        match self {
            GraspSetReason::None => "not flagged",
            GraspSetReason::ModelUnavailable => "the producer has no model (it failed to load)",
            GraspSetReason::CloudFlagged => "the object cloud was flagged by perception",
            GraspSetReason::CloudTooSmall => "the object cloud has too few points",
            GraspSetReason::CloudNonFinite => "the object cloud holds a non-finite point",
            GraspSetReason::NonFiniteOutput => "every sampled candidate was non-finite",
            GraspSetReason::NoFeasibleCandidate => {
                "the ranking rejected every candidate (unreachable or colliding)"
            }
            GraspSetReason::SynthesisFailed => "synthesis failed",
        }
    }
}

/// Candidate grasps for one observation, from inference (or the launcher's analytic grasp).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct GraspSet {
    /// Header.
    pub header: Header,
    /// `seq` of the [`ObjectCloud`] it was computed from (0 = none).
    pub cloud_seq: u64,
    /// Number of filled candidates, 1..=[`MAX_GRASPS`]; 0 only in a set flagged invalid that
    /// has nothing to show.
    pub count: u32,
    /// A [`GraspSetReason`] as u32: 0 for a usable set, else why the producer has no
    /// candidate to offer (the set is refused whatever its candidates say).
    pub invalid_reason: u32,
    /// Candidates, the first `count` filled.
    pub candidates: [GraspCandidate; MAX_GRASPS],
}

impl GraspSet {
    /// A set holding one candidate, flagged valid, with score 1 (the analytic grasp, tests).
    pub fn one_candidate(joints_rad: &[f64; DOF], header: Header) -> Self {
        let mut set = GraspSet::zeroed();
        set.header = header;
        set.count = 1;
        set.candidates[0] = GraspCandidate {
            joints_rad: *joints_rad,
            score: 1.0,
            flags: grasp_flags::VALID,
            reserved: 0,
        };
        set
    }

    /// The producer's flag: None for a usable set (unknown wire values read as
    /// [`GraspSetReason::SynthesisFailed`]: flagged, cause unknown).
    pub fn flagged(&self) -> Option<GraspSetReason> {
        match GraspSetReason::from_u32(self.invalid_reason) {
            Some(GraspSetReason::None) => None,
            Some(reason) => Some(reason),
            None => Some(GraspSetReason::SynthesisFailed),
        }
    }
}
