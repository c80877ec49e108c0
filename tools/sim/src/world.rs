//! [`SimWorld`]: the robot, the table and the object in one rapier world, stepped one control
//! period at a time, with the robot's inputs and outputs in the wire types.

use nalgebra::{Isometry3, Vector3};
use rapier3d::dynamics::CoefficientCombineRule;
use rapier3d::math::Vector;
use rapier3d::prelude::PhysicsWorld;
use shm_schema::{
    check_positions, validate_joint_command, HandSense, Intrinsics, JointCommand, JointState,
    ObjectTruth, RgbdFrame, Side, DOF, HAND_DOF, TAXELS_PER_HAND,
};

use crate::camera::{
    CameraMount, CameraPoses, CameraRenderer, CameraScene, CameraSnapshot, CameraStats,
};
use crate::convert::{from_pose, from_vector, to_wire_pose};
use crate::error::{CommandError, SimError};
use crate::object::{build_table, ObjectBody};
use crate::robot::{ColliderRole, Robot, OWN_URDF};
use crate::scene::SceneConfig;
use crate::sensing::Sensing;

/// The simulated robot and its surroundings.
pub struct SimWorld {
    physics: PhysicsWorld,
    robot: Robot,
    object: ObjectBody,
    roles: Vec<ColliderRole>,
    sensing: Sensing,
    camera_mount: CameraMount,
    camera_scene: CameraScene,
    /// The renderer and snapshot of [`Self::render_camera`] (a camera thread has its own).
    camera: CameraRenderer,
    camera_snapshot: CameraSnapshot,
    scene: SceneConfig,
    dt_s: f64,
    sim_time_s: f64,
    rejected_commands: u64,
    /// Channels whose target is frozen (fault injection: a stuck finger).
    stuck: [bool; DOF],
    /// Object friction in force when it is not the scene's (fault injection: a slipping object).
    object_friction_override: Option<f64>,
}

impl std::fmt::Debug for SimWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimWorld")
            .field("scene", &self.scene.name)
            .field("dt_s", &self.dt_s)
            .field("sim_time_s", &self.sim_time_s)
            .finish_non_exhaustive()
    }
}

impl SimWorld {
    /// The scene with the project's own robot model (`rt/model/urdf/h1_2_bimanual.urdf`).
    pub fn new(scene: SceneConfig) -> Result<Self, SimError> {
        Self::with_urdf(scene, OWN_URDF)
    }

    /// The scene with the robot model from `urdf_text`.
    pub fn with_urdf(scene: SceneConfig, urdf_text: &str) -> Result<Self, SimError> {
        scene.validate()?;
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, scene.physics.gravity_z_mps2 as f32);
        let dt_s = 1.0 / scene.physics.rate_hz;
        physics.integration_parameters.dt = dt_s as f32;
        physics.integration_parameters.num_solver_iterations = scene.physics.solver_iterations;
        // Recycled contact pairs keep the contact points of their last full update (up to 5 cm
        // old); the taxels need where the contact is now.
        physics.integration_parameters.contact_recycling = false;
        // One Coulomb cone per contact point (multibody contacts always use it; the finger
        // bodies should grip the same way).
        physics.integration_parameters.friction_model = rapier3d::dynamics::FrictionModel::Coulomb;
        let mut roles = Vec::new();
        let robot = Robot::build(
            &mut physics,
            urdf_text,
            &scene.robot,
            &scene.initial_joint_positions,
            &mut roles,
        )?;
        build_table(&mut physics, &scene.table, &mut roles);
        let object = ObjectBody::build(&mut physics, &scene.object, &scene.table, &mut roles)?;
        let sensing = Sensing::new(roles.len());
        let mount = &scene.camera.mount_link;
        let (mount_body, link_in_body) = robot.link_in_body(mount).ok_or_else(|| {
            SimError::Model(format!(
                "no link named {mount} for the head camera (camera.mount_link)"
            ))
        })?;
        let camera = CameraRenderer::new(&scene.camera)?;
        let camera_mount = CameraMount::new(&scene.camera, mount_body, link_in_body);
        let camera_scene = CameraScene::new(&physics, &roles, mount_body);
        let camera_snapshot = CameraSnapshot::new(&camera_scene);
        let world = SimWorld {
            physics,
            robot,
            object,
            roles,
            sensing,
            camera_mount,
            camera_scene,
            camera,
            camera_snapshot,
            scene,
            dt_s,
            sim_time_s: 0.0,
            rejected_commands: 0,
            stuck: [false; DOF],
            object_friction_override: None,
        };
        Ok(world)
    }

    /// The scene this world was built from.
    pub fn scene(&self) -> &SceneConfig {
        &self.scene
    }

    /// Length of one physics step, s.
    pub fn physics_dt_s(&self) -> f64 {
        self.dt_s
    }

    /// Physics steps per second.
    pub fn physics_rate_hz(&self) -> f64 {
        1.0 / self.dt_s
    }

    /// Simulated time since the start, s.
    pub fn sim_time_s(&self) -> f64 {
        self.sim_time_s
    }

    /// Commands rejected so far.
    pub fn rejected_commands(&self) -> u64 {
        self.rejected_commands
    }

    /// Takes the targets of a command. A non-finite or out-of-limit target, or an unknown mode,
    /// rejects the whole command and the previous targets stay in force. `Hold` is tracked like
    /// `Position`: it carries the executor's last safe command.
    pub fn apply_command(&mut self, command: &JointCommand) -> Result<(), CommandError> {
        if let Err(error) = validate_joint_command(command) {
            self.rejected_commands += 1;
            return Err(error.into());
        }
        self.take_targets(&command.position_rad);
        Ok(())
    }

    /// Sets the 26 servo targets directly (tests, scripted motion); validated like a command.
    pub fn set_targets(&mut self, targets_rad: &[f64; DOF]) -> Result<(), CommandError> {
        if let Err(error) = check_positions("command", targets_rad, 0.0) {
            self.rejected_commands += 1;
            return Err(error.into());
        }
        self.take_targets(targets_rad);
        Ok(())
    }

    /// Validated targets into the servo channels (stuck channels keep theirs).
    fn take_targets(&mut self, targets_rad: &[f64; DOF]) {
        for ((channel, target), stuck) in self
            .robot
            .channels
            .iter_mut()
            .zip(targets_rad)
            .zip(&self.stuck)
        {
            if !stuck {
                channel.target_rad = *target;
            }
        }
    }

    /// Freezes (or releases) the servo target of channel `index` of the 26-vector: stuck, its
    /// target is pinned to where its set-point is now, so the joint stops moving and ignores
    /// commands; released, the next command moves it again. Out-of-range indices are ignored.
    pub fn set_stuck(&mut self, index: usize, stuck: bool) {
        let Some(flag) = self.stuck.get_mut(index) else {
            return;
        };
        if stuck && !*flag {
            let channel = &mut self.robot.channels[index];
            channel.target_rad = channel.setpoint_rad;
        }
        *flag = stuck;
    }

    /// Which channels are stuck.
    pub fn stuck(&self) -> [bool; DOF] {
        self.stuck
    }

    /// Sets the friction coefficient of every object collider to `friction`, combined with the
    /// other surface's by taking the smaller one (so the contact really gets it), or restores the
    /// scene's friction and the default combine rule with `None`.
    pub fn set_object_friction(&mut self, friction: Option<f64>) {
        if friction == self.object_friction_override {
            return;
        }
        let (value, rule) = match friction {
            Some(value) => (value, CoefficientCombineRule::Min),
            None => (self.scene.object.friction, CoefficientCombineRule::Average),
        };
        let colliders: Vec<_> = self
            .physics
            .bodies
            .get(self.object.body)
            .map(|body| body.colliders().to_vec())
            .unwrap_or_default();
        for handle in colliders {
            if let Some(collider) = self.physics.colliders.get_mut(handle) {
                collider.set_friction(value as f32);
                collider.set_friction_combine_rule(rule);
            }
        }
        self.object_friction_override = friction;
    }

    /// The object's friction coefficient in force.
    pub fn object_friction(&self) -> f64 {
        self.object_friction_override
            .unwrap_or(self.scene.object.friction)
    }

    /// The servo targets in force.
    pub fn targets(&self) -> [f64; DOF] {
        std::array::from_fn(|i| self.robot.channels[i].target_rad)
    }

    /// Runs the physics steps of one control period of `period_s` (a whole number of steps).
    pub fn step_period(&mut self, period_s: f64) -> Result<(), SimError> {
        let steps = (period_s / self.dt_s).round();
        if !(period_s.is_finite() && steps >= 1.0 && (steps * self.dt_s - period_s).abs() < 1e-9) {
            return Err(SimError::BadPeriod {
                period_s,
                dt_s: self.dt_s,
            });
        }
        let steps = steps as usize;
        self.robot.plan_period(period_s);
        for step in 0..steps {
            self.robot.advance_setpoints(self.dt_s);
            self.robot.write_motors(&mut self.physics);
            self.physics.step();
            self.sensing
                .accumulate(&self.physics, &self.roles, &self.robot, step + 1 == steps);
        }
        self.sensing.finish_period(period_s);
        self.sim_time_s += period_s;
        Ok(())
    }

    /// Measured positions of the 26 joints, rad.
    pub fn joint_positions(&self) -> [f64; DOF] {
        std::array::from_fn(|i| {
            self.robot
                .joint_state(&self.physics, self.robot.channels[i].joint)
                .0
        })
    }

    /// Writes measured positions, velocities and servo torques. Leaves the header alone.
    pub fn fill_joint_state(&self, out: &mut JointState) {
        for i in 0..DOF {
            let index = self.robot.channels[i].joint;
            let (q, dq) = self.robot.joint_state(&self.physics, index);
            out.position_rad[i] = q;
            out.velocity_rad_s[i] = dq;
            out.effort_nm[i] = self.robot.joints[index].torque_nm(q, dq);
        }
    }

    /// Writes the actuator forces and taxels of the last period. Leaves the header alone.
    pub fn fill_hand_sense(&self, out: &mut HandSense) {
        out.force_n = self.sensing.force_n;
        out.tactile = *self.sensing.taxels;
    }

    /// Writes the object's ground truth. Leaves the header alone.
    pub fn fill_object_truth(&self, out: &mut ObjectTruth) {
        out.object_in_torso = to_wire_pose(&self.object_in_torso());
        out.initial_object_in_torso = to_wire_pose(&self.object.initial_pose);
        let v = self.object_linear_velocity_mps();
        out.linear_velocity_mps = [v.x, v.y, v.z];
        out.table_top_z_m = self.scene.table.top_z_m;
        out.sim_time_s = self.sim_time_s;
        out.object_on_table = u32::from(self.sensing.object_on_table);
        out.robot_contacts = self.sensing.robot_contacts;
        out.object_extent_m = self.object.extent_m;
        out.object_mass_kg = self.scene.object.mass_kg;
        out.object_kind = self.scene.object.shape.wire_kind();
        out.reserved = 0;
        [out.object_top_radius_m, out.object_bottom_radius_m] =
            self.scene.object.shape.top_bottom_radii_m();
    }

    /// Object pose in the torso frame (its frame is the centre of its bounding box).
    pub fn object_in_torso(&self) -> Isometry3<f64> {
        self.physics
            .bodies
            .get(self.object.body)
            .map(|b| from_pose(b.position()))
            .unwrap_or(self.object.initial_pose)
    }

    /// Extent of the object's bounding box in its own frame (x, y, z), m (`ObjectTruth`'s).
    pub fn object_extent_m(&self) -> [f64; 3] {
        self.object.extent_m
    }

    /// Points over the object's whole surface now, torso frame, m — a mesh's own triangles,
    /// the other shapes' collision parts — every triangle's corners and a grid over it no
    /// coarser than `spacing_m` along its edges (at least 1 mm): what a camera that saw the
    /// object from every side would give, for `ObjectGeometry::from_cloud` where the truth
    /// names no shape the grasp knows (a mesh). Allocates.
    pub fn object_surface_points_in_torso(&self, spacing_m: f64) -> Vec<[f32; 3]> {
        let spacing_m = if spacing_m.is_finite() {
            spacing_m.max(1e-3)
        } else {
            1e-3
        };
        let pose = self.object_in_torso();
        crate::mesh::sample_triangles(&self.object.surface, spacing_m)
            .into_iter()
            .map(|p| {
                let q = pose * nalgebra::Point3::from(p);
                [q.x as f32, q.y as f32, q.z as f32]
            })
            .collect()
    }

    /// Object pose at the start.
    pub fn initial_object_in_torso(&self) -> Isometry3<f64> {
        self.object.initial_pose
    }

    /// Object linear velocity (of its body frame origin), m/s.
    pub fn object_linear_velocity_mps(&self) -> Vector3<f64> {
        self.physics
            .bodies
            .get(self.object.body)
            .map(|b| from_vector(b.velocity_at_point(b.position().translation)))
            .unwrap_or_else(Vector3::zeros)
    }

    /// Palm frame of one hand in the torso frame (see `bdg_model::palm_in_hand_base`).
    pub fn palm_in_torso(&self, side: Side) -> Isometry3<f64> {
        let body = self.robot.bodies[self.robot.hand_base_body[side.index()]].handle;
        let body_pose = self
            .physics
            .bodies
            .get(body)
            .map(|b| from_pose(b.position()))
            .unwrap_or_else(Isometry3::identity);
        body_pose * self.robot.hand_base_in_body[side.index()] * bdg_model::palm_in_hand_base(side)
    }

    /// Actuator forces of the last period, `[left, right]` × hardware order, N.
    pub fn hand_force_n(&self) -> [[f64; HAND_DOF]; 2] {
        self.sensing.force_n
    }

    /// Normal contact force on each palm (hand base body and palm pad, not the fingers) over the
    /// last period, `[left, right]`, N: what the squeeze presses with.
    pub fn palm_force_n(&self) -> [f64; 2] {
        self.sensing.palm_force_n
    }

    /// Taxels of one hand from the last period, raw, laid out as [`shm_schema::PADS`].
    pub fn taxels(&self, side: Side) -> &[u16; TAXELS_PER_HAND] {
        &self.sensing.taxels[side.index()]
    }

    /// Robot colliders touching the object at the end of the last period.
    pub fn robot_contacts(&self) -> u32 {
        self.sensing.robot_contacts
    }

    /// Whether the object touched the table at the end of the last period.
    pub fn object_on_table(&self) -> bool {
        self.sensing.object_on_table
    }

    /// Renders the head camera's view of the world now into `frame`: image size, intrinsics,
    /// `camera_in_torso`, RGB and depth (see [`crate::camera`]). Leaves the header alone. Keeps
    /// the ground-truth mask and noise-free depth ([`Self::camera_object_mask`],
    /// [`Self::camera_depth_truth_m`]). The depth noise of the k-th call is noise frame k.
    /// Allocates only on the first call.
    pub fn render_camera(&mut self, frame: &mut RgbdFrame) -> CameraStats {
        let camera = self.camera_poses();
        self.camera_snapshot
            .fill(&self.camera_scene, &self.physics, camera, self.sim_time_s);
        self.camera_snapshot.noise_frame = self.camera.frames_rendered();
        self.camera.render(&self.camera_snapshot, frame)
    }

    /// A snapshot of the camera's view now (allocates: make one, then refill it with
    /// [`Self::snapshot_camera`]). Its `seq`, `stamp_ns` and `noise_frame` are 0.
    pub fn camera_snapshot(&self) -> CameraSnapshot {
        let mut snapshot = CameraSnapshot::new(&self.camera_scene);
        self.snapshot_camera(&mut snapshot);
        snapshot
    }

    /// Writes where the camera and every collider it can see are now, and the simulated time,
    /// into `out`, without allocating (unless `out` was made for another world). Leaves `seq`,
    /// `stamp_ns` and `noise_frame` to the caller.
    pub fn snapshot_camera(&self, out: &mut CameraSnapshot) {
        out.fill(
            &self.camera_scene,
            &self.physics,
            self.camera_poses(),
            self.sim_time_s,
        );
    }

    /// A renderer of this world's camera, for another thread: the same settings, no frame
    /// rendered yet.
    pub fn camera_renderer(&self) -> CameraRenderer {
        self.camera.fresh()
    }

    /// The camera's calibrated optical frame (z forward, x right, y down) in the torso frame
    /// now: what its frames publish as `camera_in_torso`.
    pub fn camera_in_torso(&self) -> Isometry3<f64> {
        self.camera_poses().calibrated_in_torso
    }

    /// The optical frame the camera really renders from now: [`Self::camera_in_torso`] moved
    /// by the scene's `[camera] calibration_error_*` (equal to it when there is none).
    pub fn true_camera_in_torso(&self) -> Isometry3<f64> {
        self.camera_poses().true_in_torso
    }

    fn camera_poses(&self) -> CameraPoses {
        let body = self.robot.bodies[self.camera_mount.body].handle;
        let body_pose = self
            .physics
            .bodies
            .get(body)
            .map(|b| from_pose(b.position()))
            .unwrap_or_else(Isometry3::identity);
        self.camera_mount.poses_in_torso(&body_pose)
    }

    /// The camera's intrinsics.
    pub fn camera_intrinsics(&self) -> Intrinsics {
        self.camera.config().intrinsics()
    }

    /// Ground-truth object mask of the last rendered frame: pixels whose first hit is the
    /// object, row-major (empty before the first frame).
    pub fn camera_object_mask(&self) -> &[bool] {
        self.camera.object_mask()
    }

    /// Noise-free optical z of each pixel's first hit in the last rendered frame, m, row-major;
    /// infinite where the ray hit nothing (empty before the first frame).
    pub fn camera_depth_truth_m(&self) -> &[f32] {
        self.camera.depth_truth_m()
    }

    /// Frames rendered so far.
    pub fn camera_frames_rendered(&self) -> u64 {
        self.camera.frames_rendered()
    }

    /// Number of robot colliders (every link box and pad of the model).
    pub fn robot_collider_count(&self) -> usize {
        self.robot.collider_count
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The camera casts against the colliders' own poses: they must be where their bodies are
    /// at the end of a period, or a moving arm would be drawn one step behind.
    #[test]
    fn colliders_follow_their_bodies_by_the_end_of_a_period() {
        let mut world = SimWorld::new(SceneConfig::default()).expect("builds");
        let palm_before = world.palm_in_torso(Side::Left).translation.vector;
        let mut targets = world.targets();
        targets[0] = -0.6; // left shoulder pitch: swing the arm forward
        world.set_targets(&targets).expect("within limits");
        for _ in 0..5 {
            world
                .step_period(crate::CONTROL_PERIOD_S)
                .expect("whole period");
        }
        let moved = (world.palm_in_torso(Side::Left).translation.vector - palm_before).norm();
        assert!(moved > 0.01, "the arm moved {moved} m");
        let mut checked = 0;
        for (_, collider) in world.physics.colliders.iter() {
            let (Some(parent), Some(local)) = (collider.parent(), collider.position_wrt_parent())
            else {
                continue;
            };
            let body = &world.physics.bodies[parent];
            let expected = body.position() * local;
            let error = (expected.translation - collider.position().translation).length();
            assert!(error < 1e-6, "collider {error} m off its body");
            checked += 1;
        }
        assert!(checked > 50, "{checked}");
    }
}
