//! One arm as a fixed-size serial chain: torso → 7 revolute joints → hand base → palm.
//!
//! Everything here that takes a joint vector runs inside the 50 Hz cycle, so it works on
//! fixed-size nalgebra types only and never allocates.

use nalgebra::{
    Isometry3, Matrix6, SMatrix, SVector, Translation3, Unit, UnitQuaternion, Vector3, Vector6,
};
use shm_schema::{JointLimit, Side};

use crate::{IkError, IkParams};

/// Step of [`ArmChain::track_squeeze_and_lift`], m.
pub const TRACKING_STEP_M: f64 = 0.01;

/// Where a tracked path was lost: how far along it, m, and the IK's failure there.
#[derive(Debug, Clone, PartialEq)]
pub struct PathLost {
    /// Distance along the path, m.
    pub at_m: f64,
    /// Why the step there failed.
    pub error: IkError,
}

/// Joints in one arm.
pub const ARM_JOINTS: usize = 7;

/// Palm Jacobian of one arm: 6 twist rows by 7 joints (nalgebra has no alias for 6×7).
pub type Matrix6x7<T> = SMatrix<T, 6, ARM_JOINTS>;

/// A 7-vector of joint values (rad) or joint deltas.
pub(crate) type Vector7 = SVector<f64, ARM_JOINTS>;

/// One revolute joint of an arm chain, with the fixed joints before it folded into its origin.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChainJoint {
    /// URDF name, e.g. `left_elbow_joint`.
    pub name: &'static str,
    /// Pose of this joint's frame in the previous joint's child link (the torso for the first),
    /// at zero angle.
    pub origin_in_parent: Isometry3<f64>,
    /// Rotation axis in this joint's frame, unit length.
    pub axis: Unit<Vector3<f64>>,
    /// Position, speed and effort limits from the URDF.
    pub limit: JointLimit,
}

impl ChainJoint {
    /// Pose of the child link in the parent link at angle `angle_rad`.
    #[inline]
    fn child_in_parent(&self, angle_rad: f64) -> Isometry3<f64> {
        self.origin_in_parent
            * Isometry3::from_parts(
                Translation3::identity(),
                UnitQuaternion::from_axis_angle(&self.axis, angle_rad),
            )
    }
}

/// Poses of an arm for one configuration, all in the torso frame.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ArmFrames {
    /// Child link of each joint (its frame is the joint frame).
    pub joint_links: [Isometry3<f64>; ARM_JOINTS],
    /// `{side}_base_link`, the hand's base.
    pub hand_base: Isometry3<f64>,
    /// Palm frame.
    pub palm: Isometry3<f64>,
}

/// Kinematic chain of one arm, from `torso_link` to the palm frame of its hand.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmChain {
    pub(crate) side: Side,
    pub(crate) joints: [ChainJoint; ARM_JOINTS],
    /// `{side}_base_link` in the last joint's child link (fixed joints folded in).
    pub(crate) hand_base_in_last_link: Isometry3<f64>,
    /// Palm frame in `{side}_base_link`.
    pub(crate) palm_in_hand_base: Isometry3<f64>,
}

impl ArmChain {
    /// Which arm this is.
    pub fn side(&self) -> Side {
        self.side
    }

    /// The seven joints, shoulder first.
    pub fn joints(&self) -> &[ChainJoint; ARM_JOINTS] {
        &self.joints
    }

    /// Limits of the seven joints, shoulder first.
    pub fn limits(&self) -> [JointLimit; ARM_JOINTS] {
        self.joints.map(|joint| joint.limit)
    }

    /// `{side}_base_link` in the last joint's child link (`{side}_wrist_yaw_link`).
    pub fn hand_base_in_wrist(&self) -> Isometry3<f64> {
        self.hand_base_in_last_link
    }

    /// Palm frame in `{side}_base_link` (see [`palm_in_hand_base`](crate::palm_in_hand_base)).
    pub fn palm_in_hand_base(&self) -> Isometry3<f64> {
        self.palm_in_hand_base
    }

    /// `q` moved into the joint limits, joint by joint.
    pub fn clamp_to_limits(&self, q: &[f64; ARM_JOINTS]) -> [f64; ARM_JOINTS] {
        let mut clamped = *q;
        for (value, joint) in clamped.iter_mut().zip(&self.joints) {
            *value = value.clamp(joint.limit.lower_rad, joint.limit.upper_rad);
        }
        clamped
    }

    /// Whether every joint of `q` is finite and within its limits (inclusive).
    pub fn within_limits(&self, q: &[f64; ARM_JOINTS]) -> bool {
        q.iter().zip(&self.joints).all(|(value, joint)| {
            *value >= joint.limit.lower_rad && *value <= joint.limit.upper_rad
        })
    }

    pub(crate) fn frames(&self, q: &[f64; ARM_JOINTS]) -> ArmFrames {
        let mut joint_links = [Isometry3::identity(); ARM_JOINTS];
        let mut link_in_torso = Isometry3::identity();
        for ((joint, angle_rad), pose) in self.joints.iter().zip(q).zip(joint_links.iter_mut()) {
            link_in_torso *= joint.child_in_parent(*angle_rad);
            *pose = link_in_torso;
        }
        let hand_base = link_in_torso * self.hand_base_in_last_link;
        ArmFrames {
            joint_links,
            hand_base,
            palm: hand_base * self.palm_in_hand_base,
        }
    }

    /// Poses in the torso frame of the seven joint child links (shoulder pitch link … wrist yaw
    /// link) followed by `{side}_base_link`.
    pub fn link_poses(&self, q: &[f64; ARM_JOINTS]) -> [Isometry3<f64>; ARM_JOINTS + 1] {
        let frames = self.frames(q);
        let mut poses = [frames.hand_base; ARM_JOINTS + 1];
        poses[..ARM_JOINTS].copy_from_slice(&frames.joint_links);
        poses
    }

    /// Pose of `{side}_base_link` in the torso frame.
    pub fn hand_base_pose(&self, q: &[f64; ARM_JOINTS]) -> Isometry3<f64> {
        self.frames(q).hand_base
    }

    /// Palm frame in the torso frame.
    pub fn palm_pose(&self, q: &[f64; ARM_JOINTS]) -> Isometry3<f64> {
        self.frames(q).palm
    }

    /// The pregrasp palm pose of an arm at `q`: its palm backed off `backoff_m` along its
    /// own normal, orientation kept (the executor's q2 target, solved with
    /// [`IkParams::pregrasp`](crate::IkParams::pregrasp) from `q`).
    pub fn pregrasp_pose(&self, q: &[f64; ARM_JOINTS], backoff_m: f64) -> Isometry3<f64> {
        let palm = self.palm_pose(q);
        let normal = palm.rotation * Vector3::z();
        Isometry3::from_parts(
            Translation3::from(palm.translation.vector - backoff_m * normal),
            palm.rotation,
        )
    }

    /// Follow the executor's squeeze and lift from a goal `q` whose palm pose is `palm`: the
    /// palm driven `squeeze_m` along `direction` (unit), then raised `lift_m`, orientation held,
    /// in [`TRACKING_STEP_M`] steps each solved from the last with `params` — as a tracking
    /// controller follows it, so a lifted pose reachable only in another branch of the arm does
    /// not count. The joints at the path's end, or where and why it was lost. A goal against
    /// a joint limit (a sampled wrist clipped onto it) may have no such path: the executor's
    /// commanded palm then falls behind its target and the lift never ends.
    #[allow(clippy::too_many_arguments)]
    pub fn track_squeeze_and_lift(
        &self,
        q: &[f64; ARM_JOINTS],
        palm: &Isometry3<f64>,
        direction: &Vector3<f64>,
        squeeze_m: f64,
        lift_m: f64,
        params: &IkParams,
    ) -> Result<[f64; ARM_JOINTS], PathLost> {
        let path_m = squeeze_m + lift_m;
        let steps = (path_m / TRACKING_STEP_M).ceil().max(1.0) as usize;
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
            q = self
                .ik(&target, &q, params)
                .map_err(|error| PathLost {
                    at_m: travelled,
                    error,
                })?
                .q;
        }
        Ok(q)
    }

    /// Outward palm normal (palm +z, the direction the palm pushes) in the torso frame.
    pub fn palm_normal(&self, q: &[f64; ARM_JOINTS]) -> Vector3<f64> {
        self.palm_pose(q).rotation * Vector3::z()
    }

    /// Geometric Jacobian of the palm frame: rows 0–2 map joint speeds to the linear velocity of
    /// the palm origin, rows 3–5 to the palm's angular velocity, both in the torso frame.
    pub fn jacobian(&self, q: &[f64; ARM_JOINTS]) -> Matrix6x7<f64> {
        let frames = self.frames(q);
        self.jacobian_from_frames(&frames)
    }

    pub(crate) fn jacobian_from_frames(&self, frames: &ArmFrames) -> Matrix6x7<f64> {
        let palm_origin = frames.palm.translation.vector;
        let mut jacobian = Matrix6x7::zeros();
        for (column, (joint, link)) in self.joints.iter().zip(&frames.joint_links).enumerate() {
            let axis_in_torso = link.rotation * joint.axis.into_inner();
            let lever = palm_origin - link.translation.vector;
            let linear = axis_in_torso.cross(&lever);
            jacobian
                .fixed_view_mut::<3, 1>(0, column)
                .copy_from(&linear);
            jacobian
                .fixed_view_mut::<3, 1>(3, column)
                .copy_from(&axis_in_torso);
        }
        jacobian
    }

    /// The external wrench at the palm origin that the arm's joint torques hold in balance,
    /// `[force (N); moment (N·m)]` in the torso frame: `w = -(J Jᵀ + λ²I)⁻¹ J τ`, the
    /// least-squares solution of `Jᵀ w = -τ` (a static arm, link gravity compensated, every
    /// external contact on the hand). A load hanging from the palms pulls `w`'s z component down
    /// by its weight. Non-finite input or a singular arm gives None.
    pub fn palm_wrench_from_torques(
        &self,
        q: &[f64; ARM_JOINTS],
        torque_nm: &[f64; ARM_JOINTS],
    ) -> Option<Vector6<f64>> {
        if !q
            .iter()
            .chain(torque_nm.iter())
            .all(|value| value.is_finite())
        {
            return None;
        }
        // Keeps the solve bounded near a singularity; small against J Jᵀ (~0.1–1 m²).
        const DAMPING_SQ: f64 = 1e-6;
        let jacobian = self.jacobian(q);
        let torque = SVector::<f64, ARM_JOINTS>::from_column_slice(torque_nm);
        let gram = jacobian * jacobian.transpose() + Matrix6::identity() * DAMPING_SQ;
        let wrench = -(gram.cholesky()?.solve(&(jacobian * torque)));
        wrench
            .iter()
            .all(|value| value.is_finite())
            .then_some(wrench)
    }

    /// One damped-least-squares step of differential IK: the joint delta (rad) that moves the
    /// palm by `desired_twist` = `[linear (m); angular (rad)]` in the torso frame, i.e. the palm
    /// twist times the cycle period. `damping` (m, rad) keeps the step bounded near
    /// singularities; 0.01–0.05 suits a 20 ms cycle.
    ///
    /// Joints already at a limit and pushed further out are dropped from the solve (so the
    /// others take over their share), and the result is clamped so that `q + delta` stays within
    /// the limits. Non-finite input gives a zero delta: the executor then holds still instead of
    /// commanding NaN.
    pub fn dls_step(
        &self,
        q: &[f64; ARM_JOINTS],
        desired_twist: &Vector6<f64>,
        damping: f64,
    ) -> [f64; ARM_JOINTS] {
        if !q.iter().all(|value| value.is_finite())
            || !desired_twist.iter().all(|value| value.is_finite())
            || !damping.is_finite()
        {
            return [0.0; ARM_JOINTS];
        }
        let jacobian = self.jacobian(q);
        let damping_sq = damping * damping;
        let delta = self.limited_dls_delta(q, &jacobian, desired_twist, damping_sq, f64::INFINITY);
        self.clamped_delta(q, &delta)
    }

    /// `delta` shortened joint by joint so that `q + delta` stays within the limits.
    pub(crate) fn clamped_delta(
        &self,
        q: &[f64; ARM_JOINTS],
        delta: &Vector7,
    ) -> [f64; ARM_JOINTS] {
        let mut clamped = [0.0; ARM_JOINTS];
        for (index, joint) in self.joints.iter().enumerate() {
            let target =
                (q[index] + delta[index]).clamp(joint.limit.lower_rad, joint.limit.upper_rad);
            clamped[index] = target - q[index];
        }
        if clamped.iter().all(|value| value.is_finite()) {
            clamped
        } else {
            [0.0; ARM_JOINTS]
        }
    }

    /// Damped least squares with a small active set: a joint sitting on a limit whose step points
    /// out of range is removed and the rest solved again, at most once per joint. The step is
    /// scaled down uniformly so that no joint moves more than `max_step_rad`.
    pub(crate) fn limited_dls_delta(
        &self,
        q: &[f64; ARM_JOINTS],
        jacobian: &Matrix6x7<f64>,
        error: &Vector6<f64>,
        damping_sq: f64,
        max_step_rad: f64,
    ) -> Vector7 {
        // Joints closer than this to a limit count as sitting on it.
        const ON_LIMIT_RAD: f64 = 1e-9;
        let mut active = *jacobian;
        let mut delta = Vector7::zeros();
        for _pass in 0..=ARM_JOINTS {
            delta = damped_least_squares(&active, error, damping_sq);
            let largest = delta.amax();
            if largest > max_step_rad {
                delta *= max_step_rad / largest;
            }
            let mut blocked_any = false;
            for (index, joint) in self.joints.iter().enumerate() {
                let pushes_below =
                    q[index] <= joint.limit.lower_rad + ON_LIMIT_RAD && delta[index] < 0.0;
                let pushes_above =
                    q[index] >= joint.limit.upper_rad - ON_LIMIT_RAD && delta[index] > 0.0;
                if (pushes_below || pushes_above) && active.column(index).iter().any(|v| *v != 0.0)
                {
                    active.column_mut(index).fill(0.0);
                    blocked_any = true;
                }
            }
            if !blocked_any {
                break;
            }
        }
        delta
    }
}

/// `Jᵀ (J Jᵀ + λ² I)⁻¹ e`, solved with a 6×6 Cholesky factorisation on the stack.
fn damped_least_squares(
    jacobian: &Matrix6x7<f64>,
    error: &Vector6<f64>,
    damping_sq: f64,
) -> Vector7 {
    // Keeps J Jᵀ + λ² I positive definite even when the caller asks for no damping.
    const MIN_DAMPING_SQ: f64 = 1e-12;
    let gram =
        jacobian * jacobian.transpose() + Matrix6::identity() * damping_sq.max(MIN_DAMPING_SQ);
    match gram.cholesky() {
        Some(factor) => jacobian.transpose() * factor.solve(error),
        None => Vector7::zeros(),
    }
}
