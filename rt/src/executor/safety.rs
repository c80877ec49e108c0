//! The safety envelope every outgoing command passes through, whatever the state machine
//! asked for: inside the joint limits, and within a per-cycle step of the previous command.

use shm_schema::{JointLimit, DOF};

/// Joint limits and per-cycle step bounds of the 26 joints.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SafetyEnvelope {
    lower_rad: [f64; DOF],
    upper_rad: [f64; DOF],
    max_step_rad: [f64; DOF],
}

impl SafetyEnvelope {
    /// Envelope from the joint limits; each joint may move `step_fraction` of its velocity limit
    /// times `period_s` per cycle.
    pub fn new(limits: &[JointLimit; DOF], period_s: f64, step_fraction: f64) -> Self {
        let mut envelope = SafetyEnvelope {
            lower_rad: [0.0; DOF],
            upper_rad: [0.0; DOF],
            max_step_rad: [0.0; DOF],
        };
        for (index, limit) in limits.iter().enumerate() {
            envelope.lower_rad[index] = limit.lower_rad;
            envelope.upper_rad[index] = limit.upper_rad;
            envelope.max_step_rad[index] = limit.velocity_rad_s * period_s * step_fraction;
        }
        envelope
    }

    /// Largest change of each joint in one cycle, rad.
    pub fn max_step_rad(&self) -> &[f64; DOF] {
        &self.max_step_rad
    }

    /// Lower limits, rad.
    pub fn lower_rad(&self) -> &[f64; DOF] {
        &self.lower_rad
    }

    /// Upper limits, rad.
    pub fn upper_rad(&self) -> &[f64; DOF] {
        &self.upper_rad
    }

    /// The first command: the measured position pulled inside the limits (there is no previous
    /// command to bound the step against). Non-finite values go to the middle of the range;
    /// the caller only gets here with a validated state, so that never happens in practice.
    pub fn initial(&self, measured_rad: &[f64; DOF]) -> [f64; DOF] {
        let mut command = [0.0; DOF];
        for index in 0..DOF {
            let value = measured_rad[index];
            command[index] = if value.is_finite() {
                value.clamp(self.lower_rad[index], self.upper_rad[index])
            } else {
                0.5 * (self.lower_rad[index] + self.upper_rad[index])
            };
        }
        command
    }

    /// The command to send given the previous one (assumed inside the limits) and what the
    /// state machine wants: NaN keeps the previous value, the rest is clamped to the limits and
    /// then moved at most one step from the previous command.
    pub fn apply(&self, previous_rad: &[f64; DOF], desired_rad: &[f64; DOF]) -> [f64; DOF] {
        let mut command = *previous_rad;
        for index in 0..DOF {
            let desired = desired_rad[index];
            if !desired.is_finite() {
                continue;
            }
            let target = desired.clamp(self.lower_rad[index], self.upper_rad[index]);
            let step = (target - previous_rad[index])
                .clamp(-self.max_step_rad[index], self.max_step_rad[index]);
            command[index] =
                (previous_rad[index] + step).clamp(self.lower_rad[index], self.upper_rad[index]);
        }
        command
    }

    /// Whether `command` is inside the limits and within one step of `previous`.
    pub fn admits(&self, previous_rad: &[f64; DOF], command_rad: &[f64; DOF]) -> bool {
        (0..DOF).all(|index| {
            let value = command_rad[index];
            value.is_finite()
                && value >= self.lower_rad[index]
                && value <= self.upper_rad[index]
                && (value - previous_rad[index]).abs() <= self.max_step_rad[index] * (1.0 + 1e-9)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use shm_schema::JOINT_LIMITS;

    fn envelope() -> SafetyEnvelope {
        SafetyEnvelope::new(&JOINT_LIMITS, 0.02, 0.5)
    }

    fn any_value() -> impl Strategy<Value = f64> {
        prop_oneof![
            8 => -10.0f64..10.0,
            1 => Just(f64::NAN),
            1 => Just(f64::INFINITY),
            1 => Just(f64::NEG_INFINITY),
            1 => Just(1e300),
        ]
    }

    proptest! {
        #[test]
        fn every_command_is_inside_limits_and_step_bound(
            start in proptest::collection::vec(-4.0f64..4.0, DOF),
            goals in proptest::collection::vec(proptest::collection::vec(any_value(), DOF), 1..40),
        ) {
            let envelope = envelope();
            let mut measured = [0.0; DOF];
            measured.copy_from_slice(&start);
            let mut previous = envelope.initial(&measured);
            for (index, value) in previous.iter().enumerate() {
                prop_assert!(*value >= JOINT_LIMITS[index].lower_rad && *value <= JOINT_LIMITS[index].upper_rad);
            }
            for goal in goals {
                let mut desired = [0.0; DOF];
                desired.copy_from_slice(&goal);
                let command = envelope.apply(&previous, &desired);
                prop_assert!(envelope.admits(&previous, &command), "{command:?} from {previous:?}");
                previous = command;
            }
        }
    }

    #[test]
    fn a_far_goal_is_approached_one_step_at_a_time() {
        let envelope = envelope();
        let previous = [0.0; DOF];
        let mut desired = [0.0; DOF];
        desired[0] = -3.0;
        let command = envelope.apply(&previous, &desired);
        assert!((command[0] + 0.09).abs() < 1e-12, "9 rad/s × 20 ms × 0.5");
        desired[0] = f64::NAN;
        assert_eq!(envelope.apply(&command, &desired)[0], command[0]);
    }
}
