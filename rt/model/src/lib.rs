//! The robot model every process shares — URDF → fixed-size kinematic chains, FK, palm frames,
//! Jacobians, IK — plus what is computed from it alone (the analytic grasp, [`grasp`]) and the
//! timing, signal and scheduling helpers of the stack's periodic processes ([`timing`],
//! [`signal`], [`sched`]). The executor, the simulator and inference depend on this crate; none
//! of them needs the executor's.
//!
//! [`RobotModel`] parses a URDF once (allocating, at start-up), checks the 26 joints of the
//! command vector, and builds one [`ArmChain`] per arm from `torso_link` to the palm frame. The
//! chains hold only fixed-size nalgebra values, so forward kinematics, the Jacobian, the
//! differential-IK step and the full IK run inside the 50 Hz cycle without touching the heap.
//! Everything is expressed in the torso frame (`torso_link`).

mod chain;
mod error;
pub mod grasp;
mod ik;
pub mod sched;
pub mod signal;
pub mod timing;
mod tree;

use std::borrow::Cow;
use std::collections::{HashMap, VecDeque};
use std::path::Path;

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};
use shm_schema::{JointLimit, Side, DOF, HAND_VELOCITY_RAD_S, JOINT_LIMITS, JOINT_NAMES};

pub use chain::{ArmChain, ChainJoint, Matrix6x7, PathLost, ARM_JOINTS, TRACKING_STEP_M};
pub use error::{IkError, ModelError};
pub use ik::{IkParams, IkSolution, PREGRASP_IK_ITERATIONS};

use tree::{KinematicTree, Motion, Source, TreeJoint};

/// The link every pose is expressed in: the robot's torso frame.
pub const ROOT_LINK: &str = "torso_link";

/// Joint names of the 26-vector `[left arm 7, right arm 7, left hand 6, right hand 6]`.
pub const JOINT_NAMES_26: [&str; DOF] = JOINT_NAMES;

/// Environment variable holding the path of Unitree's `h1_2_with_FTP_hand.urdf`, for tools and
/// tests that compare against the vendor's model.
pub const VENDOR_URDF_ENV: &str = "BDG_VENDOR_URDF";

/// The project's own model file, embedded so that the executor needs no file at run time.
pub const OWN_URDF: &str = include_str!("../urdf/h1_2_bimanual.urdf");

/// Limits must agree with `shm_schema::JOINT_LIMITS` to this much (rad, rad/s, N·m).
const LIMIT_TABLE_TOLERANCE: f64 = 1e-6;

/// Name of the hand's base link (the palm base the hand is bolted on by).
pub fn hand_base_link(side: Side) -> &'static str {
    match side {
        Side::Left => "left_base_link",
        Side::Right => "right_base_link",
    }
}

/// Palm frame in `{side}_base_link`, the same for both hands.
///
/// Origin (0, 0.0125, 0.10) m: on the palm surface (the palm tactile pad sits at y ≈ 0.0123,
/// z ≈ 0.12; the palm spans x ±0.045, z 0…0.16), a little below its centre towards the wrist.
/// Axes: +z = base +y, the outward palm normal (the side the thumb and the palm pad are on, so
/// the direction the palm pushes); +x = base +z, from the wrist towards the fingers;
/// +y = base +x. Both vendor hands put the thumb and the palm sensor at +y of their base link
/// and the fingers along +z, so the normal and the finger direction mean the same thing on both
/// sides. Base +x is mirrored between the hands, so palm +y points towards the thumb on the left
/// hand and away from it on the right.
pub fn palm_in_hand_base(_side: Side) -> Isometry3<f64> {
    // Columns are the palm axes in base-link coordinates: x_palm = z_base, y_palm = x_base,
    // z_palm = y_base.
    let palm_axes_in_base = Matrix3::new(
        0.0, 1.0, 0.0, //
        0.0, 0.0, 1.0, //
        1.0, 0.0, 0.0,
    );
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0125, 0.10),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(palm_axes_in_base)),
    )
}

/// The arm part of a 26-vector, in chain order.
pub fn arm_q(side: Side, q26: &[f64; DOF]) -> [f64; ARM_JOINTS] {
    let mut arm = [0.0; ARM_JOINTS];
    arm.copy_from_slice(&q26[side.arm()]);
    arm
}

/// `q26` with both hands' five closing actuators open (0) and each thumb's rotation kept: the
/// hands as the executor carries them from its approach through the squeeze. It closes the
/// fingers only once the palms are blocked, so what meets the object in the squeeze is the open
/// hand, whatever preshape the goal names.
pub fn with_fingers_open(q26: &[f64; DOF]) -> [f64; DOF] {
    let mut open = *q26;
    for side in Side::BOTH {
        let hand = side.hand();
        // The thumb rotation is the hand's last actuator.
        open[hand.start..hand.end - 1].fill(0.0);
    }
    open
}

/// The robot model: the parsed URDF, both arm chains, the 26 joint limits and the whole tree
/// below the torso.
#[derive(Clone, Debug)]
pub struct RobotModel {
    urdf: urdf_rs::Robot,
    arms: [ArmChain; 2],
    limits_26: [JointLimit; DOF],
    tree: KinematicTree,
}

impl RobotModel {
    /// The project's own model, `rt/model/urdf/h1_2_bimanual.urdf`, embedded at build time.
    pub fn own() -> Result<Self, ModelError> {
        Self::parse(OWN_URDF, "rt/model/urdf/h1_2_bimanual.urdf (embedded)")
    }

    /// A model from URDF text.
    pub fn from_urdf_str(urdf: &str) -> Result<Self, ModelError> {
        Self::parse(urdf, "<string>")
    }

    /// A model from a URDF file, e.g. the vendor's from [`VENDOR_URDF_ENV`].
    pub fn from_urdf_path(path: &Path) -> Result<Self, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    fn parse(text: &str, origin: &str) -> Result<Self, ModelError> {
        let text = name_anonymous_materials(text);
        let urdf = urdf_rs::read_from_string(&text).map_err(|source| ModelError::Parse {
            origin: origin.to_owned(),
            source,
        })?;
        Self::from_robot(urdf)
    }

    /// A model from an already parsed URDF.
    pub fn from_robot(urdf: urdf_rs::Robot) -> Result<Self, ModelError> {
        let index = UrdfIndex::new(&urdf)?;
        index.require_link(ROOT_LINK)?;
        let limits_26 = read_limits_26(&index)?;
        let arms = [
            build_arm(&index, Side::Left, &limits_26)?,
            build_arm(&index, Side::Right, &limits_26)?,
        ];
        let tree = build_tree(&index)?;
        Ok(Self {
            urdf,
            arms,
            limits_26,
            tree,
        })
    }

    /// The parsed URDF, for tools that build bodies or visuals from the same file.
    pub fn urdf(&self) -> &urdf_rs::Robot {
        &self.urdf
    }

    /// Chain of one arm.
    pub fn arm(&self, side: Side) -> &ArmChain {
        &self.arms[side.index()]
    }

    /// Both chains, left first.
    pub fn arms(&self) -> &[ArmChain; 2] {
        &self.arms
    }

    /// Name of joint `index` of the 26-vector, `None` past the end.
    pub fn joint_name(index: usize) -> Option<&'static str> {
        JOINT_NAMES_26.get(index).copied()
    }

    /// Limits of the 26-vector, read from the URDF.
    ///
    /// Hand joints get [`HAND_VELOCITY_RAD_S`] (2.4 rad/s) instead of the URDF's 1 rad/s: the
    /// RH56DFTP register map gives a full open→close stroke (1.4381 rad) in about 600 ms unloaded
    /// at SPEED_SET 1000, and the paper's finger loop closes at 1.57 rad/s, which a 1 rad/s limit
    /// would forbid.
    pub fn limits_26(&self) -> [JointLimit; DOF] {
        self.limits_26
    }

    /// Pose in the torso frame of every link reachable from `torso_link`, fingers included.
    /// Joints missing from `joint_positions` are at 0 rad; `<mimic>` joints are set to
    /// `multiplier · q_master + offset` from their master's entry. Allocates: tests and tools only.
    pub fn all_link_poses(
        &self,
        joint_positions: &HashMap<String, f64>,
    ) -> HashMap<String, Isometry3<f64>> {
        self.tree.link_poses(joint_positions)
    }

    /// A 26-vector as a joint map for [`all_link_poses`](Self::all_link_poses).
    pub fn joint_map_26(q26: &[f64; DOF]) -> HashMap<String, f64> {
        JOINT_NAMES_26
            .iter()
            .zip(q26)
            .map(|(name, value)| ((*name).to_owned(), *value))
            .collect()
    }
}

/// `<material>` without a name, as in 29 visuals of Unitree's `h1_2_with_FTP_hand.urdf`, is
/// valid URDF inside a `<visual>` but urdf-rs rejects it ("missing field `name`"); give it an
/// empty one.
fn name_anonymous_materials(text: &str) -> Cow<'_, str> {
    const ANONYMOUS: &str = "<material>";
    if text.contains(ANONYMOUS) {
        Cow::Owned(text.replace(ANONYMOUS, "<material name=\"\">"))
    } else {
        Cow::Borrowed(text)
    }
}

/// Name lookups over a parsed URDF, with the checks every later step relies on.
struct UrdfIndex<'a> {
    joints: HashMap<&'a str, &'a urdf_rs::Joint>,
    /// Joint whose child is the link.
    parent_joint: HashMap<&'a str, &'a urdf_rs::Joint>,
    /// Joints whose parent is the link, in file order.
    child_joints: HashMap<&'a str, Vec<&'a urdf_rs::Joint>>,
    links: HashMap<&'a str, &'a urdf_rs::Link>,
}

impl<'a> UrdfIndex<'a> {
    fn new(urdf: &'a urdf_rs::Robot) -> Result<Self, ModelError> {
        let mut links = HashMap::new();
        for link in &urdf.links {
            if links.insert(link.name.as_str(), link).is_some() {
                return Err(ModelError::DuplicateName {
                    kind: "link",
                    name: link.name.clone(),
                });
            }
        }
        let mut joints = HashMap::new();
        let mut parent_joint: HashMap<&str, &urdf_rs::Joint> = HashMap::new();
        let mut child_joints: HashMap<&str, Vec<&urdf_rs::Joint>> = HashMap::new();
        for joint in &urdf.joints {
            if joints.insert(joint.name.as_str(), joint).is_some() {
                return Err(ModelError::DuplicateName {
                    kind: "joint",
                    name: joint.name.clone(),
                });
            }
            for link in [&joint.parent.link, &joint.child.link] {
                if !links.contains_key(link.as_str()) {
                    return Err(ModelError::MissingLink { name: link.clone() });
                }
            }
            if let Some(first) = parent_joint.insert(joint.child.link.as_str(), joint) {
                return Err(ModelError::MultipleParents {
                    link: joint.child.link.clone(),
                    first_joint: first.name.clone(),
                    second_joint: joint.name.clone(),
                });
            }
            child_joints
                .entry(joint.parent.link.as_str())
                .or_default()
                .push(joint);
            check_finite(joint, "origin xyz", &joint.origin.xyz)?;
            check_finite(joint, "origin rpy", &joint.origin.rpy)?;
            if is_movable(&joint.joint_type) {
                check_finite(joint, "axis", &joint.axis.xyz)?;
            }
        }
        Ok(Self {
            joints,
            parent_joint,
            child_joints,
            links,
        })
    }

    fn require_link(&self, name: &str) -> Result<(), ModelError> {
        if self.links.contains_key(name) {
            Ok(())
        } else {
            Err(ModelError::MissingLink {
                name: name.to_owned(),
            })
        }
    }

    fn joint(&self, name: &str) -> Result<&'a urdf_rs::Joint, ModelError> {
        self.joints
            .get(name)
            .copied()
            .ok_or_else(|| ModelError::MissingJoint {
                name: name.to_owned(),
            })
    }
}

fn is_movable(joint_type: &urdf_rs::JointType) -> bool {
    matches!(
        joint_type,
        urdf_rs::JointType::Revolute
            | urdf_rs::JointType::Continuous
            | urdf_rs::JointType::Prismatic
    )
}

fn check_finite(
    joint: &urdf_rs::Joint,
    field: &'static str,
    values: &[f64; 3],
) -> Result<(), ModelError> {
    match values.iter().find(|value| !value.is_finite()) {
        Some(value) => Err(ModelError::NonFinite {
            joint: joint.name.clone(),
            field,
            value: *value,
        }),
        None => Ok(()),
    }
}

fn origin_of(joint: &urdf_rs::Joint) -> Isometry3<f64> {
    let [x, y, z] = joint.origin.xyz.0;
    let [roll, pitch, yaw] = joint.origin.rpy.0;
    // URDF rpy is fixed-axis X, then Y, then Z: R = Rz(yaw) · Ry(pitch) · Rx(roll), which is
    // nalgebra's roll-pitch-yaw convention.
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

fn unit_axis(joint: &urdf_rs::Joint) -> Result<Unit<Vector3<f64>>, ModelError> {
    // Shorter axes than this are a typo, not a direction.
    const MIN_AXIS_NORM: f64 = 1e-9;
    let axis = joint.axis.xyz.0;
    Unit::try_new(Vector3::from(axis), MIN_AXIS_NORM).ok_or_else(|| ModelError::ZeroAxis {
        joint: joint.name.clone(),
        axis,
    })
}

fn type_name(joint_type: &urdf_rs::JointType) -> String {
    format!("{joint_type:?}").to_lowercase()
}

/// Limits of the 26 named joints, which must exist, be revolute and have a finite, non-empty
/// range, and agree with `shm_schema::JOINT_LIMITS` (the table every process clips to).
fn read_limits_26(index: &UrdfIndex<'_>) -> Result<[JointLimit; DOF], ModelError> {
    let mut limits = JOINT_LIMITS;
    for (slot, (name, table)) in JOINT_NAMES_26.iter().zip(JOINT_LIMITS.iter()).enumerate() {
        let joint = index.joint(name)?;
        if joint.joint_type != urdf_rs::JointType::Revolute {
            return Err(ModelError::WrongJointType {
                joint: joint.name.clone(),
                expected: "revolute",
                found: type_name(&joint.joint_type),
            });
        }
        unit_axis(joint)?;
        let urdf_limit = &joint.limit;
        for (field, value) in [
            ("limit lower", urdf_limit.lower),
            ("limit upper", urdf_limit.upper),
            ("limit velocity", urdf_limit.velocity),
            ("limit effort", urdf_limit.effort),
        ] {
            if !value.is_finite() {
                return Err(ModelError::NonFinite {
                    joint: joint.name.clone(),
                    field,
                    value,
                });
            }
        }
        if urdf_limit.lower >= urdf_limit.upper {
            return Err(ModelError::EmptyLimitRange {
                joint: joint.name.clone(),
                lower_rad: urdf_limit.lower,
                upper_rad: urdf_limit.upper,
            });
        }
        for (field, value) in [
            ("limit velocity", urdf_limit.velocity),
            ("limit effort", urdf_limit.effort),
        ] {
            if value <= 0.0 {
                return Err(ModelError::NonPositiveLimit {
                    joint: joint.name.clone(),
                    field,
                    value,
                });
            }
        }
        let is_hand = slot >= Side::Left.hand().start;
        let limit = JointLimit {
            lower_rad: urdf_limit.lower,
            upper_rad: urdf_limit.upper,
            velocity_rad_s: if is_hand {
                HAND_VELOCITY_RAD_S
            } else {
                urdf_limit.velocity
            },
            effort_nm: urdf_limit.effort,
        };
        for (field, urdf_value, table_value) in [
            ("limit lower (rad)", limit.lower_rad, table.lower_rad),
            ("limit upper (rad)", limit.upper_rad, table.upper_rad),
            (
                "limit velocity (rad/s)",
                limit.velocity_rad_s,
                table.velocity_rad_s,
            ),
            ("limit effort (N·m)", limit.effort_nm, table.effort_nm),
        ] {
            if (urdf_value - table_value).abs() > LIMIT_TABLE_TOLERANCE {
                return Err(ModelError::LimitMismatch {
                    joint: joint.name.clone(),
                    field,
                    urdf_value,
                    table_value,
                });
            }
        }
        limits[slot] = limit;
    }
    Ok(limits)
}

/// The chain from `torso_link` through the side's 7 arm joints to `{side}_base_link`, with the
/// fixed joints on the way folded into the next origin.
fn build_arm(
    index: &UrdfIndex<'_>,
    side: Side,
    limits_26: &[JointLimit; DOF],
) -> Result<ArmChain, ModelError> {
    let tip = hand_base_link(side);
    index.require_link(tip)?;
    let arm_names = &JOINT_NAMES_26[side.arm()];

    // Walk from the hand base up to the torso.
    let mut path = Vec::new();
    let mut link = tip;
    while link != ROOT_LINK {
        let joint = index
            .parent_joint
            .get(link)
            .ok_or_else(|| ModelError::NotConnected {
                link: tip.to_owned(),
                root: ROOT_LINK.to_owned(),
            })?;
        path.push(*joint);
        link = joint.parent.link.as_str();
        if path.len() > index.joints.len() {
            return Err(ModelError::NotConnected {
                link: tip.to_owned(),
                root: ROOT_LINK.to_owned(),
            });
        }
    }
    path.reverse();

    let mut joints = Vec::with_capacity(ARM_JOINTS);
    let mut fixed_since_last = Isometry3::identity();
    for joint in path {
        if joint.joint_type == urdf_rs::JointType::Fixed {
            fixed_since_last *= origin_of(joint);
            continue;
        }
        let slot = joints.len();
        if slot >= ARM_JOINTS || joint.name != arm_names[slot] {
            let found = if arm_names.contains(&joint.name.as_str()) {
                format!("{} out of order", type_name(&joint.joint_type))
            } else {
                type_name(&joint.joint_type)
            };
            return Err(ModelError::UnexpectedJointInChain {
                joint: joint.name.clone(),
                found,
                chain: side.prefix(),
            });
        }
        joints.push(ChainJoint {
            name: arm_names[slot],
            origin_in_parent: fixed_since_last * origin_of(joint),
            axis: unit_axis(joint)?,
            limit: limits_26[side.arm().start + slot],
        });
        fixed_since_last = Isometry3::identity();
    }
    let joints: [ChainJoint; ARM_JOINTS] =
        joints
            .try_into()
            .map_err(|found: Vec<ChainJoint>| ModelError::JointNotInChain {
                joint: arm_names[found.len()].to_owned(),
                root: ROOT_LINK.to_owned(),
                tip: tip.to_owned(),
            })?;
    Ok(ArmChain {
        side,
        joints,
        hand_base_in_last_link: fixed_since_last,
        palm_in_hand_base: palm_in_hand_base(side),
    })
}

/// Every link reachable from `torso_link`, breadth first, with mimic chains resolved to the
/// joint that really has a value.
fn build_tree(index: &UrdfIndex<'_>) -> Result<KinematicTree, ModelError> {
    let mut link_names = vec![ROOT_LINK.to_owned()];
    let mut joints = Vec::new();
    let mut queue = VecDeque::from([(ROOT_LINK, 0usize)]);
    while let Some((link, link_index)) = queue.pop_front() {
        for joint in index.child_joints.get(link).into_iter().flatten() {
            let child_index = link_names.len();
            link_names.push(joint.child.link.clone());
            queue.push_back((joint.child.link.as_str(), child_index));
            let motion = match joint.joint_type {
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => {
                    Motion::Rotation(unit_axis(joint)?)
                }
                urdf_rs::JointType::Prismatic => Motion::Translation(unit_axis(joint)?),
                _ => Motion::None,
            };
            joints.push(TreeJoint {
                name: joint.name.clone(),
                parent_link: link_index,
                child_link: child_index,
                origin_in_parent: origin_of(joint),
                motion,
                source: resolve_mimic(index, joint)?,
            });
        }
    }
    Ok(KinematicTree { link_names, joints })
}

/// Follows `<mimic>` from joint to joint until one without it, composing
/// `q = m₁ (m₂ q₀ + o₂) + o₁` on the way.
fn resolve_mimic(index: &UrdfIndex<'_>, joint: &urdf_rs::Joint) -> Result<Source, ModelError> {
    let mut multiplier = 1.0;
    let mut offset = 0.0;
    let mut current = joint;
    let mut hops = 0;
    while let Some(mimic) = &current.mimic {
        let master = index.joints.get(mimic.joint.as_str()).ok_or_else(|| {
            ModelError::MimicMasterMissing {
                joint: current.name.clone(),
                master: mimic.joint.clone(),
            }
        })?;
        let link_multiplier = mimic.multiplier.unwrap_or(1.0);
        let link_offset = mimic.offset.unwrap_or(0.0);
        for (field, value) in [
            ("mimic multiplier", link_multiplier),
            ("mimic offset", link_offset),
        ] {
            if !value.is_finite() {
                return Err(ModelError::NonFinite {
                    joint: current.name.clone(),
                    field,
                    value,
                });
            }
        }
        offset += multiplier * link_offset;
        multiplier *= link_multiplier;
        current = master;
        hops += 1;
        if hops > index.joints.len() {
            return Err(ModelError::MimicCycle {
                joint: joint.name.clone(),
            });
        }
    }
    if hops == 0 {
        Ok(Source::Own)
    } else {
        Ok(Source::Mimic {
            master: current.name.clone(),
            multiplier,
            offset,
        })
    }
}
