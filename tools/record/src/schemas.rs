//! JSON Schemas of the stack's own messages as the recorder writes them (`crate::json`), so any
//! MCAP reader can decode every channel. A non-finite float is written as the string `"NaN"`,
//! `"Infinity"` or `"-Infinity"` (JSON has no such numbers, and a fault test injects them).

use serde_json::{json, Value};

/// Schema name of `/robot/joint_command`.
pub const JOINT_COMMAND: &str = "bdg.JointCommand";
/// Schema name of `/robot/joint_state`.
pub const JOINT_STATE: &str = "bdg.JointState";
/// Schema name of `/robot/hand_sense`.
pub const HAND_SENSE: &str = "bdg.HandSense";
/// Schema name of `/executor/status`.
pub const EXECUTOR_STATUS: &str = "bdg.ExecutorStatus";
/// Schema name of `/sim/object_truth`.
pub const OBJECT_TRUTH: &str = "bdg.ObjectTruth";
/// Schema name of `/grasp/grasp_set`.
pub const GRASP_SET: &str = "bdg.GraspSet";
/// Schema name of `/executor/operator_command`.
pub const OPERATOR_COMMAND: &str = "bdg.OperatorCommand";
/// Schema name of `/sim/fault`.
pub const SIM_FAULT: &str = "bdg.SimFault";
/// Schema name of `/perception/object_cloud_status`.
pub const OBJECT_CLOUD_STATUS: &str = "bdg.ObjectCloudStatus";
/// Schema name of `/bdg/recorder`.
pub const RECORDER_STATS: &str = "bdg.RecorderStats";

fn float() -> Value {
    json!({"$ref": "#/$defs/float"})
}

fn uint() -> Value {
    json!({"type": "integer", "minimum": 0})
}

fn int() -> Value {
    json!({"type": "integer"})
}

fn string() -> Value {
    json!({"type": "string"})
}

fn array(items: Value, len: usize) -> Value {
    json!({"type": "array", "items": items, "minItems": len, "maxItems": len})
}

fn list(items: Value) -> Value {
    json!({"type": "array", "items": items})
}

fn object(description: &str, properties: Value) -> Value {
    let required: Vec<String> = properties
        .as_object()
        .map(|map| map.keys().cloned().collect())
        .unwrap_or_default();
    json!({
        "type": "object",
        "description": description,
        "properties": properties,
        "required": required,
    })
}

fn header() -> Value {
    object(
        "seq: per-publisher counter from 1; stamp_ns: CLOCK_MONOTONIC when produced; source: \
         1 simulator, 2 hardware, 3 executor, 4 perception, 5 inference, 6 launcher, 7 replay",
        json!({"seq": uint(), "stamp_ns": uint(), "source": uint()}),
    )
}

fn pose() -> Value {
    object(
        "translation m, rotation as a unit quaternion [x, y, z, w]",
        json!({"translation_m": array(float(), 3), "rotation_xyzw": array(float(), 4)}),
    )
}

fn reason() -> Value {
    object(
        "shm_schema::Reason with its text; joint/stage/side 4294967295 = none",
        json!({
            "code": uint(), "code_name": string(), "joint": uint(), "stage": uint(),
            "side": uint(), "value": float(), "limit": float(), "cycle": uint(),
            "text": string(),
        }),
    )
}

fn document(name: &str, body: Value) -> Value {
    let mut body = body;
    if let Some(map) = body.as_object_mut() {
        map.insert("title".into(), json!(name));
        map.insert(
            "$schema".into(),
            json!("https://json-schema.org/draft/2020-12/schema"),
        );
        map.insert(
            "$defs".into(),
            json!({"float": {
                "description": "a float; non-finite values as the strings NaN, Infinity, -Infinity",
                "anyOf": [{"type": "number"}, {"enum": ["NaN", "Infinity", "-Infinity"]}],
            }}),
        );
    }
    body
}

fn schema_value(name: &str) -> Option<Value> {
    let q26 = || array(float(), 26);
    let body = match name {
        JOINT_COMMAND => object(
            "position targets of the 26 joints from the executor",
            json!({
                "header": header(), "state_seq": uint(), "position_rad": q26(),
                "mode": uint(), "mode_name": string(), "executor_state": uint(),
                "executor_state_name": string(),
            }),
        ),
        JOINT_STATE => object(
            "measured joints in the 26-vector layout",
            json!({
                "header": header(), "name": array(string(), 26), "position_rad": q26(),
                "velocity_rad_s": q26(), "effort_nm": q26(),
            }),
        ),
        HAND_SENSE => object(
            "actuator forces [hand][actuator] (N, hardware order) and raw taxels [hand][1062] \
             in the RH56DFTP pad layout (shm_schema::PADS)",
            json!({
                "header": header(),
                "force_n": array(array(float(), 6), 2),
                "tactile": array(array(uint(), 1062), 2),
            }),
        ),
        EXECUTOR_STATUS => object(
            "shm_schema::ExecutorStatus, state and reasons decoded",
            json!({
                "header": header(), "state": uint(), "state_name": string(),
                "lock_step": uint(), "cycle": uint(), "state_entered_cycle": uint(),
                "goal_seq": uint(), "goal_candidate": uint(), "enabled_stages": uint(),
                "deadline_misses": uint(), "last_lateness_ns": int(),
                "worst_lateness_ns": int(), "mean_lateness_ns": int(),
                "worst_cycle_compute_ns": int(), "rejected_robot_messages": uint(),
                "rejected_goals": uint(), "rejected_operator_commands": uint(),
                "fault": reason(), "last_rejection": reason(),
                "candidate_refusals": array(reason(), 16), "candidates_refused": uint(),
                "palm_contact_raw": array(uint(), 2), "carried_load_n": float(),
                "palms_held_apart_m": float(), "palms_rose_m": float(),
                "rt_priority": int(), "cpu_core": int(), "memory_locked": uint(),
                "slip_recoveries": uint(),
            }),
        ),
        OBJECT_TRUTH => object(
            "simulator ground truth (evaluation only); lift_m = z now - z at the start",
            json!({
                "header": header(), "object_in_torso": pose(),
                "initial_object_in_torso": pose(), "linear_velocity_mps": array(float(), 3),
                "table_top_z_m": float(), "sim_time_s": float(), "object_on_table": uint(),
                "robot_contacts": uint(), "object_extent_m": array(float(), 3),
                "object_mass_kg": float(), "object_kind": uint(),
                "object_top_radius_m": float(), "object_bottom_radius_m": float(),
                "lift_m": float(),
            }),
        ),
        GRASP_SET => object(
            "candidate grasps; all 16 slots, the first `count` filled; invalid_reason != 0: the \
             producer flagged the whole set (shm_schema::GraspSetReason)",
            json!({
                "header": header(), "cloud_seq": uint(), "count": uint(),
                "invalid_reason": uint(), "invalid_reason_name": string(),
                "candidates": array(object(
                    "26 goal joints, score, flags (1 valid, 2 clipped)",
                    json!({"joints_rad": q26(), "score": float(), "flags": uint()}),
                ), 16),
            }),
        ),
        OPERATOR_COMMAND => object(
            "1 Rearm, 2 Abort",
            json!({"header": header(), "command": uint(), "command_name": string()}),
        ),
        SIM_FAULT => object(
            "a fault for the simulator to inject (shm_schema::SimFaultKind)",
            json!({
                "header": header(), "kind": uint(), "kind_name": string(), "target": uint(),
                "index": uint(), "value": float(), "duration_periods": uint(),
            }),
        ),
        OBJECT_CLOUD_STATUS => object(
            "what perception said about one cloud (its points are on /perception/object_cloud)",
            json!({
                "header": header(), "frame_seq": uint(), "status": uint(),
                "status_name": string(), "count": uint(), "mask_pixels": uint(),
            }),
        ),
        RECORDER_STATS => object(
            "the recorder's counts per channel: received, lost (seq gaps: not taken in time, or \
             never published), restarts (seq went back: a new publisher), dropped (writer \
             behind)",
            json!({
                "stamp_ns": uint(), "elapsed_s": float(), "clean_close": {"type": "boolean"},
                "queued_bytes": uint(), "written_messages": uint(),
                "channels": list(object(
                    "one service",
                    json!({
                        "topic": string(), "received": uint(), "lost": uint(),
                        "restarts": uint(), "dropped": uint(), "first_seq": uint(),
                        "last_seq": uint(),
                    }),
                )),
            }),
        ),
        _ => return None,
    };
    Some(document(name, body))
}

/// The JSON Schema text of schema `name` (None: not one of ours).
pub fn json_schema(name: &str) -> Option<String> {
    schema_value(name).map(|value| value.to_string())
}

/// The parsed schema (tests walk it).
pub fn json_schema_value(name: &str) -> Option<Value> {
    schema_value(name)
}
