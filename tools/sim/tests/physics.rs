//! The physical behaviour the grasp stack relies on, in pure Rust: servo tracking, a palm
//! blocked by the object, finger force and taxels on contact, and the box lift that succeeds
//! with a squeeze and fails without one.

mod common;

use std::time::Instant;

use bdg_model::{arm_q, RobotModel};
use bdg_sim::{ObjectShape, SceneConfig, SimWorld, CONTROL_PERIOD_S, HANGING_POSE};
use common::{hold, ik_both, scripted_lift, stream, BOX_FACE_Y_M, SIDE_GRASP};
use shm_schema::{
    max_taxel_on, CommandMode, Digit, Header, JointCommand, JointState, Side, DOF, PADS,
};

fn palm_error_m(world: &SimWorld, model: &RobotModel, side: Side, q: &[f64; DOF]) -> f64 {
    let commanded = model.arm(side).palm_pose(&arm_q(side, q));
    (world.palm_in_torso(side).translation.vector - commanded.translation.vector).norm()
}

#[test]
fn arms_track_a_50hz_stream_within_a_few_mm_and_hold_still() {
    let model = RobotModel::own().expect("own model");
    // Table and box out of reach: this is about the servos alone.
    let mut scene = SceneConfig::default();
    scene.table.center_xy_m = [5.0, 0.0];
    scene.object.position_m = [5.0, 0.0, 0.0];
    let mut world = SimWorld::new(scene).expect("builds");
    let start = HANGING_POSE;
    // Arms swing out sideways and up (clear of the table), then every arm joint oscillates.
    let mut worst_moving_m: f64 = 0.0;
    let periods = 200;
    for k in 1..=periods {
        let t = k as f64 * CONTROL_PERIOD_S;
        let u = (k as f64 / 100.0).min(1.0);
        let ramp = u * u * (3.0 - 2.0 * u);
        let mut q = start;
        for side in Side::BOTH {
            let s = if side == Side::Left { 1.0 } else { -1.0 };
            let arm = side.arm().start;
            q[arm + 1] = s * 0.9 * ramp; // shoulder roll out
            q[arm] = -0.4 * ramp + 0.3 * ramp * (1.2 * t).sin(); // shoulder pitch
            q[arm + 2] = s * 0.4 * ramp * (1.8 * t).sin(); // shoulder yaw
            q[arm + 3] = start[arm + 3] - 0.3 * ramp + 0.3 * ramp * (1.5 * t).cos(); // elbow
            q[arm + 4] = 0.5 * ramp * (2.4 * t).sin(); // wrist roll
            q[arm + 5] = 0.3 * ramp * (1.8 * t).sin(); // wrist pitch
            q[arm + 6] = 0.5 * ramp * (2.1 * t).cos(); // wrist yaw
        }
        world.set_targets(&q).expect("within limits");
        world.step_period(CONTROL_PERIOD_S).expect("whole period");
        for side in Side::BOTH {
            worst_moving_m = worst_moving_m.max(palm_error_m(&world, &model, side, &q));
        }
    }
    let q = world.targets();
    hold(&mut world, 50);
    let settled = Side::BOTH.map(|side| world.palm_in_torso(side).translation.vector);
    hold(&mut world, 50);
    let mut state = zero_state();
    world.fill_joint_state(&mut state);
    for (i, side) in Side::BOTH.into_iter().enumerate() {
        let held_error = palm_error_m(&world, &model, side, &q);
        let drift = (world.palm_in_torso(side).translation.vector - settled[i]).norm();
        assert!(
            held_error < 1e-3,
            "{side:?} palm holds {held_error} m off its target"
        );
        assert!(
            drift < 1e-4,
            "{side:?} palm drifts {drift} m in 1 s while holding"
        );
        for j in side.arm() {
            assert!(
                state.velocity_rad_s[j].abs() < 1e-3,
                "joint {j} still moving"
            );
        }
    }
    assert!(
        worst_moving_m < 5e-3,
        "palm lags the 50 Hz stream by up to {worst_moving_m} m"
    );
}

fn zero_state() -> JointState {
    JointState {
        header: Header::default(),
        position_rad: [0.0; DOF],
        velocity_rad_s: [0.0; DOF],
        effort_nm: [0.0; DOF],
    }
}

#[test]
fn palm_is_blocked_by_the_box_and_presses_harder_the_deeper_the_command() {
    let model = RobotModel::own().expect("own model");
    let g = SIDE_GRASP;
    let face = BOX_FACE_Y_M;
    let q_off = ik_both(&model, &[0.0; DOF], g.x_m, face + 0.05, g.z_m, g.down_rad);
    let q_touch = ik_both(&model, &q_off, g.x_m, face + 0.001, g.z_m, g.down_rad);
    let scene = SceneConfig {
        initial_joint_positions: q_off,
        ..SceneConfig::default()
    };
    let mut world = SimWorld::new(scene).expect("builds");
    stream(&mut world, &q_off, &q_touch, 50);
    // The executor's squeeze: move the command inward 0.3 mm per cycle (1.5 cm/s).
    let mut q = q_touch;
    let mut force_at_depth = Vec::new();
    let mut last_palm_y = world.palm_in_torso(Side::Left).translation.y;
    let mut largest_late_step_m: f64 = 0.0;
    for k in 1..=100 {
        let depth = 0.0003 * k as f64 - 0.001;
        q = ik_both(&model, &q, g.x_m, face - depth, g.z_m, g.down_rad);
        world.set_targets(&q).expect("within limits");
        world.step_period(CONTROL_PERIOD_S).expect("whole period");
        let palm_y = world.palm_in_torso(Side::Left).translation.y;
        if depth > 0.005 {
            largest_late_step_m = largest_late_step_m.max((palm_y - last_palm_y).abs());
        }
        last_palm_y = palm_y;
        if k % 33 == 0 {
            force_at_depth.push((depth, world.palm_force_n()[0], palm_y));
        }
    }
    // Blocked: the palm stays at the face (within the contact's give) while the command goes on.
    assert!(
        largest_late_step_m < 5e-4,
        "palm still moved {largest_late_step_m} m in one cycle with the command inside the box"
    );
    let penetration = face - last_palm_y;
    assert!(
        penetration < 4e-3,
        "palm is {penetration} m inside the face"
    );
    // Force rises with the depth of the command, and 1-3 cm give 20+ N.
    for pair in force_at_depth.windows(2) {
        assert!(
            pair[1].1 > pair[0].1,
            "force does not rise with depth: {force_at_depth:?}"
        );
    }
    let (depth, force, _) = force_at_depth[force_at_depth.len() - 1];
    assert!(
        depth > 0.02 && force > 20.0,
        "{force} N at {depth} m: {force_at_depth:?}"
    );
    assert!(force < 150.0, "squeeze too stiff: {force_at_depth:?}");
    let right = world.palm_force_n()[1];
    assert!(right > 20.0, "the right palm presses {right} N");
}

#[test]
fn finger_force_rises_on_contact_and_taxels_light_up_only_on_the_touched_digit() {
    // At all-zero the H1-2's forearms point forward with the palms facing in at y = ±0.197 m.
    // A low, narrower box puts its faces 1.7 cm in front of the palms, under the thumbs.
    let mut scene = SceneConfig {
        initial_joint_positions: [0.0; DOF],
        ..SceneConfig::default()
    };
    scene.object.shape = ObjectShape::Box {
        size_m: [0.30, 0.36, 0.10],
    };
    let mut world = SimWorld::new(scene).expect("builds");
    hold(&mut world, 5);
    assert_eq!(
        world.robot_contacts(),
        0,
        "the hands start clear of the box"
    );
    let ring = Side::Left.hand().start + shm_schema::hand::RING;
    let mut q = world.targets();
    q[ring] = 1.0;
    world.set_targets(&q).expect("within limits");
    let mut forces = Vec::new();
    for _ in 0..40 {
        world.step_period(CONTROL_PERIOD_S).expect("whole period");
        forces.push(world.hand_force_n()[0][shm_schema::hand::RING]);
    }
    // In free air the actuator only pushes the finger's own inertia and damping: well under
    // the executor's 2.9 N contact threshold.
    let first_touch = forces
        .iter()
        .position(|f| *f > 2.9)
        .expect("the ring finger touches the box");
    assert!(
        first_touch >= 2,
        "force before the finger could reach the box: {forces:?}"
    );
    let final_force = forces[forces.len() - 1];
    assert!(
        final_force > 2.9,
        "ring finger presses only {final_force} N: {forces:?}"
    );
    assert!(
        final_force < 20.0,
        "ring finger presses {final_force} N, past its rating"
    );
    let ring_angle = world.joint_positions()[ring];
    assert!(
        ring_angle < 0.6,
        "the box did not stop the ring finger ({ring_angle} rad)"
    );

    let taxels = world.taxels(Side::Left);
    assert!(
        max_taxel_on(taxels, Digit::Ring) > 0,
        "no taxel on the ring finger"
    );
    for digit in [
        Digit::Little,
        Digit::Middle,
        Digit::Index,
        Digit::Thumb,
        Digit::Palm,
    ] {
        assert_eq!(
            max_taxel_on(taxels, digit),
            0,
            "{digit:?} pad lit without contact"
        );
    }
    assert!(world.taxels(Side::Right).iter().all(|&t| t == 0));
    let others = world.hand_force_n();
    // Idle actuators hold still: their servos carry (almost) nothing.
    for actuator in [0, 2, 3, 4, 5] {
        assert!(
            others[0][actuator].abs() < 0.5,
            "left actuator {actuator} reads {} N in free air",
            others[0][actuator]
        );
    }
    assert!(
        others[1].iter().all(|&f| f.abs() < 0.5),
        "right hand reads force in free air: {:?}",
        others[1]
    );
    // The taxels' total matches the pad's share of the actuator force (same contacts, same scale).
    let pad_sum: f64 = PADS
        .iter()
        .filter(|p| p.digit == Digit::Ring)
        .flat_map(|p| taxels[p.offset..p.offset + p.len()].iter())
        .map(|&t| f64::from(t) / bdg_sim::TAXEL_RAW_PER_N)
        .sum();
    assert!(
        // The actuator force is torque over the fingertip lever; the contact may sit nearer the
        // joint, so the pads may see more than the reported force.
        pad_sum > 0.2 * final_force && pad_sum < 3.0 * final_force,
        "taxels sum to {pad_sum} N for a {final_force} N press"
    );
}

#[test]
fn squeezed_box_is_lifted_five_cm_and_held_two_seconds_without_slip() {
    let started = Instant::now();
    let (world, result) = scripted_lift(true, SIDE_GRASP);
    let wall_s = started.elapsed().as_secs_f64();
    println!(
        "squeeze-lift trial: {result:?}; {:.2} ms of wall time per 20 ms period",
        wall_s / world.sim_time_s() * 20.0
    );
    assert!(
        result.squeeze_force_n.iter().all(|f| *f > 20.0),
        "squeeze pressed only {:?} N",
        result.squeeze_force_n
    );
    assert!(result.lift_m > 0.05, "box rose only {} m", result.lift_m);
    assert!(
        // "No slip": under 5 mm of box motion relative to the palm over the 2 s hold (the
        // servos settle under the 2 kg load by a few millimetres).
        result.slip_during_hold_m < 5e-3,
        "box slipped {} m in the hands during the hold",
        result.slip_during_hold_m
    );
    assert!(!result.on_table);
    assert!(
        world.robot_contacts() >= 4,
        "{} contacts",
        world.robot_contacts()
    );
}

#[test]
fn box_touched_but_not_squeezed_stays_on_the_table_when_the_palms_rise() {
    let (world, result) = scripted_lift(false, SIDE_GRASP);
    assert!(
        result.lift_m < 0.01,
        "box rose {} m without a squeeze",
        result.lift_m
    );
    assert!(result.on_table, "box left the table");
    let palm_rise = world.palm_in_torso(Side::Left).translation.z - SIDE_GRASP.z_m;
    assert!(palm_rise > 0.05, "palms rose only {palm_rise} m");
}

#[test]
fn bad_commands_are_rejected_and_the_previous_targets_kept() {
    let mut world = SimWorld::new(SceneConfig::default()).expect("builds");
    let before = world.targets();
    let mut command = JointCommand {
        header: Header::default(),
        state_seq: 0,
        position_rad: before,
        mode: CommandMode::Position as u32,
        executor_state: 0,
    };
    command.position_rad[3] = f64::NAN;
    let error = world.apply_command(&command).unwrap_err();
    assert!(error.to_string().contains("left_elbow_joint"), "{error}");
    command.position_rad[3] = 9.0;
    let error = world.apply_command(&command).unwrap_err();
    assert!(error.to_string().contains("above its limit"), "{error}");
    command.position_rad = before;
    command.mode = 7;
    assert!(world.apply_command(&command).is_err());
    assert_eq!(world.targets(), before);
    assert_eq!(world.rejected_commands(), 3);
    command.mode = CommandMode::Hold as u32;
    command.position_rad[3] = 1.0;
    world
        .apply_command(&command)
        .expect("a Hold command is tracked");
    assert_eq!(world.targets()[3], 1.0);
    assert!(world.step_period(0.0205).is_err());
}

#[test]
fn the_same_scene_and_commands_give_the_same_states_bit_for_bit() {
    let run = || {
        let mut world = SimWorld::new(SceneConfig::default()).expect("builds");
        let mut q = world.targets();
        let mut states = Vec::new();
        for k in 0..60 {
            q[1] = 0.01 * k as f64;
            q[15] = 0.02 * k as f64;
            world.set_targets(&q).expect("within limits");
            world.step_period(CONTROL_PERIOD_S).expect("whole period");
            let mut state = zero_state();
            world.fill_joint_state(&mut state);
            states.push(state);
        }
        (states, world.object_in_torso())
    };
    let (a, object_a) = run();
    let (b, object_b) = run();
    assert_eq!(a, b);
    assert_eq!(object_a, object_b);
}

#[test]
fn every_object_kind_rests_still_on_the_table() {
    let shapes = [
        ObjectShape::Ball { radius_m: 0.12 },
        ObjectShape::Barrel {
            radius_m: 0.15,
            height_m: 0.35,
        },
        ObjectShape::Bucket(bdg_sim::VesselSpec {
            top_radius_m: 0.16,
            bottom_radius_m: 0.13,
            height_m: 0.26,
            wall_thickness_m: 0.008,
            wall_segments: 16,
        }),
        ObjectShape::Basin(bdg_sim::VesselSpec {
            top_radius_m: 0.22,
            bottom_radius_m: 0.16,
            height_m: 0.12,
            wall_thickness_m: 0.006,
            wall_segments: 20,
        }),
    ];
    for shape in shapes {
        let mut scene = SceneConfig::default();
        scene.object.shape = shape.clone();
        scene.object.mass_kg = 1.0;
        let mut world = SimWorld::new(scene).expect("builds");
        let start = world.object_in_torso();
        hold(&mut world, 50);
        let moved = (world.object_in_torso().translation.vector - start.translation.vector).norm();
        assert!(moved < 2e-3, "{shape:?} moved {moved} m at rest");
        assert!(world.object_on_table(), "{shape:?} is not on the table");
        assert_eq!(world.robot_contacts(), 0);
    }
}
