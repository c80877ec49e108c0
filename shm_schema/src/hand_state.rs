//! What the hand bridge reads from each RH56DFTP beyond [`crate::HandSense`]: the measured
//! finger angles, the actuators' error, status and temperature bytes, and how old each hand's
//! reading is. One message for both hands, 50 Hz, from `bdg-hand-bridge`; the recorder and an
//! operator read it, and the arm bridge takes the hands' joints from it for `JointState`.

use iceoryx2::prelude::ZeroCopySend;

use crate::layout::HAND_DOF;
use crate::messages::{Header, Zeroable};

/// Why a hand's link is not answering (the [`HandReading::failure`] wire value).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandLinkFailure {
    /// The link answers.
    None = 0,
    /// The TCP connection could not be made (refused, unreachable, or the connect timed out).
    Connect = 1,
    /// A request got no answer within the request timeout.
    Timeout = 2,
    /// The hand answered a request with a Modbus exception.
    Exception = 3,
    /// The peer closed the connection, or another transport error.
    Closed = 4,
    /// An answer was malformed or a value outside the register's range.
    BadReply = 5,
}

impl HandLinkFailure {
    /// Every failure, in wire order.
    pub const ALL: [HandLinkFailure; 6] = [
        HandLinkFailure::None,
        HandLinkFailure::Connect,
        HandLinkFailure::Timeout,
        HandLinkFailure::Exception,
        HandLinkFailure::Closed,
        HandLinkFailure::BadReply,
    ];

    /// Decode the wire value.
    pub fn from_u32(value: u32) -> Option<Self> {
        Self::ALL.get(value as usize).copied()
    }

    /// What it means, for people.
    pub const fn describe(self) -> &'static str {
        match self {
            HandLinkFailure::None => "answering",
            HandLinkFailure::Connect => "cannot connect",
            HandLinkFailure::Timeout => "a request timed out",
            HandLinkFailure::Exception => "the hand answered with a Modbus exception",
            HandLinkFailure::Closed => "the connection was closed",
            HandLinkFailure::BadReply => "a reply was malformed or out of range",
        }
    }
}

/// One hand's latest complete reading.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct HandReading {
    /// CLOCK_MONOTONIC time the reading completed, ns; 0 = never read.
    pub stamp_ns: u64,
    /// Age of the reading when this message was published, ns.
    pub age_ns: u64,
    /// Measured actuator angles (ANGLE_ACT through the hand map), rad, hardware order.
    pub position_rad: [f64; HAND_DOF],
    /// ANGLE_ACT as read, 0..1000 (1000 = open).
    pub angle_raw: [u16; HAND_DOF],
    /// Keeps the layout explicit; always 0.
    pub reserved: u32,
    /// ERROR per actuator: bit 0 locked rotor, 1 over-temperature, 2 over-current, 3 motor
    /// fault, 4 communication fault.
    pub error_bits: [u8; HAND_DOF],
    /// STATUS per actuator: 0 releasing, 1 grasping, 2 position reached, 3 force reached,
    /// 5 current protection, 6 stall stop, 7 actuator fault, 255 error.
    pub status: [u8; HAND_DOF],
    /// TEMP per actuator, °C.
    pub temperature_c: [u8; HAND_DOF],
    /// 1 while the TCP connection is up.
    pub connected: u8,
    /// 1 when the reading is older than the bridge's staleness limit.
    pub stale: u8,
    /// A [`HandLinkFailure`] as u32: the last failure (None while answering).
    pub failure: u32,
    /// Failures since the bridge started.
    pub failures: u32,
    /// Successful connects since the bridge started.
    pub connects: u32,
}

/// Both hands' readings (`[left, right]`), from the hand bridge.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct HandState {
    /// Header; `stamp_ns` is the publication time (each hand's reading has its own stamp).
    pub header: Header,
    /// Per hand, `[left, right]`.
    pub hands: [HandReading; 2],
    /// 1 while the bridge holds the hands where they are (no new targets written).
    pub holding: u32,
    /// Keeps the layout explicit; always 0.
    pub reserved: u32,
}

// SAFETY: #[repr(C)], made only of integers, floats and arrays of them.
unsafe impl Zeroable for HandReading {}
// SAFETY: as above.
unsafe impl Zeroable for HandState {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failures_round_trip_through_u32() {
        for (index, failure) in HandLinkFailure::ALL.iter().enumerate() {
            assert_eq!(HandLinkFailure::from_u32(index as u32), Some(*failure));
        }
        assert_eq!(HandLinkFailure::from_u32(6), None);
    }

    #[test]
    fn reading_has_no_hidden_padding() {
        assert_eq!(core::mem::size_of::<HandReading>(), 112);
    }
}
