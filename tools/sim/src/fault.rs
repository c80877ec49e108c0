//! Fault injection: what a [`SimFault`] does to the simulator's outputs and to its world.
//!
//! [`FaultInjector`] keeps up to [`SIM_FAULT_SLOTS`] active faults. The `bdg-sim` loop calls, once
//! per 20 ms period: [`FaultInjector::inject`] for every `SimFault` that arrived,
//! [`FaultInjector::begin_period`] before stepping (stuck fingers, object friction),
//! [`FaultInjector::publishes`] / [`FaultInjector::edit_joint_state`] /
//! [`FaultInjector::edit_hand_sense`] while publishing (missing, frozen and corrupted messages),
//! and [`FaultInjector::end_period`] after it (durations count down). So a fault with
//! `duration_periods = n` shapes exactly the next `n` periods, and a `Clear` ends everything at
//! the next period. `ObjectTruth` and the camera are never affected: they are the evaluation's
//! ground truth and a separate sensor.

use shm_schema::{
    sim_fault_target as target, HandSense, JointState, SimFault, SimFaultKind, DOF, HAND_DOF,
    LEFT_HAND, PADS, PADS_PER_HAND, SIM_FAULT_SLOTS,
};

use crate::SimWorld;

/// Why a [`SimFault`] was refused (nothing of it is applied).
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FaultError {
    /// The kind is not a [`SimFaultKind`].
    #[error("unknown fault kind {0}")]
    UnknownKind(u32),
    /// `target` is out of range for the kind.
    #[error("{kind}: target {value} is invalid (expected {expected})")]
    BadTarget {
        /// The kind's name.
        kind: &'static str,
        /// The target given.
        value: u32,
        /// What it may be.
        expected: &'static str,
    },
    /// `index` is out of range for the kind.
    #[error("{kind}: index {value} is invalid (expected {expected})")]
    BadIndex {
        /// The kind's name.
        kind: &'static str,
        /// The index given.
        value: u32,
        /// What it may be.
        expected: &'static str,
    },
    /// `value` is not what the kind needs.
    #[error("{kind}: value {value} is invalid (expected {expected})")]
    BadValue {
        /// The kind's name.
        kind: &'static str,
        /// The value given.
        value: f64,
        /// What it may be.
        expected: &'static str,
    },
    /// Every slot holds an active fault.
    #[error("{SIM_FAULT_SLOTS} faults are already active: send Clear first")]
    NoFreeSlot,
}

/// One active fault.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Active {
    kind: SimFaultKind,
    fault: SimFault,
    /// Periods left; 0 = until cleared.
    remaining: u64,
}

/// The active faults and what they need to remember (the last messages, for a freeze).
#[derive(Clone, Debug)]
pub struct FaultInjector {
    active: [Option<Active>; SIM_FAULT_SLOTS],
    last_joint_state: Option<JointState>,
    last_hand_sense: Box<HandSense>,
    has_last_hand_sense: bool,
    injected: u64,
    rejected: u64,
}

impl Default for FaultInjector {
    fn default() -> Self {
        Self::new()
    }
}

/// `selector` (an index or [`target::ALL`]) selects `i`.
fn selects(selector: u32, i: usize) -> bool {
    selector == target::ALL || selector as usize == i
}

/// The stream bit set of a Freeze/Drop fault (0 = both streams).
fn streams(fault: &SimFault) -> u32 {
    if fault.target == 0 {
        target::BOTH_STREAMS
    } else {
        fault.target
    }
}

fn check_selector(
    kind: SimFaultKind,
    value: u32,
    count: usize,
    expected: &'static str,
    is_target: bool,
) -> Result<(), FaultError> {
    if value == target::ALL || (value as usize) < count {
        return Ok(());
    }
    let kind = kind.name();
    Err(if is_target {
        FaultError::BadTarget {
            kind,
            value,
            expected,
        }
    } else {
        FaultError::BadIndex {
            kind,
            value,
            expected,
        }
    })
}

impl FaultInjector {
    /// No fault active.
    pub fn new() -> Self {
        FaultInjector {
            active: [None; SIM_FAULT_SLOTS],
            last_joint_state: None,
            last_hand_sense: Box::new(shm_schema::Zeroable::zeroed()),
            has_last_hand_sense: false,
            injected: 0,
            rejected: 0,
        }
    }

    /// Check a fault's fields against its kind (see [`SimFaultKind`]).
    pub fn validate(fault: &SimFault) -> Result<SimFaultKind, FaultError> {
        let kind = fault.kind().ok_or(FaultError::UnknownKind(fault.kind))?;
        let value_error = |expected| FaultError::BadValue {
            kind: kind.name(),
            value: fault.value,
            expected,
        };
        match kind {
            SimFaultKind::Clear => {}
            SimFaultKind::FreezeState | SimFaultKind::DropState => {
                if fault.target & !target::BOTH_STREAMS != 0 {
                    return Err(FaultError::BadTarget {
                        kind: kind.name(),
                        value: fault.target,
                        expected: "a stream bit set: 1 JointState, 2 HandSense, 0 or 3 both",
                    });
                }
            }
            SimFaultKind::NonFiniteJointState => {
                if fault.target > target::EFFORT {
                    return Err(FaultError::BadTarget {
                        kind: kind.name(),
                        value: fault.target,
                        expected: "a field: 0 position, 1 velocity, 2 effort",
                    });
                }
                check_selector(kind, fault.index, DOF, "a joint 0..26 or ALL", false)?;
                if fault.value.is_finite() {
                    return Err(value_error("NaN or ±inf"));
                }
            }
            SimFaultKind::NonFiniteHandForce | SimFaultKind::ForceSpike => {
                check_selector(kind, fault.target, 2, "a hand 0, 1 or ALL", true)?;
                check_selector(
                    kind,
                    fault.index,
                    HAND_DOF,
                    "an actuator 0..6 or ALL",
                    false,
                )?;
                let non_finite = kind == SimFaultKind::NonFiniteHandForce;
                if fault.value.is_finite() == non_finite {
                    return Err(value_error(if non_finite {
                        "NaN or ±inf"
                    } else {
                        "a finite force, N"
                    }));
                }
            }
            SimFaultKind::DeadTactilePad => {
                check_selector(kind, fault.target, 2, "a hand 0, 1 or ALL", true)?;
                check_selector(
                    kind,
                    fault.index,
                    PADS_PER_HAND,
                    "a pad 0..17 or ALL",
                    false,
                )?;
            }
            SimFaultKind::StuckFinger => {
                check_selector(kind, fault.target, 2, "a hand 0, 1 or ALL", true)?;
                check_selector(
                    kind,
                    fault.index,
                    HAND_DOF,
                    "an actuator 0..6 or ALL",
                    false,
                )?;
            }
            SimFaultKind::ObjectSlip => {
                if !(fault.value.is_finite() && fault.value >= 0.0) {
                    return Err(value_error("a finite friction coefficient >= 0"));
                }
            }
        }
        Ok(kind)
    }

    /// Take a fault: `Clear` ends every active fault, any other kind takes a free slot (from the
    /// next [`FaultInjector::begin_period`] on). A refused fault changes nothing.
    pub fn inject(&mut self, fault: &SimFault) -> Result<SimFaultKind, FaultError> {
        let result = Self::validate(fault).and_then(|kind| {
            if kind == SimFaultKind::Clear {
                self.active = [None; SIM_FAULT_SLOTS];
                return Ok(kind);
            }
            let slot = self
                .active
                .iter_mut()
                .find(|slot| slot.is_none())
                .ok_or(FaultError::NoFreeSlot)?;
            *slot = Some(Active {
                kind,
                fault: *fault,
                remaining: fault.duration_periods,
            });
            Ok(kind)
        });
        match result {
            Ok(_) => self.injected += 1,
            Err(_) => self.rejected += 1,
        }
        result
    }

    /// Faults taken so far (Clear included).
    pub fn injected(&self) -> u64 {
        self.injected
    }

    /// Faults refused so far.
    pub fn rejected(&self) -> u64 {
        self.rejected
    }

    /// The active faults.
    pub fn active(&self) -> impl Iterator<Item = &SimFault> + '_ {
        self.active.iter().flatten().map(|active| &active.fault)
    }

    fn active_of(&self, kind: SimFaultKind) -> impl Iterator<Item = &SimFault> + '_ {
        self.active
            .iter()
            .flatten()
            .filter(move |active| active.kind == kind)
            .map(|active| &active.fault)
    }

    /// Start of a period: stuck fingers and the object's friction follow the active faults
    /// (a finger whose fault ended is released; the friction of the newest slip wins).
    pub fn begin_period(&self, world: &mut SimWorld) {
        let mut stuck = [false; DOF];
        for fault in self.active_of(SimFaultKind::StuckFinger) {
            for hand in 0..2 {
                for actuator in 0..HAND_DOF {
                    if selects(fault.target, hand) && selects(fault.index, actuator) {
                        stuck[LEFT_HAND.start + hand * HAND_DOF + actuator] = true;
                    }
                }
            }
        }
        for (index, stuck) in stuck.into_iter().enumerate() {
            world.set_stuck(index, stuck);
        }
        let friction = self
            .active_of(SimFaultKind::ObjectSlip)
            .last()
            .map(|fault| fault.value);
        world.set_object_friction(friction);
    }

    /// Whether the stream `stream_bit` ([`target::JOINT_STATE`] or [`target::HAND_SENSE`]) is
    /// published this period (false while a DropState covers it).
    pub fn publishes(&self, stream_bit: u32) -> bool {
        !self
            .active_of(SimFaultKind::DropState)
            .any(|fault| streams(fault) & stream_bit != 0)
    }

    fn frozen(&self, stream_bit: u32) -> bool {
        self.active_of(SimFaultKind::FreezeState)
            .any(|fault| streams(fault) & stream_bit != 0)
    }

    /// Shape the JointState about to be published (header already set): a freeze replaces it
    /// with the last one sent, non-finite values are written in. Remembers what goes out.
    pub fn edit_joint_state(&mut self, state: &mut JointState) {
        if self.frozen(target::JOINT_STATE) {
            if let Some(last) = &self.last_joint_state {
                *state = *last;
                return;
            }
        }
        for fault in self.active_of(SimFaultKind::NonFiniteJointState) {
            let field = match fault.target {
                target::POSITION => &mut state.position_rad,
                target::VELOCITY => &mut state.velocity_rad_s,
                _ => &mut state.effort_nm,
            };
            for (joint, value) in field.iter_mut().enumerate() {
                if selects(fault.index, joint) {
                    *value = fault.value;
                }
            }
        }
        self.last_joint_state = Some(*state);
    }

    /// Shape the HandSense about to be published (header already set): a freeze replaces it
    /// with the last one sent; non-finite forces and spikes are written in, dead pads zeroed.
    /// Remembers what goes out.
    pub fn edit_hand_sense(&mut self, sense: &mut HandSense) {
        if self.frozen(target::HAND_SENSE) && self.has_last_hand_sense {
            *sense = *self.last_hand_sense;
            return;
        }
        for active in self.active.iter().flatten() {
            let fault = &active.fault;
            match active.kind {
                SimFaultKind::NonFiniteHandForce | SimFaultKind::ForceSpike => {
                    for (hand, forces) in sense.force_n.iter_mut().enumerate() {
                        for (actuator, force) in forces.iter_mut().enumerate() {
                            if selects(fault.target, hand) && selects(fault.index, actuator) {
                                *force = fault.value;
                            }
                        }
                    }
                }
                SimFaultKind::DeadTactilePad => {
                    for (hand, taxels) in sense.tactile.iter_mut().enumerate() {
                        for (pad, spec) in PADS.iter().enumerate() {
                            if selects(fault.target, hand) && selects(fault.index, pad) {
                                taxels[spec.offset..spec.offset + spec.len()].fill(0);
                            }
                        }
                    }
                }
                _ => {}
            }
        }
        *self.last_hand_sense = *sense;
        self.has_last_hand_sense = true;
    }

    /// End of a period: every fault with a duration has one period less; those at zero end.
    pub fn end_period(&mut self) {
        for slot in &mut self.active {
            if let Some(active) = slot {
                if active.remaining > 0 {
                    active.remaining -= 1;
                    if active.remaining == 0 {
                        *slot = None;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{SceneConfig, CONTROL_PERIOD_S};
    use shm_schema::{Header, Zeroable, TAXELS_PER_HAND};

    fn state(seq: u64) -> JointState {
        let mut state = JointState::zeroed();
        state.header = Header::now(seq, 1);
        state.position_rad[0] = seq as f64;
        state
    }

    #[test]
    fn a_fault_shapes_exactly_its_duration_in_periods() {
        let mut faults = FaultInjector::new();
        faults
            .inject(&SimFault::new(
                SimFaultKind::NonFiniteJointState,
                target::VELOCITY,
                4,
                f64::NAN,
                2,
            ))
            .expect("valid");
        let mut seen = Vec::new();
        for seq in 1..=4 {
            let mut s = state(seq);
            faults.edit_joint_state(&mut s);
            seen.push(s.velocity_rad_s[4].is_nan());
            assert!(s.velocity_rad_s[3].is_finite() && s.position_rad[4].is_finite());
            faults.end_period();
        }
        assert_eq!(seen, [true, true, false, false]);
        assert_eq!(faults.active().count(), 0);
    }

    #[test]
    fn a_freeze_repeats_the_last_message_and_a_drop_publishes_nothing() {
        let mut faults = FaultInjector::new();
        let mut first = state(1);
        faults.edit_joint_state(&mut first);
        faults.end_period();
        faults
            .inject(&SimFault::new(SimFaultKind::FreezeState, 0, 0, 0.0, 0))
            .expect("valid");
        for seq in 2..5 {
            let mut s = state(seq);
            faults.edit_joint_state(&mut s);
            assert_eq!(s, first, "same seq and values");
            faults.end_period();
        }
        assert!(faults.publishes(target::JOINT_STATE));
        faults.inject(&SimFault::clear()).expect("clear");
        let mut s = state(5);
        faults.edit_joint_state(&mut s);
        assert_eq!(s.header.seq, 5);

        faults
            .inject(&SimFault::new(
                SimFaultKind::DropState,
                target::HAND_SENSE,
                0,
                0.0,
                3,
            ))
            .expect("valid");
        assert!(faults.publishes(target::JOINT_STATE));
        assert!(!faults.publishes(target::HAND_SENSE));
    }

    #[test]
    fn spikes_and_dead_pads_edit_hand_sense() {
        let mut faults = FaultInjector::new();
        faults
            .inject(&SimFault::new(SimFaultKind::ForceSpike, 1, 3, 30.0, 0))
            .expect("valid");
        faults
            .inject(&SimFault::new(
                SimFaultKind::DeadTactilePad,
                target::ALL,
                target::ALL,
                0.0,
                0,
            ))
            .expect("valid");
        let mut sense = HandSense::zeroed();
        sense.tactile = [[100; TAXELS_PER_HAND]; 2];
        sense.force_n = [[1.0; HAND_DOF]; 2];
        faults.edit_hand_sense(&mut sense);
        assert_eq!(sense.force_n[1][3], 30.0);
        assert_eq!(sense.force_n[0][3], 1.0);
        assert!(sense.tactile.iter().flatten().all(|&t| t == 0));
    }

    #[test]
    fn bad_faults_are_refused_by_field() {
        let mut faults = FaultInjector::new();
        let finite_nan = SimFault::new(SimFaultKind::NonFiniteHandForce, 0, 0, 3.0, 1);
        assert!(matches!(
            faults.inject(&finite_nan),
            Err(FaultError::BadValue { .. })
        ));
        let bad_joint = SimFault::new(SimFaultKind::NonFiniteJointState, 0, 26, f64::NAN, 1);
        assert!(matches!(
            faults.inject(&bad_joint),
            Err(FaultError::BadIndex { .. })
        ));
        let mut unknown = SimFault::clear();
        unknown.kind = 99;
        assert_eq!(faults.inject(&unknown), Err(FaultError::UnknownKind(99)));
        assert_eq!(faults.rejected(), 3);
        let spike = SimFault::new(SimFaultKind::ForceSpike, 0, 0, 30.0, 0);
        for _ in 0..SIM_FAULT_SLOTS {
            faults.inject(&spike).expect("a free slot");
        }
        assert_eq!(faults.inject(&spike), Err(FaultError::NoFreeSlot));
    }

    #[test]
    fn a_stuck_finger_ignores_commands_until_released() {
        let mut world = SimWorld::new(SceneConfig::default()).expect("builds");
        let index = LEFT_HAND.start + shm_schema::hand::INDEX;
        let start = world.joint_positions()[index];
        let mut faults = FaultInjector::new();
        faults
            .inject(&SimFault::new(
                SimFaultKind::StuckFinger,
                0,
                shm_schema::hand::INDEX as u32,
                0.0,
                0,
            ))
            .expect("valid");
        let mut targets = world.targets();
        targets[index] = 1.0;
        for _ in 0..10 {
            faults.begin_period(&mut world);
            world.set_targets(&targets).expect("within limits");
            world.step_period(CONTROL_PERIOD_S).expect("steps");
            faults.end_period();
        }
        let stuck_at = world.joint_positions()[index];
        assert!((stuck_at - start).abs() < 0.02, "{start} -> {stuck_at}");
        faults.inject(&SimFault::clear()).expect("clear");
        for _ in 0..20 {
            faults.begin_period(&mut world);
            world.set_targets(&targets).expect("within limits");
            world.step_period(CONTROL_PERIOD_S).expect("steps");
        }
        let released = world.joint_positions()[index];
        assert!(released > start + 0.5, "{start} -> {released}");
    }

    #[test]
    fn a_slip_lowers_the_object_friction_and_clear_restores_it() {
        let mut world = SimWorld::new(SceneConfig::default()).expect("builds");
        let scene_friction = world.object_friction();
        let mut faults = FaultInjector::new();
        faults
            .inject(&SimFault::new(SimFaultKind::ObjectSlip, 0, 0, 0.02, 0))
            .expect("valid");
        faults.begin_period(&mut world);
        assert_eq!(world.object_friction(), 0.02);
        faults.inject(&SimFault::clear()).expect("clear");
        faults.begin_period(&mut world);
        assert_eq!(world.object_friction(), scene_friction);
    }
}
