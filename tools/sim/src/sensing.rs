//! Hand sensing from the solver's contact impulses: actuator forces and tactile taxels.
//!
//! - **Actuator force** (N): what the RH56DFTP's in-line force sensor (FORCE_ACT, gram-force at
//!   the fingertip) measures — the torque the actuator applies through its linkage (its own
//!   servo plus each mimic phalanx's servo times the linkage ratio), over a lever of
//!   [`FINGERTIP_LEVER_M`], signed: positive when the digit presses closed against something.
//!   It is near 0 in free air, rises as a closing digit is blocked, and stays near 0 when a
//!   digit is pushed flat against its open stop (the stop takes that load, not the actuator),
//!   which is why it is not the sum of contact forces on the digit.
//! - **Taxels** (raw 0..=4095): every contact point on a hand body is looked up in the frames of
//!   the pads on that body; a point within a pad's footprint and within
//!   [`PAD_DEPTH_TOLERANCE_M`] of its plane lands on that pad. (The finger link boxes are the
//!   bounding boxes of the vendor parts and enclose the pads by up to 2 mm, so the contact is
//!   often on the link box, right over the pad.) Its force is spread bilinearly over the four
//!   nearest taxel centres, at [`TAXEL_RAW_PER_N`] raw per newton (4095 raw ≈ 10 N on one
//!   taxel), saturating at [`shm_schema::TAXEL_MAX_RAW`].
//!
//! Pad grids: the grid's longer dimension runs along the pad box's longer side (3×3 pads: columns
//! along the pad's x); the column index grows with that axis, the row index with the other.
//!
//! Both are averaged over the whole control period (the impulses of all its physics steps over
//! its length), the way the hand's own sensors are filtered.

use nalgebra::{Point3, Vector3};
use rapier3d::prelude::PhysicsWorld;
use shm_schema::{validate::HAND_FORCE_RANGE_N, HAND_DOF, PADS, TAXELS_PER_HAND, TAXEL_MAX_RAW};

use crate::convert::{from_pose, from_vector};
use crate::robot::{ColliderRole, PadPlacement, Robot};

/// Distance from a digit's proximal joint to its fingertip pad, m: the lever over which the
/// actuator torque becomes the fingertip force the hand reports (index finger: 3.3 cm proximal
/// phalanx + 5.4 cm distal, rounded down for the pad's centre).
pub const FINGERTIP_LEVER_M: f64 = 0.08;

/// Raw taxel units per newton on one taxel: 4095 raw ≈ 10 N.
pub const TAXEL_RAW_PER_N: f64 = 409.5;

/// A contact counts as touching when its points are this close, m.
pub const TOUCH_DISTANCE_M: f64 = 1e-3;

/// A contact point lands on a pad when it lies this close to the pad's plane, m.
pub const PAD_DEPTH_TOLERANCE_M: f64 = 0.005;

/// Slack around a pad's footprint for points on its edge, m.
pub const PAD_EDGE_MARGIN_M: f64 = 0.001;

/// Per-period accumulation of contact impulses, and the last finished period's readings.
#[derive(Clone, Debug)]
pub(crate) struct Sensing {
    force_impulse_ns: [[f64; HAND_DOF]; 2],
    actuator_torque_sum_nm: [[f64; HAND_DOF]; 2],
    steps_in_period: u32,
    palm_impulse_ns: [f64; 2],
    taxel_impulse_ns: Box<[[f64; TAXELS_PER_HAND]; 2]>,
    touching: Vec<bool>,
    /// Actuator forces of the last period, N.
    pub force_n: [[f64; HAND_DOF]; 2],
    /// Normal contact force on each palm (hand base and palm pad) over the last period, N.
    pub palm_force_n: [f64; 2],
    /// Taxels of the last period, raw.
    pub taxels: Box<[[u16; TAXELS_PER_HAND]; 2]>,
    /// Robot colliders touching the object at the end of the last period.
    pub robot_contacts: u32,
    /// Whether the object touched the table at the end of the last period.
    pub object_on_table: bool,
}

impl Sensing {
    /// Empty readings for a world with `collider_roles` colliders.
    pub fn new(collider_roles: usize) -> Self {
        Sensing {
            force_impulse_ns: [[0.0; HAND_DOF]; 2],
            actuator_torque_sum_nm: [[0.0; HAND_DOF]; 2],
            steps_in_period: 0,
            palm_impulse_ns: [0.0; 2],
            taxel_impulse_ns: Box::new([[0.0; TAXELS_PER_HAND]; 2]),
            touching: vec![false; collider_roles],
            force_n: [[0.0; HAND_DOF]; 2],
            palm_force_n: [0.0; 2],
            taxels: Box::new([[0; TAXELS_PER_HAND]; 2]),
            robot_contacts: 0,
            object_on_table: false,
        }
    }

    /// Adds the contact impulses of the physics step just taken. With `last_step`, also takes
    /// the touching state (robot colliders on the object, object on the table).
    pub fn accumulate(
        &mut self,
        world: &PhysicsWorld,
        roles: &[ColliderRole],
        robot: &Robot,
        last_step: bool,
    ) {
        let torques = robot.hand_actuator_torques_nm(world);
        for (sum, torque) in self.actuator_torque_sum_nm.iter_mut().zip(torques.iter()) {
            for (s, t) in sum.iter_mut().zip(torque.iter()) {
                *s += t;
            }
        }
        self.steps_in_period += 1;
        if last_step {
            self.touching.iter_mut().for_each(|t| *t = false);
            self.object_on_table = false;
        }
        let role_of = |handle| {
            world.colliders.get(handle).and_then(|c| {
                roles
                    .get(c.user_data as usize)
                    .map(|r| (c.user_data as usize, *r))
            })
        };
        for pair in world.narrow_phase.contact_pairs() {
            let (Some((id1, role1)), Some((id2, role2))) =
                (role_of(pair.collider1), role_of(pair.collider2))
            else {
                continue;
            };
            if last_step {
                let object_table = matches!(
                    (role1, role2),
                    (ColliderRole::Object, ColliderRole::Table)
                        | (ColliderRole::Table, ColliderRole::Object)
                );
                let robot_object = match (role1, role2) {
                    (ColliderRole::Robot { .. }, ColliderRole::Object) => Some(id1),
                    (ColliderRole::Object, ColliderRole::Robot { .. }) => Some(id2),
                    _ => None,
                };
                if object_table || robot_object.is_some() {
                    let touching = pair.manifolds().iter().any(|m| {
                        m.points
                            .iter()
                            .any(|p| f64::from(p.dist) <= TOUCH_DISTANCE_M)
                    });
                    if touching {
                        if object_table {
                            self.object_on_table = true;
                        }
                        if let Some(id) = robot_object {
                            self.touching[id] = true;
                        }
                    }
                }
            }
            // Which side is the robot's (a robot collider never pairs with another).
            let (robot_collider, robot_role, robot_is_first) = match (role1, role2) {
                (ColliderRole::Robot { .. }, ColliderRole::Robot { .. }) => continue,
                (ColliderRole::Robot { .. }, _) => (pair.collider1, role1, true),
                (_, ColliderRole::Robot { .. }) => (pair.collider2, role2, false),
                _ => continue,
            };
            let ColliderRole::Robot {
                body,
                side: Some(side),
                actuator,
            } = robot_role
            else {
                continue;
            };
            let Some(collider) = world.colliders.get(robot_collider) else {
                continue;
            };
            let collider_pose = from_pose(collider.position());
            let body_pose = world
                .bodies
                .get(robot.bodies[body].handle)
                .map(|b| from_pose(b.position()))
                .unwrap_or_else(nalgebra::Isometry3::identity);
            let hand = side.index();
            for manifold in pair.solver_manifolds() {
                for point in &manifold.points {
                    let impulse = f64::from(point.data.impulse);
                    if impulse <= 0.0 {
                        continue;
                    }
                    match actuator {
                        Some(actuator) => self.force_impulse_ns[hand][actuator] += impulse,
                        None => self.palm_impulse_ns[hand] += impulse,
                    }
                    let local = if robot_is_first {
                        point.local_p1
                    } else {
                        point.local_p2
                    };
                    let in_world = collider_pose * Point3::from(from_vector(local));
                    let in_body = body_pose.inverse_transform_point(&in_world);
                    self.splat_on_pad(robot, body, in_body, impulse);
                }
            }
        }
        if last_step {
            self.robot_contacts = self
                .touching
                .iter()
                .zip(roles)
                .filter(|(t, r)| **t && matches!(r, ColliderRole::Robot { .. }))
                .count() as u32;
        }
    }

    /// Puts `impulse` at `point_in_body` onto the pad of `body` it lies on, if any.
    fn splat_on_pad(
        &mut self,
        robot: &Robot,
        body: usize,
        point_in_body: Point3<f64>,
        impulse: f64,
    ) {
        let mut best: Option<(&PadPlacement, Vector3<f64>)> = None;
        for &pad_index in &robot.bodies[body].pads {
            let pad = &robot.pads[pad_index];
            let p = pad
                .pad_in_body
                .inverse_transform_point(&point_in_body)
                .coords;
            let inside = p.x.abs() <= pad.half_extent_m[0] + PAD_EDGE_MARGIN_M
                && p.y.abs() <= pad.half_extent_m[1] + PAD_EDGE_MARGIN_M
                && p.z.abs() <= PAD_DEPTH_TOLERANCE_M;
            if inside && best.is_none_or(|(_, q)| p.z.abs() < q.z.abs()) {
                best = Some((pad, p));
            }
        }
        let Some((pad, p)) = best else {
            return;
        };
        let spec = &PADS[pad.pad];
        let (along_cols, along_rows, half_cols, half_rows) = if pad.cols_along_x {
            (p.x, p.y, pad.half_extent_m[0], pad.half_extent_m[1])
        } else {
            (p.y, p.x, pad.half_extent_m[1], pad.half_extent_m[0])
        };
        let cell = |coord: f64, half: f64, n: usize| {
            let u = ((coord + half) / (2.0 * half) * n as f64 - 0.5).clamp(0.0, (n - 1) as f64);
            let i0 = u.floor() as usize;
            let i1 = (i0 + 1).min(n - 1);
            (i0, i1, u - i0 as f64)
        };
        let (c0, c1, fc) = cell(along_cols, half_cols, spec.cols);
        let (r0, r1, fr) = cell(along_rows, half_rows, spec.rows);
        let taxels = &mut self.taxel_impulse_ns[pad.side.index()];
        let mut add = |row: usize, col: usize, weight: f64| {
            taxels[spec.offset + row * spec.cols + col] += impulse * weight;
        };
        add(r0, c0, (1.0 - fr) * (1.0 - fc));
        add(r0, c1, (1.0 - fr) * fc);
        add(r1, c0, fr * (1.0 - fc));
        add(r1, c1, fr * fc);
    }

    /// Turns the impulses gathered over `period_s` into readings, and starts a new period.
    pub fn finish_period(&mut self, period_s: f64) {
        let steps_in_period = self.steps_in_period;
        self.steps_in_period = 0;
        for hand in 0..2 {
            self.palm_force_n[hand] = self.palm_impulse_ns[hand] / period_s;
            self.palm_impulse_ns[hand] = 0.0;
            let steps = f64::from(steps_in_period.max(1));
            for actuator in 0..HAND_DOF {
                let torque_nm = self.actuator_torque_sum_nm[hand][actuator] / steps;
                let force = torque_nm / FINGERTIP_LEVER_M;
                // The sensor saturates at its range (validation rejects anything beyond it).
                self.force_n[hand][actuator] = force.clamp(-HAND_FORCE_RANGE_N, HAND_FORCE_RANGE_N);
                self.actuator_torque_sum_nm[hand][actuator] = 0.0;
                self.force_impulse_ns[hand][actuator] = 0.0;
            }
            for (raw, impulse) in self.taxels[hand]
                .iter_mut()
                .zip(self.taxel_impulse_ns[hand].iter_mut())
            {
                let value = (*impulse / period_s * TAXEL_RAW_PER_N).round();
                *raw = value.clamp(0.0, f64::from(TAXEL_MAX_RAW)) as u16;
                *impulse = 0.0;
            }
        }
    }
}
