//! The arms' IK: random reachable palm poses, seeds, position-only targets, joint limits, the
//! damped least-squares step, and bad or unreachable targets.

mod common;

use std::time::Instant;

use bdg_model::{IkError, IkParams, ARM_JOINTS};
use common::{own_model, position_distance, random_arm_q, rotation_angle_between};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3, Vector6};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use shm_schema::Side;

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
