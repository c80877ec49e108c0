//! Errors of loading a robot model and of solving inverse kinematics.

use std::path::PathBuf;

use nalgebra::Vector3;

/// Why a URDF could not become a [`RobotModel`](crate::RobotModel).
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// The URDF file could not be read.
    #[error("cannot read URDF file {path}: {source}")]
    Read {
        /// File that was asked for.
        path: PathBuf,
        /// What the operating system said.
        source: std::io::Error,
    },
    /// The text is not a URDF that urdf-rs understands.
    #[error("cannot parse URDF {origin}: {source}")]
    Parse {
        /// File path, or `<string>` for [`RobotModel::from_urdf_str`](crate::RobotModel::from_urdf_str).
        origin: String,
        /// What urdf-rs said.
        source: urdf_rs::UrdfError,
    },
    /// A joint the model needs is not in the URDF.
    #[error("joint {name} is missing from the URDF")]
    MissingJoint {
        /// The joint's name.
        name: String,
    },
    /// A link the model needs is not in the URDF.
    #[error("link {name} is missing from the URDF")]
    MissingLink {
        /// The link's name.
        name: String,
    },
    /// Two joints, or two links, share one name.
    #[error("{kind} name {name} appears more than once in the URDF")]
    DuplicateName {
        /// `"joint"` or `"link"`.
        kind: &'static str,
        /// The repeated name.
        name: String,
    },
    /// A link is the child of more than one joint, so the URDF is not a tree.
    #[error("link {link} is the child of both {first_joint} and {second_joint}")]
    MultipleParents {
        /// The link.
        link: String,
        /// One parent joint.
        first_joint: String,
        /// Another parent joint.
        second_joint: String,
    },
    /// A joint has a type the model cannot use there.
    #[error("joint {joint} is {found}, expected {expected}")]
    WrongJointType {
        /// The joint.
        joint: String,
        /// What the model needs, e.g. `"revolute"`.
        expected: &'static str,
        /// What the URDF says, e.g. `"Continuous"`.
        found: String,
    },
    /// A number in the URDF is NaN or infinite.
    #[error("joint {joint}: {field} = {value} is not finite")]
    NonFinite {
        /// The joint.
        joint: String,
        /// Which number, e.g. `"origin xyz[2]"` or `"limit lower"`.
        field: &'static str,
        /// The value read.
        value: f64,
    },
    /// A movable joint's axis has (nearly) zero length.
    #[error("joint {joint}: axis {axis:?} has zero length")]
    ZeroAxis {
        /// The joint.
        joint: String,
        /// The axis as written.
        axis: [f64; 3],
    },
    /// A joint's lower limit is not below its upper limit.
    #[error("joint {joint}: lower limit {lower_rad} rad is not below upper limit {upper_rad} rad")]
    EmptyLimitRange {
        /// The joint.
        joint: String,
        /// Lower limit read.
        lower_rad: f64,
        /// Upper limit read.
        upper_rad: f64,
    },
    /// A joint's velocity or effort limit is not positive.
    #[error("joint {joint}: {field} = {value} must be positive")]
    NonPositiveLimit {
        /// The joint.
        joint: String,
        /// `"limit velocity"` or `"limit effort"`.
        field: &'static str,
        /// The value read.
        value: f64,
    },
    /// A limit in the URDF differs from the 26-DoF table every other process clips to.
    #[error(
        "joint {joint}: URDF {field} = {urdf_value} differs from shm_schema::JOINT_LIMITS {table_value}"
    )]
    LimitMismatch {
        /// The joint.
        joint: String,
        /// Which limit.
        field: &'static str,
        /// Value from the URDF (hand speed already replaced by the hardware's).
        urdf_value: f64,
        /// Value from `shm_schema::JOINT_LIMITS`.
        table_value: f64,
    },
    /// Walking from a link towards the root never reached the root.
    #[error("link {link} is not connected to {root}")]
    NotConnected {
        /// The link the walk started from.
        link: String,
        /// The root it should reach.
        root: String,
    },
    /// A movable joint sits in an arm chain where only the seven arm joints may move.
    #[error(
        "joint {joint} ({found}) sits in the {chain} chain, where only its 7 arm joints may move"
    )]
    UnexpectedJointInChain {
        /// The joint.
        joint: String,
        /// Its type or position in the chain.
        found: String,
        /// `"left"` or `"right"`.
        chain: &'static str,
    },
    /// An arm joint exists but is not between the torso and the hand base.
    #[error("joint {joint} is not on the path from {root} to {tip}")]
    JointNotInChain {
        /// The joint.
        joint: String,
        /// Chain root link.
        root: String,
        /// Chain tip link.
        tip: String,
    },
    /// A `<mimic>` names a joint that does not exist.
    #[error("joint {joint} mimics {master}, which is not in the URDF")]
    MimicMasterMissing {
        /// The mimicking joint.
        joint: String,
        /// The joint it names.
        master: String,
    },
    /// `<mimic>` joints refer to each other in a loop.
    #[error("joint {joint} is part of a mimic cycle")]
    MimicCycle {
        /// A joint in the cycle.
        joint: String,
    },
}

/// Why inverse kinematics gave no solution.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    /// The target pose has a NaN or infinite component.
    #[error(
        "IK target is not finite: translation {translation_m:?} m, quaternion {quaternion_wxyz:?}"
    )]
    NonFiniteTarget {
        /// Target translation, m.
        translation_m: [f64; 3],
        /// Target rotation as a quaternion (w, x, y, z).
        quaternion_wxyz: [f64; 4],
    },
    /// The seed has a NaN or infinite joint value.
    #[error("IK seed joint {index} = {value} rad is not finite")]
    NonFiniteSeed {
        /// Index into the arm's 7 joints.
        index: usize,
        /// The value given.
        value: f64,
    },
    /// A solver parameter is out of its range.
    #[error("IK parameter {name} = {value} is invalid: {reason}")]
    InvalidParams {
        /// The parameter.
        name: &'static str,
        /// The value given.
        value: f64,
        /// The allowed range.
        reason: &'static str,
    },
    /// No seed converged: the target is out of reach (or beyond the joint limits).
    #[error(
        "IK did not reach the target within {iterations} iterations: residual {position_error_m:.6} m, \
         {orientation_error_rad:.6} rad (best palm position {best_palm_position_m:?} m)"
    )]
    Unreachable {
        /// Position residual of the best configuration found, m.
        position_error_m: f64,
        /// Orientation residual of the best configuration found, rad.
        orientation_error_rad: f64,
        /// Iterations spent over all seeds.
        iterations: usize,
        /// Best configuration found (within limits).
        best_q: [f64; 7],
        /// Palm position of `best_q` in the torso frame, m.
        best_palm_position_m: [f64; 3],
    },
}

impl IkError {
    pub(crate) fn non_finite_target(translation: &Vector3<f64>, quaternion_wxyz: [f64; 4]) -> Self {
        Self::NonFiniteTarget {
            translation_m: [translation.x, translation.y, translation.z],
            quaternion_wxyz,
        }
    }
}
