use super::*;
use crate::schemas;
use shm_schema::{source, SimFaultKind, DOF};

/// Every key the encoder wrote is in the schema and every schema property was written, at
/// every depth (arrays by their items): the schema cannot drift from the encoder unnoticed.
fn assert_matches_schema(value: &Value, schema: &Value, root: &Value, path: &str) {
    let schema = match schema.get("$ref").and_then(Value::as_str) {
        Some(reference) => {
            let name = reference.trim_start_matches("#/$defs/");
            &root["$defs"][name]
        }
        None => schema,
    };
    if let Some(options) = schema.get("anyOf").and_then(Value::as_array) {
        let fits = options.iter().any(|option| match option.get("type") {
            Some(kind) if kind == "number" => value.is_number(),
            _ => option["enum"]
                .as_array()
                .is_some_and(|names| names.contains(value)),
        });
        assert!(fits, "{path}: {value} is not a float");
        return;
    }
    match schema["type"].as_str() {
        Some("object") => {
            let map = value
                .as_object()
                .unwrap_or_else(|| panic!("{path}: not an object"));
            let properties = schema["properties"]
                .as_object()
                .unwrap_or_else(|| panic!("{path}: schema without properties"));
            for key in map.keys() {
                assert!(
                    properties.contains_key(key),
                    "{path}.{key} is not in the schema"
                );
            }
            for (key, property) in properties {
                let field = map
                    .get(key)
                    .unwrap_or_else(|| panic!("{path}.{key} is in the schema but not written"));
                assert_matches_schema(field, property, root, &format!("{path}.{key}"));
            }
        }
        Some("array") => {
            let items = value
                .as_array()
                .unwrap_or_else(|| panic!("{path}: not an array"));
            if let Some(len) = schema.get("minItems").and_then(Value::as_u64) {
                assert_eq!(items.len() as u64, len, "{path}: length");
            }
            for (index, item) in items.iter().enumerate() {
                assert_matches_schema(item, &schema["items"], root, &format!("{path}[{index}]"));
            }
        }
        Some("integer") => assert!(value.is_i64() || value.is_u64(), "{path}: {value}"),
        Some("string") => assert!(value.is_string(), "{path}: {value}"),
        Some("boolean") => assert!(value.is_boolean(), "{path}: {value}"),
        other => panic!("{path}: schema type {other:?} not handled"),
    }
}

fn check(name: &str, value: &Value) {
    let schema = schemas::json_schema_value(name).expect("our schema");
    assert_matches_schema(value, &schema, &schema, name);
}

/// Awkward floats: a subnormal, the largest, a negative zero, a value with 17 digits.
const AWKWARD: [f64; 5] = [
    5e-324,
    f64::MAX,
    -0.0,
    0.1 + 0.2,
    -1.234_567_890_123_456_7e-7,
];

fn joint_state() -> JointState {
    let mut state = JointState::zeroed();
    state.header = Header::now(42, source::SIMULATOR);
    for i in 0..DOF {
        state.position_rad[i] = (i as f64 * 0.37).sin() / 3.0;
        state.velocity_rad_s[i] = AWKWARD[i % AWKWARD.len()];
        state.effort_nm[i] = -(i as f64) / 7.0;
    }
    state.effort_nm[3] = f64::NAN;
    state.velocity_rad_s[5] = f64::INFINITY;
    state.position_rad[25] = f64::NEG_INFINITY;
    state
}

fn bits<const N: usize>(values: &[f64; N]) -> [u64; N] {
    values.map(f64::to_bits)
}

#[test]
fn a_joint_state_comes_back_bit_for_bit_nan_and_infinity_included() {
    let state = joint_state();
    let value = super::joint_state(&state);
    check(schemas::JOINT_STATE, &value);
    let back = decode_joint_state(value.to_string().as_bytes()).expect("decodes");
    assert_eq!(back.header, state.header);
    assert_eq!(bits(&back.position_rad), bits(&state.position_rad));
    assert_eq!(bits(&back.velocity_rad_s), bits(&state.velocity_rad_s));
    // NaN's payload is not kept, only that it is NaN.
    assert!(back.effort_nm[3].is_nan());
    assert_eq!(back.effort_nm[4].to_bits(), state.effort_nm[4].to_bits());
    assert_eq!(value["name"][3], "left_elbow_joint");
}

#[test]
fn a_joint_command_and_a_status_come_back_exactly() {
    let mut command = JointCommand::zeroed();
    command.header = Header::now(7, source::EXECUTOR);
    command.state_seq = 6;
    command.position_rad = joint_state().position_rad;
    command.position_rad[25] = 1.0 / 3.0;
    command.mode = CommandMode::Hold as u32;
    command.executor_state = ExecutorState::Squeeze as u32;
    let value = super::joint_command(&command);
    check(schemas::JOINT_COMMAND, &value);
    assert_eq!(value["executor_state_name"], "Squeeze");
    let back = decode_joint_command(value.to_string().as_bytes()).expect("decodes");
    assert_eq!(
        bits(&back.position_rad)[..25],
        bits(&command.position_rad)[..25]
    );
    assert_eq!(back.position_rad[25].to_bits(), (1.0f64 / 3.0).to_bits());
    assert_eq!((back.mode, back.executor_state, back.state_seq), (2, 4, 6));

    let mut status = ExecutorStatus::zeroed();
    status.header = Header::now(9, source::EXECUTOR);
    status.state = ExecutorState::Fault as u32;
    status.cycle = 9;
    status.last_lateness_ns = -12;
    status.fault = Reason::new(ReasonCode::StaleRobotState, Reason::NO_JOINT, 2.0, 2.0, 9);
    status.candidate_refusals[3] = Reason::new(ReasonCode::AboveLimit, 3, 3.4, 3.18, 8);
    status.carried_load_n = 0.1;
    status.palms_held_apart_m = 0.21;
    status.palms_rose_m = 0.093;
    status.cpu_core = -1;
    status.slip_recoveries = 3;
    let value = super::executor_status(&status);
    check(schemas::EXECUTOR_STATUS, &value);
    assert_eq!(value["slip_recoveries"], 3);
    assert_eq!(value["state_name"], "Fault");
    assert!(
        value["fault"]["text"]
            .as_str()
            .is_some_and(|t| t.starts_with("robot state stale")),
        "{}",
        value["fault"]
    );
    let back = decode_executor_status(value.to_string().as_bytes()).expect("decodes");
    assert_eq!(back, status);
    // A recording from before the fields were recorded: no recovery, the palms' rise not
    // measured, everything else as written.
    let mut older = value.clone();
    let fields = older.as_object_mut().expect("an object");
    fields.remove("slip_recoveries");
    fields.remove("palms_rose_m");
    let back = decode_executor_status(older.to_string().as_bytes()).expect("decodes");
    assert_eq!(back.slip_recoveries, 0);
    assert!(back.palms_rose_m.is_nan());
    assert_eq!(back.cycle, status.cycle);
}

#[test]
fn sense_truth_goals_operator_and_faults_round_trip() {
    let mut sense = HandSense::zeroed();
    sense.header = Header::now(3, source::SIMULATOR);
    sense.force_n[1][4] = 2.95;
    sense.tactile[0][1061] = 4095;
    sense.tactile[1][0] = 17;
    let value = super::hand_sense(&sense);
    check(schemas::HAND_SENSE, &value);
    assert_eq!(
        *decode_hand_sense(value.to_string().as_bytes()).expect("decodes"),
        sense
    );

    let mut truth = ObjectTruth::zeroed();
    truth.header = Header::now(3, source::SIMULATOR);
    truth.object_in_torso.translation_m = [0.45, 0.0, 0.183];
    truth.initial_object_in_torso.translation_m = [0.45, 0.0, 0.1];
    truth.object_in_torso.rotation_xyzw = [0.0, 0.0, 0.0, 1.0];
    truth.sim_time_s = 12.34;
    truth.object_kind = 1;
    let value = super::object_truth(&truth);
    check(schemas::OBJECT_TRUTH, &value);
    assert!((value["lift_m"].as_f64().expect("lift") - 0.083).abs() < 1e-12);
    assert_eq!(
        decode_object_truth(value.to_string().as_bytes()).expect("decodes"),
        truth
    );

    let set = GraspSet::one_candidate(
        &joint_state()
            .position_rad
            .map(|v| if v.is_finite() { v } else { 0.0 }),
        Header::now(1, source::LAUNCHER),
    );
    let value = super::grasp_set(&set);
    check(schemas::GRASP_SET, &value);
    assert_eq!(
        *decode_grasp_set(value.to_string().as_bytes()).expect("decodes"),
        set
    );
    let mut flagged = set;
    flagged.count = 0;
    flagged.invalid_reason = shm_schema::GraspSetReason::CloudTooSmall as u32;
    let value = super::grasp_set(&flagged);
    check(schemas::GRASP_SET, &value);
    assert_eq!(value["invalid_reason_name"], "CloudTooSmall");
    assert_eq!(
        *decode_grasp_set(value.to_string().as_bytes()).expect("decodes"),
        flagged
    );
    // A recording from before the field existed reads as not flagged.
    let mut old = super::grasp_set(&set);
    old.as_object_mut()
        .expect("object")
        .remove("invalid_reason");
    assert_eq!(
        decode_grasp_set(old.to_string().as_bytes())
            .expect("decodes")
            .invalid_reason,
        0
    );

    let command = OperatorCommand {
        header: Header::now(2, source::LAUNCHER),
        command: OperatorCommandKind::Rearm as u32,
        reserved: 0,
    };
    let value = super::operator_command(&command);
    check(schemas::OPERATOR_COMMAND, &value);
    assert_eq!(
        decode_operator_command(value.to_string().as_bytes()).expect("decodes"),
        command
    );

    let fault =
        SimFault::new(SimFaultKind::ForceSpike, 0, 3, 30.0, 5).with_seq(1, source::LAUNCHER);
    let value = super::sim_fault(&fault);
    check(schemas::SIM_FAULT, &value);
    assert_eq!(value["kind_name"], "ForceSpike");

    let mut cloud = Box::new(ObjectCloud::zeroed());
    cloud.count = 2048;
    check(
        schemas::OBJECT_CLOUD_STATUS,
        &super::object_cloud_status(&cloud),
    );
}

#[test]
fn malformed_json_names_the_field() {
    let mut value = super::joint_state(&joint_state());
    value["position_rad"][4] = Value::from("fast");
    let error = decode_joint_state(value.to_string().as_bytes()).expect_err("a string");
    assert_eq!(error.field, "position_rad[4]");
    value["position_rad"] = json!([1.0, 2.0]);
    let error = decode_joint_state(value.to_string().as_bytes()).expect_err("too short");
    assert!(error.what.contains("2 entries, not 26"), "{error}");
    let error = decode_joint_state(b"{\"header\": 3}").expect_err("header");
    assert_eq!(error.to_string(), "field header: is not an object");
    assert!(decode_joint_state(b"\x89PNG").is_err());
}
