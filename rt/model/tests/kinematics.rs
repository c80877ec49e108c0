//! Kinematics of the robot model: our URDF against the vendor's, the Jacobian against finite
//! differences, palm frames, bad URDFs, and no allocation in the per-cycle functions. The IK is
//! in `ik.rs`.

mod common;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::HashMap;

use bdg_model::{
    palm_in_hand_base, IkError, IkParams, ModelError, RobotModel, ARM_JOINTS, JOINT_NAMES_26,
};
use common::{
    own_model, position_distance, random_arm_q, random_q26, rotation_angle_between,
    vendor_urdf_path,
};
use nalgebra::{Isometry3, Vector3, Vector6};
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
