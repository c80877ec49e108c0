//! Helpers shared by the physics tests: palm targets, IK through `bdg_model`, streaming
//! targets at 50 Hz, and the scripted squeeze-and-lift of the default box.

#![allow(dead_code)]

use bdg_model::{arm_q, IkParams, RobotModel};
use bdg_sim::{SceneConfig, SimWorld, CONTROL_PERIOD_S};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use shm_schema::{Side, DOF};

/// Half width of the default box along y (its ±y faces), m.
pub const BOX_FACE_Y_M: f64 = 0.20;

/// Palm pose for a side grasp of the default box: palm normal into the box (−y for the left
/// hand), fingers pointing forward and `down_rad` below horizontal, palm origin at (x, ±y, z).
///
/// Why 45° down: the H1-2 wrist (the wrist yaw link box) stands 1.5 cm proud of the palm plane
/// 8 cm behind the palm origin, and the RH56DFTP thumb stands 2–4 cm proud on the palm's thumb
/// side. With the fingers horizontal the palm only reaches a flat face when the wrist is past
/// the face's rear edge and the thumb past its top edge, which puts the palm well behind the
/// box's centre of mass; tilted 45° the wrist and the thumb both clear the top edge with the
/// palm centred on the box.
pub fn palm_target(side: Side, x_m: f64, y_abs_m: f64, z_m: f64, down_rad: f64) -> Isometry3<f64> {
    let s = if side == Side::Left { 1.0 } else { -1.0 };
    let fingers = Vector3::new(down_rad.cos(), 0.0, -down_rad.sin());
    let normal = Vector3::new(0.0, -s, 0.0);
    let third = normal.cross(&fingers);
    let rotation =
        Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[fingers, third, normal]));
    Isometry3::from_parts(
        Translation3::new(x_m, s * y_abs_m, z_m),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// Both arms' joints for symmetric palm targets, seeded from `seed` (hands kept from `seed`).
pub fn ik_both(
    model: &RobotModel,
    seed: &[f64; DOF],
    x_m: f64,
    y_abs_m: f64,
    z_m: f64,
    down_rad: f64,
) -> [f64; DOF] {
    let mut q = *seed;
    for side in Side::BOTH {
        let target = palm_target(side, x_m, y_abs_m, z_m, down_rad);
        let solution = model
            .arm(side)
            .ik(&target, &arm_q(side, seed), &IkParams::default())
            .unwrap_or_else(|e| {
                panic!("IK for the {side:?} palm at ({x_m}, {y_abs_m}, {z_m}): {e}")
            });
        q[side.arm()].copy_from_slice(&solution.q);
    }
    q
}

/// Streams targets linearly from `from` to `to` over `periods` 20 ms periods.
pub fn stream(world: &mut SimWorld, from: &[f64; DOF], to: &[f64; DOF], periods: usize) {
    for k in 1..=periods {
        let a = k as f64 / periods as f64;
        let q: [f64; DOF] = std::array::from_fn(|i| from[i] + a * (to[i] - from[i]));
        world.set_targets(&q).expect("targets within limits");
        world.step_period(CONTROL_PERIOD_S).expect("whole period");
    }
}

/// Holds the current targets for `periods` periods.
pub fn hold(world: &mut SimWorld, periods: usize) {
    for _ in 0..periods {
        world.step_period(CONTROL_PERIOD_S).expect("whole period");
    }
}

/// The default-box grasp used by the tests.
#[derive(Clone, Copy, Debug)]
pub struct Grasp {
    /// Palm origin x, m.
    pub x_m: f64,
    /// Palm origin height, m.
    pub z_m: f64,
    /// Finger direction below horizontal, rad.
    pub down_rad: f64,
}

/// Palms centred on the box's mass (x = 0.45 m), 1.2 cm below its top edge, fingers 45° down.
pub const SIDE_GRASP: Grasp = Grasp {
    x_m: 0.45,
    z_m: 0.238,
    down_rad: std::f64::consts::FRAC_PI_4,
};

/// What a scripted grasp trial measured.
#[derive(Clone, Copy, Debug)]
pub struct LiftResult {
    /// Box height gained by the end of the hold, m.
    pub lift_m: f64,
    /// Box motion relative to the left palm during the 2 s hold, m.
    pub slip_during_hold_m: f64,
    /// Palm normal force after the squeeze, `[left, right]`, N.
    pub squeeze_force_n: [f64; 2],
    /// Whether the box still touched the table at the end.
    pub on_table: bool,
}

/// Scripted trial on the default scene: start 5 cm off the faces, insert to touching, then (if
/// `squeeze`) press both palms 2 cm into the box and close the four fingers until 2.9 N; lift
/// the palms 6 cm in 1 s; hold 2 s.
pub fn scripted_lift(squeeze: bool, grasp: Grasp) -> (SimWorld, LiftResult) {
    let model = RobotModel::own().expect("own model");
    let Grasp { x_m, z_m, down_rad } = grasp;
    let face = BOX_FACE_Y_M;
    let q_backed_off = ik_both(&model, &[0.0; DOF], x_m, face + 0.05, z_m, down_rad);
    let q_touch = ik_both(&model, &q_backed_off, x_m, face + 0.001, z_m, down_rad);
    let scene = SceneConfig {
        initial_joint_positions: q_backed_off,
        ..SceneConfig::default()
    };
    let mut world = SimWorld::new(scene).expect("default scene builds");
    hold(&mut world, 10);
    stream(&mut world, &q_backed_off, &q_touch, 50);
    let mut q = q_touch;
    let inward = if squeeze { 0.02 } else { -0.001 };
    if squeeze {
        let q_in = ik_both(&model, &q_touch, x_m, face - inward, z_m, down_rad);
        stream(&mut world, &q_touch, &q_in, 50);
        q = q_in;
    }
    let squeeze_force_n = world.palm_force_n();
    if squeeze {
        // The executor's finger loop: close each finger at 1.57 rad/s until it reads 2.9 N.
        for _ in 0..40 {
            let force = world.hand_force_n();
            for side in Side::BOTH {
                // Little, ring, middle, index: the four fingers.
                for (actuator, f) in force[side.index()].iter().take(4).enumerate() {
                    let i = side.hand().start + actuator;
                    if *f < 2.9 {
                        q[i] = (q[i] + 1.57 * CONTROL_PERIOD_S).min(1.4);
                    }
                }
            }
            world.set_targets(&q).expect("within limits");
            world.step_period(CONTROL_PERIOD_S).expect("whole period");
        }
    }
    let box_z0 = world.initial_object_in_torso().translation.z;
    for k in 1..=50 {
        let z = z_m + 0.06 * k as f64 / 50.0;
        let arms = ik_both(&model, &q, x_m, face - inward, z, down_rad);
        q[..14].copy_from_slice(&arms[..14]);
        world.set_targets(&q).expect("within limits");
        world.step_period(CONTROL_PERIOD_S).expect("whole period");
    }
    let relative = |w: &SimWorld| {
        (w.palm_in_torso(Side::Left).inverse() * w.object_in_torso())
            .translation
            .vector
    };
    let before_hold = relative(&world);
    hold(&mut world, 100);
    let slip_during_hold_m = (relative(&world) - before_hold).norm();
    let result = LiftResult {
        lift_m: world.object_in_torso().translation.z - box_z0,
        slip_during_hold_m,
        squeeze_force_n,
        on_table: world.object_on_table(),
    };
    (world, result)
}
