//! Faults the simulator injects on request (tests and drills): the [`SimFault`] message and
//! what its fields mean per [`SimFaultKind`].

use iceoryx2::prelude::ZeroCopySend;

use crate::messages::{Header, Zeroable};

/// Faults the simulator can inject (tests, drills). The simulator reads [`SimFault`] messages
/// at the start of each 20 ms period and applies them from that period on, for
/// `duration_periods` periods (0 = until a [`SimFaultKind::Clear`]). Several faults may be
/// active at once (up to [`SIM_FAULT_SLOTS`]); `target` and `index` mean what each kind says.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimFaultKind {
    /// Clear every active fault: streams published normally again, stuck fingers released, the
    /// object's friction restored. `target`, `index`, `value` and `duration_periods` unused.
    Clear = 0,
    /// Frozen robot state: the streams in `target` (a [`sim_fault_target`] stream bit set; 0 =
    /// both) keep being published, and `robot_state_event` keeps firing, but with the seq and
    /// values of the last message sent before the fault — a bridge whose input stopped updating.
    FreezeState = 1,
    /// Missing frames: the streams in `target` (stream bits; 0 = both) are not published at all;
    /// with neither published, `robot_state_event` is not notified either (in lock-step such a
    /// period runs no executor cycle). The seq keeps counting periods, so it jumps afterwards.
    DropState = 2,
    /// A non-finite JointState value: `target` = field ([`sim_fault_target::POSITION`],
    /// `VELOCITY`, `EFFORT`), `index` = joint 0..26 in the 26-vector (or `ALL`); `value` must be
    /// NaN or ±inf.
    NonFiniteJointState = 3,
    /// A non-finite HandSense actuator force: `target` = hand (0 left, 1 right, or `ALL`),
    /// `index` = actuator 0..6 in hardware order (or `ALL`); `value` must be NaN or ±inf.
    NonFiniteHandForce = 4,
    /// A force spike: the actuator force of `target` = hand, `index` = actuator reads `value` N
    /// (finite; above [`crate::HAND_FORCE_RANGE_N`] the executor rejects it as out of range).
    ForceSpike = 5,
    /// A dead tactile pad: every taxel of pad `index` (0..17 in [`crate::PADS`] order, or `ALL`
    /// pads) of hand `target` (0, 1 or `ALL`) reads 0. Forces are unaffected.
    DeadTactilePad = 6,
    /// A stuck finger: the servo target of actuator `index` of hand `target` is frozen where
    /// its set-point is, so the digit does not move; commands for it are ignored until the
    /// fault ends. JointState reports where it really is.
    StuckFinger = 7,
    /// The object slips: the friction of every object collider becomes `value` (finite, ≥ 0),
    /// combined with the other surface's by taking the smaller of the two.
    ObjectSlip = 8,
}

impl SimFaultKind {
    /// Every kind, in wire order.
    pub const ALL: [SimFaultKind; 9] = [
        SimFaultKind::Clear,
        SimFaultKind::FreezeState,
        SimFaultKind::DropState,
        SimFaultKind::NonFiniteJointState,
        SimFaultKind::NonFiniteHandForce,
        SimFaultKind::ForceSpike,
        SimFaultKind::DeadTactilePad,
        SimFaultKind::StuckFinger,
        SimFaultKind::ObjectSlip,
    ];

    /// Decode the wire value.
    pub fn from_u32(value: u32) -> Option<Self> {
        Self::ALL.get(value as usize).copied()
    }

    /// Name for logs and reports.
    pub const fn name(self) -> &'static str {
        match self {
            SimFaultKind::Clear => "Clear",
            SimFaultKind::FreezeState => "FreezeState",
            SimFaultKind::DropState => "DropState",
            SimFaultKind::NonFiniteJointState => "NonFiniteJointState",
            SimFaultKind::NonFiniteHandForce => "NonFiniteHandForce",
            SimFaultKind::ForceSpike => "ForceSpike",
            SimFaultKind::DeadTactilePad => "DeadTactilePad",
            SimFaultKind::StuckFinger => "StuckFinger",
            SimFaultKind::ObjectSlip => "ObjectSlip",
        }
    }
}

/// Values of [`SimFault::target`] and [`SimFault::index`].
pub mod sim_fault_target {
    /// Every hand, joint, actuator or pad.
    pub const ALL: u32 = u32::MAX;
    /// Stream bit: `JointState`.
    pub const JOINT_STATE: u32 = 1;
    /// Stream bit: `HandSense`.
    pub const HAND_SENSE: u32 = 2;
    /// Both robot-state streams (what 0 means for the stream kinds).
    pub const BOTH_STREAMS: u32 = JOINT_STATE | HAND_SENSE;
    /// JointState field: `position_rad`.
    pub const POSITION: u32 = 0;
    /// JointState field: `velocity_rad_s`.
    pub const VELOCITY: u32 = 1;
    /// JointState field: `effort_nm`.
    pub const EFFORT: u32 = 2;
}

/// Most faults the simulator keeps active at once.
pub const SIM_FAULT_SLOTS: usize = 8;

/// A fault for the simulator to inject (tests and drills only; the hardware bridges never
/// subscribe to it). See [`SimFaultKind`] for what `target`, `index` and `value` mean.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct SimFault {
    /// Header.
    pub header: Header,
    /// A [`SimFaultKind`] as u32.
    pub kind: u32,
    /// Hand, JointState field or stream bit set, by kind.
    pub target: u32,
    /// Joint, actuator or pad, by kind.
    pub index: u32,
    /// Keeps the layout explicit; always 0.
    pub reserved: u32,
    /// Injected value (NaN/±inf, N, friction coefficient), by kind.
    pub value: f64,
    /// Periods (20 ms each) the fault lasts from the period it is applied in; 0 = until cleared.
    pub duration_periods: u64,
}

impl SimFault {
    /// A fault of `kind` (header seq 0: set it before sending, or use [`SimFault::with_seq`]).
    pub const fn new(
        kind: SimFaultKind,
        target: u32,
        index: u32,
        value: f64,
        duration_periods: u64,
    ) -> Self {
        SimFault {
            header: Header {
                seq: 0,
                stamp_ns: 0,
                source: 0,
                reserved: 0,
            },
            kind: kind as u32,
            target,
            index,
            reserved: 0,
            value,
            duration_periods,
        }
    }

    /// Clear every active fault.
    pub const fn clear() -> Self {
        SimFault::new(SimFaultKind::Clear, 0, 0, 0.0, 0)
    }

    /// This fault with a header stamped now.
    pub fn with_seq(mut self, seq: u64, source: u32) -> Self {
        self.header = Header::now(seq, source);
        self
    }

    /// The decoded kind (None for an unknown wire value).
    pub fn kind(&self) -> Option<SimFaultKind> {
        SimFaultKind::from_u32(self.kind)
    }
}

// SAFETY: #[repr(C)], made only of integers and floats.
unsafe impl Zeroable for SimFault {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_fault_kinds_round_trip_and_the_layout_is_packed() {
        for kind in SimFaultKind::ALL {
            assert_eq!(SimFaultKind::from_u32(kind as u32), Some(kind));
        }
        assert_eq!(SimFaultKind::from_u32(9), None);
        assert_eq!(core::mem::size_of::<SimFault>(), 56);
        let fault = SimFault::new(SimFaultKind::ForceSpike, 0, 3, 30.0, 5).with_seq(7, 6);
        assert_eq!(fault.kind(), Some(SimFaultKind::ForceSpike));
        assert_eq!(fault.header.seq, 7);
        assert_eq!(SimFault::zeroed().kind(), Some(SimFaultKind::Clear));
    }
}
