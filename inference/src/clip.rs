//! The last step of sampling, `h* = clip(h0, h_min, h_max)`: a sampled joint vector brought
//! inside the joint limits, so what leaves inference passes the executor's goal validation.
//!
//! A non-finite value anywhere makes the whole candidate invalid. It is reported and the
//! vector left as it was: NaN is never clipped into a valid-looking pose that the executor's
//! NaN check could no longer catch.

use shm_schema::{check_finite, ValidationError, DOF, JOINT_LIMITS};

/// Clip `joints_rad` to the joint limits in place and return how many values changed; or,
/// when a value is NaN or infinite, the error naming it, with `joints_rad` untouched.
pub fn clip_to_joint_limits(joints_rad: &mut [f64; DOF]) -> Result<usize, ValidationError> {
    check_finite("sample", joints_rad)?;
    let mut changed = 0;
    for (value, limit) in joints_rad.iter_mut().zip(JOINT_LIMITS.iter()) {
        let clipped = value.clamp(limit.lower_rad, limit.upper_rad);
        if clipped.to_bits() != value.to_bits() {
            changed += 1;
        }
        *value = clipped;
    }
    Ok(changed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clipping_brings_every_value_inside_its_limits() {
        let mut joints = [10.0; DOF];
        joints[5] = 0.1;
        let changed = clip_to_joint_limits(&mut joints).expect("finite");
        assert_eq!(changed, DOF - 1);
        assert!(shm_schema::validate_goal(&joints).is_ok());
        assert_eq!(joints[5], 0.1);
        for (value, limit) in joints.iter().zip(JOINT_LIMITS.iter()) {
            assert!(*value == limit.upper_rad || *value == 0.1);
        }
    }

    #[test]
    fn a_non_finite_value_makes_the_candidate_invalid_and_changes_nothing() {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let mut joints = [10.0; DOF];
            joints[7] = bad;
            let before = joints;
            let error = clip_to_joint_limits(&mut joints).expect_err("non-finite");
            assert!(
                matches!(error, ValidationError::NonFinite { joint: 7, .. }),
                "{error}"
            );
            assert_eq!(joints.map(f64::to_bits), before.map(f64::to_bits));
            // What the vector now holds is still refused by the executor's goal check.
            assert!(shm_schema::validate_goal(&joints).is_err());
        }
    }
}
