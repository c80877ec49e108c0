//! The scripted demonstrator, our stand-in for teleoperation: for an object at a placement it
//! proposes grasps from the object's true geometry, solves each by IK (the analytic grasp's own
//! reach and clearance checks drop the unreachable and those that would meet the table or the
//! object on the way), runs the rest in lock-step through the executor's own `step`
//! ([`crate::trial`]) and keeps the trials that pass the paper's test, up to K distinct ones.
//!
//! Proposals vary what a person varies: how steeply the fingers point down on a face (each of
//! the analytic grasp's tilts tried first in turn), how low on the face the palms sit, how far
//! out they stop before the squeeze, and for a ball the fingers' angle and curl. Distinct is
//! judged on what the dataset stores — the measured joints at the annotated cycle — so two
//! proposals that end in the same grasp count once.

use bdg_model::grasp::{analytic_grasp, AnalyticGrasp, GraspRules, ObjectGeometry, Profile};
use bdg_model::{arm_q, RobotModel};
use bdg_rt::executor::ExecutorConfig;
use bdg_sim::SceneConfig;
use nalgebra::Vector3;
use shm_schema::{Side, DOF};

use crate::annotate::{annotate, CycleRecord};

use crate::trial::{run_trial_observed, TrialError, TrialLimits, TrialOutcome, TrialRecording};

/// Palms at least this far apart (either palm), m …
pub const DISTINCT_PALM_M: f64 = 0.03;
/// … or a finger joint at least this far apart, rad, for two grasps to be distinct.
pub const DISTINCT_FINGER_RAD: f64 = 0.3;

/// One proposed grasp, solved.
#[derive(Clone, Debug)]
pub struct Proposal {
    /// How it was made, e.g. `tilt2+lower3cm`.
    pub variant: String,
    /// The solved grasp (goal joints, palm poses).
    pub grasp: AnalyticGrasp,
}

/// Why a proposal was not run.
#[derive(Clone, Debug)]
pub struct Unreachable {
    /// The variant.
    pub variant: String,
    /// The analytic grasp's reason.
    pub reason: String,
}

/// Rules variants, each named, starting with the executor's own rules.
fn rule_variants(geometry: &ObjectGeometry, base: &GraspRules) -> Vec<(String, GraspRules)> {
    let mut variants = vec![("default".to_string(), *base)];
    match geometry.profile {
        Profile::Ball { .. } => {
            for (name, down_rad, curl_rad) in [
                ("fingers-down-15deg", 15f64.to_radians(), None),
                ("curl-0.6", 0.0, Some(0.6)),
                ("fingers-down-15deg+curl-0.6", 15f64.to_radians(), Some(0.6)),
                ("open", 0.0, Some(0.0)),
            ] {
                let mut rules = *base;
                rules.ball_fingers_down_rad = base.ball_fingers_down_rad + down_rad;
                if let Some(curl) = curl_rad {
                    for finger in 0..4 {
                        rules.ball_preshape_rad[finger] = curl;
                    }
                }
                variants.push((name.to_string(), rules));
            }
        }
        Profile::BoxLike | Profile::RoundWalled { .. } => {
            // Each tilt first in turn (the others stay as fallbacks for the other arm).
            for first in 1..base.tilts.len() {
                let mut rules = *base;
                rules.tilts.rotate_left(first);
                variants.push((format!("tilt{first}"), rules));
            }
            for lower_m in [0.03, 0.06] {
                let mut rules = *base;
                for tilt in &mut rules.tilts {
                    tilt.palm_below_top_m += lower_m;
                }
                variants.push((format!("lower{}cm", (lower_m * 100.0).round()), rules));
            }
        }
    }
    let mut wider = *base;
    wider.clearance_m = base.clearance_m + 0.01;
    variants.push(("clearance+1cm".to_string(), wider));
    variants
}

/// Every proposal for the object, solved; the unreachable ones with their reasons. Proposals
/// whose goals are the same to 1 mrad are one.
pub fn propose(
    model: &RobotModel,
    geometry: &ObjectGeometry,
    base: &GraspRules,
) -> (Vec<Proposal>, Vec<Unreachable>) {
    let mut proposals: Vec<Proposal> = Vec::new();
    let mut unreachable = Vec::new();
    for (variant, rules) in rule_variants(geometry, base) {
        match analytic_grasp(model, geometry, &rules) {
            Ok(grasp) => {
                let same = proposals.iter().any(|p| {
                    p.grasp
                        .joints_rad
                        .iter()
                        .zip(&grasp.joints_rad)
                        .all(|(a, b)| (a - b).abs() < 1e-3)
                });
                if !same {
                    proposals.push(Proposal { variant, grasp });
                }
            }
            Err(error) => unreachable.push(Unreachable {
                variant,
                reason: error.to_string(),
            }),
        }
    }
    (proposals, unreachable)
}

/// The grasp as the dataset stores it: the measured joints at the annotated cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnnotatedGrasp {
    /// The cycle (from 1).
    pub cycle: u64,
    /// Measured joints then, rad, 26-DoF layout.
    pub joints_rad: [f64; DOF],
    /// Palm origins by FK of those joints, `[left, right]`, torso frame, m.
    pub palms_m: [[f64; 3]; 2],
}

impl AnnotatedGrasp {
    /// The goal of a proposal in the same terms (its palm poses and goal joints; cycle 0).
    pub fn of_goal(grasp: &AnalyticGrasp) -> Self {
        let palms_m = grasp.palms_in_torso.map(|palm| {
            let p = palm.translation.vector;
            [p.x, p.y, p.z]
        });
        AnnotatedGrasp {
            cycle: 0,
            joints_rad: grasp.joints_rad,
            palms_m,
        }
    }

    /// Whether `self` and `other` are distinct grasps (palms ≥ 3 cm or a finger ≥ 0.3 rad).
    pub fn distinct_from(&self, other: &AnnotatedGrasp) -> bool {
        let palms = (0..2).any(|side| {
            let a = Vector3::from(self.palms_m[side]);
            let b = Vector3::from(other.palms_m[side]);
            (a - b).norm() >= DISTINCT_PALM_M
        });
        let fingers = Side::BOTH.iter().any(|side| {
            side.hand()
                .any(|j| (self.joints_rad[j] - other.joints_rad[j]).abs() >= DISTINCT_FINGER_RAD)
        });
        palms || fingers
    }
}

/// One demonstration run.
#[derive(Clone, Debug)]
pub struct Demonstration {
    /// The proposal it ran.
    pub proposal: Proposal,
    /// How the trial ended.
    pub outcome: TrialOutcome,
    /// The annotated grasp (None when the trial never reached it).
    pub annotated: Option<AnnotatedGrasp>,
}

/// Run one proposal, recording it if asked; `id` names the trial in errors. The annotation is
/// the dataset builder's own rule ([`crate::annotate`]) over the trial's cycles.
pub fn demonstrate(
    model: &RobotModel,
    scene: &SceneConfig,
    config: &ExecutorConfig,
    proposal: &Proposal,
    id: &str,
    recording: Option<TrialRecording>,
) -> Result<Demonstration, TrialError> {
    let mut cycles = Vec::new();
    let outcome = run_trial_observed(
        scene.clone(),
        *config,
        &proposal.grasp.joints_rad,
        TrialLimits::default(),
        recording,
        |view| {
            let truth = view.truth;
            cycles.push(CycleRecord {
                cycle: view.cycle,
                state: Some(view.out.state),
                joints_rad: Some(view.joint_state.position_rad),
                lift_m: Some(
                    truth.object_in_torso.translation_m[2]
                        - truth.initial_object_in_torso.translation_m[2],
                ),
            });
        },
    )?;
    let annotated = annotate(id, &cycles, None).ok().map(|annotation| {
        let q = annotation.joints_rad;
        let palms_m = Side::BOTH.map(|side| {
            let p = model
                .arm(side)
                .palm_pose(&arm_q(side, &q))
                .translation
                .vector;
            [p.x, p.y, p.z]
        });
        AnnotatedGrasp {
            cycle: annotation.cycle,
            joints_rad: q,
            palms_m,
        }
    });
    Ok(Demonstration {
        proposal: proposal.clone(),
        outcome,
        annotated,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grasps_are_distinct_by_palm_distance_or_finger_angle() {
        let base = AnnotatedGrasp {
            cycle: 1,
            joints_rad: [0.0; DOF],
            palms_m: [[0.4, 0.2, 0.1], [0.4, -0.2, 0.1]],
        };
        let mut near = base;
        near.palms_m[0][2] += 0.029;
        near.joints_rad[Side::Left.hand().start] += 0.29;
        assert!(!base.distinct_from(&near));
        let mut moved = base;
        moved.palms_m[1][0] += 0.031;
        assert!(base.distinct_from(&moved));
        let mut curled = base;
        curled.joints_rad[Side::Right.hand().start + 2] = 0.31;
        assert!(base.distinct_from(&curled));
    }
}
