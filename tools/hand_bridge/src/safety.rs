//! When the bridge may pass the executor's targets to the hands, and when it holds them where
//! they are. Pure: one call per bridge period, no I/O, so every rule is unit-tested here and
//! the binary only carries out the decision.
//!
//! - Nothing is written before the first valid command.
//! - A valid `Position` command from an executor that is not in Fault drives the hands.
//! - Hold (write the measured angles back once, then nothing new) on: `command_timeout_periods`
//!   periods without a new valid command; a command in `Hold` mode or an executor status in
//!   Fault; stopping (SIGTERM/SIGINT). A hold is left only by a new `Position` command from an
//!   executor that is not in Fault; stopping is never left.

use shm_schema::{
    validate_joint_command, CommandMode, JointCommand, Side, ValidationError, HAND_DOF,
};

/// Why the hands are held.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HoldReason {
    /// No new valid command for this many periods.
    CommandsLost {
        /// Periods without a command.
        periods: u32,
        /// The limit.
        limit: u32,
    },
    /// The executor is in Fault (its status, or a command in Hold mode).
    ExecutorFault,
    /// The bridge is stopping.
    Stopping,
}

impl std::fmt::Display for HoldReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            HoldReason::CommandsLost { periods, limit } => write!(
                f,
                "no new executor command for {periods} periods (limit {limit} periods)"
            ),
            HoldReason::ExecutorFault => write!(f, "the executor is in Fault"),
            HoldReason::Stopping => write!(f, "the bridge is stopping"),
        }
    }
}

/// What to do this period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decision {
    /// No command yet: write nothing.
    Wait,
    /// Drive each hand (`[left, right]`) to these targets, rad.
    Drive([[f64; HAND_DOF]; 2]),
    /// Hold the hands where they are.
    Hold(HoldReason),
}

/// The state of the rules above.
#[derive(Debug, Clone)]
pub struct CommandGate {
    limit_periods: u32,
    last_seq: u64,
    periods_without: u32,
    ever: bool,
    hold: Option<HoldReason>,
    targets: [[f64; HAND_DOF]; 2],
    rejected: u64,
    last_rejection: Option<ValidationError>,
}

impl CommandGate {
    /// Hold after `limit_periods` periods without a new valid command.
    pub fn new(limit_periods: u32) -> Self {
        CommandGate {
            limit_periods,
            last_seq: 0,
            periods_without: 0,
            ever: false,
            hold: None,
            targets: [[0.0; HAND_DOF]; 2],
            rejected: 0,
            last_rejection: None,
        }
    }

    /// Commands dropped by validation, and why the last one was.
    pub fn rejected(&self) -> (u64, Option<ValidationError>) {
        (self.rejected, self.last_rejection)
    }

    /// One period: `command` is the newest JointCommand seen (None when none was ever seen;
    /// the same seq again counts as no new command), `executor_fault` whether the executor's
    /// newest status says Fault, `stopping` whether SIGTERM/SIGINT arrived.
    pub fn step(
        &mut self,
        command: Option<&JointCommand>,
        executor_fault: bool,
        stopping: bool,
    ) -> Decision {
        let mut fresh = None;
        if let Some(command) = command.filter(|c| c.header.seq != self.last_seq) {
            self.last_seq = command.header.seq;
            match validate_joint_command(command) {
                Ok(mode) => fresh = Some((mode, command)),
                Err(error) => {
                    self.rejected += 1;
                    self.last_rejection = Some(error);
                }
            }
        }
        if fresh.is_some() {
            self.periods_without = 0;
        } else {
            self.periods_without = self.periods_without.saturating_add(1);
        }
        if stopping {
            self.hold = Some(HoldReason::Stopping);
        }
        if self.hold == Some(HoldReason::Stopping) {
            return Decision::Hold(HoldReason::Stopping);
        }
        let faulted = executor_fault || matches!(fresh, Some((CommandMode::Hold, _)));
        if faulted {
            self.hold = Some(HoldReason::ExecutorFault);
        } else if let Some((CommandMode::Position, command)) = fresh {
            self.ever = true;
            self.hold = None;
            for side in Side::BOTH {
                self.targets[side.index()].copy_from_slice(&command.position_rad[side.hand()]);
            }
        } else if self.ever && self.hold.is_none() && self.periods_without >= self.limit_periods {
            self.hold = Some(HoldReason::CommandsLost {
                periods: self.periods_without,
                limit: self.limit_periods,
            });
        }
        match self.hold {
            Some(reason) => Decision::Hold(reason),
            None if self.ever => Decision::Drive(self.targets),
            None => Decision::Wait,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_schema::{Header, Zeroable, JOINT_LIMITS};

    fn command(seq: u64, mode: CommandMode, finger_rad: f64) -> JointCommand {
        let mut command = JointCommand::zeroed();
        command.header = Header::now(seq, shm_schema::source::EXECUTOR);
        command.mode = mode as u32;
        for (q, limit) in command.position_rad.iter_mut().zip(JOINT_LIMITS.iter()) {
            *q = (0.0f64).clamp(limit.lower_rad, limit.upper_rad);
        }
        command.position_rad[shm_schema::LEFT_HAND.start] = finger_rad;
        command
    }

    #[test]
    fn nothing_is_written_before_the_first_command() {
        let mut gate = CommandGate::new(2);
        for _ in 0..5 {
            assert_eq!(gate.step(None, false, false), Decision::Wait);
        }
    }

    #[test]
    fn commands_lost_for_two_periods_hold_and_a_new_one_drives_again() {
        let mut gate = CommandGate::new(2);
        let first = command(1, CommandMode::Position, 0.5);
        let Decision::Drive(targets) = gate.step(Some(&first), false, false) else {
            panic!("a position command drives");
        };
        assert_eq!(targets[0][0], 0.5);
        // The same seq is no new command: one period is tolerated, the second holds.
        assert!(matches!(
            gate.step(Some(&first), false, false),
            Decision::Drive(_)
        ));
        assert_eq!(
            gate.step(Some(&first), false, false),
            Decision::Hold(HoldReason::CommandsLost {
                periods: 2,
                limit: 2
            })
        );
        let second = command(2, CommandMode::Position, 0.6);
        assert!(
            matches!(gate.step(Some(&second), false, false), Decision::Drive(t) if t[0][0] == 0.6)
        );
    }

    #[test]
    fn a_fault_holds_until_a_position_command_from_a_rearmed_executor() {
        let mut gate = CommandGate::new(2);
        gate.step(Some(&command(1, CommandMode::Position, 0.5)), false, false);
        let hold = command(2, CommandMode::Hold, 0.5);
        assert_eq!(
            gate.step(Some(&hold), false, false),
            Decision::Hold(HoldReason::ExecutorFault)
        );
        // Still in Fault by its status: a position command does not release the hold.
        let position = command(3, CommandMode::Position, 0.7);
        assert_eq!(
            gate.step(Some(&position), true, false),
            Decision::Hold(HoldReason::ExecutorFault)
        );
        let rearmed = command(4, CommandMode::Position, 0.7);
        assert!(matches!(
            gate.step(Some(&rearmed), false, false),
            Decision::Drive(_)
        ));
    }

    #[test]
    fn stopping_holds_for_good_and_an_invalid_command_counts_as_none() {
        let mut gate = CommandGate::new(2);
        gate.step(Some(&command(1, CommandMode::Position, 0.5)), false, false);
        let mut bad = command(2, CommandMode::Position, 0.5);
        bad.position_rad[shm_schema::LEFT_HAND.start] = f64::NAN;
        assert!(
            matches!(gate.step(Some(&bad), false, false), Decision::Drive(t) if t[0][0] == 0.5)
        );
        assert_eq!(gate.rejected().0, 1);
        assert_eq!(
            gate.step(Some(&command(3, CommandMode::Position, 0.5)), false, true),
            Decision::Hold(HoldReason::Stopping)
        );
        assert_eq!(
            gate.step(Some(&command(4, CommandMode::Position, 0.5)), false, false),
            Decision::Hold(HoldReason::Stopping)
        );
    }
}
