//! Whether the executor's squeeze and lift can be tracked from a goal. After the insertion the
//! executor drives each palm toward the palms' midpoint and then straight up by its lift
//! height, both with the palm's orientation held, by differential IK inside the joint limits.
//! A goal that sits against a limit (a sampled wrist clipped onto it) may have no such path:
//! the commanded palm then falls behind its target and the lift never ends (its stage times
//! out with the object part way up). Checked as the analytic grasp checks its own postures:
//! the path followed in 1 cm steps, each solved from the last to 1 mm and 0.01 rad, so a
//! lifted pose reachable only in another branch of the arm does not count.

use bdg_model::{ArmChain, IkError, IkParams, ARM_JOINTS};
use nalgebra::{Isometry3, Translation3, Vector3};

/// Step along the squeeze-and-lift path, m.
const STEP_M: f64 = 0.01;

/// Where the path could not be followed: the remaining IK error, m and rad, and how far along
/// it, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Untracked {
    pub position_error_m: f64,
    pub orientation_error_rad: f64,
    pub at_m: f64,
}

/// Follow `palm` (the goal's palm pose, `q` its joints) `squeeze_m` along `direction` (unit)
/// and then `lift_m` up, orientation held.
pub(super) fn track_squeeze_and_lift(
    arm: &ArmChain,
    q: &[f64; ARM_JOINTS],
    palm: &Isometry3<f64>,
    direction: &Vector3<f64>,
    squeeze_m: f64,
    lift_m: f64,
) -> Result<(), Untracked> {
    let params = IkParams::pregrasp();
    let path_m = squeeze_m + lift_m;
    let steps = (path_m / STEP_M).ceil().max(1.0) as usize;
    let mut q = *q;
    for step in 1..=steps {
        let travelled = path_m * step as f64 / steps as f64;
        let offset = if travelled <= squeeze_m {
            direction * travelled
        } else {
            direction * squeeze_m + Vector3::z() * (travelled - squeeze_m)
        };
        let target = Isometry3::from_parts(
            Translation3::from(palm.translation.vector + offset),
            palm.rotation,
        );
        match arm.ik(&target, &q, &params) {
            Ok(solution) => q = solution.q,
            Err(IkError::Unreachable {
                position_error_m,
                orientation_error_rad,
                ..
            }) => {
                return Err(Untracked {
                    position_error_m,
                    orientation_error_rad,
                    at_m: travelled,
                })
            }
            Err(_) => {
                return Err(Untracked {
                    position_error_m: f64::INFINITY,
                    orientation_error_rad: f64::INFINITY,
                    at_m: travelled,
                })
            }
        }
    }
    Ok(())
}
