//! Does the robot carry the object? Decided from what the robot itself senses — never the
//! simulator's truth — after the lift and through the hold.
//!
//! Two kinds of evidence:
//! - **palm contact**: the largest taxel of each palm pad. The hug holds the object between the
//!   palms; when the object stays on the table as the palms rise, or slips out in the hold, the
//!   palm pads lose it (measured in the simulator: 2400–4095 raw while carried, 0 once the palms
//!   slid off a 25 kg box or a box with zero friction fell; the fingers' pads may keep touching
//!   the object's top edge, so they are not evidence).
//! - **weight**: the vertical force on both palms, from the arm joint torques through the palm
//!   Jacobians ([`bdg_model::ArmChain::palm_wrench_from_torques`]). It is biased by how the
//!   squeeze presses (≈ 5–10 N on a box resting on the table), so it only decides when it
//!   falls: below `load_min_n`, or below `load_lost_fraction` of what was carried when the load
//!   was confirmed.
//!
//! A palm pad that never read contact although the squeeze found that palm blocked by the object
//! is taken as dead (a broken pad, not a missing object): for that palm the weight alone
//! decides. Without the squeeze (an ablation) nothing proves the palm touched, so a silent pad
//! means no contact.
//!
//! A verdict needs `load_check_cycles` consecutive cycles of the same evidence, so one noisy
//! reading neither confirms nor refutes a load.

use nalgebra::Vector3;
use shm_schema::{Digit, Reason, ReasonCode, Side, TAXELS_PER_HAND};

use super::config::ExecutorConfig;

/// Largest taxel on the palm pad of one hand.
pub fn palm_contact_raw(taxels: &[u16; TAXELS_PER_HAND]) -> u16 {
    shm_schema::max_taxel_on(taxels, Digit::Palm)
}

/// What the load check sees in one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoadEvidence {
    /// Largest palm-pad taxel per hand (`[left, right]`), raw.
    pub palm_contact_raw: [u16; 2],
    /// Whether that hand's palm pad counts as evidence (see the module doc).
    pub palm_pad_usable: [bool; 2],
    /// Vertical load carried by both palms (positive = the palms hold weight up), N.
    pub load_n: f64,
}

/// The vertical load on both palms from their wrenches: minus the sum of the z forces.
pub fn carried_load_n(palm_forces_in_torso: &[Vector3<f64>; 2]) -> f64 {
    -(palm_forces_in_torso[0].z + palm_forces_in_torso[1].z)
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

    /// Why `evidence` does not show a carried load (None when it does).
    fn missing(
        &self,
        evidence: &LoadEvidence,
        config: &ExecutorConfig,
        cycle: u64,
    ) -> Option<Reason> {
        let (contact_code, weight_code) = if self.confirmed {
            (ReasonCode::LostLoad, ReasonCode::LostLoadWeight)
        } else {
            (ReasonCode::NoLoad, ReasonCode::NoLoadWeight)
        };
        for side in Side::BOTH {
            let raw = evidence.palm_contact_raw[side.index()];
            if evidence.palm_pad_usable[side.index()] && raw <= config.load_contact_raw {
                return Some(
                    Reason::new(
                        contact_code,
                        Reason::NO_JOINT,
                        f64::from(raw),
                        f64::from(config.load_contact_raw),
                        cycle,
                    )
                    .on_side(side),
                );
            }
        }
        let least_n = if self.confirmed {
            config
                .load_min_n
                .max(config.load_lost_fraction * self.confirmed_load_n)
        } else {
            config.load_min_n
        };
        // NaN never counts as a load.
        if evidence.load_n.is_nan() || evidence.load_n < least_n {
            return Some(Reason::new(
                weight_code,
                Reason::NO_JOINT,
                evidence.load_n,
                least_n,
                cycle,
            ));
        }
        None
    }

    /// Take one cycle's evidence.
    pub fn observe(
        &mut self,
        evidence: &LoadEvidence,
        config: &ExecutorConfig,
        cycle: u64,
    ) -> LoadVerdict {
        let needed = config.load_check_cycles;
        match self.missing(evidence, config, cycle) {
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
                } else if self.confirmed {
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
            palm_contact_raw: [3000, 2500],
            palm_pad_usable: [true, true],
            load_n,
        }
    }

    fn run(monitor: &mut LoadMonitor, evidence: LoadEvidence, cycles: u32) -> LoadVerdict {
        let config = ExecutorConfig::default();
        let mut verdict = LoadVerdict::Pending;
        for cycle in 0..cycles {
            verdict = monitor.observe(&evidence, &config, u64::from(cycle));
        }
        verdict
    }

    #[test]
    fn a_carried_load_is_confirmed_after_the_check_cycles_and_then_held() {
        let cycles = ExecutorConfig::default().load_check_cycles;
        let mut monitor = LoadMonitor::new();
        assert_eq!(
            run(&mut monitor, carried(30.0), cycles - 1),
            LoadVerdict::Pending
        );
        assert_eq!(run(&mut monitor, carried(30.0), 1), LoadVerdict::Carrying);
        assert_eq!(monitor.confirmed_load_n(), 30.0);
        assert_eq!(run(&mut monitor, carried(20.0), 100), LoadVerdict::Carrying);
    }

    #[test]
    fn a_palm_without_contact_after_the_lift_is_no_load_naming_the_side() {
        let cycles = ExecutorConfig::default().load_check_cycles;
        let mut monitor = LoadMonitor::new();
        let mut evidence = carried(30.0);
        evidence.palm_contact_raw[1] = 0;
        let verdict = run(&mut monitor, evidence, cycles);
        let LoadVerdict::NoLoad(reason) = verdict else {
            panic!("expected NoLoad, got {verdict:?}");
        };
        assert_eq!(reason.code(), ReasonCode::NoLoad);
        assert_eq!(reason.side(), Some(Side::Right));
        assert!(reason.to_string().contains("right palm"), "{reason}");
    }

    #[test]
    fn a_dead_pad_leaves_the_weight_to_decide() {
        let cycles = ExecutorConfig::default().load_check_cycles;
        let mut evidence = carried(30.0);
        evidence.palm_contact_raw = [0, 0];
        evidence.palm_pad_usable = [false, false];
        assert_eq!(
            run(&mut LoadMonitor::new(), evidence, cycles),
            LoadVerdict::Carrying
        );
        evidence.load_n = 0.2;
        let verdict = run(&mut LoadMonitor::new(), evidence, cycles);
        assert!(
            matches!(verdict, LoadVerdict::NoLoad(reason) if reason.code() == ReasonCode::NoLoadWeight),
            "{verdict:?}"
        );
        evidence.load_n = f64::NAN;
        assert!(matches!(
            run(&mut LoadMonitor::new(), evidence, cycles),
            LoadVerdict::NoLoad(_)
        ));
    }

    #[test]
    fn a_confirmed_load_that_slips_out_is_lost_and_one_bad_cycle_is_not() {
        let config = ExecutorConfig::default();
        let mut monitor = LoadMonitor::new();
        run(&mut monitor, carried(30.0), config.load_check_cycles);
        let mut slipped = carried(30.0);
        slipped.palm_contact_raw[0] = 0;
        assert_eq!(run(&mut monitor, slipped, 1), LoadVerdict::Pending);
        assert_eq!(run(&mut monitor, carried(30.0), 1), LoadVerdict::Carrying);
        let verdict = run(&mut monitor, slipped, config.load_check_cycles);
        assert!(
            matches!(verdict, LoadVerdict::LostLoad(reason) if reason.code() == ReasonCode::LostLoad),
            "{verdict:?}"
        );
        // The weight falling below the fraction of what was carried is a loss too.
        let mut monitor = LoadMonitor::new();
        run(&mut monitor, carried(30.0), config.load_check_cycles);
        let verdict = run(&mut monitor, carried(0.4 * 30.0), config.load_check_cycles);
        let LoadVerdict::LostLoad(reason) = verdict else {
            panic!("expected LostLoad, got {verdict:?}");
        };
        assert_eq!(reason.code(), ReasonCode::LostLoadWeight);
        assert!((reason.limit - config.load_lost_fraction * 30.0).abs() < 1e-12);
    }

    #[test]
    fn the_load_is_minus_the_vertical_force_on_both_palms() {
        let down = [Vector3::new(5.0, 0.0, -9.0), Vector3::new(-5.0, 0.0, -11.0)];
        assert_eq!(carried_load_n(&down), 20.0);
    }
}
