//! Every channel of a recording, named once: its topic, schema, message encoding and rate. The
//! recorder registers exactly these, the reader and `bdg show` look them up here, and the
//! README's channel table is this list.

use foxglove::messages::{CameraCalibration, FrameTransforms, PointCloud, RawImage, SceneUpdate};
use foxglove::Encode;

use crate::schemas;

/// How a channel's messages are encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// JSON text described by a JSON Schema (the stack's own messages).
    Json,
    /// Protobuf with its file descriptor set as the schema (Foxglove's well-known schemas).
    Protobuf,
}

impl Encoding {
    /// MCAP message encoding.
    pub fn message_encoding(self) -> &'static str {
        match self {
            Encoding::Json => "json",
            Encoding::Protobuf => "protobuf",
        }
    }

    /// MCAP schema encoding.
    pub fn schema_encoding(self) -> &'static str {
        match self {
            Encoding::Json => "jsonschema",
            Encoding::Protobuf => "protobuf",
        }
    }
}

/// One channel of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelSpec {
    /// MCAP topic.
    pub topic: &'static str,
    /// Schema name.
    pub schema: &'static str,
    /// Encoding of schema and messages.
    pub encoding: Encoding,
    /// When messages come, for people.
    pub rate: &'static str,
    /// Where the messages come from, for people.
    pub from: &'static str,
}

/// `JointCommand`, executor → robot.
pub const JOINT_COMMAND: &str = "/robot/joint_command";
/// `JointState`, robot → executor.
pub const JOINT_STATE: &str = "/robot/joint_state";
/// `HandSense`, robot → executor.
pub const HAND_SENSE: &str = "/robot/hand_sense";
/// `ExecutorStatus`, decoded.
pub const EXECUTOR_STATUS: &str = "/executor/status";
/// `OperatorCommand`.
pub const OPERATOR_COMMAND: &str = "/executor/operator_command";
/// `GraspSet`.
pub const GRASP_SET: &str = "/grasp/grasp_set";
/// `ObjectTruth` (simulator only).
pub const OBJECT_TRUTH: &str = "/sim/object_truth";
/// `SimFault` (tests, drills).
pub const SIM_FAULT: &str = "/sim/fault";
/// The RGB half of each `RgbdFrame`.
pub const CAMERA_RGB: &str = "/camera/rgb";
/// The depth half of each `RgbdFrame`, millimetres.
pub const CAMERA_DEPTH: &str = "/camera/depth";
/// The intrinsics of each frame.
pub const CAMERA_CALIBRATION: &str = "/camera/calibration";
/// The object cloud's points.
pub const OBJECT_CLOUD: &str = "/perception/object_cloud";
/// What perception said about each cloud (status, counts, frame).
pub const OBJECT_CLOUD_STATUS: &str = "/perception/object_cloud_status";
/// Link, object and camera frames in `torso_link`.
pub const TF: &str = "/tf";
/// The robot's link boxes, the table and the object, for the 3D panel.
pub const SCENE: &str = "/scene";
/// The recorder's own counts (received, lost, queued), once a second.
pub const RECORDER: &str = "/bdg/recorder";

/// Every channel, in the order of the README's table.
pub const CHANNELS: [ChannelSpec; 16] = [
    json(JOINT_COMMAND, schemas::JOINT_COMMAND, "50 Hz", "bdg-rt"),
    json(
        JOINT_STATE,
        schemas::JOINT_STATE,
        "50 Hz",
        "robot (bdg-sim)",
    ),
    json(HAND_SENSE, schemas::HAND_SENSE, "50 Hz", "robot (bdg-sim)"),
    json(EXECUTOR_STATUS, schemas::EXECUTOR_STATUS, "50 Hz", "bdg-rt"),
    json(OBJECT_TRUTH, schemas::OBJECT_TRUTH, "50 Hz", "bdg-sim"),
    json(
        GRASP_SET,
        schemas::GRASP_SET,
        "per goal",
        "launcher / inference",
    ),
    json(
        OPERATOR_COMMAND,
        schemas::OPERATOR_COMMAND,
        "per command",
        "operator / launcher",
    ),
    json(SIM_FAULT, schemas::SIM_FAULT, "per fault", "tests / drills"),
    proto(
        CAMERA_RGB,
        "foxglove.RawImage",
        "per frame (15 Hz)",
        "camera (bdg-sim)",
    ),
    proto(
        CAMERA_DEPTH,
        "foxglove.RawImage",
        "per frame (15 Hz)",
        "camera (bdg-sim)",
    ),
    proto(
        CAMERA_CALIBRATION,
        "foxglove.CameraCalibration",
        "per frame",
        "camera (bdg-sim)",
    ),
    proto(
        OBJECT_CLOUD,
        "foxglove.PointCloud",
        "per cloud",
        "bdg-perception",
    ),
    json(
        OBJECT_CLOUD_STATUS,
        schemas::OBJECT_CLOUD_STATUS,
        "per cloud",
        "bdg-perception",
    ),
    proto(
        TF,
        "foxglove.FrameTransforms",
        "50 Hz + per frame",
        "recorder: FK of JointState, ObjectTruth, frame pose",
    ),
    proto(
        SCENE,
        "foxglove.SceneUpdate",
        "1 Hz",
        "recorder: URDF boxes, scene table, object shape",
    ),
    json(RECORDER, schemas::RECORDER_STATS, "1 Hz", "bdg-record"),
];

const fn json(
    topic: &'static str,
    schema: &'static str,
    rate: &'static str,
    from: &'static str,
) -> ChannelSpec {
    ChannelSpec {
        topic,
        schema,
        encoding: Encoding::Json,
        rate,
        from,
    }
}

const fn proto(
    topic: &'static str,
    schema: &'static str,
    rate: &'static str,
    from: &'static str,
) -> ChannelSpec {
    ChannelSpec {
        topic,
        schema,
        encoding: Encoding::Protobuf,
        rate,
        from,
    }
}

/// The channel spec of `topic`.
pub fn spec(topic: &str) -> Option<&'static ChannelSpec> {
    CHANNELS.iter().find(|spec| spec.topic == topic)
}

/// The schema bytes of a channel: the JSON Schema text, or the protobuf descriptor set.
pub fn schema_data(spec: &ChannelSpec) -> Vec<u8> {
    match spec.encoding {
        Encoding::Json => schemas::json_schema(spec.schema)
            .map(|text| text.into_bytes())
            .unwrap_or_default(),
        Encoding::Protobuf => {
            let schema = match spec.schema {
                "foxglove.RawImage" => RawImage::get_schema(),
                "foxglove.CameraCalibration" => CameraCalibration::get_schema(),
                "foxglove.PointCloud" => PointCloud::get_schema(),
                "foxglove.FrameTransforms" => FrameTransforms::get_schema(),
                "foxglove.SceneUpdate" => SceneUpdate::get_schema(),
                _ => None,
            };
            schema
                .map(|schema| schema.data.into_owned())
                .unwrap_or_default()
        }
    }
}

/// The README's channel table (Markdown).
pub fn markdown_table() -> String {
    let mut text =
        String::from("| topic | schema | encoding | rate | from |\n|---|---|---|---|---|\n");
    for spec in &CHANNELS {
        text.push_str(&format!(
            "| `{}` | `{}` | {} | {} | {} |\n",
            spec.topic,
            spec.schema,
            spec.encoding.message_encoding(),
            spec.rate,
            spec.from
        ));
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_channel_has_a_schema_and_a_unique_topic() {
        for (index, spec) in CHANNELS.iter().enumerate() {
            assert!(
                !schema_data(spec).is_empty(),
                "{} has no schema data",
                spec.topic
            );
            assert!(
                CHANNELS[..index]
                    .iter()
                    .all(|other| other.topic != spec.topic),
                "{} twice",
                spec.topic
            );
        }
        // Foxglove's own names, as its panels look them up.
        assert_eq!(
            RawImage::get_schema().map(|s| s.name),
            Some("foxglove.RawImage".to_string())
        );
        assert_eq!(RawImage::get_message_encoding(), "protobuf");
    }
}
