//! Taking in the robot's state: freshness by seq and the validation every receiver applies
//! (`shm_schema::validate`), then the values the stages read.

use shm_schema::{
    check_newer, max_taxel_on, validate_hand_sense, validate_joint_state, Digit, ExecutorState,
    HandSense, JointState, Reason, ReasonCode, Side, ValidationError,
};

use super::load::palm_contact_raw;
use super::machine::Executor;

/// Digits closed in the finger stage, by actuator index (thumb rotation stays put).
pub(super) const CLOSING_DIGITS: [Digit; 5] = [
    Digit::Little,
    Digit::Ring,
    Digit::Middle,
    Digit::Index,
    Digit::Thumb,
];

/// Tracks one robot-side stream: which seq was seen, which accepted, how many cycles without
/// a new accepted message.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct StreamFreshness {
    seen_seq: u64,
    pub(super) accepted_seq: u64,
    pub(super) cycles_without_new: u32,
    pub(super) ever_accepted: bool,
}

/// What happened to the newest message of a stream this cycle.
enum Arrival {
    /// Nothing new.
    Nothing,
    /// A new message to validate.
    New,
    /// The seq went backwards (the robot side restarted, or a replayed message).
    Regressed(ValidationError),
}

impl StreamFreshness {
    fn arrival(&mut self, seq: u64) -> Arrival {
        if seq == self.seen_seq {
            return Arrival::Nothing;
        }
        self.seen_seq = seq;
        match check_newer(seq, self.accepted_seq) {
            Ok(()) => Arrival::New,
            Err(error) => Arrival::Regressed(error),
        }
    }

    fn accept(&mut self, seq: u64) {
        self.accepted_seq = seq;
        self.cycles_without_new = 0;
        self.ever_accepted = true;
    }

    pub(super) fn end_cycle(&mut self, accepted_this_cycle: bool) {
        if !accepted_this_cycle && self.ever_accepted {
            self.cycles_without_new = self.cycles_without_new.saturating_add(1);
        }
    }

    /// Forget the seq history: the next message is accepted whatever its seq.
    fn restart(&mut self) {
        self.accepted_seq = 0;
    }
}

impl Executor {
    fn reject_robot(&mut self, error: ValidationError) {
        self.rejected_robot_messages += 1;
        self.last_rejection = error.to_reason(self.cycle).in_stage(self.state);
    }

    /// Whether a message with `seq` on `stream` is new and may be validated. A seq that went
    /// backwards is rejected, except while in Fault or before the first message: then the robot
    /// side restarted and its new numbering is followed.
    fn admit(&mut self, joint_stream: bool, seq: u64) -> bool {
        let restartable = self.state == ExecutorState::Fault;
        let stream = if joint_stream {
            &mut self.joint_stream
        } else {
            &mut self.sense_stream
        };
        match stream.arrival(seq) {
            Arrival::Nothing => false,
            Arrival::New => true,
            Arrival::Regressed(error) => {
                if restartable || !stream.ever_accepted {
                    stream.restart();
                    true
                } else {
                    self.reject_robot(error);
                    false
                }
            }
        }
    }

    /// Validate and take a new joint state. Returns whether one was accepted.
    pub(super) fn ingest_joint_state(&mut self, joint_state: Option<&JointState>) -> bool {
        let Some(message) = joint_state else {
            return false;
        };
        let seq = message.header.seq;
        if !self.admit(true, seq) {
            return false;
        }
        let out_of_limits =
            match validate_joint_state(message, self.config.measured_limit_tolerance_rad) {
                Ok(()) => None,
                // Corrupt data: dropped and counted; two in a row read as a stale robot.
                Err(error @ ValidationError::NonFinite { .. }) => {
                    self.reject_robot(error);
                    return false;
                }
                // A finite reading past a joint's range: the robot really is there (or a joint is
                // miscalibrated). The state is taken — it is fresh — and the executor faults.
                Err(error) => Some(error),
            };
        self.joint_stream.accept(seq);
        self.measured_rad = message.position_rad;
        self.measured_effort_nm = message.effort_nm;
        if let Some(error) = out_of_limits {
            if self.state != ExecutorState::Fault {
                let reason = error.to_reason(self.cycle);
                self.enter_fault(Reason {
                    code: ReasonCode::MeasuredOutOfLimits as u32,
                    ..reason
                });
            }
        }
        true
    }

    /// Validate and take new hand sensing. Returns whether one was accepted.
    pub(super) fn ingest_hand_sense(&mut self, hand_sense: Option<&HandSense>) -> bool {
        let Some(message) = hand_sense else {
            return false;
        };
        let seq = message.header.seq;
        if !self.admit(false, seq) {
            return false;
        }
        if let Err(error) = validate_hand_sense(message) {
            self.reject_robot(error);
            return false;
        }
        self.sense_stream.accept(seq);
        self.finger_force_n = message.force_n;
        for side in Side::BOTH {
            let hand = side.index();
            for (slot, digit) in CLOSING_DIGITS.iter().enumerate() {
                self.digit_max_taxel[hand][slot] = max_taxel_on(&message.tactile[hand], *digit);
            }
            self.palm_contact_raw[hand] = palm_contact_raw(&message.tactile[hand]);
        }
        true
    }
}
