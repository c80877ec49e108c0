//! Judging a trial from the simulator's object pose, as the paper does: success is the object
//! lifted at least 5 cm above where it started and held there 2 s, within 30 s of the goal.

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
    initial_z_m: f64,
    max_lift_m: f64,
    lifted_since_s: Option<f64>,
    longest_hold_s: f64,
    succeeded_at_s: Option<f64>,
    last_time_s: f64,
}

/// The verdict.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Verdict {
    /// Whether the criterion was met.
    pub success: bool,
    /// Highest lift of the object over its start, m.
    pub max_lift_m: f64,
    /// Longest time it stayed lifted ≥ the threshold, s.
    pub hold_s: f64,
    /// Time from the goal to success (or to the end of the trial), s.
    pub elapsed_s: f64,
}

impl Judge {
    /// A judge for a trial whose object started at the pose in `truth`.
    pub fn new(criterion: Criterion) -> Self {
        Judge {
            criterion,
            start_time_s: None,
            initial_z_m: 0.0,
            max_lift_m: 0.0,
            lifted_since_s: None,
            longest_hold_s: 0.0,
            succeeded_at_s: None,
            last_time_s: 0.0,
        }
    }

    /// Start the clock at the goal, with the object where it is now.
    pub fn start(&mut self, truth: &ObjectTruth) {
        self.start_time_s = Some(truth.sim_time_s);
        self.initial_z_m = truth.initial_object_in_torso.translation_m[2];
        self.last_time_s = truth.sim_time_s;
    }

    /// Take one ground-truth sample.
    pub fn observe(&mut self, truth: &ObjectTruth) {
        let Some(start) = self.start_time_s else {
            return;
        };
        let now = truth.sim_time_s;
        if !now.is_finite() || now < self.last_time_s {
            return;
        }
        self.last_time_s = now;
        let lift = truth.object_in_torso.translation_m[2] - self.initial_z_m;
        if lift.is_finite() {
            self.max_lift_m = self.max_lift_m.max(lift);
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
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_schema::Zeroable;

    fn truth(time_s: f64, z_m: f64) -> ObjectTruth {
        let mut truth = ObjectTruth::zeroed();
        truth.sim_time_s = time_s;
        truth.initial_object_in_torso.translation_m[2] = 0.1;
        truth.object_in_torso.translation_m[2] = z_m;
        truth
    }

    #[test]
    fn lifted_and_held_two_seconds_succeeds() {
        let mut judge = Judge::new(Criterion::default());
        judge.start(&truth(1.0, 0.1));
        for step in 0..400 {
            let t = 1.0 + step as f64 * 0.02;
            let z = if t < 4.0 { 0.1 } else { 0.17 };
            judge.observe(&truth(t, z));
        }
        let verdict = judge.verdict();
        assert!(verdict.success, "{verdict:?}");
        assert!((verdict.max_lift_m - 0.07).abs() < 1e-9);
        assert!((verdict.elapsed_s - 5.0).abs() < 0.03);
    }

    #[test]
    fn dropping_before_two_seconds_restarts_the_hold() {
        let mut judge = Judge::new(Criterion::default());
        judge.start(&truth(0.0, 0.1));
        for step in 0..200 {
            let t = step as f64 * 0.02;
            let z = if (1.0..2.5).contains(&t) { 0.16 } else { 0.1 };
            judge.observe(&truth(t, z));
        }
        let verdict = judge.verdict();
        assert!(!verdict.success);
        assert!(verdict.hold_s < 1.6 && verdict.hold_s > 1.4, "{verdict:?}");
    }

    #[test]
    fn success_after_the_deadline_does_not_count() {
        let mut judge = Judge::new(Criterion::default());
        judge.start(&truth(0.0, 0.1));
        for step in 0..2000 {
            let t = step as f64 * 0.02;
            judge.observe(&truth(t, if t > 29.0 { 0.2 } else { 0.1 }));
        }
        assert!(!judge.verdict().success);
        assert!(judge.expired());
    }
}
