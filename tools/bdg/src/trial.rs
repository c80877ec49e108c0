//! Judging a trial from the simulator's object pose, as the paper does: success is the object
//! lifted at least 5 cm above where it rested when the goal was sent, and held there 2 s, within
//! 30 s of the goal. Every `ObjectTruth` sample is judged (the launcher visits each one the
//! simulator published, so a dip between two polls breaks "held"); samples that never arrived
//! (a seq gap) are counted, and a verdict with a gap inside the hold is not a success.
//!
//! Held means held steadily: from the sample the object first stands lifted, its position
//! relative to the palms' midpoint (FK of the measured arm joints) may drift at most
//! [`Criterion::max_drift_m`] and its orientation turn at most [`Criterion::max_rotation_deg`];
//! past either the hold restarts from that sample (an object sliding or turning in the hands is
//! not held, even while it stays up).

use std::collections::VecDeque;

use bdg_model::{arm_q, RobotModel};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use shm_schema::{JointState, ObjectTruth, Side, DOF};

/// Midpoint of the two palms for measured joints `q`, torso frame, m.
pub fn palms_midpoint(model: &RobotModel, q: &[f64; DOF]) -> Vector3<f64> {
    let palm = |side| {
        model
            .arm(side)
            .palm_pose(&arm_q(side, q))
            .translation
            .vector
    };
    (palm(Side::Left) + palm(Side::Right)) / 2.0
}

/// The palms' midpoint of the last joint states by seq, so that each truth sample is judged
/// with the palms of its own physics instant (the simulator stamps both with one seq).
pub struct PalmHistory {
    model: RobotModel,
    kept: usize,
    recent: VecDeque<(u64, Vector3<f64>)>,
}

impl PalmHistory {
    /// An empty history for `model` keeping the last `kept` states (≥ 1).
    pub fn new(model: RobotModel, kept: usize) -> Self {
        PalmHistory {
            model,
            kept: kept.max(1),
            recent: VecDeque::with_capacity(kept.max(1)),
        }
    }

    /// Take one joint state; non-finite joints, and a seq not after the last, are not kept.
    pub fn record(&mut self, joints: &JointState) {
        if joints.position_rad.iter().any(|q| !q.is_finite())
            || self
                .recent
                .back()
                .is_some_and(|(seq, _)| *seq >= joints.header.seq)
        {
            return;
        }
        if self.recent.len() == self.kept {
            self.recent.pop_front();
        }
        let midpoint = palms_midpoint(&self.model, &joints.position_rad);
        self.recent.push_back((joints.header.seq, midpoint));
    }

    /// The palms' midpoint at state `seq`, when that state was seen.
    pub fn at(&self, seq: u64) -> Option<Vector3<f64>> {
        let index = self.recent.binary_search_by_key(&seq, |(s, _)| *s).ok()?;
        self.recent.get(index).map(|(_, midpoint)| *midpoint)
    }
}

/// The success criterion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Criterion {
    /// Lift the object must reach and keep, m.
    pub lift_m: f64,
    /// Time it must stay lifted, s.
    pub hold_s: f64,
    /// Time from the goal within which it must be achieved, s.
    pub deadline_s: f64,
    /// Most the object may move relative to the palms' midpoint while held, m.
    pub max_drift_m: f64,
    /// Most the object may turn while held, degrees.
    pub max_rotation_deg: f64,
}

impl Default for Criterion {
    fn default() -> Self {
        Criterion {
            lift_m: 0.05,
            hold_s: 2.0,
            deadline_s: 30.0,
            max_drift_m: 0.03,
            max_rotation_deg: 15.0,
        }
    }
}

/// Running judgement of one trial.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Judge {
    criterion: Criterion,
    start_time_s: Option<f64>,
    rest_z_m: f64,
    max_lift_m: f64,
    lifted_since_s: Option<f64>,
    longest_hold_s: f64,
    succeeded_at_s: Option<f64>,
    last_time_s: f64,
    last_seq: u64,
    samples: u64,
    missed_samples: u64,
    /// At the start of the current hold: the object relative to the palms' midpoint (None when
    /// the palms were not known) and its orientation.
    hold_reference: Option<(Option<Vector3<f64>>, UnitQuaternion<f64>)>,
    max_drift_m: f64,
    max_rotation_deg: f64,
    slips: u32,
}

/// The verdict.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Verdict {
    /// Whether the criterion was met.
    pub success: bool,
    /// Highest lift of the object over its rest height at the goal, m.
    pub max_lift_m: f64,
    /// Longest time it stayed lifted ≥ the threshold, s.
    pub hold_s: f64,
    /// Time from the goal to success (or to the end of the trial), s.
    pub elapsed_s: f64,
    /// Truth samples judged.
    pub samples: u64,
    /// Truth samples that never arrived (seq gaps) since the goal.
    pub missed_samples: u64,
    /// Largest drift of the object relative to the palms' midpoint within a hold, m.
    pub max_drift_m: f64,
    /// Largest turn of the object within a hold, degrees.
    pub max_rotation_deg: f64,
    /// Holds broken by drift or rotation past the criterion.
    pub slips: u32,
}

impl Judge {
    /// A judge that has not started.
    pub fn new(criterion: Criterion) -> Self {
        Judge {
            criterion,
            start_time_s: None,
            rest_z_m: 0.0,
            max_lift_m: 0.0,
            lifted_since_s: None,
            longest_hold_s: 0.0,
            succeeded_at_s: None,
            last_time_s: 0.0,
            last_seq: 0,
            samples: 0,
            missed_samples: 0,
            hold_reference: None,
            max_drift_m: 0.0,
            max_rotation_deg: 0.0,
            slips: 0,
        }
    }

    /// Start the clock at the goal, with the object's rest height where it is now (not where it
    /// was when the simulation started: it may have settled, or been pushed, since).
    pub fn start(&mut self, truth: &ObjectTruth) {
        self.start_time_s = Some(truth.sim_time_s);
        self.rest_z_m = truth.object_in_torso.translation_m[2];
        self.last_time_s = truth.sim_time_s;
        self.last_seq = truth.header.seq;
    }

    /// Take one ground-truth sample with the palms' midpoint at the same instant (torso frame,
    /// m; None when no joint state of that instant is known: then only rotation is checked);
    /// samples from before the start, out of order or with a non-finite time are ignored, and
    /// so is every sample once the trial has succeeded: the verdict's figures are those of the
    /// sample that decided it, not of whichever sample the watcher read last before it stopped.
    pub fn observe(&mut self, truth: &ObjectTruth, palms_midpoint_m: Option<Vector3<f64>>) {
        let Some(start) = self.start_time_s else {
            return;
        };
        if self.succeeded_at_s.is_some() {
            return;
        }
        let now = truth.sim_time_s;
        if !now.is_finite() || now < self.last_time_s || truth.header.seq <= self.last_seq {
            return;
        }
        let gap = truth.header.seq - self.last_seq - 1;
        self.missed_samples += gap;
        self.last_seq = truth.header.seq;
        self.last_time_s = now;
        self.samples += 1;
        let lift = truth.object_in_torso.translation_m[2] - self.rest_z_m;
        if lift.is_finite() {
            self.max_lift_m = self.max_lift_m.max(lift);
        }
        // A hold is only as long as it was seen: a gap restarts it (what happened in the
        // missing samples is unknown).
        if gap > 0 {
            self.lifted_since_s = None;
        }
        if lift >= self.criterion.lift_m && !self.moved_in_hands(truth, palms_midpoint_m) {
            let since = *self.lifted_since_s.get_or_insert(now);
            self.longest_hold_s = self.longest_hold_s.max(now - since);
            if self.longest_hold_s >= self.criterion.hold_s
                && self.succeeded_at_s.is_none()
                && now - start <= self.criterion.deadline_s
            {
                self.succeeded_at_s = Some(now);
            }
        } else {
            self.lifted_since_s = None;
            self.hold_reference = None;
        }
    }

    /// Whether the lifted object drifted or turned past the criterion since the current hold
    /// began (a hold begins at this sample when none runs). A break restarts the hold here.
    fn moved_in_hands(
        &mut self,
        truth: &ObjectTruth,
        palms_midpoint_m: Option<Vector3<f64>>,
    ) -> bool {
        let position = Vector3::from(truth.object_in_torso.translation_m);
        let [x, y, z, w] = truth.object_in_torso.rotation_xyzw;
        let rotation = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
        let relative = palms_midpoint_m.map(|palms| position - palms);
        if self.lifted_since_s.is_none() {
            self.hold_reference = Some((relative, rotation));
            return false;
        }
        let Some((reference_relative, reference_rotation)) = self.hold_reference else {
            self.hold_reference = Some((relative, rotation));
            return false;
        };
        let drift = match (relative, reference_relative) {
            (Some(now), Some(then)) => (now - then).norm(),
            _ => 0.0,
        };
        let turn_deg = reference_rotation.angle_to(&rotation).to_degrees();
        // NaN compares false: a non-finite pose counts as moved.
        let steady =
            drift <= self.criterion.max_drift_m && turn_deg <= self.criterion.max_rotation_deg;
        if drift.is_finite() {
            self.max_drift_m = self.max_drift_m.max(drift);
        }
        if turn_deg.is_finite() {
            self.max_rotation_deg = self.max_rotation_deg.max(turn_deg);
        }
        if steady {
            return false;
        }
        self.slips += 1;
        self.lifted_since_s = None;
        self.hold_reference = None;
        true
    }

    /// Whether the deadline has passed without success.
    pub fn expired(&self) -> bool {
        match self.start_time_s {
            Some(start) => {
                self.succeeded_at_s.is_none()
                    && self.last_time_s - start > self.criterion.deadline_s
            }
            None => false,
        }
    }

    /// The verdict so far.
    pub fn verdict(&self) -> Verdict {
        let start = self.start_time_s.unwrap_or(self.last_time_s);
        Verdict {
            success: self.succeeded_at_s.is_some(),
            max_lift_m: self.max_lift_m,
            hold_s: self.longest_hold_s,
            elapsed_s: self.succeeded_at_s.unwrap_or(self.last_time_s) - start,
            samples: self.samples,
            missed_samples: self.missed_samples,
            max_drift_m: self.max_drift_m,
            max_rotation_deg: self.max_rotation_deg,
            slips: self.slips,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_schema::Zeroable;

    const PERIOD_S: f64 = 0.02;

    /// The sample of period `seq`: time seq × 20 ms, object centre at `z_m`; the simulation
    /// started with the object at 0.1 m.
    fn truth(seq: u64, z_m: f64) -> ObjectTruth {
        let mut truth = ObjectTruth::zeroed();
        truth.header.seq = seq;
        truth.sim_time_s = seq as f64 * PERIOD_S;
        truth.initial_object_in_torso.translation_m[2] = 0.1;
        truth.object_in_torso.translation_m[2] = z_m;
        truth.object_in_torso.rotation_xyzw = [0.0, 0.0, 0.0, 1.0];
        truth
    }

    /// The same sample with the object turned `yaw_deg` about z.
    fn turned(mut truth: ObjectTruth, yaw_deg: f64) -> ObjectTruth {
        let half = yaw_deg.to_radians() / 2.0;
        truth.object_in_torso.rotation_xyzw = [0.0, 0.0, half.sin(), half.cos()];
        truth
    }

    fn judge_run(start_seq: u64, heights: impl Fn(u64) -> Option<f64>, end_seq: u64) -> Verdict {
        let mut judge = Judge::new(Criterion::default());
        judge.start(&truth(start_seq, heights(start_seq).unwrap_or(0.1)));
        for seq in start_seq + 1..=end_seq {
            if let Some(z) = heights(seq) {
                judge.observe(&truth(seq, z), None);
            }
        }
        judge.verdict()
    }

    #[test]
    fn lifted_and_held_two_seconds_succeeds() {
        // Goal at 1 s; lifted 7 cm from 4 s on.
        let verdict = judge_run(50, |seq| Some(if seq < 200 { 0.1 } else { 0.17 }), 450);
        assert!(verdict.success, "{verdict:?}");
        assert!((verdict.max_lift_m - 0.07).abs() < 1e-9);
        assert!((verdict.elapsed_s - 5.0).abs() < 0.03, "{verdict:?}");
        assert_eq!(verdict.missed_samples, 0);
        // Judged up to the sample that decided it: 2 s after the lift at 4 s.
        assert_eq!(verdict.samples, 250);
        assert!((verdict.hold_s - 2.0).abs() < 1e-9, "{verdict:?}");
    }

    #[test]
    fn a_decided_success_is_not_changed_by_the_samples_watched_after_it() {
        // Succeeded at 6 s (seq 300); then lifted further, then dropped: whichever sample the
        // watcher stops at, the verdict is the one of seq 300.
        let decided = judge_run(50, |seq| Some(if seq < 200 { 0.1 } else { 0.17 }), 300);
        assert!(decided.success, "{decided:?}");
        for end in [301, 320, 450] {
            let later = judge_run(
                50,
                |seq| {
                    Some(match seq {
                        ..200 => 0.1,
                        200..=305 => 0.17,
                        306..=330 => 0.25,
                        _ => 0.1,
                    })
                },
                end,
            );
            assert_eq!(later, decided, "watched to seq {end}");
        }
    }

    #[test]
    fn the_rest_height_is_taken_at_the_goal_not_at_the_start_of_the_simulation() {
        // The object settled 3 cm lower before the goal; lifted to 4 cm over its start but
        // 7 cm over where it rested at the goal: that is a 7 cm lift.
        let verdict = judge_run(50, |seq| Some(if seq < 200 { 0.07 } else { 0.14 }), 450);
        assert!(verdict.success, "{verdict:?}");
        assert!((verdict.max_lift_m - 0.07).abs() < 1e-9, "{verdict:?}");
        // Raised 3 cm by the robot before the goal, then 4 cm more: 4 cm is not enough.
        let verdict = judge_run(50, |seq| Some(if seq < 200 { 0.13 } else { 0.17 }), 450);
        assert!(!verdict.success, "{verdict:?}");
        assert!((verdict.max_lift_m - 0.04).abs() < 1e-9, "{verdict:?}");
    }

    #[test]
    fn one_dipped_sample_breaks_the_hold() {
        // Lifted from 1 s; a single 20 ms sample back at the table at 2.5 s.
        let verdict = judge_run(
            0,
            |seq| {
                Some(if seq == 125 {
                    0.1
                } else if seq >= 50 {
                    0.17
                } else {
                    0.1
                })
            },
            220,
        );
        assert!(!verdict.success, "{verdict:?}");
        assert!(verdict.hold_s < 2.0, "{verdict:?}");
    }

    #[test]
    fn dropping_before_two_seconds_restarts_the_hold() {
        let verdict = judge_run(
            0,
            |seq| {
                let t = seq as f64 * PERIOD_S;
                Some(if (1.0..2.5).contains(&t) { 0.16 } else { 0.1 })
            },
            200,
        );
        assert!(!verdict.success);
        assert!(verdict.hold_s < 1.6 && verdict.hold_s > 1.4, "{verdict:?}");
    }

    #[test]
    fn missing_samples_are_counted_and_do_not_count_as_held() {
        // Lifted from 1 s, but 10 samples in the middle of the hold never arrived: what the
        // object did then is unknown, so the hold restarts after the gap.
        let verdict = judge_run(
            0,
            |seq| (!(100..110).contains(&seq)).then_some(if seq >= 50 { 0.17 } else { 0.1 }),
            200,
        );
        assert_eq!(verdict.missed_samples, 10);
        assert!(!verdict.success, "{verdict:?}");
        assert!(verdict.hold_s < 2.0, "{verdict:?}");
    }

    #[test]
    fn an_object_turning_30_degrees_in_the_hold_is_not_held() {
        // Lifted 7 cm from 1 s; from 1.5 s it turns steadily to 30° at 2.5 s and stays there
        // until 3.5 s: up the whole time, but never 2 s without turning past 15°.
        let mut judge = Judge::new(Criterion::default());
        judge.start(&truth(0, 0.1));
        for seq in 1..=175 {
            let t = seq as f64 * PERIOD_S;
            let z = if t >= 1.0 { 0.17 } else { 0.1 };
            let yaw = (30.0 * (t - 1.5)).clamp(0.0, 30.0);
            judge.observe(&turned(truth(seq, z), yaw), None);
        }
        let verdict = judge.verdict();
        assert!(!verdict.success, "{verdict:?}");
        assert_eq!(verdict.slips, 1, "{verdict:?}");
        assert!(verdict.max_rotation_deg > 15.0, "{verdict:?}");
        // The same turn of 10° is within the criterion.
        let mut judge = Judge::new(Criterion::default());
        judge.start(&truth(0, 0.1));
        for seq in 1..=175 {
            let t = seq as f64 * PERIOD_S;
            let z = if t >= 1.0 { 0.17 } else { 0.1 };
            let yaw = (10.0 * (t - 1.5)).clamp(0.0, 10.0);
            judge.observe(&turned(truth(seq, z), yaw), None);
        }
        let verdict = judge.verdict();
        assert!(verdict.success, "{verdict:?}");
        assert!(
            (verdict.max_rotation_deg - 10.0).abs() < 1e-6,
            "{verdict:?}"
        );
    }

    #[test]
    fn an_object_sliding_down_between_the_palms_is_not_held() {
        // Palms lifted 12 cm from 1 s; the object came up 12 cm with them, then slides down
        // 1 cm per 0.2 s from 1.5 s: still 7 cm up at 2.5 s, but 4 cm below the palms' grip.
        let palms = |seq: u64| {
            let t = seq as f64 * PERIOD_S;
            Vector3::new(0.0, 0.0, if t >= 1.0 { 0.22 } else { 0.1 })
        };
        let object_z = |seq: u64| {
            let t = seq as f64 * PERIOD_S;
            if t < 1.0 {
                0.1
            } else {
                0.22 - (0.05 * (t - 1.5)).clamp(0.0, 0.05)
            }
        };
        let mut judge = Judge::new(Criterion::default());
        judge.start(&truth(0, 0.1));
        for seq in 1..=175 {
            judge.observe(&truth(seq, object_z(seq)), Some(palms(seq)));
        }
        let verdict = judge.verdict();
        assert!(!verdict.success, "{verdict:?}");
        assert!(
            verdict.slips >= 1 && verdict.max_drift_m > 0.03,
            "{verdict:?}"
        );
        // Without the palms it only sees an object that is up: the palms are what tell.
        let mut judge = Judge::new(Criterion::default());
        judge.start(&truth(0, 0.1));
        for seq in 1..=175 {
            judge.observe(&truth(seq, object_z(seq)), None);
        }
        assert!(judge.verdict().success);
        // Object and palms rising together are held, however far they go.
        let mut judge = Judge::new(Criterion::default());
        judge.start(&truth(0, 0.1));
        for seq in 1..=200 {
            let rise = (seq as f64 * PERIOD_S - 1.0).max(0.0) * 0.05;
            judge.observe(
                &truth(seq, 0.1 + rise),
                Some(Vector3::new(0.0, 0.0, 0.1 + rise)),
            );
        }
        let verdict = judge.verdict();
        assert!(verdict.success, "{verdict:?}");
        assert!(verdict.max_drift_m < 1e-9, "{verdict:?}");
    }

    #[test]
    fn lifted_only_4_cm_fails() {
        let verdict = judge_run(0, |seq| Some(if seq >= 50 { 0.14 } else { 0.1 }), 400);
        assert!(!verdict.success, "{verdict:?}");
        assert!((verdict.max_lift_m - 0.04).abs() < 1e-9, "{verdict:?}");
    }

    #[test]
    fn a_non_finite_pose_in_the_hold_breaks_it() {
        let mut judge = Judge::new(Criterion::default());
        judge.start(&truth(0, 0.1));
        for seq in 1..=200 {
            let mut sample = truth(seq, if seq >= 10 { 0.17 } else { 0.1 });
            if seq == 100 {
                sample.object_in_torso.rotation_xyzw = [f64::NAN; 4];
            }
            judge.observe(&sample, None);
        }
        let verdict = judge.verdict();
        assert_eq!(verdict.slips, 1, "{verdict:?}");
        assert!(verdict.hold_s < 2.0 && !verdict.success, "{verdict:?}");
    }

    #[test]
    fn success_after_the_deadline_does_not_count() {
        let verdict = judge_run(
            0,
            |seq| {
                Some(if seq as f64 * PERIOD_S > 29.0 {
                    0.2
                } else {
                    0.1
                })
            },
            2000,
        );
        assert!(!verdict.success);
        let mut judge = Judge::new(Criterion::default());
        judge.start(&truth(0, 0.1));
        for seq in 1..2000 {
            judge.observe(&truth(seq, 0.1), None);
        }
        assert!(judge.expired());
    }
}
