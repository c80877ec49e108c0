//! Is the held object starting to slip? Decided in the lift and the hold from what the robot
//! itself senses — never the simulator's truth — early enough for the executor to squeeze
//! harder (`recovery.rs`), while the load check (`load.rs`) still reports a load that is lost.
//!
//! Measured in the simulator, lock-step, on the default box and the 14 shipped scenes, holding
//! undisturbed for the 2 s hold and with the object's friction lowered to 0.1–0.3 (the
//! `ObjectSlip` fault) 20 cycles into it:
//! - **finger drag**: a sliding object drags the curled fingers down with it, so a hand's
//!   closing-finger forces (sum of the five) rise fast. Over 3 cycles: at most 0.33 N in an
//!   undisturbed hold (a ball's fingers settle by up to 0.1 N a cycle), 0.9–19 N in a slip
//!   (the default box at friction 0.2: 0.7 N after 3 cycles, 3.8 N at the most) — the cue is a
//!   rise above `slip_finger_rise_n` over `slip_window_cycles`. Their taxels rise too, but an
//!   undisturbed ball's rise by as much (470 raw in 3 cycles), so they are not evidence.
//! - **grip loss**: the object sliding out lets the palms close in, so they are held apart
//!   less than when the hold began: at most 1.55 mm less in an undisturbed hold (a ball
//!   settling), 2.6–9.5 mm in the slips that ended on the table — the cue is a loss above
//!   `slip_grip_loss_m`. It comes late (the default box had lost 0.3 mm after 4 cycles, when it
//!   had slid 6 mm); the drag comes first.
//! - **not cues**: the load from the joint torques stays while the object slides (kinetic
//!   friction still hangs it from the palms: the default box read 29–33 N until it hit the
//!   table), and it swings by 17 % in an undisturbed hold (a small ball); the finger forces do
//!   not fall in a slip, they rise; the palms do not sink against their command.
//!
//! A slip needs `slip_check_cycles` consecutive cycles of a cue. Evidence that is not a number
//! is a cue: it never counts as a steady grip.

use super::config::ExecutorConfig;

/// Longest window of the finger-force rise, cycles.
pub const MAX_WINDOW_CYCLES: u32 = 8;

const HISTORY: usize = MAX_WINDOW_CYCLES as usize + 1;

/// What the slip check sees in one cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlipEvidence {
    /// How much farther apart the measured palms are than the commanded ones, m.
    pub held_apart_m: f64,
    /// Sum of the five closing-finger forces of each hand (`[left, right]`), N.
    pub finger_force_n: [f64; 2],
}

/// Why a slip was declared.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SlipCue {
    /// A hand's finger forces rose by `rise_n` over the window: the object drags them.
    FingerDrag {
        /// 0 = left, 1 = right.
        hand: usize,
        /// Rise over the window, N.
        rise_n: f64,
    },
    /// The palms are held apart `loss_m` less than at the reference.
    GripLoss {
        /// Loss of grip, m.
        loss_m: f64,
    },
    /// The evidence was not a number.
    Unreadable,
}

/// The running check: a reference grip, a short history of finger forces, a count of cue cycles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SlipDetector {
    reference_held_apart_m: Option<f64>,
    finger_history_n: [[f64; 2]; HISTORY],
    recorded: usize,
    cue_cycles: u32,
}

impl SlipDetector {
    /// No reference yet: the next evidence becomes it.
    pub const fn new() -> Self {
        SlipDetector {
            reference_held_apart_m: None,
            finger_history_n: [[0.0; 2]; HISTORY],
            recorded: 0,
            cue_cycles: 0,
        }
    }

    /// Start again from the next evidence (after a recovery changed the grip on purpose).
    pub fn restart(&mut self) {
        *self = SlipDetector::new();
    }

    /// The grip the losses are measured from, m (None before the first evidence).
    pub fn reference_held_apart_m(&self) -> Option<f64> {
        self.reference_held_apart_m
    }

    /// This cycle's cue, if any (the rise is over the last `slip_window_cycles`).
    fn cue(&self, evidence: &SlipEvidence, config: &ExecutorConfig) -> Option<SlipCue> {
        let grip = evidence.held_apart_m;
        if grip.is_nan() || evidence.finger_force_n.iter().any(|f| f.is_nan()) {
            return Some(SlipCue::Unreadable);
        }
        if let Some(reference) = self.reference_held_apart_m {
            let loss_m = reference - grip;
            if loss_m > config.slip_grip_loss_m {
                return Some(SlipCue::GripLoss { loss_m });
            }
        }
        let window = config.slip_window_cycles.clamp(1, MAX_WINDOW_CYCLES) as usize;
        if self.recorded < window {
            return None;
        }
        let then = self.finger_history_n[(self.recorded - window) % HISTORY];
        for (hand, (now, then)) in evidence.finger_force_n.iter().zip(then).enumerate() {
            let rise_n = now - then;
            if rise_n > config.slip_finger_rise_n {
                return Some(SlipCue::FingerDrag { hand, rise_n });
            }
        }
        None
    }

    /// Take one cycle's evidence; returns the cue once it has lasted `slip_check_cycles`.
    pub fn observe(&mut self, evidence: &SlipEvidence, config: &ExecutorConfig) -> Option<SlipCue> {
        let cue = self.cue(evidence, config);
        if self.reference_held_apart_m.is_none() && !evidence.held_apart_m.is_nan() {
            self.reference_held_apart_m = Some(evidence.held_apart_m);
        }
        self.finger_history_n[self.recorded % HISTORY] = evidence.finger_force_n;
        self.recorded = self.recorded.saturating_add(1);
        match cue {
            Some(cue) => {
                self.cue_cycles = self.cue_cycles.saturating_add(1);
                (self.cue_cycles >= config.slip_check_cycles).then_some(cue)
            }
            None => {
                self.cue_cycles = 0;
                None
            }
        }
    }
}

impl Default for SlipDetector {
    fn default() -> Self {
        SlipDetector::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steady() -> SlipEvidence {
        SlipEvidence {
            held_apart_m: 0.0497,
            finger_force_n: [8.5, 12.3],
        }
    }

    /// Cycles of `evidence` from `make(cycle)`; the first cycle a slip was declared.
    fn first_slip(
        detector: &mut SlipDetector,
        cycles: u32,
        make: impl Fn(u32) -> SlipEvidence,
    ) -> Option<(u32, SlipCue)> {
        let config = ExecutorConfig::default();
        (0..cycles).find_map(|cycle| {
            detector
                .observe(&make(cycle), &config)
                .map(|cue| (cycle, cue))
        })
    }

    #[test]
    fn a_steady_hold_and_a_settling_ball_are_no_slip() {
        let mut detector = SlipDetector::new();
        assert_eq!(first_slip(&mut detector, 100, |_| steady()), None);
        // A ball's fingers settle by 0.1 N a cycle and its grip by 1.5 mm over the hold.
        let mut detector = SlipDetector::new();
        let settling = |cycle: u32| SlipEvidence {
            held_apart_m: 0.0432 - 1.5e-5 * f64::from(cycle),
            finger_force_n: [12.5 + 0.1 * f64::from(cycle), 12.5],
        };
        assert_eq!(first_slip(&mut detector, 100, settling), None);
        assert_eq!(detector.reference_held_apart_m(), Some(0.0432));
    }

    #[test]
    fn fingers_dragged_down_are_a_slip_within_the_window() {
        // The default box at friction 0.2: the left hand's forces 8.5, 8.6, 8.9, 9.2, 9.5 N …
        let forces = [8.5, 8.5, 8.5, 8.6, 8.9, 9.2, 9.5, 9.7, 9.8, 10.0];
        let mut detector = SlipDetector::new();
        let found = first_slip(&mut detector, forces.len() as u32, |cycle| SlipEvidence {
            finger_force_n: [forces[cycle as usize], 12.3],
            ..steady()
        });
        let Some((cycle, SlipCue::FingerDrag { hand, rise_n })) = found else {
            panic!("no drag found: {found:?}");
        };
        assert_eq!(hand, 0);
        assert_eq!(
            cycle, 5,
            "9.2 N is 0.7 N over the 8.5 N of three cycles before"
        );
        assert!((rise_n - 0.7).abs() < 1e-9, "{rise_n}");
    }

    #[test]
    fn a_grip_that_shrinks_is_a_slip_and_the_restart_takes_a_new_reference() {
        let mut detector = SlipDetector::new();
        let shrinking = |cycle: u32| SlipEvidence {
            held_apart_m: 0.0497 - 0.0007 * f64::from(cycle),
            ..steady()
        };
        let found = first_slip(&mut detector, 20, shrinking);
        let Some((cycle, SlipCue::GripLoss { loss_m })) = found else {
            panic!("no grip loss found: {found:?}");
        };
        assert_eq!(cycle, 3, "2.1 mm lost, over the 2 mm allowed");
        assert!((loss_m - 0.0021).abs() < 1e-9);
        // After a recovery the grip is wider on purpose and the losses count from there.
        detector.restart();
        let wider = SlipEvidence {
            held_apart_m: 0.062,
            ..steady()
        };
        assert_eq!(first_slip(&mut detector, 10, |_| wider), None);
        assert_eq!(detector.reference_held_apart_m(), Some(0.062));
    }

    #[test]
    fn nan_evidence_is_never_a_steady_grip() {
        let config = ExecutorConfig::default();
        let mut detector = SlipDetector::new();
        detector.observe(&steady(), &config);
        for evidence in [
            SlipEvidence {
                held_apart_m: f64::NAN,
                ..steady()
            },
            SlipEvidence {
                finger_force_n: [f64::NAN, 12.3],
                ..steady()
            },
        ] {
            assert_eq!(
                detector.observe(&evidence, &config),
                Some(SlipCue::Unreadable)
            );
        }
        // A first reading that is NaN sets no reference.
        let mut detector = SlipDetector::new();
        let nan = SlipEvidence {
            held_apart_m: f64::NAN,
            ..steady()
        };
        assert_eq!(detector.observe(&nan, &config), Some(SlipCue::Unreadable));
        assert_eq!(detector.reference_held_apart_m(), None);
    }

    #[test]
    fn a_cue_must_last_the_check_cycles() {
        let config = ExecutorConfig {
            slip_check_cycles: 2,
            ..ExecutorConfig::default()
        };
        let mut detector = SlipDetector::new();
        let lost = SlipEvidence {
            held_apart_m: 0.040,
            ..steady()
        };
        detector.observe(&steady(), &config);
        assert_eq!(detector.observe(&lost, &config), None);
        assert_eq!(detector.observe(&steady(), &config), None);
        assert_eq!(detector.observe(&lost, &config), None);
        assert!(matches!(
            detector.observe(&lost, &config),
            Some(SlipCue::GripLoss { .. })
        ));
    }
}
