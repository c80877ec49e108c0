//! Does the robot carry the object? Decided from what the robot itself senses — never the
//! simulator's truth — once the lift is done (palms still at the top), through the hold and
//! after it.
//!
//! The evidence, measured in the simulator on every shipped scene and on grasps made to fail:
//! - **grip**: the object holds the palms apart. After the squeeze each palm's command is inside
//!   the object, so the measured palms stand wider apart than the commanded ones, by at least
//!   `load_min_held_apart_m` (carried: 42–101 mm; palms placed in light contact without the
//!   squeeze: 3–7 mm; 0 once the palms rose off the object or it fell out).
//! - **weight**: the vertical force on both palms, from the arm joint torques through the palm
//!   Jacobians ([`bdg_model::ArmChain::palm_wrench_from_torques`]), at least `load_min_n`; after
//!   it was confirmed, at least `load_lost_fraction` of the load then (a box whose friction
//!   vanished fell in 0.14 s: 25 → 9 N).
//! - **grip kept through the lift**: palms that slide up along an object that stays down lose
//!   part of their grip (25 kg objects: the palms held 22–39 % less far apart at the top than at
//!   the start of the lift); a carried object keeps it (within 6 %): at the top it must still
//!   hold them apart by `load_grip_kept_fraction` of what it did when the lift began.
//! - **the palms rose**: palms wedged under or against something that stays down (arms driven
//!   straight to the goal, without the staged approach) are held far apart and pulled down
//!   hard, but the lift raises them only part of the way: at the top the grasping palms'
//!   midpoint must have risen by `load_min_rise_fraction` of `lift_height_m`, chosen midway
//!   between the two for the lower palm on the training split (10 cm lift, one trial per
//!   object: carried 78–95 mm; wedged 0.4–58 mm, held 0.19–0.34 m apart under 16–447 N). The
//!   midpoint (since stop 27) passes a box turned in the grip, but also one palm wedged while
//!   the other came free (README: a regression, not fixed).
//! - **steadiness in the hold**: a carried load stays (within 2–5 % over the 2 s hold on every
//!   scene). Palms stuck by friction to an object too heavy to leave the table also feel a pull,
//!   and also stay held apart, but that pull relaxes as the contact creeps (25 kg objects:
//!   27–38 % within the hold): in the hold the load must stay above `load_relax_fraction` of what
//!   it was when the lift ended.
//!
//! With one hand grasping (`hands = "left"` or `"right"`, the single-hand baseline) no pair
//! of palms is held apart: the weight, its steadiness in the hold and its loss are the whole
//! evidence, read from the grasping arm alone.
//!
//! The palm pads are not evidence: on several grasps the hand base or the fingers carry the
//! contact, and a carried basin's palms lose their pads' contact as it settles. They are
//! reported in the status for people.
//!
//! A verdict needs `load_check_cycles` consecutive cycles of the same evidence, so one noisy
//! reading neither confirms nor refutes a load.

use nalgebra::Vector3;
use shm_schema::{Digit, Reason, ReasonCode, TAXELS_PER_HAND};

use super::config::{ExecutorConfig, HandsInUse};

/// Largest taxel on the palm pad of one hand (reported, not evidence: see the module doc).
pub fn palm_contact_raw(taxels: &[u16; TAXELS_PER_HAND]) -> u16 {
    shm_schema::max_taxel_on(taxels, Digit::Palm)
}

/// What the load check sees in one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadEvidence {
    /// Vertical load carried by both palms (positive = the palms hold weight up), N.
    pub load_n: f64,
    /// How much farther apart the measured palms are than the commanded ones, m.
    pub held_apart_m: f64,
    /// The same when the lift began, m.
    pub held_apart_at_lift_m: f64,
    /// How far the midpoint of the grasping measured palms rose since the lift began, m.
    pub palms_rose_m: f64,
}

/// The vertical load on both palms from their wrenches: minus the sum of the z forces.
pub fn carried_load_n(palm_forces_in_torso: &[Vector3<f64>; 2]) -> f64 {
    -(palm_forces_in_torso[0].z + palm_forces_in_torso[1].z)
}

/// Where in the grasp the evidence is taken: the steadiness of the load is checked in the hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LoadPhase {
    /// At the top of the lift, palms still.
    AfterLift,
    /// The hold.
    Hold,
    /// The hold or after it, while a slip recovery moves the palms and until they come to rest:
    /// the weight is not read (the re-squeeze moves the torques it is read from: held-out
    /// boxes that stayed up read 22 N of 35 N, and -7 N), the grip is.
    Recovering,
    /// After the hold (Done).
    Done,
}

/// What one cycle of checking decided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LoadVerdict {
    /// Not decided yet.
    Pending,
    /// The load is confirmed (this cycle) or still held.
    Carrying,
    /// It never came along: the reason says which evidence failed.
    NoLoad(Reason),
    /// It was carried and is not any more.
    LostLoad(Reason),
}

/// The running check: unconfirmed until `load_check_cycles` good cycles, then watching for loss.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadMonitor {
    confirmed: bool,
    confirmed_load_n: f64,
    good_cycles: u32,
    bad_cycles: u32,
}

impl LoadMonitor {
    /// Nothing confirmed yet.
    pub const fn new() -> Self {
        LoadMonitor {
            confirmed: false,
            confirmed_load_n: 0.0,
            good_cycles: 0,
            bad_cycles: 0,
        }
    }

    /// Whether a load has been confirmed.
    pub fn confirmed(&self) -> bool {
        self.confirmed
    }

    /// Load carried when it was confirmed, N.
    pub fn confirmed_load_n(&self) -> f64 {
        self.confirmed_load_n
    }

    /// After a recovery changed the grip on purpose, the palms at rest again: the load the
    /// checks compare with is the one read now (a harder squeeze changes the load read from
    /// the joint torques: a ball that stayed up read 26 N after its re-squeeze, 36 N before).
    /// A reading the weight check would call lost (below `load_lost_fraction` of the reference
    /// or `load_min_n`), or not a number, leaves the reference as it was: the check decides.
    pub fn rebase(&mut self, load_n: f64, config: &ExecutorConfig) {
        let least_n = config
            .load_min_n
            .max(config.load_lost_fraction * self.confirmed_load_n);
        if self.confirmed && load_n.is_finite() && load_n >= least_n {
            self.confirmed_load_n = load_n;
        }
    }

    /// Why `evidence` does not show a carried load (None when it does). NaN never counts.
    fn missing(
        &self,
        evidence: &LoadEvidence,
        phase: LoadPhase,
        config: &ExecutorConfig,
        cycle: u64,
    ) -> Option<Reason> {
        let reason =
            |code, value, limit| Some(Reason::new(code, Reason::NO_JOINT, value, limit, cycle));
        let grip = evidence.held_apart_m;
        // One hand holds no two palms apart: its load is judged by the weight alone.
        let grip_is_evidence = config.hands == HandsInUse::Both;
        if grip_is_evidence && (grip.is_nan() || grip < config.load_min_held_apart_m) {
            let code = if self.confirmed {
                ReasonCode::LostLoad
            } else {
                ReasonCode::NoLoad
            };
            return reason(code, grip, config.load_min_held_apart_m);
        }
        let load = evidence.load_n;
        if !self.confirmed {
            let least_rise_m = config.load_min_rise_fraction * config.lift_height_m;
            let rose_m = evidence.palms_rose_m;
            if rose_m.is_nan() || rose_m < least_rise_m {
                return reason(ReasonCode::NoLoadNotRaised, rose_m, least_rise_m);
            }
            let kept_m = config.load_grip_kept_fraction * evidence.held_apart_at_lift_m;
            if grip_is_evidence && grip < kept_m {
                return reason(ReasonCode::NoLoadSlid, grip, kept_m);
            }
            if load.is_nan() || load < config.load_min_n {
                return reason(ReasonCode::NoLoadWeight, load, config.load_min_n);
            }
            return None;
        }
        if phase == LoadPhase::Recovering {
            return None;
        }
        let least_n = config
            .load_min_n
            .max(config.load_lost_fraction * self.confirmed_load_n);
        if load.is_nan() || load < least_n {
            return reason(ReasonCode::LostLoadWeight, load, least_n);
        }
        let steady_n = config.load_relax_fraction * self.confirmed_load_n;
        if phase == LoadPhase::Hold && load < steady_n {
            return reason(ReasonCode::NoLoadRelaxed, load, steady_n);
        }
        None
    }

    /// Take one cycle's evidence.
    pub fn observe(
        &mut self,
        evidence: &LoadEvidence,
        phase: LoadPhase,
        config: &ExecutorConfig,
        cycle: u64,
    ) -> LoadVerdict {
        let needed = config.load_check_cycles;
        match self.missing(evidence, phase, config, cycle) {
            None => {
                self.bad_cycles = 0;
                self.good_cycles = self.good_cycles.saturating_add(1);
                if !self.confirmed && self.good_cycles >= needed {
                    self.confirmed = true;
                    self.confirmed_load_n = evidence.load_n;
                }
                if self.confirmed {
                    LoadVerdict::Carrying
                } else {
                    LoadVerdict::Pending
                }
            }
            Some(reason) => {
                self.good_cycles = 0;
                self.bad_cycles = self.bad_cycles.saturating_add(1);
                if self.bad_cycles < needed {
                    LoadVerdict::Pending
                } else if self.confirmed && reason.code() != ReasonCode::NoLoadRelaxed {
                    LoadVerdict::LostLoad(reason)
                } else {
                    LoadVerdict::NoLoad(reason)
                }
            }
        }
    }
}

impl Default for LoadMonitor {
    fn default() -> Self {
        LoadMonitor::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn carried(load_n: f64) -> LoadEvidence {
        LoadEvidence {
            load_n,
            held_apart_m: 0.05,
            held_apart_at_lift_m: 0.05,
            palms_rose_m: ExecutorConfig::default().lift_height_m - 0.01,
        }
    }

    fn run(
        monitor: &mut LoadMonitor,
        evidence: LoadEvidence,
        phase: LoadPhase,
        cycles: u32,
    ) -> LoadVerdict {
        let config = ExecutorConfig::default();
        let mut verdict = LoadVerdict::Pending;
        for cycle in 0..cycles {
            verdict = monitor.observe(&evidence, phase, &config, u64::from(cycle));
        }
        verdict
    }

    fn confirmed(load_n: f64) -> LoadMonitor {
        let mut monitor = LoadMonitor::new();
        let cycles = ExecutorConfig::default().load_check_cycles;
        run(&mut monitor, carried(load_n), LoadPhase::AfterLift, cycles);
        assert!(monitor.confirmed());
        monitor
    }

    #[test]
    fn a_carried_load_is_confirmed_after_the_check_cycles_and_then_held() {
        let cycles = ExecutorConfig::default().load_check_cycles;
        let mut monitor = LoadMonitor::new();
        let after_lift = LoadPhase::AfterLift;
        assert_eq!(
            run(&mut monitor, carried(30.0), after_lift, cycles - 1),
            LoadVerdict::Pending
        );
        assert_eq!(
            run(&mut monitor, carried(30.0), after_lift, 1),
            LoadVerdict::Carrying
        );
        assert_eq!(monitor.confirmed_load_n(), 30.0);
        // Steady through the hold, and a slow drift afterwards is no loss.
        assert_eq!(
            run(&mut monitor, carried(29.0), LoadPhase::Hold, 100),
            LoadVerdict::Carrying
        );
        assert_eq!(
            run(&mut monitor, carried(20.0), LoadPhase::Done, 100),
            LoadVerdict::Carrying
        );
    }

    #[test]
    fn palms_not_held_apart_by_the_object_carry_nothing_whatever_they_feel() {
        let cycles = ExecutorConfig::default().load_check_cycles;
        // Light contact without a squeeze: a pull of 8 N, palms 7 mm apart.
        let mut evidence = carried(8.0);
        evidence.held_apart_m = 0.007;
        let verdict = run(
            &mut LoadMonitor::new(),
            evidence,
            LoadPhase::AfterLift,
            cycles,
        );
        let LoadVerdict::NoLoad(reason) = verdict else {
            panic!("expected NoLoad, got {verdict:?}");
        };
        assert_eq!(reason.code(), ReasonCode::NoLoad);
        assert!(reason.to_string().contains("0.007 m"), "{reason}");
        evidence.held_apart_m = f64::NAN;
        assert!(matches!(
            run(
                &mut LoadMonitor::new(),
                evidence,
                LoadPhase::AfterLift,
                cycles
            ),
            LoadVerdict::NoLoad(_)
        ));
    }

    #[test]
    fn held_apart_but_weightless_is_no_load() {
        let cycles = ExecutorConfig::default().load_check_cycles;
        for load in [0.2, f64::NAN] {
            let verdict = run(
                &mut LoadMonitor::new(),
                carried(load),
                LoadPhase::AfterLift,
                cycles,
            );
            assert!(
                matches!(verdict, LoadVerdict::NoLoad(reason) if reason.code() == ReasonCode::NoLoadWeight),
                "{verdict:?}"
            );
        }
    }

    #[test]
    fn a_confirmed_load_that_slips_out_is_lost_and_one_bad_cycle_is_not() {
        let config = ExecutorConfig::default();
        let mut monitor = confirmed(30.0);
        let mut slipped = carried(30.0);
        slipped.held_apart_m = 0.0;
        assert_eq!(
            run(&mut monitor, slipped, LoadPhase::Hold, 1),
            LoadVerdict::Pending
        );
        assert_eq!(
            run(&mut monitor, carried(30.0), LoadPhase::Hold, 1),
            LoadVerdict::Carrying
        );
        let verdict = run(
            &mut monitor,
            slipped,
            LoadPhase::Hold,
            config.load_check_cycles,
        );
        assert!(
            matches!(verdict, LoadVerdict::LostLoad(reason) if reason.code() == ReasonCode::LostLoad),
            "{verdict:?}"
        );
        // The weight falling below the fraction of what was carried is a loss too.
        let mut monitor = confirmed(30.0);
        let verdict = run(
            &mut monitor,
            carried(0.4 * 30.0),
            LoadPhase::Done,
            config.load_check_cycles,
        );
        let LoadVerdict::LostLoad(reason) = verdict else {
            panic!("expected LostLoad, got {verdict:?}");
        };
        assert_eq!(reason.code(), ReasonCode::LostLoadWeight);
        assert!((reason.limit - config.load_lost_fraction * 30.0).abs() < 1e-12);
    }

    #[test]
    fn palms_that_slid_along_the_object_in_the_lift_lost_their_grip() {
        let cycles = ExecutorConfig::default().load_check_cycles;
        // Held 52 mm apart when the lift began, 35 mm at its top: they slid (a 25 kg basin).
        let evidence = LoadEvidence {
            load_n: 34.0,
            held_apart_m: 0.035,
            held_apart_at_lift_m: 0.052,
            palms_rose_m: 0.097,
        };
        let verdict = run(
            &mut LoadMonitor::new(),
            evidence,
            LoadPhase::AfterLift,
            cycles,
        );
        let LoadVerdict::NoLoad(reason) = verdict else {
            panic!("expected NoLoad, got {verdict:?}");
        };
        assert_eq!(reason.code(), ReasonCode::NoLoadSlid);
        assert!(
            (reason.limit - ExecutorConfig::default().load_grip_kept_fraction * 0.052).abs()
                < 1e-12
        );
        // A carried ball loosens a little as it settles (95 → 90 mm): no slide.
        let settled = LoadEvidence {
            held_apart_m: 0.090,
            held_apart_at_lift_m: 0.095,
            ..evidence
        };
        assert_eq!(
            run(
                &mut LoadMonitor::new(),
                settled,
                LoadPhase::AfterLift,
                cycles
            ),
            LoadVerdict::Carrying
        );
    }

    #[test]
    fn palms_that_did_not_rise_carry_nothing_however_hard_they_are_pulled() {
        let config = ExecutorConfig::default();
        // Arms driven straight to the goal wedged both palms: 512 N, 0.34 m held apart, and
        // the palms 4 mm up after a 10 cm lift.
        let wedged = LoadEvidence {
            load_n: 512.0,
            held_apart_m: 0.34,
            held_apart_at_lift_m: 0.34,
            palms_rose_m: 0.004,
        };
        for rose_m in [0.004, f64::NAN, -0.01] {
            let evidence = LoadEvidence {
                palms_rose_m: rose_m,
                ..wedged
            };
            let verdict = run(
                &mut LoadMonitor::new(),
                evidence,
                LoadPhase::AfterLift,
                config.load_check_cycles,
            );
            let LoadVerdict::NoLoad(reason) = verdict else {
                panic!("expected NoLoad, got {verdict:?}");
            };
            assert_eq!(reason.code(), ReasonCode::NoLoadNotRaised);
            let least_m = config.load_min_rise_fraction * config.lift_height_m;
            assert!((reason.limit - least_m).abs() < 1e-12, "{reason}");
        }
        // Risen by most of the lift (a heavy load sags the arms a little): carried.
        let risen = LoadEvidence {
            palms_rose_m: 0.8 * config.lift_height_m,
            ..wedged
        };
        assert_eq!(
            run(
                &mut LoadMonitor::new(),
                risen,
                LoadPhase::AfterLift,
                config.load_check_cycles
            ),
            LoadVerdict::Carrying
        );
    }

    #[test]
    fn a_pull_that_relaxes_in_the_hold_was_never_a_load() {
        let config = ExecutorConfig::default();
        // Friction on an object that stayed down: 30 N at the top of the lift, 22 N in the hold.
        let mut monitor = confirmed(30.0);
        let verdict = run(
            &mut monitor,
            carried(22.0),
            LoadPhase::Hold,
            config.load_check_cycles,
        );
        let LoadVerdict::NoLoad(reason) = verdict else {
            panic!("expected NoLoad, got {verdict:?}");
        };
        assert_eq!(reason.code(), ReasonCode::NoLoadRelaxed);
        assert!((reason.limit - config.load_relax_fraction * 30.0).abs() < 1e-12);
        assert!(reason.to_string().contains("22.0 N"), "{reason}");
        // After the hold the same drift is not checked (only a loss is).
        let mut monitor = confirmed(30.0);
        assert_eq!(
            run(&mut monitor, carried(22.0), LoadPhase::Done, 50),
            LoadVerdict::Carrying
        );
    }

    #[test]
    fn the_load_is_minus_the_vertical_force_on_both_palms() {
        let down = [Vector3::new(5.0, 0.0, -9.0), Vector3::new(-5.0, 0.0, -11.0)];
        assert_eq!(carried_load_n(&down), 20.0);
    }

    #[test]
    fn while_a_recovery_moves_the_palms_only_the_grip_is_checked_then_the_load_is_rebased() {
        let config = ExecutorConfig::default();
        let cycles = 2 * config.load_check_cycles;
        // 25 N of a 30 N load relaxed (below 85 %), 10 N lost (below 50 %): not while recovering.
        let mut monitor = confirmed(30.0);
        for load_n in [25.0, 10.0, -7.0] {
            assert_eq!(
                run(&mut monitor, carried(load_n), LoadPhase::Recovering, cycles),
                LoadVerdict::Carrying,
                "{load_n} N"
            );
        }
        let dropped = LoadEvidence {
            held_apart_m: 0.0,
            ..carried(30.0)
        };
        assert!(matches!(
            run(&mut monitor, dropped, LoadPhase::Recovering, cycles),
            LoadVerdict::LostLoad(reason) if reason.code() == ReasonCode::LostLoad
        ));
        // At rest again the hold compares with the load read then, not with the old one.
        let mut monitor = confirmed(30.0);
        assert!(matches!(
            run(&mut monitor, carried(25.0), LoadPhase::Hold, cycles),
            LoadVerdict::NoLoad(reason) if reason.code() == ReasonCode::NoLoadRelaxed
        ));
        let mut monitor = confirmed(30.0);
        monitor.rebase(25.0, &config);
        assert_eq!(monitor.confirmed_load_n(), 25.0);
        assert_eq!(
            run(&mut monitor, carried(25.0), LoadPhase::Hold, cycles),
            LoadVerdict::Carrying
        );
        // 12 N is below half of 25 N: a lost load, not a new reference.
        for nonsense in [f64::NAN, f64::INFINITY, -3.0, 0.0, 12.0] {
            monitor.rebase(nonsense, &config);
            assert_eq!(monitor.confirmed_load_n(), 25.0, "{nonsense}");
        }
        // Nothing confirmed, nothing to rebase.
        let mut unconfirmed = LoadMonitor::new();
        unconfirmed.rebase(25.0, &config);
        assert_eq!(unconfirmed.confirmed_load_n(), 0.0);
    }
}
