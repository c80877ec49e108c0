//! What the camera needs of the world, split in two: a [`CameraScene`], fixed when the world is
//! built (every collider the camera can see, with its shape and what it is), and a
//! [`CameraSnapshot`] per physics instant (where those colliders and the camera are then, and
//! which instant it is). A renderer on another thread draws a snapshot while the physics goes on:
//! the shapes are shared, never copied, and a snapshot is a few dozen poses.

use std::sync::Arc;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rapier3d::math::Pose;
use rapier3d::parry::shape::SharedShape;
use rapier3d::prelude::{ColliderHandle, PhysicsWorld};

use super::{optical_in_link, CameraConfig};
use crate::robot::ColliderRole;

/// What a pixel's first hit is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub(crate) enum Kind {
    Nothing = 0,
    Table = 1,
    Object = 2,
    Robot = 3,
}

/// One collider the camera can see.
#[derive(Clone)]
pub(crate) struct SceneCollider {
    pub(crate) handle: ColliderHandle,
    pub(crate) shape: SharedShape,
    pub(crate) kind: Kind,
}

/// Every collider the head camera can see (the table, the object, the robot links but those of
/// the body it rides on), in the physics world's order, which is the order they are drawn in.
/// Cloning shares it.
#[derive(Clone)]
pub struct CameraScene {
    colliders: Arc<[SceneCollider]>,
}

impl std::fmt::Debug for CameraScene {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CameraScene")
            .field("colliders", &self.colliders.len())
            .finish()
    }
}

impl CameraScene {
    /// The colliders of `physics` that `roles[user_data]` names, but those on `mount_body` (the
    /// shell around the camera).
    pub(crate) fn new(physics: &PhysicsWorld, roles: &[ColliderRole], mount_body: usize) -> Self {
        let colliders = physics
            .colliders
            .iter()
            .filter_map(|(handle, collider)| {
                let kind = match roles.get(collider.user_data as usize) {
                    Some(ColliderRole::Table) => Kind::Table,
                    Some(ColliderRole::Object) => Kind::Object,
                    Some(ColliderRole::Robot { body, .. }) if *body == mount_body => return None,
                    Some(ColliderRole::Robot { .. }) => Kind::Robot,
                    None => return None,
                };
                Some(SceneCollider {
                    handle,
                    shape: collider.shared_shape().clone(),
                    kind,
                })
            })
            .collect();
        CameraScene { colliders }
    }

    /// Number of colliders the camera can see.
    pub fn len(&self) -> usize {
        self.colliders.len()
    }

    /// Whether the camera can see no collider at all.
    pub fn is_empty(&self) -> bool {
        self.colliders.is_empty()
    }

    pub(crate) fn colliders(&self) -> &[SceneCollider] {
        &self.colliders
    }

    fn same_as(&self, other: &CameraScene) -> bool {
        Arc::ptr_eq(&self.colliders, &other.colliders)
    }
}

/// Where one collider is at the snapshot's instant.
#[derive(Clone, Copy, Debug)]
pub(crate) struct ColliderPose {
    pub(crate) pose: Pose,
    pub(crate) enabled: bool,
}

/// One physics instant as the camera sees it: the scene, each of its colliders' poses and the
/// camera's, and which instant it is. Filled by [`crate::SimWorld::snapshot_camera`] without
/// allocating; drawn by [`super::CameraRenderer::render`].
#[derive(Clone, Debug)]
pub struct CameraSnapshot {
    /// Seq of the physics instant (that of its `JointState`): the frame's `header.seq`.
    pub seq: u64,
    /// Stamp of the physics instant (that of its `JointState`): the frame's `header.stamp_ns`.
    pub stamp_ns: u64,
    /// Which depth-noise stream the frame draws from: with the seed, it alone decides the noise,
    /// so a frame's pixels depend on its instant and index, not on what was rendered before.
    pub noise_frame: u64,
    /// Simulated time of the instant, s.
    pub sim_time_s: f64,
    /// The calibrated optical frame: what the frame publishes.
    pub(crate) camera_in_torso: Isometry3<f64>,
    /// The optical frame the image is rendered from (the calibrated one × the calibration
    /// error).
    pub(crate) true_camera_in_torso: Isometry3<f64>,
    pub(crate) scene: CameraScene,
    /// One per collider of `scene`, in its order.
    pub(crate) poses: Vec<ColliderPose>,
}

impl CameraSnapshot {
    /// A snapshot of `scene` with every collider at the origin (to be filled).
    pub(crate) fn new(scene: &CameraScene) -> Self {
        CameraSnapshot {
            seq: 0,
            stamp_ns: 0,
            noise_frame: 0,
            sim_time_s: 0.0,
            camera_in_torso: Isometry3::identity(),
            true_camera_in_torso: Isometry3::identity(),
            scene: scene.clone(),
            poses: vec![
                ColliderPose {
                    pose: Pose::IDENTITY,
                    enabled: false,
                };
                scene.len()
            ],
        }
    }

    /// Takes the colliders' poses from `physics` (and the camera's, calibrated and true):
    /// allocates only when the snapshot was made for another scene.
    pub(crate) fn fill(
        &mut self,
        scene: &CameraScene,
        physics: &PhysicsWorld,
        camera: CameraPoses,
        sim_time_s: f64,
    ) {
        if !self.scene.same_as(scene) {
            *self = CameraSnapshot::new(scene);
        }
        for (out, collider) in self.poses.iter_mut().zip(scene.colliders()) {
            *out = match physics.colliders.get(collider.handle) {
                Some(live) => ColliderPose {
                    pose: *live.position(),
                    enabled: live.is_enabled(),
                },
                None => ColliderPose {
                    pose: Pose::IDENTITY,
                    enabled: false,
                },
            };
        }
        self.camera_in_torso = camera.calibrated_in_torso;
        self.true_camera_in_torso = camera.true_in_torso;
        self.sim_time_s = sim_time_s;
    }

    /// The camera's calibrated optical frame (z forward, x right, y down) in the torso frame:
    /// what the frame publishes as `camera_in_torso`.
    pub fn camera_in_torso(&self) -> Isometry3<f64> {
        self.camera_in_torso
    }

    /// The optical frame the image is rendered from: [`Self::camera_in_torso`] unless the
    /// scene has a calibration error.
    pub fn true_camera_in_torso(&self) -> Isometry3<f64> {
        self.true_camera_in_torso
    }
}

/// The camera's optical frame in the torso frame at one instant, as calibrated and as it is.
#[derive(Clone, Copy, Debug)]
pub(crate) struct CameraPoses {
    /// Where the calibration says it is (published).
    pub(crate) calibrated_in_torso: Isometry3<f64>,
    /// Where it is (rendered from).
    pub(crate) true_in_torso: Isometry3<f64>,
}

/// Where the camera sits: the robot body it rides on and its optical frame on that body, as
/// calibrated and as it really is.
#[derive(Clone, Copy, Debug)]
pub(crate) struct CameraMount {
    /// Robot body the camera is mounted on (its colliders are the shell around the camera).
    pub(crate) body: usize,
    /// The calibrated optical frame in the mount body's frame.
    optical_in_body: Isometry3<f64>,
    /// The true optical frame in the mount body's frame (the calibration error applied).
    true_optical_in_body: Isometry3<f64>,
}

/// A translation then a roll-pitch-yaw rotation (URDF convention).
fn xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Isometry3<f64> {
    let [x, y, z] = xyz;
    let [roll, pitch, yaw] = rpy;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

impl CameraMount {
    /// A camera on robot body `body`, whose mount link sits at `link_in_body`, offset as
    /// `config` says; really off its calibration by `config`'s calibration error.
    pub(crate) fn new(config: &CameraConfig, body: usize, link_in_body: Isometry3<f64>) -> Self {
        let offset = xyz_rpy(config.mount_offset_xyz_m, config.mount_offset_rpy_rad);
        let error = xyz_rpy(
            config.calibration_error_xyz_m,
            config.calibration_error_rpy_rad,
        );
        let optical = Isometry3::from_parts(Translation3::identity(), optical_in_link());
        CameraMount {
            body,
            optical_in_body: link_in_body * offset * optical,
            true_optical_in_body: link_in_body * offset * error * optical,
        }
    }

    /// The optical frame in the torso frame, calibrated and true, given the mount body's pose.
    pub(crate) fn poses_in_torso(&self, mount_body_in_torso: &Isometry3<f64>) -> CameraPoses {
        CameraPoses {
            calibrated_in_torso: mount_body_in_torso * self.optical_in_body,
            true_in_torso: mount_body_in_torso * self.true_optical_in_body,
        }
    }
}
