//! Helpers shared by the model's integration tests (one implementation each).

#![allow(dead_code)] // each test file uses its own subset

use std::path::PathBuf;

use bdg_model::{ArmChain, RobotModel, ARM_JOINTS, VENDOR_URDF_ENV};
use nalgebra::Isometry3;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use shm_schema::DOF;

pub fn own_model() -> RobotModel {
    RobotModel::own().expect("the embedded model loads")
}

/// The vendor URDF from `BDG_VENDOR_URDF`, or `None` (with a notice) where it is not set.
pub fn vendor_urdf_path() -> Option<PathBuf> {
    match std::env::var_os(VENDOR_URDF_ENV) {
        Some(path) => Some(PathBuf::from(path)),
        None => {
            eprintln!("{VENDOR_URDF_ENV} is not set: skipping the comparison with the vendor URDF");
            None
        }
    }
}

pub fn random_q26(model: &RobotModel, rng: &mut ChaCha8Rng) -> [f64; DOF] {
    let limits = model.limits_26();
    std::array::from_fn(|i| rng.random_range(limits[i].lower_rad..=limits[i].upper_rad))
}

pub fn random_arm_q(arm: &ArmChain, rng: &mut ChaCha8Rng) -> [f64; ARM_JOINTS] {
    let limits = arm.limits();
    std::array::from_fn(|i| rng.random_range(limits[i].lower_rad..=limits[i].upper_rad))
}

pub fn rotation_angle_between(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    a.rotation.angle_to(&b.rotation)
}

pub fn position_distance(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}
