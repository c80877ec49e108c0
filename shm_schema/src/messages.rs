//! Message payloads. Each is `#[repr(C)]`, fixed size, plain old data (all-zero bytes are a
//! valid value), and starts with a [`Header`].

use iceoryx2::prelude::ZeroCopySend;

use crate::layout::{DOF, HAND_DOF};
use crate::tactile::TAXELS_PER_HAND;

/// Who produced a message.
pub mod source {
    /// The physics simulator standing in for the robot.
    pub const SIMULATOR: u32 = 1;
    /// The hardware bridges (Unitree DDS, Inspire Modbus).
    pub const HARDWARE: u32 = 2;
    /// The real-time executor.
    pub const EXECUTOR: u32 = 3;
    /// The perception process.
    pub const PERCEPTION: u32 = 4;
    /// The inference process.
    pub const INFERENCE: u32 = 5;
    /// The `bdg` launcher (scripted grasps, operator commands).
    pub const LAUNCHER: u32 = 6;
    /// Replay of a recording.
    pub const REPLAY: u32 = 7;
}

/// Common first field of every message.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, ZeroCopySend)]
pub struct Header {
    /// Per-publisher sequence number, starting at 1 and rising by one per message.
    pub seq: u64,
    /// CLOCK_MONOTONIC time the content was produced, ns.
    pub stamp_ns: u64,
    /// Producer, one of [`source`].
    pub source: u32,
    /// Keeps the layout explicit; always 0.
    pub reserved: u32,
}

impl Header {
    /// A header stamped now.
    pub fn now(seq: u64, source: u32) -> Self {
        Header {
            seq,
            stamp_ns: crate::monotonic_now_ns(),
            source,
            reserved: 0,
        }
    }
}

/// Marker for payloads whose all-zero bit pattern is a valid value, so a loaned, uninitialised
/// shared-memory sample can be zeroed in place instead of building a megabyte on the stack.
///
/// # Safety
/// Implement only for `#[repr(C)]` types made of integers, floats and arrays of them.
pub unsafe trait Zeroable: Sized {
    /// Zero `slot` in place and return it initialised.
    fn zero_in_place(slot: &mut core::mem::MaybeUninit<Self>) -> &mut Self {
        // SAFETY: by the trait's contract all-zero bytes are a valid `Self`.
        unsafe {
            core::ptr::write_bytes(slot.as_mut_ptr(), 0, 1);
            slot.assume_init_mut()
        }
    }

    /// An all-zero value (stack-allocated: use only for the small messages).
    fn zeroed() -> Self {
        let mut slot = core::mem::MaybeUninit::<Self>::uninit();
        Self::zero_in_place(&mut slot);
        // SAFETY: zero_in_place initialised it.
        unsafe { slot.assume_init() }
    }
}

/// Measured joint state of the 26 joints, 50 Hz from the robot side.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct JointState {
    /// Header; `seq` must advance every period or the executor faults.
    pub header: Header,
    /// Measured positions, rad, in the 26-vector layout.
    pub position_rad: [f64; DOF],
    /// Measured velocities, rad/s.
    pub velocity_rad_s: [f64; DOF],
    /// Estimated joint torques, N·m.
    pub effort_nm: [f64; DOF],
}

/// Hand sensing: actuator forces and the tactile taxels of both hands, 50 Hz from the robot side.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct HandSense {
    /// Header.
    pub header: Header,
    /// Actuator force per hand (`[left, right]`) and actuator (hardware order), N, positive
    /// when the digit presses on something.
    pub force_n: [[f64; HAND_DOF]; 2],
    /// Raw taxel values per hand (`[left, right]`), laid out as [`crate::PADS`].
    pub tactile: [[u16; TAXELS_PER_HAND]; 2],
}

/// What the robot side should do with a [`JointCommand`].
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CommandMode {
    /// Track `position_rad` with the joint position servos.
    Position = 1,
    /// Fault hold: track `position_rad` (the last safe command) and accept nothing new.
    Hold = 2,
}

impl CommandMode {
    /// Decode the wire value.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            1 => Some(CommandMode::Position),
            2 => Some(CommandMode::Hold),
            _ => None,
        }
    }
}

/// Position targets for the 26 joints, 50 Hz from the executor only.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct JointCommand {
    /// Header.
    pub header: Header,
    /// `seq` of the [`JointState`] this command was computed from (lock-step hand-shake and
    /// end-to-end latency).
    pub state_seq: u64,
    /// Position targets, rad, in the 26-vector layout; always inside limits and step bounds.
    pub position_rad: [f64; DOF],
    /// A [`CommandMode`] as u32.
    pub mode: u32,
    /// The [`ExecutorState`] that produced it, as u32.
    pub executor_state: u32,
}

/// Stages of the grasp, in the order the executor runs them.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ExecutorState {
    /// Waiting for a goal.
    Idle = 0,
    /// q0 → q1 (arms raised laterally) → q2 (pre-grasp, backed off along the palm normals).
    Approach = 1,
    /// q2 → q*, slow.
    Insert = 2,
    /// Hands to the goal's finger values.
    HandPreshape = 3,
    /// Palms toward their midpoint until blocked.
    Squeeze = 4,
    /// Each finger closes until force or touch.
    FingerClose = 5,
    /// Palms up, keeping the squeeze.
    Lift = 6,
    /// Keep still for the hold time.
    Hold = 7,
    /// Grasp finished; holding the object.
    Done = 8,
    /// Something went wrong; holding the last safe command until re-armed.
    Fault = 9,
}

impl ExecutorState {
    /// Every state, in order.
    pub const ALL: [ExecutorState; 10] = [
        ExecutorState::Idle,
        ExecutorState::Approach,
        ExecutorState::Insert,
        ExecutorState::HandPreshape,
        ExecutorState::Squeeze,
        ExecutorState::FingerClose,
        ExecutorState::Lift,
        ExecutorState::Hold,
        ExecutorState::Done,
        ExecutorState::Fault,
    ];

    /// Decode the wire value.
    pub fn from_u32(value: u32) -> Option<Self> {
        Self::ALL.get(value as usize).copied()
    }

    /// Name for logs and reports.
    pub const fn name(self) -> &'static str {
        match self {
            ExecutorState::Idle => "Idle",
            ExecutorState::Approach => "Approach",
            ExecutorState::Insert => "Insert",
            ExecutorState::HandPreshape => "HandPreshape",
            ExecutorState::Squeeze => "Squeeze",
            ExecutorState::FingerClose => "FingerClose",
            ExecutorState::Lift => "Lift",
            ExecutorState::Hold => "Hold",
            ExecutorState::Done => "Done",
            ExecutorState::Fault => "Fault",
        }
    }
}

/// Why the executor faulted or rejected something. Kept as plain numbers so the real-time loop
/// never formats text; [`core::fmt::Display`] renders it for people.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ReasonCode {
    /// Nothing wrong.
    None = 0,
    /// The robot's `JointState`/`HandSense` seq stopped advancing.
    StaleRobotState = 1,
    /// A joint value was NaN or infinite (`joint`, `value`).
    NonFinite = 2,
    /// A goal joint was below its lower limit (`joint`, `value`, `limit`).
    BelowLimit = 3,
    /// A goal joint was above its upper limit (`joint`, `value`, `limit`).
    AboveLimit = 4,
    /// A grasp set held no valid candidate.
    NoValidCandidate = 5,
    /// A grasp set's count was out of range (`value` = count).
    BadCount = 6,
    /// An actuator force passed the ceiling (`joint` = 26-index of the actuator, `value` N, `limit` N).
    ForceCeiling = 7,
    /// A stage ran past its timeout (`joint` = stage as u32, `value` s, `limit` s).
    StageTimeout = 8,
    /// A measured joint left its limits by more than the tolerance (`joint`, `value`, `limit`).
    MeasuredOutOfLimits = 9,
    /// The goal's palm poses could not be planned (IK failed; `value` = residual m).
    PlanningFailed = 10,
    /// A message's seq went backwards (`value` = seq received, `limit` = last seq).
    SeqRegressed = 11,
    /// A force or taxel value was out of the sensor's range (`joint` = 26-index, `value`).
    SensorOutOfRange = 12,
    /// An operator asked to abort.
    OperatorAbort = 13,
    /// A finger's force or taxel data stopped changing while it was commanded to move.
    SensorDead = 14,
}

impl ReasonCode {
    /// Decode the wire value.
    pub fn from_u32(value: u32) -> Option<Self> {
        use ReasonCode::*;
        const ALL: [ReasonCode; 15] = [
            None,
            StaleRobotState,
            NonFinite,
            BelowLimit,
            AboveLimit,
            NoValidCandidate,
            BadCount,
            ForceCeiling,
            StageTimeout,
            MeasuredOutOfLimits,
            PlanningFailed,
            SeqRegressed,
            SensorOutOfRange,
            OperatorAbort,
            SensorDead,
        ];
        ALL.get(value as usize).copied()
    }
}

/// A reason with its evidence: which joint, which value, which limit.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct Reason {
    /// A [`ReasonCode`] as u32.
    pub code: u32,
    /// Joint index in the 26-vector (or stage for timeouts); [`Reason::NO_JOINT`] when none.
    pub joint: u32,
    /// The offending value.
    pub value: f64,
    /// The limit it broke.
    pub limit: f64,
    /// Executor cycle at which it happened.
    pub cycle: u64,
}

impl Reason {
    /// `joint` value meaning "no particular joint".
    pub const NO_JOINT: u32 = u32::MAX;

    /// No reason.
    pub const NONE: Reason = Reason {
        code: ReasonCode::None as u32,
        joint: Reason::NO_JOINT,
        value: 0.0,
        limit: 0.0,
        cycle: 0,
    };

    /// Build one.
    pub const fn new(code: ReasonCode, joint: u32, value: f64, limit: f64, cycle: u64) -> Self {
        Reason {
            code: code as u32,
            joint,
            value,
            limit,
            cycle,
        }
    }

    /// The decoded code (unknown values read as `None`).
    pub fn code(&self) -> ReasonCode {
        ReasonCode::from_u32(self.code).unwrap_or(ReasonCode::None)
    }

    /// Whether there is a reason at all.
    pub fn is_some(&self) -> bool {
        self.code() != ReasonCode::None
    }
}

impl core::fmt::Display for Reason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        let joint = crate::layout::JOINT_NAMES
            .get(self.joint as usize)
            .copied()
            .unwrap_or("-");
        let (value, limit) = (self.value, self.limit);
        match self.code() {
            ReasonCode::None => write!(f, "no fault"),
            ReasonCode::StaleRobotState => write!(
                f,
                "robot state stale: seq did not advance for {value:.0} cycles (limit {limit:.0})"
            ),
            ReasonCode::NonFinite => write!(f, "joint {joint} = {value} is not finite"),
            ReasonCode::BelowLimit => write!(
                f,
                "goal joint {joint} = {value:.3} rad is below its limit {limit:.3} rad"
            ),
            ReasonCode::AboveLimit => write!(
                f,
                "goal joint {joint} = {value:.3} rad is above its limit {limit:.3} rad"
            ),
            ReasonCode::NoValidCandidate => write!(f, "grasp set holds no valid candidate"),
            ReasonCode::BadCount => write!(
                f,
                "grasp set count {value:.0} is outside 1..={limit:.0}"
            ),
            ReasonCode::ForceCeiling => write!(
                f,
                "force on {joint} = {value:.2} N is above the ceiling {limit:.2} N"
            ),
            ReasonCode::StageTimeout => {
                let stage = ExecutorState::from_u32(self.joint)
                    .map(ExecutorState::name)
                    .unwrap_or("?");
                write!(f, "stage {stage} ran {value:.2} s, past its timeout {limit:.2} s")
            }
            ReasonCode::MeasuredOutOfLimits => write!(
                f,
                "measured joint {joint} = {value:.3} rad is outside its limits (by more than {limit:.3} rad)"
            ),
            ReasonCode::PlanningFailed => write!(
                f,
                "goal could not be planned: palm pose residual {value:.4} m (tolerance {limit:.4} m)"
            ),
            ReasonCode::SeqRegressed => write!(
                f,
                "message seq went backwards: {value:.0} after {limit:.0}"
            ),
            ReasonCode::SensorOutOfRange => {
                write!(f, "sensor value {value} on {joint} is outside its range ±{limit}")
            }
            ReasonCode::OperatorAbort => write!(f, "aborted by the operator"),
            ReasonCode::SensorDead => write!(f, "sensor on {joint} reads nothing while it moves"),
        }?;
        if self.code() != ReasonCode::None {
            write!(f, " (cycle {})", self.cycle)?;
        }
        Ok(())
    }
}

/// Health and progress of the executor, published every cycle.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct ExecutorStatus {
    /// Header.
    pub header: Header,
    /// Current [`ExecutorState`] as u32.
    pub state: u32,
    /// 1 when driven in lock-step with the simulator, 0 on the wall clock.
    pub lock_step: u32,
    /// Cycles run since start.
    pub cycle: u64,
    /// Cycle at which the current state was entered.
    pub state_entered_cycle: u64,
    /// `seq` of the grasp set currently executed (0 = none).
    pub goal_seq: u64,
    /// Index of the candidate executed within that set.
    pub goal_candidate: u32,
    /// Bit set of the stages enabled by configuration (bit = state as u32).
    pub enabled_stages: u32,
    /// Periods missed: a wake-up more than one period late counts every period it skipped
    /// (a 130 ms stall at 50 Hz is 6), wall-clock driver only.
    pub deadline_misses: u64,
    /// Lateness of the last wake-up past its absolute deadline, ns.
    pub last_lateness_ns: i64,
    /// Worst lateness so far, ns.
    pub worst_lateness_ns: i64,
    /// Mean lateness so far, ns.
    pub mean_lateness_ns: i64,
    /// Longest compute time of one cycle so far, ns.
    pub worst_cycle_compute_ns: i64,
    /// Robot-state messages dropped by validation.
    pub rejected_robot_messages: u64,
    /// Goal messages dropped by validation.
    pub rejected_goals: u64,
    /// Operator commands dropped by validation.
    pub rejected_operator_commands: u64,
    /// Why the executor is in Fault (NONE otherwise).
    pub fault: Reason,
    /// Why the last rejected message was rejected.
    pub last_rejection: Reason,
    /// SCHED_FIFO priority in effect, 0 when not real-time.
    pub rt_priority: i32,
    /// CPU core the loop is pinned to, -1 when unpinned.
    pub cpu_core: i32,
    /// 1 when mlockall succeeded.
    pub memory_locked: u32,
    /// Keeps the layout explicit; always 0.
    pub reserved: u32,
}

/// Most grasp candidates in one set.
pub const MAX_GRASPS: usize = 16;

/// Flags of a [`GraspCandidate`].
pub mod grasp_flags {
    /// The candidate may be executed.
    pub const VALID: u32 = 1;
    /// The producer clipped it to the joint limits.
    pub const CLIPPED: u32 = 2;
}

/// One candidate grasp: the 26 goal joint values h*.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct GraspCandidate {
    /// Goal joint values q* (arms) and finger preshape (hands), rad.
    pub joints_rad: [f64; DOF],
    /// Producer's score, higher is better.
    pub score: f64,
    /// [`grasp_flags`].
    pub flags: u32,
    /// Keeps the layout explicit; always 0.
    pub reserved: u32,
}

/// Candidate grasps for one observation, from inference (or the launcher's analytic grasp).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct GraspSet {
    /// Header.
    pub header: Header,
    /// `seq` of the [`ObjectCloud`] it was computed from (0 = none).
    pub cloud_seq: u64,
    /// Number of filled candidates, 1..=[`MAX_GRASPS`].
    pub count: u32,
    /// Keeps the layout explicit; always 0.
    pub reserved: u32,
    /// Candidates, the first `count` filled.
    pub candidates: [GraspCandidate; MAX_GRASPS],
}

/// Most points in an [`ObjectCloud`].
pub const MAX_CLOUD_POINTS: usize = 4096;

/// Outcome of perception for one frame.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CloudStatus {
    /// The cloud is usable.
    Valid = 0,
    /// No object segment was found.
    NoObject = 1,
    /// Every depth pixel was invalid.
    AllDepthInvalid = 2,
    /// The frame's intrinsics were not finite or not positive.
    BadIntrinsics = 3,
    /// The object mask had too few pixels.
    MaskTooSmall = 4,
    /// The frame was older than allowed.
    StaleFrame = 5,
    /// The camera pose was not finite or its rotation not a unit quaternion.
    BadCameraPose = 6,
}

impl CloudStatus {
    /// Decode the wire value.
    pub fn from_u32(value: u32) -> Option<Self> {
        use CloudStatus::*;
        [
            Valid,
            NoObject,
            AllDepthInvalid,
            BadIntrinsics,
            MaskTooSmall,
            StaleFrame,
            BadCameraPose,
        ]
        .get(value as usize)
        .copied()
    }
}

/// The segmented, downsampled partial cloud of the object, in the torso frame.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct ObjectCloud {
    /// Header.
    pub header: Header,
    /// `seq` of the [`RgbdFrame`] it came from.
    pub frame_seq: u64,
    /// A [`CloudStatus`] as u32; points are meaningful only when Valid.
    pub status: u32,
    /// Number of filled points.
    pub count: u32,
    /// Pixels in the object mask.
    pub mask_pixels: u32,
    /// Keeps the layout explicit; always 0.
    pub reserved: u32,
    /// Points, m, torso frame; the first `count` filled.
    pub points_in_torso: [[f32; 3]; MAX_CLOUD_POINTS],
}

/// Image width of the head camera.
pub const IMAGE_WIDTH: usize = 640;
/// Image height of the head camera.
pub const IMAGE_HEIGHT: usize = 480;
/// Pixels per image.
pub const IMAGE_PIXELS: usize = IMAGE_WIDTH * IMAGE_HEIGHT;

/// Pinhole intrinsics, pixels.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct Intrinsics {
    /// Focal length along u, px.
    pub fx: f64,
    /// Focal length along v, px.
    pub fy: f64,
    /// Principal point u, px.
    pub cx: f64,
    /// Principal point v, px.
    pub cy: f64,
}

/// A rigid transform: translation (m) and unit quaternion `[x, y, z, w]`.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct Pose {
    /// Translation, m.
    pub translation_m: [f64; 3],
    /// Rotation as a unit quaternion, `[x, y, z, w]`.
    pub rotation_xyzw: [f64; 4],
}

impl Pose {
    /// The identity transform.
    pub const IDENTITY: Pose = Pose {
        translation_m: [0.0; 3],
        rotation_xyzw: [0.0, 0.0, 0.0, 1.0],
    };
}

/// One head RGB-D frame (≈1.5 MB): rgb8 and depth in mm, with intrinsics and the camera pose.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct RgbdFrame {
    /// Header.
    pub header: Header,
    /// Width, px (≤ [`IMAGE_WIDTH`]).
    pub width: u32,
    /// Height, px (≤ [`IMAGE_HEIGHT`]).
    pub height: u32,
    /// Intrinsics of the depth (and registered colour) image.
    pub intrinsics: Intrinsics,
    /// Optical frame of the camera in the torso frame (z forward, x right, y down).
    pub camera_in_torso: Pose,
    /// RGB, row-major, 3 bytes per pixel.
    pub rgb: [u8; IMAGE_PIXELS * 3],
    /// Depth, row-major, mm; 0 = invalid.
    pub depth_mm: [u16; IMAGE_PIXELS],
}

/// Ground truth about the object, published by the simulator only (evaluation, never control).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct ObjectTruth {
    /// Header; `seq` matches the JointState of the same physics instant.
    pub header: Header,
    /// Object pose in the torso frame now.
    pub object_in_torso: Pose,
    /// Object pose when the trial started.
    pub initial_object_in_torso: Pose,
    /// Object linear velocity, m/s.
    pub linear_velocity_mps: [f64; 3],
    /// Height of the table top, torso frame, m.
    pub table_top_z_m: f64,
    /// Simulated time since the trial started, s.
    pub sim_time_s: f64,
    /// 1 when the object touches the table.
    pub object_on_table: u32,
    /// Number of robot colliders touching the object.
    pub robot_contacts: u32,
    /// Extent of the object's bounding box in its own frame (x, y, z), m.
    pub object_extent_m: [f64; 3],
    /// Object mass, kg.
    pub object_mass_kg: f64,
    /// Object kind: 1 box, 2 ball, 3 bucket, 4 basin, 5 barrel (0 unknown).
    pub object_kind: u32,
    /// Keeps the layout explicit; always 0.
    pub reserved: u32,
    /// Outer radius at the top (a vessel's rim) of a round object — ball, barrel, bucket,
    /// basin — m; 0 for a box. With the bottom radius it gives a flared wall's width at any
    /// height, which a bounding box does not.
    pub object_top_radius_m: f64,
    /// Outer radius at the bottom of a round object, m (a ball's radius again); 0 for a box.
    pub object_bottom_radius_m: f64,
}

/// Commands from an operator (or the launcher) to the executor.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OperatorCommandKind {
    /// Leave Fault (or Done) for Idle, accepting new goals; only honoured with fresh robot state.
    Rearm = 1,
    /// Stop what is running and hold (enters Fault with OperatorAbort).
    Abort = 2,
}

impl OperatorCommandKind {
    /// Decode the wire value.
    pub fn from_u32(value: u32) -> Option<Self> {
        match value {
            1 => Some(OperatorCommandKind::Rearm),
            2 => Some(OperatorCommandKind::Abort),
            _ => None,
        }
    }
}

/// An operator command.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct OperatorCommand {
    /// Header.
    pub header: Header,
    /// An [`OperatorCommandKind`] as u32.
    pub command: u32,
    /// Keeps the layout explicit; always 0.
    pub reserved: u32,
}

/// Faults the simulator can inject (tests, drills). The simulator reads [`SimFault`] messages
/// at the start of each 20 ms period and applies them from that period on, for
/// `duration_periods` periods (0 = until a [`SimFaultKind::Clear`]). Several faults may be
/// active at once (up to [`SIM_FAULT_SLOTS`]); `target` and `index` mean what each kind says.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SimFaultKind {
    /// Clear every active fault: streams published normally again, stuck fingers released, the
    /// object's friction restored. `target`, `index`, `value` and `duration_periods` unused.
    Clear = 0,
    /// Frozen robot state: the streams in `target` (a [`sim_fault_target`] stream bit set; 0 =
    /// both) keep being published, and `robot_state_event` keeps firing, but with the seq and
    /// values of the last message sent before the fault — a bridge whose input stopped updating.
    FreezeState = 1,
    /// Missing frames: the streams in `target` (stream bits; 0 = both) are not published at all;
    /// with neither published, `robot_state_event` is not notified either (in lock-step such a
    /// period runs no executor cycle). The seq keeps counting periods, so it jumps afterwards.
    DropState = 2,
    /// A non-finite JointState value: `target` = field ([`sim_fault_target::POSITION`],
    /// `VELOCITY`, `EFFORT`), `index` = joint 0..26 in the 26-vector (or `ALL`); `value` must be
    /// NaN or ±inf.
    NonFiniteJointState = 3,
    /// A non-finite HandSense actuator force: `target` = hand (0 left, 1 right, or `ALL`),
    /// `index` = actuator 0..6 in hardware order (or `ALL`); `value` must be NaN or ±inf.
    NonFiniteHandForce = 4,
    /// A force spike: the actuator force of `target` = hand, `index` = actuator reads `value` N
    /// (finite; above [`crate::HAND_FORCE_RANGE_N`] the executor rejects it as out of range).
    ForceSpike = 5,
    /// A dead tactile pad: every taxel of pad `index` (0..17 in [`crate::PADS`] order, or `ALL`
    /// pads) of hand `target` (0, 1 or `ALL`) reads 0. Forces are unaffected.
    DeadTactilePad = 6,
    /// A stuck finger: the servo target of actuator `index` of hand `target` is frozen where
    /// its set-point is, so the digit does not move; commands for it are ignored until the
    /// fault ends. JointState reports where it really is.
    StuckFinger = 7,
    /// The object slips: the friction of every object collider becomes `value` (finite, ≥ 0),
    /// combined with the other surface's by taking the smaller of the two.
    ObjectSlip = 8,
}

impl SimFaultKind {
    /// Every kind, in wire order.
    pub const ALL: [SimFaultKind; 9] = [
        SimFaultKind::Clear,
        SimFaultKind::FreezeState,
        SimFaultKind::DropState,
        SimFaultKind::NonFiniteJointState,
        SimFaultKind::NonFiniteHandForce,
        SimFaultKind::ForceSpike,
        SimFaultKind::DeadTactilePad,
        SimFaultKind::StuckFinger,
        SimFaultKind::ObjectSlip,
    ];

    /// Decode the wire value.
    pub fn from_u32(value: u32) -> Option<Self> {
        Self::ALL.get(value as usize).copied()
    }

    /// Name for logs and reports.
    pub const fn name(self) -> &'static str {
        match self {
            SimFaultKind::Clear => "Clear",
            SimFaultKind::FreezeState => "FreezeState",
            SimFaultKind::DropState => "DropState",
            SimFaultKind::NonFiniteJointState => "NonFiniteJointState",
            SimFaultKind::NonFiniteHandForce => "NonFiniteHandForce",
            SimFaultKind::ForceSpike => "ForceSpike",
            SimFaultKind::DeadTactilePad => "DeadTactilePad",
            SimFaultKind::StuckFinger => "StuckFinger",
            SimFaultKind::ObjectSlip => "ObjectSlip",
        }
    }
}

/// Values of [`SimFault::target`] and [`SimFault::index`].
pub mod sim_fault_target {
    /// Every hand, joint, actuator or pad.
    pub const ALL: u32 = u32::MAX;
    /// Stream bit: `JointState`.
    pub const JOINT_STATE: u32 = 1;
    /// Stream bit: `HandSense`.
    pub const HAND_SENSE: u32 = 2;
    /// Both robot-state streams (what 0 means for the stream kinds).
    pub const BOTH_STREAMS: u32 = JOINT_STATE | HAND_SENSE;
    /// JointState field: `position_rad`.
    pub const POSITION: u32 = 0;
    /// JointState field: `velocity_rad_s`.
    pub const VELOCITY: u32 = 1;
    /// JointState field: `effort_nm`.
    pub const EFFORT: u32 = 2;
}

/// Most faults the simulator keeps active at once.
pub const SIM_FAULT_SLOTS: usize = 8;

/// A fault for the simulator to inject (tests and drills only; the hardware bridges never
/// subscribe to it). See [`SimFaultKind`] for what `target`, `index` and `value` mean.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
pub struct SimFault {
    /// Header.
    pub header: Header,
    /// A [`SimFaultKind`] as u32.
    pub kind: u32,
    /// Hand, JointState field or stream bit set, by kind.
    pub target: u32,
    /// Joint, actuator or pad, by kind.
    pub index: u32,
    /// Keeps the layout explicit; always 0.
    pub reserved: u32,
    /// Injected value (NaN/±inf, N, friction coefficient), by kind.
    pub value: f64,
    /// Periods (20 ms each) the fault lasts from the period it is applied in; 0 = until cleared.
    pub duration_periods: u64,
}

impl SimFault {
    /// A fault of `kind` (header seq 0: set it before sending, or use [`SimFault::with_seq`]).
    pub const fn new(
        kind: SimFaultKind,
        target: u32,
        index: u32,
        value: f64,
        duration_periods: u64,
    ) -> Self {
        SimFault {
            header: Header {
                seq: 0,
                stamp_ns: 0,
                source: 0,
                reserved: 0,
            },
            kind: kind as u32,
            target,
            index,
            reserved: 0,
            value,
            duration_periods,
        }
    }

    /// Clear every active fault.
    pub const fn clear() -> Self {
        SimFault::new(SimFaultKind::Clear, 0, 0, 0.0, 0)
    }

    /// This fault with a header stamped now.
    pub fn with_seq(mut self, seq: u64, source: u32) -> Self {
        self.header = Header::now(seq, source);
        self
    }

    /// The decoded kind (None for an unknown wire value).
    pub fn kind(&self) -> Option<SimFaultKind> {
        SimFaultKind::from_u32(self.kind)
    }
}

// SAFETY: every type below is #[repr(C)] and made only of integers, floats and arrays of them.
unsafe impl Zeroable for Header {}
unsafe impl Zeroable for JointState {}
unsafe impl Zeroable for HandSense {}
unsafe impl Zeroable for JointCommand {}
unsafe impl Zeroable for ExecutorStatus {}
unsafe impl Zeroable for GraspCandidate {}
unsafe impl Zeroable for GraspSet {}
unsafe impl Zeroable for ObjectCloud {}
unsafe impl Zeroable for RgbdFrame {}
unsafe impl Zeroable for ObjectTruth {}
unsafe impl Zeroable for OperatorCommand {}
unsafe impl Zeroable for SimFault {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_and_codes_round_trip_through_u32() {
        for state in ExecutorState::ALL {
            assert_eq!(ExecutorState::from_u32(state as u32), Some(state));
        }
        assert_eq!(ExecutorState::from_u32(10), None);
        for code in 0..15 {
            assert_eq!(ReasonCode::from_u32(code).map(|c| c as u32), Some(code));
        }
        assert_eq!(ReasonCode::from_u32(99), None);
    }

    #[test]
    fn reasons_name_the_joint_value_and_limit() {
        let reason = Reason::new(ReasonCode::AboveLimit, 3, 3.4, 3.18, 12);
        assert_eq!(
            reason.to_string(),
            "goal joint left_elbow_joint = 3.400 rad is above its limit 3.180 rad (cycle 12)"
        );
    }

    #[test]
    fn zeroed_messages_are_all_zero() {
        let status = ExecutorStatus::zeroed();
        assert_eq!(status.cycle, 0);
        assert_eq!(status.fault.code(), ReasonCode::None);
        let mut frame = Box::new(core::mem::MaybeUninit::<RgbdFrame>::uninit());
        let frame = RgbdFrame::zero_in_place(&mut frame);
        assert!(frame.depth_mm.iter().all(|&d| d == 0));
    }

    #[test]
    fn sim_fault_kinds_round_trip_and_the_layout_is_packed() {
        for kind in SimFaultKind::ALL {
            assert_eq!(SimFaultKind::from_u32(kind as u32), Some(kind));
        }
        assert_eq!(SimFaultKind::from_u32(9), None);
        assert_eq!(core::mem::size_of::<SimFault>(), 56);
        let fault = SimFault::new(SimFaultKind::ForceSpike, 0, 3, 30.0, 5).with_seq(7, 6);
        assert_eq!(fault.kind(), Some(SimFaultKind::ForceSpike));
        assert_eq!(fault.header.seq, 7);
        assert_eq!(SimFault::zeroed().kind(), Some(SimFaultKind::Clear));
    }

    #[test]
    fn frame_is_about_one_and_a_half_megabytes() {
        let bytes = core::mem::size_of::<RgbdFrame>();
        assert!(bytes > 1_500_000 && bytes < 1_600_000, "{bytes}");
    }
}
