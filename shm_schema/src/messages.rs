//! Message payloads. Each is `#[repr(C)]`, fixed size, plain old data (all-zero bytes are a
//! valid value), and starts with a [`Header`].

use iceoryx2::prelude::ZeroCopySend;

use crate::layout::{DOF, HAND_DOF};
use crate::reason::Reason;
use crate::tactile::TAXELS_PER_HAND;

mod grasp;
pub use grasp::*;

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
    /// Palms up, keeping the squeeze; then, palms still, the load check confirms the object
    /// came along before anything later runs.
    Lift = 6,
    /// Keep still for the hold time.
    Hold = 7,
    /// Grasp finished; holding the object (still checked every cycle: a load that slips out
    /// ends in Failed).
    Done = 8,
    /// Something went wrong; holding the last safe command until re-armed.
    Fault = 9,
    /// The grasp ran but did not carry the object (no load after the lift, or the load lost in
    /// the hold): arms and hands keep their last command; `fault` says why. Left by Rearm.
    Failed = 10,
}

impl ExecutorState {
    /// Every state, in order.
    pub const ALL: [ExecutorState; 11] = [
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
        ExecutorState::Failed,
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
            ExecutorState::Failed => "Failed",
        }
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
    /// Why the executor is in Fault or Failed (NONE otherwise).
    pub fault: Reason,
    /// Why the last rejected message was rejected.
    pub last_rejection: Reason,
    /// Per candidate of the grasp set being executed (by index): why it was refused (not
    /// flagged valid, invalid goal, not plannable); NONE for the one that runs and for those
    /// ranked below it, which were not tried.
    pub candidate_refusals: [Reason; MAX_GRASPS],
    /// Candidates of that set refused before one could be planned.
    pub candidates_refused: u32,
    /// Keeps the layout explicit; always 0.
    pub reserved_refusals: u32,
    /// Largest taxel on each palm pad (`[left, right]`), raw: the contact the load check sees.
    pub palm_contact_raw: [u32; 2],
    /// Vertical load the palms carry, estimated from the arm joint torques, N (0 outside the
    /// lift, hold and done).
    pub carried_load_n: f64,
    /// How much farther apart the measured palms are than the commanded ones, m: the grip the
    /// load check sees (0 outside the lift, hold and done).
    pub palms_held_apart_m: f64,
    /// How far the measured palms rose since the lift began, m: the lower of the grasping
    /// palms, what the load check reads as "the lift raised them" (0 outside the lift, hold
    /// and done).
    pub palms_rose_m: f64,
    /// SCHED_FIFO priority in effect, 0 when not real-time.
    pub rt_priority: i32,
    /// CPU core the loop is pinned to, -1 when unpinned.
    pub cpu_core: i32,
    /// 1 when mlockall succeeded.
    pub memory_locked: u32,
    /// Slip recoveries the executor started in the current grasp (re-squeeze and re-close in
    /// the lift, when `lift_slip_recovery` is on, and in the hold; 0 when both are off).
    pub slip_recoveries: u32,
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
    /// Header; `seq` and `stamp_ns` are those of the JointState of the physics instant shown
    /// (from the simulator: 3 or 4 states apart at 15 Hz, more where a frame was skipped).
    pub header: Header,
    /// The camera's own count of frames it sent, from 1: a receiver that sees a gap here lost
    /// frames (the header's seq has gaps by design).
    pub frame_index: u64,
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
    /// Object kind: 1 box, 2 ball, 3 bucket, 4 basin, 5 barrel, 6 mesh (0 unknown).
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn states_round_trip_through_u32() {
        for state in ExecutorState::ALL {
            assert_eq!(ExecutorState::from_u32(state as u32), Some(state));
        }
        assert_eq!(
            ExecutorState::from_u32(ExecutorState::ALL.len() as u32),
            None
        );
    }

    #[test]
    fn zeroed_messages_are_all_zero() {
        let status = ExecutorStatus::zeroed();
        assert_eq!(status.cycle, 0);
        assert_eq!(status.fault.code(), crate::ReasonCode::None);
        let mut frame = Box::new(core::mem::MaybeUninit::<RgbdFrame>::uninit());
        let frame = RgbdFrame::zero_in_place(&mut frame);
        assert!(frame.depth_mm.iter().all(|&d| d == 0));
    }

    #[test]
    fn grasp_set_reasons_round_trip_and_an_unknown_one_still_flags_the_set() {
        for (index, reason) in GraspSetReason::ALL.iter().enumerate() {
            assert_eq!(*reason as u32, index as u32);
            assert_eq!(GraspSetReason::from_u32(index as u32), Some(*reason));
        }
        let mut set = GraspSet::zeroed();
        assert_eq!(set.flagged(), None);
        set.invalid_reason = GraspSetReason::CloudTooSmall as u32;
        assert_eq!(set.flagged(), Some(GraspSetReason::CloudTooSmall));
        set.invalid_reason = 99;
        assert_eq!(set.flagged(), Some(GraspSetReason::SynthesisFailed));
    }

    #[test]
    fn frame_is_about_one_and_a_half_megabytes() {
        let bytes = core::mem::size_of::<RgbdFrame>();
        assert!(bytes > 1_500_000 && bytes < 1_600_000, "{bytes}");
    }
}
