//! The annotated cycle of a trial: the grasp as the hands hold the object, before it is lifted.
//!
//! Rule: the first executor cycle whose state is past FingerClose (Lift, or Hold / Done when
//! the lift stage is switched off): the squeeze and the finger closing are done. The object
//! must not have risen yet there (lift over its start below [`MAX_ANNOTATION_LIFT_M`]); a trial
//! where it already has is an error naming the trial (the annotation would show the grasp
//! after the object moved in the hands). The manifest's `annotation_cycle` overrides the rule
//! (and is the only way to annotate a recording without an executor, e.g. teleoperation). The
//! pair's joints are the measured `JointState.position_rad` the cycle held (26-DoF layout).

use shm_schema::{ExecutorState, DOF};

use crate::error::DatasetError;

/// The object counts as risen from this lift over its start, m.
pub const MAX_ANNOTATION_LIFT_M: f64 = 0.005;

/// One cycle of a trial, as far as the annotation needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleRecord {
    /// Executor cycle (from 1), or the robot state's number without an executor.
    pub cycle: u64,
    /// The executor's state after the cycle (None: no executor, or an unknown value).
    pub state: Option<ExecutorState>,
    /// The measured joints the cycle held (None: it held no robot state yet).
    pub joints_rad: Option<[f64; DOF]>,
    /// The object's lift over its start at that physics instant (None: no ground truth).
    pub lift_m: Option<f64>,
}

/// The cycle chosen and the pair's joints.
#[derive(Debug, Clone, PartialEq)]
pub struct Annotation {
    /// The cycle.
    pub cycle: u64,
    /// Measured joints there, rad.
    pub joints_rad: [f64; DOF],
}

fn past_finger_close(state: Option<ExecutorState>) -> bool {
    matches!(
        state,
        Some(ExecutorState::Lift | ExecutorState::Hold | ExecutorState::Done)
    )
}

/// Annotate trial `trial_id` (named in errors) from its cycles; `override_cycle` is the
/// manifest's `annotation_cycle`.
pub fn annotate(
    trial_id: &str,
    cycles: &[CycleRecord],
    override_cycle: Option<u64>,
) -> Result<Annotation, DatasetError> {
    let bad = |what: String| DatasetError::at(format!("trial {trial_id}"), what);
    let chosen = match override_cycle {
        Some(cycle) => cycles.iter().find(|c| c.cycle == cycle).ok_or_else(|| {
            bad(format!(
                "annotation_cycle {cycle} is not in its recording (cycles {} … {})",
                cycles.first().map_or(0, |c| c.cycle),
                cycles.last().map_or(0, |c| c.cycle)
            ))
        })?,
        None => {
            let chosen = cycles
                .iter()
                .find(|c| past_finger_close(c.state))
                .ok_or_else(|| {
                    let last = cycles
                        .iter()
                        .rev()
                        .find_map(|c| c.state)
                        .map_or("none", ExecutorState::name);
                    bad(format!(
                        "the executor never got past FingerClose (last state {last}): no cycle \
                         to annotate (set annotation_cycle to choose one)"
                    ))
                })?;
            match chosen.lift_m {
                Some(lift) if lift < MAX_ANNOTATION_LIFT_M => {}
                Some(lift) => {
                    return Err(bad(format!(
                        "at cycle {} (the executor in {}) the object has already risen {:.1} mm \
                         (≥ {:.0} mm): the grasp is not annotated after the object moved",
                        chosen.cycle,
                        chosen.state.map_or("?", ExecutorState::name),
                        lift * 1e3,
                        MAX_ANNOTATION_LIFT_M * 1e3
                    )))
                }
                None => {
                    return Err(bad(format!(
                        "cycle {} has no object ground truth: cannot check that the object has \
                         not risen",
                        chosen.cycle
                    )))
                }
            }
            chosen
        }
    };
    let joints_rad = chosen.joints_rad.ok_or_else(|| {
        bad(format!(
            "cycle {} held no robot state: no joints to annotate",
            chosen.cycle
        ))
    })?;
    if let Some(joint) = joints_rad.iter().position(|q| !q.is_finite()) {
        return Err(bad(format!(
            "cycle {}: measured joint {} is {}, not finite",
            chosen.cycle,
            shm_schema::JOINT_NAMES[joint],
            joints_rad[joint]
        )));
    }
    Ok(Annotation {
        cycle: chosen.cycle,
        joints_rad,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A trial with known timing: Approach from cycle 1, Squeeze from 20, FingerClose from 30,
    /// Lift from `lift_from`, Hold from 80; the object rises from cycle `rises_at`, 2 mm per
    /// cycle. Joints encode the cycle so the test sees which cycle's state was taken.
    fn trial(lift_from: u64, rises_at: u64, lift_stage: bool) -> Vec<CycleRecord> {
        (1..=100)
            .map(|cycle| {
                let state = match cycle {
                    0..20 => ExecutorState::Approach,
                    20..30 => ExecutorState::Squeeze,
                    c if c < lift_from => ExecutorState::FingerClose,
                    c if c < 80 && lift_stage => ExecutorState::Lift,
                    _ => ExecutorState::Hold,
                };
                let lift_m = if cycle >= rises_at {
                    (cycle - rises_at + 1) as f64 * 0.002
                } else {
                    0.0001
                };
                CycleRecord {
                    cycle,
                    state: Some(state),
                    joints_rad: Some([cycle as f64; DOF]),
                    lift_m: Some(lift_m),
                }
            })
            .collect()
    }

    #[test]
    fn the_first_cycle_in_lift_is_annotated_with_the_joints_it_held() {
        let annotation = annotate("box/p00/g0", &trial(42, 45, true), None).expect("annotated");
        assert_eq!(annotation.cycle, 42);
        assert_eq!(annotation.joints_rad, [42.0; DOF]);
    }

    #[test]
    fn without_a_lift_stage_the_stage_after_finger_close_is_annotated() {
        let cycles = trial(50, 90, false);
        let annotation = annotate("box/p00/g0", &cycles, None).expect("annotated");
        assert_eq!(annotation.cycle, 50);
        assert_eq!(cycles[49].state, Some(ExecutorState::Hold));
    }

    #[test]
    fn an_object_that_already_rose_is_an_error_naming_the_trial() {
        // Rises at 40 (2 mm), 41 (4 mm), 42 (6 mm): Lift entered at 42 is too late.
        let error = annotate("ball/p03/g1", &trial(42, 40, true), None).expect_err("refused");
        let text = error.to_string();
        assert!(text.starts_with("trial ball/p03/g1: at cycle 42"), "{text}");
        assert!(text.contains("6.0 mm"), "{text}");
        // One cycle earlier the object has risen 4 mm only: accepted.
        assert_eq!(
            annotate("ball/p03/g1", &trial(41, 40, true), None)
                .expect("4 mm is below 5 mm")
                .cycle,
            41
        );
    }

    #[test]
    fn the_manifest_override_wins_and_must_exist() {
        let cycles = trial(42, 45, true);
        let annotation = annotate("box/p00/g0", &cycles, Some(35)).expect("override");
        assert_eq!((annotation.cycle, annotation.joints_rad[0]), (35, 35.0));
        let error = annotate("box/p00/g0", &cycles, Some(500)).expect_err("no such cycle");
        assert_eq!(
            error.to_string(),
            "trial box/p00/g0: annotation_cycle 500 is not in its recording (cycles 1 … 100)"
        );
    }

    #[test]
    fn a_trial_that_never_passed_finger_close_is_an_error() {
        let cycles: Vec<CycleRecord> = trial(200, 300, true)
            .into_iter()
            .map(|mut c| {
                if c.cycle > 60 {
                    c.state = Some(ExecutorState::Failed);
                }
                c
            })
            .collect();
        let error = annotate("box/p00/g0", &cycles, None).expect_err("refused");
        assert!(error.to_string().contains("last state Failed"), "{error}");
    }
}
