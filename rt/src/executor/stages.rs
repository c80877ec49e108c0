//! The stages, one function each, in the paper's order: approach (q0 → q1 → q2), insertion
//! (q2 → q*), hand preshape, squeeze, finger closing, lift (ending with the load check), hold.

use nalgebra::{Isometry3, UnitQuaternion, Vector3, Vector6};
use shm_schema::{ExecutorState, Reason, ReasonCode, Side, DOF};

use super::ingest::CLOSING_DIGITS;
use super::load::{carried_load_n, LoadEvidence, LoadPhase, LoadVerdict};
use super::machine::{Executor, LiftReference, SqueezeProgress};
use super::plan::{segment_duration, Segment};
use super::recovery::stalled;
use bdg_model::{arm_q, ARM_JOINTS};

impl Executor {
    pub(super) fn palm_pose_of(&self, side: Side, q: &[f64; DOF]) -> Isometry3<f64> {
        self.arms[side.index()].palm_pose(&arm_q(side, q))
    }

    pub(super) fn run_approach(&mut self) -> [f64; DOF] {
        let Some(plan) = self.plan else {
            return self.command_rad;
        };
        let segment = plan.approach[self.approach_segment.min(1)];
        let elapsed = self.elapsed_s(self.segment_started_cycle);
        let desired = segment.at(elapsed);
        if segment.finished(elapsed) {
            self.approach_segment += 1;
            self.segment_started_cycle = self.cycle;
            if self.approach_segment >= plan.approach_segments {
                self.enter(ExecutorState::Insert);
            }
        }
        desired
    }

    pub(super) fn run_insert(&mut self) -> [f64; DOF] {
        let Some(plan) = self.plan else {
            return self.command_rad;
        };
        let elapsed = self.elapsed_s(self.state_entered_cycle);
        let desired = plan.insert.at(elapsed);
        if plan.insert.finished(elapsed) {
            self.advance();
        }
        desired
    }

    pub(super) fn begin_preshape(&mut self) {
        let Some(plan) = self.plan else {
            self.preshape = None;
            return;
        };
        let mut target = self.command_rad;
        for side in Side::BOTH {
            let hand = side.hand();
            target[hand.clone()].copy_from_slice(&plan.goal_rad[hand]);
        }
        let mut config = self.config;
        config.min_segment_s = self.config.preshape_s;
        let duration = segment_duration(
            &self.arms,
            &self.limits,
            &self.command_rad,
            &target,
            self.config.palm_speed_slow_mps,
            &config,
        );
        self.preshape = Some(Segment {
            from_rad: self.command_rad,
            to_rad: target,
            duration_s: duration,
        });
    }

    pub(super) fn run_preshape(&mut self) -> [f64; DOF] {
        let Some(segment) = self.preshape else {
            self.advance();
            return self.command_rad;
        };
        let elapsed = self.elapsed_s(self.state_entered_cycle);
        let desired = segment.at(elapsed);
        if segment.finished(elapsed) {
            self.advance();
        }
        desired
    }

    pub(super) fn begin_squeeze(&mut self) {
        let left = self.palm_pose_of(Side::Left, &self.command_rad);
        let right = self.palm_pose_of(Side::Right, &self.command_rad);
        let midpoint = 0.5 * (left.translation.vector + right.translation.vector);
        for (side, palm) in [(Side::Left, left), (Side::Right, right)] {
            let toward_midpoint = midpoint - palm.translation.vector;
            let direction = if toward_midpoint.norm() > 1e-6 {
                toward_midpoint.normalize()
            } else {
                palm.rotation * Vector3::z()
            };
            let measured = self.palm_pose_of(side, &self.measured_rad);
            self.squeeze[side.index()] = SqueezeProgress {
                start_in_torso: palm.translation.vector,
                direction_in_torso: direction,
                orientation: palm.rotation,
                travelled_m: 0.0,
                previous_measured_in_torso: measured.translation.vector,
                still_cycles: 0,
                blocked: false,
                blocked_lead_m: 0.0,
            };
        }
    }

    /// Joint delta that moves `side`'s commanded palm toward the given pose.
    pub(super) fn track_palm(
        &self,
        side: Side,
        target_in_torso: &Vector3<f64>,
        orientation: &UnitQuaternion<f64>,
    ) -> [f64; ARM_JOINTS] {
        let arm = &self.arms[side.index()];
        let q = arm_q(side, &self.command_rad);
        let palm = arm.palm_pose(&q);
        let position_error = target_in_torso - palm.translation.vector;
        let orientation_error = (orientation * palm.rotation.inverse()).scaled_axis();
        let twist = Vector6::new(
            position_error.x,
            position_error.y,
            position_error.z,
            orientation_error.x,
            orientation_error.y,
            orientation_error.z,
        );
        arm.dls_step(&q, &twist, self.config.differential_ik_damping)
    }

    pub(super) fn run_squeeze(&mut self) -> [f64; DOF] {
        let mut desired = self.command_rad;
        let step_m = self.config.squeeze_speed_mps * self.config.period_s;
        for side in Side::BOTH {
            let hand = side.index();
            let measured = self
                .palm_pose_of(side, &self.measured_rad)
                .translation
                .vector;
            let commanded = self
                .palm_pose_of(side, &self.command_rad)
                .translation
                .vector;
            let progress = self.squeeze[hand];
            if progress.blocked {
                self.squeeze[hand].previous_measured_in_torso = measured;
                continue;
            }
            let motion_m = (measured - progress.previous_measured_in_torso).norm();
            let gap_m = (commanded - measured).dot(&progress.direction_in_torso);
            let still = motion_m < self.config.squeeze_still_motion_m
                && gap_m >= self.config.squeeze_min_gap_m;
            let still_cycles = if still { progress.still_cycles + 1 } else { 0 };
            self.squeeze[hand].still_cycles = still_cycles;
            self.squeeze[hand].previous_measured_in_torso = measured;
            if still_cycles >= self.config.squeeze_still_cycles {
                self.squeeze[hand].blocked = true;
                self.squeeze[hand].blocked_lead_m = gap_m;
                continue;
            }
            // Once the other palm is blocked this one presses as hard as it does and no harder:
            // pushing on would only shove the object (and the other arm) along. Before that, up
            // to squeeze_max_gap_m. Pressing that far ahead, the command holds until the palm
            // catches up or comes to rest (blocked); the held cycles spend no travel.
            let partner = self.squeeze[1 - hand];
            let lead_limit_m = if partner.blocked {
                partner.blocked_lead_m.min(self.config.squeeze_max_gap_m)
            } else {
                self.config.squeeze_max_gap_m
            };
            if gap_m >= lead_limit_m {
                continue;
            }
            if progress.travelled_m >= self.config.squeeze_max_travel_m {
                self.enter_fault(
                    Reason::new(
                        ReasonCode::SqueezeOutOfTravel,
                        Reason::NO_JOINT,
                        progress.travelled_m,
                        self.config.squeeze_max_travel_m,
                        self.cycle,
                    )
                    .on_side(side),
                );
                return self.command_rad;
            }
            let travelled = progress.travelled_m + step_m;
            self.squeeze[hand].travelled_m = travelled;
            let target = progress.start_in_torso + travelled * progress.direction_in_torso;
            let delta = self.track_palm(side, &target, &progress.orientation);
            for (offset, index) in side.arm().enumerate() {
                desired[index] = self.command_rad[index] + delta[offset];
            }
        }
        if self.squeeze.iter().all(|progress| progress.blocked) {
            self.advance();
        }
        desired
    }

    pub(super) fn run_finger_close(&mut self) -> [f64; DOF] {
        let mut desired = self.command_rad;
        let step_rad = self.config.finger_speed_rad_s * self.config.period_s;
        for side in Side::BOTH {
            let hand = side.index();
            for (slot, _digit) in CLOSING_DIGITS.iter().enumerate() {
                if self.finger_done[hand][slot] {
                    continue;
                }
                let index = side.hand().start + slot;
                let upper = self.limits[index].upper_rad;
                let touched = self.finger_force_n[hand][slot] > self.config.contact_force_n
                    || self.digit_max_taxel[hand][slot] > self.config.tactile_threshold_raw;
                let closed = self.command_rad[index] >= upper - 1e-9
                    && self.measured_rad[index] >= upper - self.config.finger_closed_tolerance_rad;
                if touched || closed {
                    self.finger_done[hand][slot] = true;
                } else {
                    desired[index] = (self.command_rad[index] + step_rad).min(upper);
                }
            }
        }
        if self.finger_done.iter().flatten().all(|done| *done) {
            self.advance();
        }
        desired
    }

    pub(super) fn begin_lift(&mut self) {
        self.lifted_m = 0.0;
        self.slip.restart();
        self.palms_held_apart_at_lift_m = self.measure_palms_held_apart_m();
        for side in Side::BOTH {
            let palm = self.palm_pose_of(side, &self.command_rad);
            self.lift[side.index()] = LiftReference {
                start_in_torso: palm.translation.vector,
                orientation: palm.rotation,
            };
            let measured = self
                .palm_pose_of(side, &self.measured_rad)
                .translation
                .vector;
            self.previous_measured_palms[side.index()] = measured;
            self.measured_palms_at_lift[side.index()] = measured;
        }
        self.palms_rose_m = 0.0;
        self.lift_error_m = f64::INFINITY;
    }

    /// Palms up by the lift height, then — palms still — the load check: the next stage runs
    /// only once the object is confirmed carried; a grasp that left it behind ends in Failed.
    /// A slip on the way pauses the lift for a recovery (`recovery.rs`). A command an arm
    /// joint's limit holds short of the top is judged where it stopped (the check then sees
    /// how far the palms rose), not waited on until the stage times out.
    pub(super) fn run_lift(&mut self) -> [f64; DOF] {
        if let Some(desired) = self.recover_in_lift() {
            self.carried_load_n = self.measure_load_n();
            return desired;
        }
        let mut desired = self.command_rad;
        let height = self.config.lift_height_m;
        self.lifted_m =
            (self.lifted_m + self.config.lift_speed_mps * self.config.period_s).min(height);
        let mut worst_error_m: f64 = 0.0;
        for side in Side::BOTH {
            if !self.config.hands.grasps_with(side) {
                continue;
            }
            let reference = self.lift[side.index()];
            let target = reference.start_in_torso
                + self.lifted_m * Vector3::z()
                + self.recovery.resqueezed_m[side.index()]
                    * self.squeeze[side.index()].direction_in_torso;
            let commanded = self
                .palm_pose_of(side, &self.command_rad)
                .translation
                .vector;
            worst_error_m = worst_error_m.max((target - commanded).norm());
            let delta = self.track_palm(side, &target, &reference.orientation);
            for (offset, index) in side.arm().enumerate() {
                desired[index] = self.command_rad[index] + delta[offset];
            }
        }
        // Progress counts once the target stands still at the top (while it rises the gap is
        // the lag).
        let stopped = stalled(self.lift_error_m, worst_error_m);
        self.lift_error_m = if self.lifted_m >= height {
            worst_error_m
        } else {
            f64::INFINITY
        };
        self.carried_load_n = self.measure_load_n();
        // The measured palms come to rest too before the check (while they move, the servos'
        // damping adds to the torques the weight is read from).
        let at_rest = self.measured_palms_still(self.config.lift_settle_motion_m);
        if self.lifted_m >= height && (worst_error_m < 0.002 || stopped) && at_rest {
            match self.check_load(LoadPhase::AfterLift) {
                LoadVerdict::Carrying => self.advance(),
                LoadVerdict::NoLoad(reason) | LoadVerdict::LostLoad(reason) => {
                    self.enter_failed(reason)
                }
                LoadVerdict::Pending => {}
            }
        }
        desired
    }

    /// Palms still, the load checked every cycle; a slip is answered by a recovery
    /// (`recovery.rs`), and the hold does not end while one is under way.
    pub(super) fn run_hold(&mut self) -> [f64; DOF] {
        if !self.keep_checking_load(LoadPhase::Hold) {
            return self.command_rad;
        }
        let desired = self.watch_for_slip();
        if !self.recovery.active && self.elapsed_s(self.state_entered_cycle) >= self.config.hold_s {
            self.advance();
        }
        desired
    }

    /// After the hold the load is still checked and a slip still answered, until a rearm.
    pub(super) fn run_done(&mut self) -> [f64; DOF] {
        if !self.keep_checking_load(LoadPhase::Done) {
            return self.command_rad;
        }
        self.watch_for_slip()
    }

    /// In the hold and after: the confirmed load must stay. Returns false once it is lost
    /// (the executor is then Failed). Without a lift nothing was confirmed and nothing is
    /// checked: Done then means "grasped", not "lifted".
    fn keep_checking_load(&mut self, phase: LoadPhase) -> bool {
        if !self.load.confirmed() {
            return true;
        }
        self.carried_load_n = self.measure_load_n();
        let phase = self.load_phase_after_recovery(phase);
        match self.check_load(phase) {
            LoadVerdict::Carrying | LoadVerdict::Pending => true,
            LoadVerdict::NoLoad(reason) | LoadVerdict::LostLoad(reason) => {
                self.enter_failed(reason);
                false
            }
        }
    }

    /// Whether neither measured palm moved more than `squeeze_still_motion_m` since the last
    /// cycle that asked.
    pub(super) fn measured_palms_at_rest(&mut self) -> bool {
        self.measured_palms_still(self.config.squeeze_still_motion_m)
    }

    /// Whether neither measured palm moved more than `motion_limit_m` since the last cycle
    /// that asked.
    fn measured_palms_still(&mut self, motion_limit_m: f64) -> bool {
        let mut motion_m: f64 = 0.0;
        for side in Side::BOTH {
            let measured = self
                .palm_pose_of(side, &self.measured_rad)
                .translation
                .vector;
            let previous = &mut self.previous_measured_palms[side.index()];
            motion_m = motion_m.max((measured - *previous).norm());
            *previous = measured;
        }
        motion_m < motion_limit_m
    }

    /// Vertical load on the grasping palms from the measured joint torques, N (NaN when the
    /// arm statics cannot be solved, which never counts as a load). A resting arm carries
    /// nothing and is not read.
    fn measure_load_n(&self) -> f64 {
        let mut forces = [Vector3::zeros(); 2];
        for side in Side::BOTH {
            if !self.config.hands.grasps_with(side) {
                continue;
            }
            let q = arm_q(side, &self.measured_rad);
            let torque = arm_q(side, &self.measured_effort_nm);
            match self.arms[side.index()].palm_wrench_from_torques(&q, &torque) {
                Some(wrench) => forces[side.index()] = wrench.fixed_rows::<3>(0).into_owned(),
                None => return f64::NAN,
            }
        }
        carried_load_n(&forces)
    }

    /// How much farther apart the measured palms are than the commanded ones, m.
    pub(super) fn measure_palms_held_apart_m(&self) -> f64 {
        let separation = |q: &[f64; DOF]| {
            (self.palm_pose_of(Side::Left, q).translation.vector
                - self.palm_pose_of(Side::Right, q).translation.vector)
                .norm()
        };
        separation(&self.measured_rad) - separation(&self.command_rad)
    }

    /// How far the midpoint of the grasping measured palms rose since the lift began, m (one
    /// hand: its palm). The midpoint, not the lower palm: an object that turned in the grip
    /// while the lift paused for a recovery leaves one palm low and the other high.
    fn measure_palms_rose_m(&self) -> f64 {
        let (sum_m, palms) = Side::BOTH
            .into_iter()
            .filter(|side| self.config.hands.grasps_with(*side))
            .map(|side| {
                self.palm_pose_of(side, &self.measured_rad).translation.z
                    - self.measured_palms_at_lift[side.index()].z
            })
            .fold((0.0, 0.0), |(sum_m, palms), rose_m| {
                (sum_m + rose_m, palms + 1.0)
            });
        sum_m / palms
    }

    fn check_load(&mut self, phase: LoadPhase) -> LoadVerdict {
        self.palms_held_apart_m = self.measure_palms_held_apart_m();
        self.palms_rose_m = self.measure_palms_rose_m();
        let evidence = LoadEvidence {
            load_n: self.carried_load_n,
            held_apart_m: self.palms_held_apart_m,
            held_apart_at_lift_m: self.palms_held_apart_at_lift_m,
            palms_rose_m: self.palms_rose_m,
        };
        self.load
            .observe(&evidence, phase, &self.config, self.cycle)
    }
}
