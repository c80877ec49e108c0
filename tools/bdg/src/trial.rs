//! Judging a trial from the simulator's object pose, as the paper does: success is the object
//! lifted at least 5 cm above where it rested when the goal was sent, and held there 2 s, within
//! 30 s of the goal. Every `ObjectTruth` sample is judged (the launcher visits each one the
//! simulator published, so a dip between two polls breaks "held"); samples that never arrived
//! (a seq gap) are counted, and a verdict with a gap inside the hold is not a success.

use shm_schema::ObjectTruth;

/// The success criterion.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Criterion {
    /// Lift the object must reach and keep, m.
    pub lift_m: f64,
    /// Time it must stay lifted, s.
    pub hold_s: f64,
    /// Time from the goal within which it must be achieved, s.
    pub deadline_s: f64,
}

impl Default for Criterion {
    fn default() -> Self {
        Criterion {
            lift_m: 0.05,
            hold_s: 2.0,
            deadline_s: 30.0,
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

    /// Take one ground-truth sample; samples from before the start, out of order or with a
    /// non-finite time are ignored.
    pub fn observe(&mut self, truth: &ObjectTruth) {
        let Some(start) = self.start_time_s else {
            return;
        };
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
        if lift >= self.criterion.lift_m {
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
        }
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
        truth
    }

    fn judge_run(start_seq: u64, heights: impl Fn(u64) -> Option<f64>, end_seq: u64) -> Verdict {
        let mut judge = Judge::new(Criterion::default());
        judge.start(&truth(start_seq, heights(start_seq).unwrap_or(0.1)));
        for seq in start_seq + 1..=end_seq {
            if let Some(z) = heights(seq) {
                judge.observe(&truth(seq, z));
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
        assert_eq!(verdict.samples, 400);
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
            judge.observe(&truth(seq, 0.1));
        }
        assert!(judge.expired());
    }
}
