//! The stack's messages as JSON, both ways, described by `crate::schemas`. Floats are written
//! shortest-round-trip and read back exactly (serde_json's `float_roundtrip`), so a decoded
//! `JointCommand` is bit for bit the published one; NaN and ±inf become the strings `"NaN"`,
//! `"Infinity"`, `"-Infinity"` and come back as themselves. Reserved fields are not written
//! (always 0) and read back as 0.

use serde_json::{json, Map, Value};
use shm_schema::{
    CloudStatus, CommandMode, ExecutorState, ExecutorStatus, GraspCandidate, GraspSet, HandSense,
    Header, JointCommand, JointState, ObjectCloud, ObjectTruth, OperatorCommand,
    OperatorCommandKind, Pose, Reason, ReasonCode, SimFault, Zeroable, JOINT_NAMES, MAX_GRASPS,
};

/// A message whose JSON does not have the shape of its schema.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("field {field}: {what}")]
pub struct DecodeError {
    /// The field path, e.g. `header.seq` or `position_rad[3]`.
    pub field: String,
    /// What is wrong with it.
    pub what: String,
}

fn error(field: &str, what: impl Into<String>) -> DecodeError {
    DecodeError {
        field: field.to_string(),
        what: what.into(),
    }
}

/// A float as JSON: a number, or the name of a non-finite value.
pub fn float(value: f64) -> Value {
    if value.is_finite() {
        Value::from(value)
    } else if value.is_nan() {
        Value::from("NaN")
    } else if value > 0.0 {
        Value::from("Infinity")
    } else {
        Value::from("-Infinity")
    }
}

fn floats(values: &[f64]) -> Value {
    Value::Array(values.iter().map(|v| float(*v)).collect())
}

fn header(header: &Header) -> Value {
    json!({"seq": header.seq, "stamp_ns": header.stamp_ns, "source": header.source})
}

fn pose(pose: &Pose) -> Value {
    json!({"translation_m": floats(&pose.translation_m), "rotation_xyzw": floats(&pose.rotation_xyzw)})
}

fn reason(reason: &Reason) -> Value {
    let text = if reason.is_some() {
        reason.to_string()
    } else {
        String::new()
    };
    json!({
        "code": reason.code,
        "code_name": format!("{:?}", reason.code()),
        "joint": reason.joint, "stage": reason.stage, "side": reason.side,
        "value": float(reason.value), "limit": float(reason.limit), "cycle": reason.cycle,
        "text": text,
    })
}

fn state_name(state: u32) -> &'static str {
    ExecutorState::from_u32(state).map_or("?", ExecutorState::name)
}

/// `JointCommand` → JSON.
pub fn joint_command(command: &JointCommand) -> Value {
    json!({
        "header": header(&command.header),
        "state_seq": command.state_seq,
        "position_rad": floats(&command.position_rad),
        "mode": command.mode,
        "mode_name": match CommandMode::from_u32(command.mode) {
            Some(CommandMode::Position) => "Position",
            Some(CommandMode::Hold) => "Hold",
            None => "?",
        },
        "executor_state": command.executor_state,
        "executor_state_name": state_name(command.executor_state),
    })
}

/// `JointState` → JSON, with the joint names.
pub fn joint_state(state: &JointState) -> Value {
    json!({
        "header": header(&state.header),
        "name": JOINT_NAMES.to_vec(),
        "position_rad": floats(&state.position_rad),
        "velocity_rad_s": floats(&state.velocity_rad_s),
        "effort_nm": floats(&state.effort_nm),
    })
}

/// `HandSense` → JSON: forces and every taxel.
pub fn hand_sense(sense: &HandSense) -> Value {
    json!({
        "header": header(&sense.header),
        "force_n": [floats(&sense.force_n[0]), floats(&sense.force_n[1])],
        "tactile": [sense.tactile[0].to_vec(), sense.tactile[1].to_vec()],
    })
}

/// `ExecutorStatus` → JSON, state names and reason texts decoded.
pub fn executor_status(status: &ExecutorStatus) -> Value {
    json!({
        "header": header(&status.header),
        "state": status.state,
        "state_name": state_name(status.state),
        "lock_step": status.lock_step,
        "cycle": status.cycle,
        "state_entered_cycle": status.state_entered_cycle,
        "goal_seq": status.goal_seq,
        "goal_candidate": status.goal_candidate,
        "enabled_stages": status.enabled_stages,
        "deadline_misses": status.deadline_misses,
        "last_lateness_ns": status.last_lateness_ns,
        "worst_lateness_ns": status.worst_lateness_ns,
        "mean_lateness_ns": status.mean_lateness_ns,
        "worst_cycle_compute_ns": status.worst_cycle_compute_ns,
        "rejected_robot_messages": status.rejected_robot_messages,
        "rejected_goals": status.rejected_goals,
        "rejected_operator_commands": status.rejected_operator_commands,
        "fault": reason(&status.fault),
        "last_rejection": reason(&status.last_rejection),
        "candidate_refusals": status.candidate_refusals.iter().map(reason).collect::<Vec<_>>(),
        "candidates_refused": status.candidates_refused,
        "palm_contact_raw": status.palm_contact_raw.to_vec(),
        "carried_load_n": float(status.carried_load_n),
        "palms_held_apart_m": float(status.palms_held_apart_m),
        "palms_rose_m": float(status.palms_rose_m),
        "rt_priority": status.rt_priority,
        "cpu_core": status.cpu_core,
        "memory_locked": status.memory_locked,
        "slip_recoveries": status.slip_recoveries,
    })
}

/// `ObjectTruth` → JSON, with the lift over the start.
pub fn object_truth(truth: &ObjectTruth) -> Value {
    json!({
        "header": header(&truth.header),
        "object_in_torso": pose(&truth.object_in_torso),
        "initial_object_in_torso": pose(&truth.initial_object_in_torso),
        "linear_velocity_mps": floats(&truth.linear_velocity_mps),
        "table_top_z_m": float(truth.table_top_z_m),
        "sim_time_s": float(truth.sim_time_s),
        "object_on_table": truth.object_on_table,
        "robot_contacts": truth.robot_contacts,
        "object_extent_m": floats(&truth.object_extent_m),
        "object_mass_kg": float(truth.object_mass_kg),
        "object_kind": truth.object_kind,
        "object_top_radius_m": float(truth.object_top_radius_m),
        "object_bottom_radius_m": float(truth.object_bottom_radius_m),
        "lift_m": float(
            truth.object_in_torso.translation_m[2] - truth.initial_object_in_torso.translation_m[2]
        ),
    })
}

/// `GraspSet` → JSON, all candidate slots.
pub fn grasp_set(set: &GraspSet) -> Value {
    let candidates: Vec<Value> = set
        .candidates
        .iter()
        .map(|c| json!({"joints_rad": floats(&c.joints_rad), "score": float(c.score), "flags": c.flags}))
        .collect();
    json!({
        "header": header(&set.header),
        "cloud_seq": set.cloud_seq,
        "count": set.count,
        "invalid_reason": set.invalid_reason,
        "invalid_reason_name": set.flagged().map_or("None".to_string(), |r| format!("{r:?}")),
        "candidates": candidates,
    })
}

/// `OperatorCommand` → JSON.
pub fn operator_command(command: &OperatorCommand) -> Value {
    json!({
        "header": header(&command.header),
        "command": command.command,
        "command_name": match OperatorCommandKind::from_u32(command.command) {
            Some(OperatorCommandKind::Rearm) => "Rearm",
            Some(OperatorCommandKind::Abort) => "Abort",
            None => "?",
        },
    })
}

/// `SimFault` → JSON.
pub fn sim_fault(fault: &SimFault) -> Value {
    json!({
        "header": header(&fault.header),
        "kind": fault.kind,
        "kind_name": fault.kind().map_or("?", |kind| kind.name()),
        "target": fault.target,
        "index": fault.index,
        "value": float(fault.value),
        "duration_periods": fault.duration_periods,
    })
}

/// What perception said about an `ObjectCloud` (its points go to a PointCloud channel).
pub fn object_cloud_status(cloud: &ObjectCloud) -> Value {
    json!({
        "header": header(&cloud.header),
        "frame_seq": cloud.frame_seq,
        "status": cloud.status,
        "status_name": CloudStatus::from_u32(cloud.status).map_or("?".to_string(), |s| format!("{s:?}")),
        "count": cloud.count,
        "mask_pixels": cloud.mask_pixels,
    })
}

// ---------------------------------------------------------------------------------------------
// Decoding
// ---------------------------------------------------------------------------------------------

/// A JSON object being read, with the path of where it sits for errors.
struct Fields<'a> {
    map: &'a Map<String, Value>,
    path: String,
}

impl<'a> Fields<'a> {
    fn of(value: &'a Value, path: &str) -> Result<Self, DecodeError> {
        match value.as_object() {
            Some(map) => Ok(Fields {
                map,
                path: path.to_string(),
            }),
            None => Err(error(path, "is not an object")),
        }
    }

    fn name(&self, key: &str) -> String {
        if self.path.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.path)
        }
    }

    fn get(&self, key: &str) -> Result<&'a Value, DecodeError> {
        self.map
            .get(key)
            .ok_or_else(|| error(&self.name(key), "is missing"))
    }

    fn object(&self, key: &str) -> Result<Fields<'a>, DecodeError> {
        Fields::of(self.get(key)?, &self.name(key))
    }

    fn u64(&self, key: &str) -> Result<u64, DecodeError> {
        self.get(key)?
            .as_u64()
            .ok_or_else(|| error(&self.name(key), "is not an unsigned integer"))
    }

    fn u32(&self, key: &str) -> Result<u32, DecodeError> {
        u32::try_from(self.u64(key)?).map_err(|_| error(&self.name(key), "exceeds u32"))
    }

    fn f64(&self, key: &str) -> Result<f64, DecodeError> {
        read_float(self.get(key)?, &self.name(key))
    }

    fn floats<const N: usize>(&self, key: &str) -> Result<[f64; N], DecodeError> {
        read_floats(self.get(key)?, &self.name(key))
    }
}

fn read_float(value: &Value, path: &str) -> Result<f64, DecodeError> {
    match value {
        Value::Number(number) => number.as_f64().ok_or_else(|| error(path, "is not a float")),
        Value::String(text) => match text.as_str() {
            "NaN" => Ok(f64::NAN),
            "Infinity" => Ok(f64::INFINITY),
            "-Infinity" => Ok(f64::NEG_INFINITY),
            other => Err(error(path, format!("is the string {other:?}, not a float"))),
        },
        _ => Err(error(path, "is not a float")),
    }
}

fn items<'v>(value: &'v Value, path: &str, len: usize) -> Result<&'v [Value], DecodeError> {
    let items = value
        .as_array()
        .ok_or_else(|| error(path, "is not an array"))?;
    if items.len() != len {
        return Err(error(
            path,
            format!("has {} entries, not {len}", items.len()),
        ));
    }
    Ok(items)
}

fn read_floats<const N: usize>(value: &Value, path: &str) -> Result<[f64; N], DecodeError> {
    let items = items(value, path, N)?;
    let mut out = [0.0; N];
    for (index, (slot, item)) in out.iter_mut().zip(items).enumerate() {
        *slot = read_float(item, &format!("{path}[{index}]"))?;
    }
    Ok(out)
}

fn read_header(fields: &Fields) -> Result<Header, DecodeError> {
    let header = fields.object("header")?;
    Ok(Header {
        seq: header.u64("seq")?,
        stamp_ns: header.u64("stamp_ns")?,
        source: header.u32("source")?,
        reserved: 0,
    })
}

fn parse(bytes: &[u8]) -> Result<Value, DecodeError> {
    serde_json::from_slice(bytes).map_err(|e| error("(message)", format!("is not JSON: {e}")))
}

/// Only the header of any of our JSON messages.
pub fn decode_header(bytes: &[u8]) -> Result<Header, DecodeError> {
    read_header(&Fields::of(&parse(bytes)?, "")?)
}

/// JSON → `JointState`.
pub fn decode_joint_state(bytes: &[u8]) -> Result<JointState, DecodeError> {
    let value = parse(bytes)?;
    let fields = Fields::of(&value, "")?;
    Ok(JointState {
        header: read_header(&fields)?,
        position_rad: fields.floats("position_rad")?,
        velocity_rad_s: fields.floats("velocity_rad_s")?,
        effort_nm: fields.floats("effort_nm")?,
    })
}

/// JSON → `HandSense` (boxed: 4 KB).
pub fn decode_hand_sense(bytes: &[u8]) -> Result<Box<HandSense>, DecodeError> {
    let value = parse(bytes)?;
    let fields = Fields::of(&value, "")?;
    let mut sense = Box::new(HandSense::zeroed());
    sense.header = read_header(&fields)?;
    let forces = items(fields.get("force_n")?, "force_n", 2)?;
    let tactile = items(fields.get("tactile")?, "tactile", 2)?;
    for hand in 0..2 {
        sense.force_n[hand] = read_floats(&forces[hand], &format!("force_n[{hand}]"))?;
        let path = format!("tactile[{hand}]");
        let taxels = items(&tactile[hand], &path, sense.tactile[hand].len())?;
        for (index, (slot, taxel)) in sense.tactile[hand].iter_mut().zip(taxels).enumerate() {
            *slot = taxel
                .as_u64()
                .and_then(|t| u16::try_from(t).ok())
                .ok_or_else(|| error(&format!("{path}[{index}]"), "is not a u16"))?;
        }
    }
    Ok(sense)
}

/// JSON → `JointCommand`.
pub fn decode_joint_command(bytes: &[u8]) -> Result<JointCommand, DecodeError> {
    let value = parse(bytes)?;
    let fields = Fields::of(&value, "")?;
    Ok(JointCommand {
        header: read_header(&fields)?,
        state_seq: fields.u64("state_seq")?,
        position_rad: fields.floats("position_rad")?,
        mode: fields.u32("mode")?,
        executor_state: fields.u32("executor_state")?,
    })
}

fn read_reason(fields: &Fields, key: &str) -> Result<Reason, DecodeError> {
    read_reason_at(&fields.object(key)?)
}

fn read_reason_at(reason: &Fields) -> Result<Reason, DecodeError> {
    Ok(Reason {
        code: reason.u32("code")?,
        joint: reason.u32("joint")?,
        stage: reason.u32("stage")?,
        side: reason.u32("side")?,
        value: reason.f64("value")?,
        limit: reason.f64("limit")?,
        cycle: reason.u64("cycle")?,
    })
}

/// JSON → `ExecutorStatus` (every field the recorder wrote).
pub fn decode_executor_status(bytes: &[u8]) -> Result<ExecutorStatus, DecodeError> {
    let value = parse(bytes)?;
    let f = Fields::of(&value, "")?;
    let i64_of = |key: &str| -> Result<i64, DecodeError> {
        f.get(key)?
            .as_i64()
            .ok_or_else(|| error(key, "is not an integer"))
    };
    let i32_of = |key: &str| -> Result<i32, DecodeError> {
        i32::try_from(i64_of(key)?).map_err(|_| error(key, "exceeds i32"))
    };
    let mut status = ExecutorStatus::zeroed();
    status.header = read_header(&f)?;
    status.state = f.u32("state")?;
    status.lock_step = f.u32("lock_step")?;
    status.cycle = f.u64("cycle")?;
    status.state_entered_cycle = f.u64("state_entered_cycle")?;
    status.goal_seq = f.u64("goal_seq")?;
    status.goal_candidate = f.u32("goal_candidate")?;
    status.enabled_stages = f.u32("enabled_stages")?;
    status.deadline_misses = f.u64("deadline_misses")?;
    status.last_lateness_ns = i64_of("last_lateness_ns")?;
    status.worst_lateness_ns = i64_of("worst_lateness_ns")?;
    status.mean_lateness_ns = i64_of("mean_lateness_ns")?;
    status.worst_cycle_compute_ns = i64_of("worst_cycle_compute_ns")?;
    status.rejected_robot_messages = f.u64("rejected_robot_messages")?;
    status.rejected_goals = f.u64("rejected_goals")?;
    status.rejected_operator_commands = f.u64("rejected_operator_commands")?;
    status.fault = read_reason(&f, "fault")?;
    status.last_rejection = read_reason(&f, "last_rejection")?;
    let refusals = items(
        f.get("candidate_refusals")?,
        "candidate_refusals",
        MAX_GRASPS,
    )?;
    for (index, (slot, item)) in status
        .candidate_refusals
        .iter_mut()
        .zip(refusals)
        .enumerate()
    {
        *slot = read_reason_at(&Fields::of(item, &format!("candidate_refusals[{index}]"))?)?;
    }
    status.candidates_refused = f.u32("candidates_refused")?;
    let palms = items(f.get("palm_contact_raw")?, "palm_contact_raw", 2)?;
    for (index, (slot, item)) in status.palm_contact_raw.iter_mut().zip(palms).enumerate() {
        *slot = item
            .as_u64()
            .and_then(|v| u32::try_from(v).ok())
            .ok_or_else(|| error(&format!("palm_contact_raw[{index}]"), "is not a u32"))?;
    }
    status.carried_load_n = f.f64("carried_load_n")?;
    status.palms_held_apart_m = f.f64("palms_held_apart_m")?;
    // Recordings made before the field was recorded did not measure it.
    status.palms_rose_m = if f.map.contains_key("palms_rose_m") {
        f.f64("palms_rose_m")?
    } else {
        f64::NAN
    };
    status.rt_priority = i32_of("rt_priority")?;
    status.cpu_core = i32_of("cpu_core")?;
    status.memory_locked = f.u32("memory_locked")?;
    // Recordings made before the field was recorded read as no recovery.
    status.slip_recoveries = if f.map.contains_key("slip_recoveries") {
        f.u32("slip_recoveries")?
    } else {
        0
    };
    Ok(status)
}

fn read_pose(fields: &Fields, key: &str) -> Result<Pose, DecodeError> {
    let pose = fields.object(key)?;
    Ok(Pose {
        translation_m: pose.floats("translation_m")?,
        rotation_xyzw: pose.floats("rotation_xyzw")?,
    })
}

/// JSON → `ObjectTruth`.
pub fn decode_object_truth(bytes: &[u8]) -> Result<ObjectTruth, DecodeError> {
    let value = parse(bytes)?;
    let f = Fields::of(&value, "")?;
    let mut truth = ObjectTruth::zeroed();
    truth.header = read_header(&f)?;
    truth.object_in_torso = read_pose(&f, "object_in_torso")?;
    truth.initial_object_in_torso = read_pose(&f, "initial_object_in_torso")?;
    truth.linear_velocity_mps = f.floats("linear_velocity_mps")?;
    truth.table_top_z_m = f.f64("table_top_z_m")?;
    truth.sim_time_s = f.f64("sim_time_s")?;
    truth.object_on_table = f.u32("object_on_table")?;
    truth.robot_contacts = f.u32("robot_contacts")?;
    truth.object_extent_m = f.floats("object_extent_m")?;
    truth.object_mass_kg = f.f64("object_mass_kg")?;
    truth.object_kind = f.u32("object_kind")?;
    truth.object_top_radius_m = f.f64("object_top_radius_m")?;
    truth.object_bottom_radius_m = f.f64("object_bottom_radius_m")?;
    Ok(truth)
}

/// JSON → `GraspSet` (boxed: 4 KB).
pub fn decode_grasp_set(bytes: &[u8]) -> Result<Box<GraspSet>, DecodeError> {
    let value = parse(bytes)?;
    let f = Fields::of(&value, "")?;
    let mut set = Box::new(GraspSet::zeroed());
    set.header = read_header(&f)?;
    set.cloud_seq = f.u64("cloud_seq")?;
    set.count = f.u32("count")?;
    // Recordings made before grasp sets carried a reason have none: not flagged.
    set.invalid_reason = match f.map.get("invalid_reason") {
        Some(_) => f.u32("invalid_reason")?,
        None => 0,
    };
    let candidates = items(f.get("candidates")?, "candidates", MAX_GRASPS)?;
    for (index, (slot, item)) in set.candidates.iter_mut().zip(candidates).enumerate() {
        let c = Fields::of(item, &format!("candidates[{index}]"))?;
        *slot = GraspCandidate {
            joints_rad: c.floats("joints_rad")?,
            score: c.f64("score")?,
            flags: c.u32("flags")?,
            reserved: 0,
        };
    }
    Ok(set)
}

/// JSON → `OperatorCommand`.
pub fn decode_operator_command(bytes: &[u8]) -> Result<OperatorCommand, DecodeError> {
    let value = parse(bytes)?;
    let f = Fields::of(&value, "")?;
    Ok(OperatorCommand {
        header: read_header(&f)?,
        command: f.u32("command")?,
        reserved: 0,
    })
}

/// The decoded name of a reason code, for people (`ReasonCode::None` for unknown codes).
pub fn reason_code_name(reason: &Reason) -> String {
    format!(
        "{:?}",
        ReasonCode::from_u32(reason.code).unwrap_or(ReasonCode::None)
    )
}

#[cfg(test)]
#[path = "json_tests.rs"]
mod tests;
