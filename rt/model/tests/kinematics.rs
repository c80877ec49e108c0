//! Kinematics of the robot model: our URDF against the vendor's, the Jacobian against finite
//! differences, and the IK on random reachable targets and on bad input.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::HashMap;
use std::path::PathBuf;
use std::time::Instant;

use bdg_model::{
    palm_in_hand_base, ArmChain, IkError, IkParams, ModelError, RobotModel, ARM_JOINTS,
    JOINT_NAMES_26, VENDOR_URDF_ENV,
};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use shm_schema::{Side, DOF};

/// Counts heap allocations per thread, so that tests running in parallel do not disturb each
/// other's counts.
struct CountingAllocator;

thread_local! {
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

// SAFETY: forwards every call to the system allocator unchanged; the counter is a thread-local
// Cell that never allocates.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|count| count.set(count.get() + 1));
        // SAFETY: same contract as our caller's.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as our caller's.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let _ = ALLOCATIONS.try_with(|count| count.set(count.get() + 1));
        // SAFETY: same contract as our caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

fn allocations_on_this_thread() -> usize {
    ALLOCATIONS.with(Cell::get)
}

fn own_model() -> RobotModel {
    RobotModel::own().expect("the embedded model loads")
}

/// The vendor URDF from `BDG_VENDOR_URDF`, or `None` (with a notice) where it is not set.
fn vendor_urdf_path() -> Option<PathBuf> {
    match std::env::var_os(VENDOR_URDF_ENV) {
        Some(path) => Some(PathBuf::from(path)),
        None => {
            eprintln!("{VENDOR_URDF_ENV} is not set: skipping the comparison with the vendor URDF");
            None
        }
    }
}

fn random_q26(model: &RobotModel, rng: &mut ChaCha8Rng) -> [f64; DOF] {
    let limits = model.limits_26();
    std::array::from_fn(|i| rng.random_range(limits[i].lower_rad..=limits[i].upper_rad))
}

fn random_arm_q(arm: &ArmChain, rng: &mut ChaCha8Rng) -> [f64; ARM_JOINTS] {
    let limits = arm.limits();
    std::array::from_fn(|i| rng.random_range(limits[i].lower_rad..=limits[i].upper_rad))
}

fn rotation_angle_between(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    a.rotation.angle_to(&b.rotation)
}

fn position_distance(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

#[test]
fn fk_matches_vendor_urdf_on_1000_random_configurations() {
    let Some(vendor_path) = vendor_urdf_path() else {
        return;
    };
    let vendor = RobotModel::from_urdf_path(&vendor_path).expect("the vendor URDF loads");
    let ours = own_model();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut compared_links = 0;
    let mut worst_position_m: f64 = 0.0;
    let mut worst_rotation_rad: f64 = 0.0;
    for _ in 0..1000 {
        let q26 = random_q26(&ours, &mut rng);
        let joint_map = RobotModel::joint_map_26(&q26);
        let our_poses = ours.all_link_poses(&joint_map);
        let vendor_poses = vendor.all_link_poses(&joint_map);
        compared_links = 0;
        for (link, our_pose) in &our_poses {
            let Some(vendor_pose) = vendor_poses.get(link) else {
                continue;
            };
            compared_links += 1;
            let position_m = position_distance(our_pose, vendor_pose);
            let rotation_rad = rotation_angle_between(our_pose, vendor_pose);
            worst_position_m = worst_position_m.max(position_m);
            worst_rotation_rad = worst_rotation_rad.max(rotation_rad);
            assert!(
                position_m < 1e-3 && rotation_rad < 0.01,
                "link {link} differs by {position_m:.6} m, {rotation_rad:.6} rad at q = {q26:?}"
            );
        }
        for side in Side::BOTH {
            let arm_q = bdg_model::arm_q(side, &q26);
            let base_link = format!("{}_base_link", side.prefix());
            let palm_from_tree = our_poses[&base_link] * palm_in_hand_base(side);
            for model in [&ours, &vendor] {
                let palm_from_chain = model.arm(side).palm_pose(&arm_q);
                assert!(position_distance(&palm_from_chain, &palm_from_tree) < 1e-9);
                assert!(rotation_angle_between(&palm_from_chain, &palm_from_tree) < 1e-9);
            }
        }
    }
    // At least the torso and both arms' 8 links; with our file, every link (hands and pads too).
    assert!(
        compared_links >= 17,
        "only {compared_links} links in common"
    );
    println!(
        "{compared_links} links compared, worst {worst_position_m:.2e} m, {worst_rotation_rad:.2e} rad"
    );
}

#[test]
fn own_model_has_the_26_joints_with_vendor_limits_and_hardware_hand_speed() {
    let model = own_model();
    let limits = model.limits_26();
    assert_eq!(limits, shm_schema::JOINT_LIMITS);
    for (index, name) in JOINT_NAMES_26.iter().enumerate() {
        assert_eq!(RobotModel::joint_name(index), Some(*name));
    }
    assert_eq!(RobotModel::joint_name(DOF), None);
    for i in Side::Left.hand().start..DOF {
        assert_eq!(limits[i].velocity_rad_s, 2.4, "{}", JOINT_NAMES_26[i]);
    }
    for side in Side::BOTH {
        let arm = model.arm(side);
        assert_eq!(arm.side(), side);
        for (joint, name) in arm.joints().iter().zip(&JOINT_NAMES_26[side.arm()]) {
            assert_eq!(joint.name, *name);
        }
        assert_eq!(arm.limits().as_slice(), &limits[side.arm()]);
    }
}

#[test]
fn jacobian_matches_finite_differences() {
    let model = own_model();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let step_rad = 1e-6;
    for side in Side::BOTH {
        let arm = model.arm(side);
        for _ in 0..100 {
            let q = random_arm_q(arm, &mut rng);
            let jacobian = arm.jacobian(&q);
            let palm = arm.palm_pose(&q);
            for joint in 0..ARM_JOINTS {
                let mut plus = q;
                plus[joint] += step_rad;
                let mut minus = q;
                minus[joint] -= step_rad;
                let palm_plus = arm.palm_pose(&plus);
                let palm_minus = arm.palm_pose(&minus);
                let linear = (palm_plus.translation.vector - palm_minus.translation.vector)
                    / (2.0 * step_rad);
                let angular = (palm_plus.rotation * palm_minus.rotation.inverse()).scaled_axis()
                    / (2.0 * step_rad);
                let column = jacobian.column(joint);
                let linear_gap = (column.fixed_rows::<3>(0) - linear).norm();
                let angular_gap = (column.fixed_rows::<3>(3) - angular).norm();
                assert!(
                    linear_gap < 1e-6 && angular_gap < 1e-6,
                    "{side:?} joint {joint}: linear gap {linear_gap:.2e}, angular gap {angular_gap:.2e} at {q:?} \
                     (palm at {:?})",
                    palm.translation.vector
                );
            }
        }
    }
}

#[test]
fn the_palm_wrench_is_recovered_from_the_joint_torques_that_balance_it() {
    let model = own_model();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut checked = 0;
    for side in Side::BOTH {
        let arm = model.arm(side);
        for _ in 0..200 {
            let q = random_arm_q(arm, &mut rng);
            let jacobian = arm.jacobian(&q);
            // Skip near-singular poses, where no wrench is observable in every direction.
            let smallest = jacobian.svd(false, false).singular_values.min();
            if smallest < 0.05 {
                continue;
            }
            let wrench = Vector6::from_fn(|_, _| rng.random_range(-30.0..30.0));
            // The servos hold the arm still against the wrench: τ = -Jᵀ w.
            let torque = -(jacobian.transpose() * wrench);
            let mut torque_nm = [0.0; ARM_JOINTS];
            torque_nm.copy_from_slice(torque.as_slice());
            let recovered = arm
                .palm_wrench_from_torques(&q, &torque_nm)
                .expect("a regular pose");
            assert!(
                (recovered - wrench).norm() < 1e-3 * wrench.norm().max(1.0),
                "{side:?}: {recovered:?} vs {wrench:?}"
            );
            checked += 1;
        }
        let q = [0.3; ARM_JOINTS];
        let mut torque_nm = [1.0; ARM_JOINTS];
        torque_nm[2] = f64::NAN;
        assert_eq!(arm.palm_wrench_from_torques(&q, &torque_nm), None);
    }
    assert!(checked > 200, "only {checked} regular poses");
}

#[test]
fn ik_reaches_100_random_reachable_palm_poses_within_1mm() {
    let model = own_model();
    let params = IkParams::default();
    let seed = [0.0; ARM_JOINTS];
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for side in Side::BOTH {
        let arm = model.arm(side);
        let mut total_iterations = 0;
        let mut total_seeds = 0;
        let mut worst_iterations = 0;
        let mut solve_time = std::time::Duration::ZERO;
        let mut worst_solve_time = std::time::Duration::ZERO;
        for case in 0..100 {
            let q_target = random_arm_q(arm, &mut rng);
            let target = arm.palm_pose(&q_target);
            let started = Instant::now();
            let solution = arm.ik(&target, &seed, &params).unwrap_or_else(|error| {
                panic!("{side:?} case {case}: {error} (target q {q_target:?})")
            });
            solve_time += started.elapsed();
            worst_solve_time = worst_solve_time.max(started.elapsed());
            let reached = arm.palm_pose(&solution.q);
            assert!(
                arm.within_limits(&solution.q),
                "{side:?} case {case}: {:?}",
                solution.q
            );
            assert!(
                position_distance(&reached, &target) < 1e-3,
                "{side:?} case {case}"
            );
            assert!(
                rotation_angle_between(&reached, &target) < 0.01,
                "{side:?} case {case}"
            );
            total_iterations += solution.iterations;
            total_seeds += solution.seeds_tried;
            worst_iterations = worst_iterations.max(solution.iterations);
        }
        println!(
            "{side:?}: 100/100 reached; mean {:.1} iterations (worst {worst_iterations}), mean {:.2} seeds, \
             mean {:.1} µs per ik() (worst {:.1} µs)",
            total_iterations as f64 / 100.0,
            total_seeds as f64 / 100.0,
            solve_time.as_secs_f64() * 1e6 / 100.0,
            worst_solve_time.as_secs_f64() * 1e6
        );
    }
}

#[test]
fn ik_from_a_nearby_seed_stays_near_it() {
    let model = own_model();
    let arm = model.arm(Side::Left);
    let q_start = [-0.3, 0.3, 0.1, 1.2, 0.2, 0.1, -0.1];
    let palm = arm.palm_pose(&q_start);
    let target = Isometry3::from_parts(
        Translation3::from(palm.translation.vector + Vector3::new(0.02, -0.01, 0.01)),
        palm.rotation,
    );
    let solution = arm
        .ik(&target, &q_start, &IkParams::default())
        .expect("a 2.4 cm move is reachable");
    assert_eq!(solution.seeds_tried, 1);
    let largest_change = q_start
        .iter()
        .zip(&solution.q)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        largest_change < 0.3,
        "moved a joint by {largest_change} rad"
    );
}

#[test]
fn ik_position_only_ignores_orientation() {
    let model = own_model();
    let arm = model.arm(Side::Right);
    let palm = arm.palm_pose(&[-0.4, -0.2, 0.0, 1.0, 0.0, 0.0, 0.0]);
    let target = Isometry3::from_parts(
        palm.translation,
        UnitQuaternion::from_euler_angles(3.0, 0.0, 0.0),
    );
    let solution = arm
        .ik(&target, &[0.0; ARM_JOINTS], &IkParams::position_only())
        .expect("the position alone is reachable");
    assert!(solution.position_error_m < 1e-4);
}

#[test]
fn ik_rejects_non_finite_target() {
    let model = own_model();
    let arm = model.arm(Side::Left);
    let seed = [0.0; ARM_JOINTS];
    let nan_position = Isometry3::translation(0.3, f64::NAN, 0.1);
    let error = arm
        .ik(&nan_position, &seed, &IkParams::default())
        .unwrap_err();
    assert!(matches!(error, IkError::NonFiniteTarget { .. }), "{error}");
    assert!(error.to_string().contains("NaN"), "{error}");
    let infinite = Isometry3::translation(f64::INFINITY, 0.0, 0.0);
    assert!(matches!(
        arm.ik(&infinite, &seed, &IkParams::default()),
        Err(IkError::NonFiniteTarget { .. })
    ));
    let nan_seed = [0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0];
    assert!(matches!(
        arm.ik(&arm.palm_pose(&seed), &nan_seed, &IkParams::default()),
        Err(IkError::NonFiniteSeed { index: 2, .. })
    ));
    let bad_params = IkParams {
        damping: -1.0,
        ..IkParams::default()
    };
    assert!(matches!(
        arm.ik(&arm.palm_pose(&seed), &seed, &bad_params),
        Err(IkError::InvalidParams {
            name: "damping",
            ..
        })
    ));
}

#[test]
fn ik_reports_the_residual_of_an_unreachable_target() {
    let model = own_model();
    let arm = model.arm(Side::Right);
    let far_away = Isometry3::translation(2.0, -0.3, 0.4);
    let started = Instant::now();
    let result = arm.ik(&far_away, &[0.0; ARM_JOINTS], &IkParams::default());
    println!(
        "unreachable target: gave up after {:.0} µs",
        started.elapsed().as_secs_f64() * 1e6
    );
    match result {
        Err(IkError::Unreachable {
            position_error_m,
            best_q,
            ..
        }) => {
            // The arm is well under a metre long, so the best it can do is still > 1 m short.
            assert!(position_error_m > 1.0, "residual {position_error_m} m");
            assert!(arm.within_limits(&best_q));
            let residual =
                (arm.palm_pose(&best_q).translation.vector - far_away.translation.vector).norm();
            assert!((residual - position_error_m).abs() < 1e-12);
        }
        other => panic!("expected Unreachable, got {other:?}"),
    }
}

#[test]
fn ik_respects_joint_limits() {
    let model = own_model();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for side in Side::BOTH {
        let arm = model.arm(side);
        let limits = arm.limits();
        for _ in 0..30 {
            // A target just reachable with the wrist pitch on its limit, from a seed far outside
            // the limits: every answer, and the best guess of a failure, must lie within them.
            let mut q_target = random_arm_q(arm, &mut rng);
            q_target[5] = limits[5].upper_rad;
            let target = arm.palm_pose(&q_target);
            let seed: [f64; ARM_JOINTS] = std::array::from_fn(|i| limits[i].upper_rad + 1.0);
            match arm.ik(&target, &seed, &IkParams::default()) {
                Ok(solution) => assert!(arm.within_limits(&solution.q), "{:?}", solution.q),
                Err(IkError::Unreachable { best_q, .. }) => assert!(arm.within_limits(&best_q)),
                Err(other) => panic!("{other}"),
            }
            // A target beyond the reach of the limited wrist: rotate the palm by 1.5 rad about
            // its normal only, which the arm may or may not manage; either way within limits.
            let twisted = target * UnitQuaternion::from_euler_angles(0.0, 0.0, 1.5);
            match arm.ik(&twisted, &q_target, &IkParams::default()) {
                Ok(solution) => assert!(arm.within_limits(&solution.q)),
                Err(IkError::Unreachable { best_q, .. }) => assert!(arm.within_limits(&best_q)),
                Err(other) => panic!("{other}"),
            }
        }
    }
}

#[test]
fn dls_step_follows_a_small_twist_and_stays_within_limits() {
    let model = own_model();
    let arm = model.arm(Side::Left);
    let q = [-0.4, 0.3, 0.0, 1.0, 0.0, 0.0, 0.0];
    let palm = arm.palm_pose(&q);
    // 2 mm towards the body midline in one 20 ms cycle (0.1 m/s).
    let twist = Vector6::new(0.0, -0.002, 0.0, 0.0, 0.0, 0.0);
    let delta = arm.dls_step(&q, &twist, 0.01);
    let moved: [f64; ARM_JOINTS] = std::array::from_fn(|i| q[i] + delta[i]);
    let palm_after = arm.palm_pose(&moved);
    let displacement = palm_after.translation.vector - palm.translation.vector;
    assert!(
        (displacement - Vector3::new(0.0, -0.002, 0.0)).norm() < 1e-4,
        "{displacement:?}"
    );
    assert!(rotation_angle_between(&palm, &palm_after) < 1e-3);

    // At a limit the step never leaves it.
    let limits = arm.limits();
    let mut at_limit = q;
    at_limit[5] = limits[5].upper_rad;
    for axis in 0..6 {
        let mut twist = Vector6::zeros();
        twist[axis] = 0.01;
        let delta = arm.dls_step(&at_limit, &twist, 0.01);
        let moved: [f64; ARM_JOINTS] = std::array::from_fn(|i| at_limit[i] + delta[i]);
        assert!(arm.within_limits(&moved));
    }
    let nan_twist = Vector6::new(f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0);
    assert_eq!(arm.dls_step(&q, &nan_twist, 0.01), [0.0; ARM_JOINTS]);

    let started = Instant::now();
    let mut q_walk = q;
    let loops = 100_000;
    for _ in 0..loops {
        let delta = arm.dls_step(&q_walk, &twist, 0.01);
        for (value, step) in q_walk.iter_mut().zip(delta) {
            *value += step * 1e-3;
        }
    }
    println!(
        "dls_step: {:.2} µs per call",
        started.elapsed().as_secs_f64() * 1e6 / loops as f64
    );
}

#[test]
fn missing_joint_is_a_clear_error() {
    let urdf = bdg_model::OWN_URDF.replace("\"left_elbow_joint\"", "\"left_elbow_jnt\"");
    match RobotModel::from_urdf_str(&urdf) {
        Err(error @ ModelError::MissingJoint { .. }) => {
            assert_eq!(
                error.to_string(),
                "joint left_elbow_joint is missing from the URDF"
            );
        }
        other => panic!("expected MissingJoint, got {other:?}"),
    }
}

#[test]
fn bad_urdfs_are_clear_errors() {
    let own = bdg_model::OWN_URDF;
    let not_xml = RobotModel::from_urdf_str("<robot name=\"x\"><link").unwrap_err();
    assert!(matches!(not_xml, ModelError::Parse { .. }), "{not_xml}");
    let missing_file =
        RobotModel::from_urdf_path(std::path::Path::new("/no/such/robot.urdf")).unwrap_err();
    assert!(
        missing_file.to_string().contains("/no/such/robot.urdf"),
        "{missing_file}"
    );

    let continuous = own.replacen(
        "<joint name=\"right_wrist_yaw_joint\" type=\"revolute\"",
        "<joint name=\"right_wrist_yaw_joint\" type=\"continuous\"",
        1,
    );
    assert_ne!(continuous, own, "test edit did not apply");
    match RobotModel::from_urdf_str(&continuous) {
        Err(ModelError::WrongJointType { joint, found, .. }) => {
            assert_eq!(joint, "right_wrist_yaw_joint");
            assert_eq!(found, "continuous");
        }
        other => panic!("expected WrongJointType, got {other:?}"),
    }

    let no_root = own.replace("\"torso_link\"", "\"chest_link\"");
    assert!(matches!(
        RobotModel::from_urdf_str(&no_root),
        Err(ModelError::MissingLink { name }) if name == "torso_link"
    ));
}

#[test]
fn palm_frame_is_the_documented_offset_on_both_hands() {
    for side in Side::BOTH {
        let palm = palm_in_hand_base(side);
        assert!((palm.translation.vector - Vector3::new(0.0, 0.0125, 0.10)).norm() < 1e-12);
        assert!(
            (palm.rotation * Vector3::z() - Vector3::y()).norm() < 1e-12,
            "normal = base +y"
        );
        assert!(
            (palm.rotation * Vector3::x() - Vector3::z()).norm() < 1e-12,
            "fingers = base +z"
        );
    }
}

#[test]
fn palm_frame_sits_on_the_palm_pad_with_the_thumb_in_front_on_both_hands() {
    let model = own_model();
    let poses = model.all_link_poses(&HashMap::new());
    for side in Side::BOTH {
        let prefix = side.prefix();
        let palm = poses[&format!("{prefix}_base_link")] * palm_in_hand_base(side);
        let in_palm =
            |link: &str| palm.inverse_transform_point(&poses[link].translation.vector.into());
        // The palm tactile pad lies in the palm plane, towards the fingers from the origin.
        let pad = in_palm(&format!("{prefix}_palm_force_sensor"));
        assert!(
            pad.z.abs() < 1e-3 && pad.x > 0.0 && pad.x < 0.03,
            "{side:?} pad at {pad:?}"
        );
        // The thumb base stands out on the normal's side; the finger bases are further along x.
        let thumb = in_palm(&format!("{prefix}_thumb_1"));
        assert!(thumb.z > 0.005, "{side:?} thumb at {thumb:?}");
        for finger in ["index", "middle", "ring", "little"] {
            let base = in_palm(&format!("{prefix}_{finger}_1"));
            assert!(
                base.x > 0.05 && base.z.abs() < 0.015,
                "{side:?} {finger} at {base:?}"
            );
        }
    }
    // At the zero pose (upper arms down, forearms forward) both palms face the midline with the
    // fingers forward and the thumbs up: the hands are mirror images.
    let zero = [0.0; ARM_JOINTS];
    let left = model.arm(Side::Left).palm_pose(&zero);
    let right = model.arm(Side::Right).palm_pose(&zero);
    for (palm, normal_y) in [(left, -1.0), (right, 1.0)] {
        assert!((palm.rotation * Vector3::z() - Vector3::new(0.0, normal_y, 0.0)).norm() < 1e-6);
        assert!((palm.rotation * Vector3::x() - Vector3::x()).norm() < 1e-6);
    }
    let thumb_up = |side: Side, palm: &Isometry3<f64>| {
        poses[&format!("{}_thumb_1", side.prefix())].translation.z > palm.translation.z
    };
    assert!(thumb_up(Side::Left, &left) && thumb_up(Side::Right, &right));
}

#[test]
fn palm_normals_face_each_other_in_a_hug_pose() {
    let model = own_model();
    // Arms forward and slightly out, elbows bent, the right arm the mirror image of the left
    // (roll and yaw joints change sign).
    let left_q = [-0.6, 0.25, 0.1, 0.9, 0.1, 0.0, 0.05];
    let right_q = [-0.6, -0.25, -0.1, 0.9, -0.1, 0.0, -0.05];
    let left = model.arm(Side::Left);
    let right = model.arm(Side::Right);
    let left_normal = left.palm_normal(&left_q);
    let right_normal = right.palm_normal(&right_q);
    assert!(left_normal.y < -0.8, "left palm normal {left_normal:?}");
    assert!(right_normal.y > 0.8, "right palm normal {right_normal:?}");
    let mirror = Vector3::new(1.0, -1.0, 1.0);
    assert!((left_normal.component_mul(&mirror) - right_normal).norm() < 1e-3);
    let left_palm = left.palm_pose(&left_q).translation.vector;
    let right_palm = right.palm_pose(&right_q).translation.vector;
    assert!((left_palm.component_mul(&mirror) - right_palm).norm() < 2e-3);
    assert!(left_palm.y > right_palm.y, "left palm on the left");
    // Each palm faces the other one.
    let left_to_right = (right_palm - left_palm).normalize();
    assert!(left_normal.dot(&left_to_right) > 0.8);
    assert!(right_normal.dot(&-left_to_right) > 0.8);
}

#[test]
fn all_link_poses_honours_mimic_joints() {
    let model = own_model();
    let thumb_bend_rad = 0.5;
    let mut joints = HashMap::new();
    joints.insert("left_thumb_2_joint".to_owned(), thumb_bend_rad);
    joints.insert("left_thumb_3_joint".to_owned(), 99.0); // ignored: it mimics thumb_2
    let poses = model.all_link_poses(&joints);
    // thumb_3 = 0.8024 · thumb_2, and thumb_4 = 0.9487 · thumb_3 (a mimic of a mimic).
    let thumb_3_rad = 0.8024 * thumb_bend_rad;
    let thumb_4_rad = 0.9487 * thumb_3_rad;
    let open = model.all_link_poses(&HashMap::new());
    let relative = |poses: &HashMap<String, Isometry3<f64>>, parent: &str, child: &str| {
        poses[parent].inverse() * poses[child]
    };
    for (parent, child, angle_rad) in [
        ("left_thumb_2", "left_thumb_3", thumb_3_rad),
        ("left_thumb_3", "left_thumb_4", thumb_4_rad),
    ] {
        let turned = relative(&open, parent, child)
            .rotation
            .angle_to(&relative(&poses, parent, child).rotation);
        assert!(
            (turned - angle_rad).abs() < 1e-9,
            "{child} turned {turned} rad, expected {angle_rad}"
        );
    }
}

#[test]
fn per_cycle_functions_do_not_allocate() {
    let model = own_model();
    let arm = model.arm(Side::Right);
    let q = [-0.4, -0.3, 0.1, 1.0, 0.1, 0.1, 0.1];
    let target = arm.palm_pose(&[-0.2, -0.5, 0.3, 0.8, -0.4, 0.3, -0.6]);
    let unreachable = Isometry3::translation(2.0, 0.0, 0.0);
    let twist = Vector6::new(0.001, 0.0, -0.001, 0.0, 0.01, 0.0);
    let params = IkParams::default();
    let before = allocations_on_this_thread();
    let mut checksum = 0.0;
    for _ in 0..10 {
        checksum += arm.palm_pose(&q).translation.x;
        checksum += arm.palm_normal(&q).x;
        checksum += arm.link_poses(&q)[7].translation.y;
        checksum += arm.jacobian(&q)[(0, 0)];
        checksum += arm.dls_step(&q, &twist, 0.02)[0];
        checksum += arm
            .ik(&target, &q, &params)
            .map_or(0.0, |solution| solution.q[0]);
        checksum += match arm.ik(&unreachable, &q, &params) {
            Err(IkError::Unreachable {
                position_error_m, ..
            }) => position_error_m,
            _ => 0.0,
        };
    }
    let allocations = allocations_on_this_thread() - before;
    let counter_works = std::hint::black_box(vec![checksum]);
    assert!(
        allocations_on_this_thread() > before + allocations,
        "{counter_works:?}"
    );
    assert!(checksum.is_finite());
    assert_eq!(
        allocations, 0,
        "per-cycle functions allocated {allocations} times"
    );
}
