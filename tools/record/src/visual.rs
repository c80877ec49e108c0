//! The stack's data as Foxglove's well-known messages, so Foxglove's Image and 3D panels show
//! the camera, the cloud, the robot and the object without any extension: RawImage (`rgb8`,
//! `16UC1` depth in mm), CameraCalibration, PointCloud, FrameTransforms (every link from FK of
//! the measured joints, the object from the ground truth, the camera from its frame) and a
//! SceneUpdate drawing the URDF's collision boxes on the link frames, the table and the object.

use std::collections::HashMap;

use foxglove::messages::{
    packed_element_field::NumericType, CameraCalibration, Color, CubePrimitive, CylinderPrimitive,
    FrameTransform, FrameTransforms, PackedElementField, PointCloud, Pose as FoxPose, Quaternion,
    RawImage, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3 as FoxVector3,
};
use nalgebra::{Isometry3, UnitQuaternion};
use shm_schema::{JointState, ObjectCloud, ObjectTruth, Pose, RgbdFrame};

use bdg_model::{RobotModel, ROOT_LINK};

/// The camera's optical frame (z forward, x right, y down).
pub const CAMERA_FRAME: &str = "head_camera_optical";
/// The object's frame (centre of its bounding box).
pub const OBJECT_FRAME: &str = "object";

/// A CLOCK_MONOTONIC stamp as a Foxglove timestamp.
pub fn timestamp(stamp_ns: u64) -> Timestamp {
    let sec = u32::try_from(stamp_ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (stamp_ns % 1_000_000_000) as u32)
}

fn frame_size(frame: &RgbdFrame) -> (usize, usize) {
    let width = (frame.width as usize).min(shm_schema::IMAGE_WIDTH);
    let height = (frame.height as usize).min(shm_schema::IMAGE_HEIGHT);
    (width, height)
}

/// The colour image of a frame.
pub fn rgb_image(frame: &RgbdFrame) -> RawImage {
    let (width, height) = frame_size(frame);
    RawImage {
        timestamp: Some(timestamp(frame.header.stamp_ns)),
        frame_id: CAMERA_FRAME.to_string(),
        width: width as u32,
        height: height as u32,
        encoding: "rgb8".to_string(),
        step: (width * 3) as u32,
        data: frame.rgb[..width * height * 3].to_vec().into(),
    }
}

/// The depth image of a frame: `16UC1`, millimetres, little-endian (0 = no reading).
pub fn depth_image(frame: &RgbdFrame) -> RawImage {
    let (width, height) = frame_size(frame);
    let mut data = Vec::with_capacity(width * height * 2);
    for depth in &frame.depth_mm[..width * height] {
        data.extend_from_slice(&depth.to_le_bytes());
    }
    RawImage {
        timestamp: Some(timestamp(frame.header.stamp_ns)),
        frame_id: CAMERA_FRAME.to_string(),
        width: width as u32,
        height: height as u32,
        encoding: "16UC1".to_string(),
        step: (width * 2) as u32,
        data: data.into(),
    }
}

/// The intrinsics of a frame (pinhole, no distortion).
pub fn calibration(frame: &RgbdFrame) -> CameraCalibration {
    let (width, height) = frame_size(frame);
    let k = &frame.intrinsics;
    CameraCalibration {
        timestamp: Some(timestamp(frame.header.stamp_ns)),
        frame_id: CAMERA_FRAME.to_string(),
        width: width as u32,
        height: height as u32,
        distortion_model: "plumb_bob".to_string(),
        d: vec![0.0; 5],
        k: vec![k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: vec![
            k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
    }
}

/// The object cloud's points (`x`, `y`, `z` float32) in the torso frame.
pub fn point_cloud(cloud: &ObjectCloud) -> PointCloud {
    let count = (cloud.count as usize).min(cloud.points_in_torso.len());
    let mut data = Vec::with_capacity(count * 12);
    for point in &cloud.points_in_torso[..count] {
        for coordinate in point {
            data.extend_from_slice(&coordinate.to_le_bytes());
        }
    }
    let field = |name: &str, offset: u32| PackedElementField {
        name: name.to_string(),
        offset,
        r#type: NumericType::Float32 as i32,
    };
    PointCloud {
        timestamp: Some(timestamp(cloud.header.stamp_ns)),
        frame_id: ROOT_LINK.to_string(),
        pose: Some(identity_pose()),
        point_stride: 12,
        fields: vec![field("x", 0), field("y", 4), field("z", 8)],
        data: data.into(),
    }
}

fn identity_pose() -> FoxPose {
    FoxPose {
        position: Some(FoxVector3 {
            x: 0.0,
            y: 0.0,
            z: 0.0,
        }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    }
}

fn transform(stamp_ns: u64, child: &str, translation: [f64; 3], xyzw: [f64; 4]) -> FrameTransform {
    FrameTransform {
        timestamp: Some(timestamp(stamp_ns)),
        parent_frame_id: ROOT_LINK.to_string(),
        child_frame_id: child.to_string(),
        translation: Some(FoxVector3 {
            x: translation[0],
            y: translation[1],
            z: translation[2],
        }),
        rotation: Some(Quaternion {
            x: xyzw[0],
            y: xyzw[1],
            z: xyzw[2],
            w: xyzw[3],
        }),
    }
}

fn isometry_parts(pose: &Isometry3<f64>) -> ([f64; 3], [f64; 4]) {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    ([t.x, t.y, t.z], [q.i, q.j, q.k, q.w])
}

fn pose_transform(stamp_ns: u64, child: &str, pose: &Pose) -> FrameTransform {
    transform(stamp_ns, child, pose.translation_m, pose.rotation_xyzw)
}

/// Every link of `model` in `torso_link`, from FK of the measured joints (fingers included),
/// sorted by name. None when a measured joint is not finite (nothing meaningful to draw).
pub fn link_transforms(model: &RobotModel, state: &JointState) -> Option<FrameTransforms> {
    if state.position_rad.iter().any(|q| !q.is_finite()) {
        return None;
    }
    let poses = model.all_link_poses(&RobotModel::joint_map_26(&state.position_rad));
    let mut names: Vec<&String> = poses.keys().filter(|name| *name != ROOT_LINK).collect();
    names.sort();
    let transforms = names
        .into_iter()
        .map(|name| {
            let (translation, xyzw) = isometry_parts(&poses[name]);
            transform(state.header.stamp_ns, name, translation, xyzw)
        })
        .collect();
    Some(FrameTransforms { transforms })
}

/// The object frame from the ground truth.
pub fn object_transform(truth: &ObjectTruth) -> FrameTransforms {
    FrameTransforms {
        transforms: vec![pose_transform(
            truth.header.stamp_ns,
            OBJECT_FRAME,
            &truth.object_in_torso,
        )],
    }
}

/// The camera's optical frame from a frame's pose.
pub fn camera_transform(frame: &RgbdFrame) -> FrameTransforms {
    FrameTransforms {
        transforms: vec![pose_transform(
            frame.header.stamp_ns,
            CAMERA_FRAME,
            &frame.camera_in_torso,
        )],
    }
}

const ROBOT_GREY: Color = Color {
    r: 0.62,
    g: 0.66,
    b: 0.72,
    a: 0.9,
};
const OBJECT_ORANGE: Color = Color {
    r: 0.95,
    g: 0.55,
    b: 0.15,
    a: 0.85,
};
const TABLE_BROWN: Color = Color {
    r: 0.55,
    g: 0.42,
    b: 0.3,
    a: 0.8,
};

fn fox_pose(translation: [f64; 3], xyzw: [f64; 4]) -> FoxPose {
    FoxPose {
        position: Some(FoxVector3 {
            x: translation[0],
            y: translation[1],
            z: translation[2],
        }),
        orientation: Some(Quaternion {
            x: xyzw[0],
            y: xyzw[1],
            z: xyzw[2],
            w: xyzw[3],
        }),
    }
}

fn size(x: f64, y: f64, z: f64) -> Option<FoxVector3> {
    Some(FoxVector3 { x, y, z })
}

fn entity(stamp_ns: u64, frame: &str, id: &str) -> SceneEntity {
    SceneEntity {
        timestamp: Some(timestamp(stamp_ns)),
        frame_id: frame.to_string(),
        id: id.to_string(),
        frame_locked: true,
        ..SceneEntity::default()
    }
}

/// The static part of the scene: one entity per link holding its URDF boxes, cylinders and
/// spheres (meshes are skipped), in the link's own frame, and the table of the scene.
pub fn robot_and_table(model: &RobotModel, table: Option<&bdg_sim::TableSpec>) -> Vec<SceneEntity> {
    let mut entities = Vec::new();
    for link in &model.urdf().links {
        let mut link_entity = entity(0, &link.name, &format!("link/{}", link.name));
        for collision in &link.collision {
            let xyz = collision.origin.xyz.0;
            let rpy = collision.origin.rpy.0;
            let q = UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]);
            let pose = Some(fox_pose(xyz, [q.i, q.j, q.k, q.w]));
            match &collision.geometry {
                urdf_rs::Geometry::Box { size: s } => link_entity.cubes.push(CubePrimitive {
                    pose,
                    size: size(s.0[0], s.0[1], s.0[2]),
                    color: Some(ROBOT_GREY),
                }),
                urdf_rs::Geometry::Cylinder { radius, length } => {
                    link_entity.cylinders.push(CylinderPrimitive {
                        pose,
                        size: size(2.0 * radius, 2.0 * radius, *length),
                        bottom_scale: 1.0,
                        top_scale: 1.0,
                        color: Some(ROBOT_GREY),
                    })
                }
                urdf_rs::Geometry::Sphere { radius } => link_entity.spheres.push(SpherePrimitive {
                    pose,
                    size: size(2.0 * radius, 2.0 * radius, 2.0 * radius),
                    color: Some(ROBOT_GREY),
                }),
                _ => {}
            }
        }
        if !(link_entity.cubes.is_empty()
            && link_entity.cylinders.is_empty()
            && link_entity.spheres.is_empty())
        {
            entities.push(link_entity);
        }
    }
    if let Some(table) = table {
        let mut table_entity = entity(0, ROOT_LINK, "table");
        let [x, y] = table.center_xy_m;
        table_entity.cubes.push(CubePrimitive {
            pose: Some(fox_pose(
                [x, y, table.top_z_m - 0.5 * table.size_m[2]],
                [0.0, 0.0, 0.0, 1.0],
            )),
            size: size(table.size_m[0], table.size_m[1], table.size_m[2]),
            color: Some(TABLE_BROWN),
        });
        entities.push(table_entity);
    }
    entities
}

/// The object's shape in its own frame, from the ground truth's kind and dimensions.
pub fn object_entity(truth: &ObjectTruth) -> SceneEntity {
    let mut object = entity(truth.header.stamp_ns, OBJECT_FRAME, "object");
    let [ex, ey, ez] = truth.object_extent_m;
    let pose = Some(fox_pose([0.0; 3], [0.0, 0.0, 0.0, 1.0]));
    let color = Some(OBJECT_ORANGE);
    match truth.object_kind {
        2 => object.spheres.push(SpherePrimitive {
            pose,
            size: size(ex, ey, ez),
            color,
        }),
        3..=5 => {
            let top = truth.object_top_radius_m;
            let bottom = truth.object_bottom_radius_m;
            let widest = top.max(bottom).max(1e-6);
            object.cylinders.push(CylinderPrimitive {
                pose,
                size: size(ex, ey, ez),
                bottom_scale: bottom / widest,
                top_scale: top / widest,
                color,
            })
        }
        _ => object.cubes.push(CubePrimitive {
            pose,
            size: size(ex, ey, ez),
            color,
        }),
    }
    object
}

/// A scene update with `entities`, stamped `stamp_ns`.
pub fn scene_update(stamp_ns: u64, entities: &[SceneEntity]) -> SceneUpdate {
    SceneUpdate {
        deletions: Vec::new(),
        entities: entities
            .iter()
            .map(|e| SceneEntity {
                timestamp: Some(timestamp(stamp_ns)),
                ..e.clone()
            })
            .collect(),
    }
}

/// Link poses keyed by name, for tools that need positions (`bdg show`'s palm distance).
pub fn link_poses(
    model: &RobotModel,
    q: &[f64; shm_schema::DOF],
) -> HashMap<String, Isometry3<f64>> {
    model.all_link_poses(&RobotModel::joint_map_26(q))
}

/// An `rgb8` RawImage read back: width, height, rows without padding.
pub fn decode_rgb(data: &[u8]) -> Result<(usize, usize, Vec<u8>), String> {
    let image = <RawImage as prost::Message>::decode(data).map_err(|e| e.to_string())?;
    if image.encoding != "rgb8" {
        return Err(format!("encoding {} is not rgb8", image.encoding));
    }
    let (width, height, step) = (
        image.width as usize,
        image.height as usize,
        image.step as usize,
    );
    if step < width * 3 || image.data.len() < step * height {
        return Err(format!(
            "{} bytes do not hold {width}×{height} rgb8 rows of {step} bytes",
            image.data.len()
        ));
    }
    let mut rows = Vec::with_capacity(width * height * 3);
    for row in image.data.chunks(step).take(height) {
        rows.extend_from_slice(&row[..width * 3]);
    }
    Ok((width, height, rows))
}
