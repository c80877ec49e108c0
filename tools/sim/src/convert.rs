//! Conversions between the f64 nalgebra poses the model is computed in and rapier's f32 glam
//! poses, and between URDF origins and poses.

use nalgebra::{Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3};
use rapier3d::math::{Pose, Rotation, Vector};

/// A URDF `<origin xyz rpy>` as a pose (R = Rz(yaw)·Ry(pitch)·Rx(roll)).
pub(crate) fn urdf_pose(origin: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = origin.xyz.0;
    let [roll, pitch, yaw] = origin.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// An f64 pose as rapier's f32 pose.
pub(crate) fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose::from_parts(
        Vector::new(t.x as f32, t.y as f32, t.z as f32),
        Rotation::from_xyzw(q.i as f32, q.j as f32, q.k as f32, q.w as f32).normalize(),
    )
}

/// A rapier pose as an f64 pose.
pub(crate) fn from_pose(pose: &Pose) -> Isometry3<f64> {
    let t = pose.translation;
    let q = pose.rotation;
    Isometry3::from_parts(
        Translation3::new(f64::from(t.x), f64::from(t.y), f64::from(t.z)),
        UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
            f64::from(q.w),
            f64::from(q.x),
            f64::from(q.y),
            f64::from(q.z),
        )),
    )
}

/// An f64 vector as rapier's f32 vector.
pub(crate) fn to_vector(v: &Vector3<f64>) -> Vector {
    Vector::new(v.x as f32, v.y as f32, v.z as f32)
}

/// A rapier vector as an f64 vector.
pub(crate) fn from_vector(v: Vector) -> Vector3<f64> {
    Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
}

/// An f64 3×3 matrix as rapier's f32 matrix.
pub(crate) fn to_matrix(m: &Matrix3<f64>) -> rapier3d::math::Matrix {
    let c = |j: usize| Vector::new(m[(0, j)] as f32, m[(1, j)] as f32, m[(2, j)] as f32);
    rapier3d::math::Matrix::from_cols(c(0), c(1), c(2))
}

/// A pose as the wire format's translation and `[x, y, z, w]` quaternion.
pub(crate) fn to_wire_pose(iso: &Isometry3<f64>) -> shm_schema::Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    shm_schema::Pose {
        translation_m: [t.x, t.y, t.z],
        rotation_xyzw: [q.i, q.j, q.k, q.w],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_survive_the_round_trip_to_f32() {
        let iso = Isometry3::from_parts(
            Translation3::new(0.1, -0.2, 0.3),
            UnitQuaternion::from_euler_angles(0.3, -1.2, 2.5),
        );
        let back = from_pose(&to_pose(&iso));
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-6);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-6);
        let p = Vector3::new(0.3, 0.4, -0.5);
        let via_rapier = from_vector(to_pose(&iso).transform_point(to_vector(&p)));
        assert!((via_rapier - (iso * nalgebra::Point3::from(p)).coords).norm() < 1e-6);
    }
}
