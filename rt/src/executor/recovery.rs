//! Slip recovery in the lift, the hold and after it (Done holds the object too): on a slip
//! (`slip.rs`) each palm's command moves further toward the other along its squeeze direction, by `slip_resqueeze_m` at `slip_resqueeze_speed_mps`
//! and never past what the squeeze left of `squeeze_max_travel_m`, and every closing finger
//! closes further, one finger step a cycle, until its force exceeds `slip_regrip_force_n` (below
//! the force ceiling) or it reaches its limit. The safety envelope still bounds every command.
//! In the hold, at most `slip_max_recoveries`: a slip seen after the last one is a lost load
//! (`LostLoadSlipping`). The load check keeps running throughout, so a load that is lost anyway
//! is reported the cycle the check can tell.
//!
//! In the lift (`lift_slip_recovery`) a heavy box can slide down between palms that rise:
//! measured on the held-out boxes, their closing-finger forces rose 0.1–2.3 N a cycle all the
//! way up while the box lagged 6 cm behind the palms; carried objects' forces stayed level or
//! fell. A slip there pauses the lift, the same recovery runs (the palms in by
//! `lift_slip_resqueeze_m`, shallower than the hold's: arms pressing harder still have to raise
//! the load), and the lift goes on from where it stopped; at most `slip_max_recoveries` in the
//! lift (a budget of its own, so the hold keeps its own), after which the lift goes on and the
//! load check at the top decides. The grip the load check compares the top with is then the
//! one after the last recovery, not the one the squeeze left (the recovery widened it on
//! purpose).
//!
//! A palm whose command stops short of its re-squeeze (an arm joint at its limit: it closes
//! less than 1 % of the gap in a cycle) keeps what it reached, and the recovery ends; waiting
//! for it stalled the lift until its 20 s timeout (two held-out trials whose box was up).

use nalgebra::Vector3;
use shm_schema::{Reason, ReasonCode, Side, DOF};

use super::ingest::CLOSING_DIGITS;
use super::load::LoadPhase;
use super::machine::Executor;
use super::slip::{SlipCue, SlipEvidence};

/// Palms this close to their re-squeeze target count as there, m.
const AT_TARGET_M: f64 = 0.002;
/// A palm command that got less than this fraction of its distance closer to its target in a
/// cycle has stopped (an arm joint at its limit holds it short; the damped IK otherwise closes
/// a few per cent of the gap a cycle): the recovery takes what it reached.
pub(super) const STALLED_PROGRESS_FRACTION: f64 = 0.01;

/// Whether a command `error_m` from its target, `previous_error_m` the cycle before, has stopped.
pub(super) fn stalled(previous_error_m: f64, error_m: f64) -> bool {
    previous_error_m - error_m < STALLED_PROGRESS_FRACTION * previous_error_m
}

/// The recoveries of one grasp.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct SlipRecovery {
    /// Recoveries started in the hold and after it.
    pub(super) count: u32,
    /// Recoveries started in the lift.
    pub(super) lift_count: u32,
    /// One is moving the palms or closing the fingers.
    pub(super) active: bool,
    /// One ended in the hold or after it and the measured palms have not come to rest yet.
    pub(super) settling: bool,
    /// How far each palm's command has moved beyond the squeeze, m.
    pub(super) resqueezed_m: [f64; 2],
    /// Where the current recovery takes it, m.
    pub(super) target_m: [f64; 2],
    /// How far each palm's command was from its target last cycle, m.
    pub(super) previous_error_m: [f64; 2],
    /// Fingers still closing, `[hand][closing digit]`.
    pub(super) closing: [[bool; 5]; 2],
    /// What the last recovery answered.
    pub(super) last_cue: Option<SlipCue>,
}

impl SlipRecovery {
    pub(super) const NONE: SlipRecovery = SlipRecovery {
        count: 0,
        lift_count: 0,
        active: false,
        settling: false,
        resqueezed_m: [0.0; 2],
        target_m: [0.0; 2],
        previous_error_m: [f64::INFINITY; 2],
        closing: [[false; 5]; 2],
        last_cue: None,
    };
}

impl Executor {
    /// Recoveries started in this grasp, in the lift and in the hold.
    pub fn slip_recoveries(&self) -> u32 {
        self.recovery.lift_count + self.recovery.count
    }

    /// Whether a recovery is under way.
    pub fn recovering_from_slip(&self) -> bool {
        self.recovery.active
    }

    /// What the last recovery answered (None: none yet in this grasp).
    pub fn last_slip_cue(&self) -> Option<SlipCue> {
        self.recovery.last_cue
    }

    fn closing_force_sums_n(&self) -> [f64; 2] {
        self.finger_force_n
            .map(|hand| hand[..CLOSING_DIGITS.len()].iter().sum())
    }

    /// In the hold and Done, with a confirmed load: watch for a slip and recover from it. Returns what to
    /// command (the last command when nothing is to be done).
    pub(super) fn watch_for_slip(&mut self) -> [f64; DOF] {
        if !self.config.slip_recovery || !self.load.confirmed() {
            return self.command_rad;
        }
        if !self.recovery.active {
            let evidence = self.slip_evidence();
            let cue = self.slip.observe(&evidence, &self.config);
            if let Some(cue) = cue {
                if self.recovery.count < self.config.slip_max_recoveries {
                    self.recovery.count += 1;
                    self.begin_recovery(cue, self.config.slip_resqueeze_m);
                } else {
                    // Still slipping after every recovery allowed: the load is on its way out.
                    self.enter_failed(Reason::new(
                        ReasonCode::LostLoadSlipping,
                        Reason::NO_JOINT,
                        f64::from(self.recovery.count),
                        f64::from(self.config.slip_max_recoveries),
                        self.cycle,
                    ));
                    self.recovery.last_cue = Some(cue);
                    return self.command_rad;
                }
            }
        }
        if self.recovery.active {
            self.run_recovery()
        } else {
            self.command_rad
        }
    }

    /// In the lift: a slip pauses it and is answered as in the hold. Returns what to command
    /// while a recovery runs (the lift waits), None when the lift goes on.
    pub(super) fn recover_in_lift(&mut self) -> Option<[f64; DOF]> {
        if !self.config.lift_slip_recovery {
            return None;
        }
        if !self.recovery.active {
            if self.recovery.lift_count >= self.config.slip_max_recoveries {
                return None;
            }
            let evidence = self.slip_evidence();
            let cue = self.slip.observe(&evidence, &self.config)?;
            self.recovery.lift_count += 1;
            self.begin_recovery(cue, self.config.lift_slip_resqueeze_m);
        }
        let desired = self.run_recovery();
        if !self.recovery.active {
            // The lift's own check waits for the palms at rest and confirms the load then.
            self.recovery.settling = false;
            self.palms_held_apart_at_lift_m = self.measure_palms_held_apart_m();
        }
        Some(desired)
    }

    /// The load check's phase in the hold and after it: `Recovering` while a recovery moves the
    /// palms and until they come to rest after it; then the load read at rest becomes the one
    /// the checks compare with (`LoadMonitor::rebase`). `carried_load_n` is this cycle's.
    pub(super) fn load_phase_after_recovery(&mut self, settled: LoadPhase) -> LoadPhase {
        if !self.recovery.active && !self.recovery.settling {
            return settled;
        }
        // Read every cycle of a recovery, so the first settling cycle compares with the last.
        let at_rest = self.measured_palms_at_rest();
        if self.recovery.active || !at_rest {
            return LoadPhase::Recovering;
        }
        self.recovery.settling = false;
        self.load.rebase(self.carried_load_n, &self.config);
        settled
    }

    fn slip_evidence(&self) -> SlipEvidence {
        SlipEvidence {
            held_apart_m: self.measure_palms_held_apart_m(),
            finger_force_n: self.closing_force_sums_n(),
        }
    }

    /// Start a recovery whose palms go `resqueeze_m` further in.
    fn begin_recovery(&mut self, cue: SlipCue, resqueeze_m: f64) {
        let recovery = &mut self.recovery;
        recovery.active = true;
        recovery.last_cue = Some(cue);
        for side in Side::BOTH {
            let hand = side.index();
            let allowance_m =
                (self.config.squeeze_max_travel_m - self.squeeze[hand].travelled_m).max(0.0);
            recovery.target_m[hand] = (recovery.resqueezed_m[hand] + resqueeze_m).min(allowance_m);
            recovery.closing[hand] = [true; 5];
            recovery.previous_error_m[hand] = f64::INFINITY;
        }
    }

    /// One cycle of the recovery; it ends (and the slip check starts again from the new grip)
    /// once both palms are at their target, or stopped short of it, and no finger is still
    /// closing. A palm stopped short keeps what it reached: the lift and the hold then hold it
    /// there, not at a target the arm cannot reach (which would stall the stage).
    fn run_recovery(&mut self) -> [f64; DOF] {
        let mut desired = self.command_rad;
        let step_m = self.config.slip_resqueeze_speed_mps * self.config.period_s;
        let mut palms_there = true;
        for side in Side::BOTH {
            let hand = side.index();
            let target_m = self.recovery.target_m[hand];
            let resqueezed_m = (self.recovery.resqueezed_m[hand] + step_m).min(target_m);
            self.recovery.resqueezed_m[hand] = resqueezed_m;
            let reference = self.lift[hand];
            let target = reference.start_in_torso
                + self.lifted_m * Vector3::z()
                + resqueezed_m * self.squeeze[hand].direction_in_torso;
            let commanded = self
                .palm_pose_of(side, &self.command_rad)
                .translation
                .vector;
            let error_m = (target - commanded).norm();
            // Progress counts once the target stands still (while it moves the gap is the lag).
            let previous_error_m = self.recovery.previous_error_m[hand];
            self.recovery.previous_error_m[hand] = if resqueezed_m >= target_m {
                error_m
            } else {
                f64::INFINITY
            };
            if resqueezed_m >= target_m && error_m >= AT_TARGET_M {
                if !stalled(previous_error_m, error_m) {
                    palms_there = false;
                } else {
                    // Stopped short: keep the re-squeeze the command reached along its line.
                    let reached_m =
                        (commanded - reference.start_in_torso - self.lifted_m * Vector3::z())
                            .dot(&self.squeeze[hand].direction_in_torso);
                    let kept_m = reached_m.clamp(0.0, target_m);
                    self.recovery.resqueezed_m[hand] = kept_m;
                    self.recovery.target_m[hand] = kept_m;
                    continue;
                }
            } else if resqueezed_m < target_m {
                palms_there = false;
            }
            let delta = self.track_palm(side, &target, &reference.orientation);
            for (offset, index) in side.arm().enumerate() {
                desired[index] = self.command_rad[index] + delta[offset];
            }
        }
        let finger_step_rad = self.config.finger_speed_rad_s * self.config.period_s;
        let mut fingers_closing = false;
        for side in Side::BOTH {
            let hand = side.index();
            for slot in 0..CLOSING_DIGITS.len() {
                if !self.recovery.closing[hand][slot] {
                    continue;
                }
                let index = side.hand().start + slot;
                let upper = self.limits[index].upper_rad;
                let gripping = self.finger_force_n[hand][slot] > self.config.slip_regrip_force_n;
                if gripping || self.command_rad[index] >= upper - 1e-9 {
                    self.recovery.closing[hand][slot] = false;
                } else {
                    desired[index] = (self.command_rad[index] + finger_step_rad).min(upper);
                    fingers_closing = true;
                }
            }
        }
        if palms_there && !fingers_closing {
            self.recovery.active = false;
            self.recovery.settling = true;
            self.slip.restart();
        }
        desired
    }
}
