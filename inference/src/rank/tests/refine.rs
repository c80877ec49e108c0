//! The refinement on the box of the ranking tests: a sample tilted off the faces and short of
//! them is turned and moved onto them, a palm over the top is lowered under it, and what
//! cannot be refined keeps the sample's joints.

use super::*;
use crate::rank::{refine_sample, refined_samples, Kept, RefineConfig};
use bdg_model::grasp::PalmTilt;

/// Each palm's origin and normal for the goal `q`.
fn palms(model: &RobotModel, q: &[f64; DOF]) -> [(Vector3<f64>, Vector3<f64>); 2] {
    Side::BOTH.map(|side| {
        let palm = model.arm(side).palm_pose(&arm_q(side, q));
        (palm.translation.vector, palm.rotation * Vector3::z())
    })
}

/// The palms 5 cm off the faces, both wrists pitched down 0.3 rad and yawed 0.15 rad: what
/// the network's misses look like (palms tilted ~20° and turned off the face, short of it).
fn tilted_off_the_faces(model: &RobotModel) -> [f64; DOF] {
    let mut q = grasp_off_the_faces(model);
    q[LEFT_WRIST_PITCH] -= 0.3;
    q[RIGHT_WRIST_PITCH] -= 0.3;
    q[LEFT_WRIST_PITCH + 1] += 0.15;
    q[RIGHT_WRIST_PITCH + 1] -= 0.15;
    q
}

#[test]
fn a_palm_tilted_and_short_of_the_face_is_turned_and_moved_onto_it_under_the_top() {
    let model = model();
    let geometry = box_geometry(0.0);
    let config = RefineConfig::default();
    let original = sample(tilted_off_the_faces(&model));
    let before = palms(&model, &original.joints_rad);
    for (side, (position, normal)) in before.into_iter().enumerate() {
        assert!(
            normal.z.abs() > 0.08,
            "side {side}: the sample is tilted: {normal:?}"
        );
        // and turned in plan off the face (a level-only refinement would keep that).
        let level = Vector3::new(normal.x, normal.y, 0.0).normalize();
        assert!(level.y.abs() < 0.99, "side {side}: {level:?}");
        let off = contact::distance_bound_m(&geometry, &position);
        assert!(off > 0.04, "the sample stands off the face: {off} m");
    }
    let (refined, report) = refine_sample(&model, &geometry, &config, &original);
    assert_eq!(report.moved, [true, true], "{report:?}");
    assert_eq!(report.kept_because, [None, None]);
    validate_goal(&refined.joints_rad).expect("inside the limits");
    for (side, ((position, normal), (was_at, was_facing))) in palms(&model, &refined.joints_rad)
        .into_iter()
        .zip(before)
        .enumerate()
    {
        // On the face's normal (the box is square to the torso: ∓y) to the IK's orientation
        // tolerance (0.01 rad), the face the sample's palm faced.
        let face = if side == 0 {
            -Vector3::y()
        } else {
            Vector3::y()
        };
        assert!(normal.angle(&face) < 0.012, "side {side}: {normal:?}");
        assert!(was_facing.dot(&face) > 0.9, "side {side}");
        let off = contact::distance_bound_m(&geometry, &position);
        assert!(
            (off - config.clearance_m).abs() < 0.002,
            "side {side}: {off} m off the face, not {}",
            config.clearance_m
        );
        // At the analytic grasp's height under the top; along the face where the sample was.
        let height = geometry.top_z_m - config.below_top_m;
        assert!(
            (position.z - height).abs() < 0.002,
            "side {side}: {} m, not {height} m",
            position.z
        );
        assert!((position.x - was_at.x).abs() < 0.01, "side {side}");
        assert!(report.turn_rad[side] > 0.15 && report.shift_m[side] > 0.03);
    }
    // The hands are the sample's.
    assert_eq!(refined.joints_rad[14..], original.joints_rad[14..]);
    // The ranking accepts the refined copy and scores it above the sample it came from.
    let copies = refined_samples(
        &model,
        &box_cloud(),
        &config,
        std::slice::from_ref(&original),
    );
    assert_eq!(copies.len(), 1);
    assert_eq!(copies[0].from, 0);
    let ranked = rank(
        &model,
        &box_cloud(),
        &[original.clone(), copies[0].sample.clone()],
        &RankConfig::default(),
    )
    .expect("config");
    let copy = ranked.iter().find(|c| c.sample == 1).expect("ranked");
    assert!(copy.accepted(), "{copy:#?}");
    assert_eq!(ranked[0].sample, 1, "{ranked:#?}");
}

#[test]
fn a_palm_over_the_top_or_low_on_the_face_is_put_under_the_top() {
    let model = model();
    let geometry = box_geometry(0.0);
    let config = RefineConfig::default();
    // The analytic grasp with its palms 3 cm over the top edge, then 6 cm under it.
    for palm_below_top_m in [-0.03, 0.06] {
        let mut rules = GraspRules::default();
        for tilt in rules.tilts.iter_mut() {
            *tilt = PalmTilt {
                palm_below_top_m,
                ..*tilt
            };
        }
        let q = analytic_grasp(&model, &geometry, &rules)
            .expect("reachable")
            .joints_rad;
        for (position, _) in palms(&model, &q) {
            let depth = geometry.top_z_m - position.z;
            assert!((depth - palm_below_top_m).abs() < 0.002, "{depth}");
        }
        let (refined, report) = refine_sample(&model, &geometry, &config, &sample(q));
        assert_eq!(report.moved, [true, true], "{palm_below_top_m}: {report:?}");
        for (position, normal) in palms(&model, &refined.joints_rad) {
            let depth = geometry.top_z_m - position.z;
            assert!(
                (depth - config.below_top_m).abs() < 0.002,
                "from {palm_below_top_m}: {depth} m under the top, not {}",
                config.below_top_m
            );
            let off = contact::distance_bound_m(&geometry, &position);
            assert!(
                (off - config.clearance_m).abs() < 0.002,
                "{off} m off the face"
            );
            assert!(normal.z.abs() < 0.012, "{normal:?}");
        }
    }
}

#[test]
fn a_palm_on_a_ball_is_put_at_its_equator_facing_its_centre() {
    let model = model();
    let ball = ObjectGeometry::ball(Vector3::new(0.45, 0.0, 0.12), 0.12).expect("ball");
    let mut q = analytic_grasp(&model, &ball, &GraspRules::default())
        .expect("the ball is graspable")
        .joints_rad;
    q[LEFT_WRIST_PITCH] -= 0.25;
    q[RIGHT_WRIST_PITCH] -= 0.25;
    for (position, normal) in palms(&model, &q) {
        assert!(normal.z.abs() > 0.1, "tilted: {normal:?}");
        assert!(
            (position.z - 0.12).abs() > 0.005,
            "off the equator: {position:?}"
        );
    }
    let config = RefineConfig::default();
    let (refined, report) = refine_sample(&model, &ball, &config, &sample(q));
    assert_eq!(report.moved, [true, true], "{report:?}");
    for (position, normal) in palms(&model, &refined.joints_rad) {
        assert!((position.z - 0.12).abs() < 0.002, "{position:?}");
        let to_centre = (ball.centroid_in_torso - position).normalize();
        assert!(normal.angle(&to_centre) < 0.012, "{normal:?}");
        let off = (ball.centroid_in_torso - position).norm() - 0.12;
        assert!(
            (off - config.clearance_m).abs() < 0.002,
            "{off} m off the ball"
        );
    }
}

#[test]
fn what_cannot_be_refined_keeps_the_samples_joints_and_says_why() {
    let model = model();
    let geometry = box_geometry(0.0);
    let tilted = sample(tilted_off_the_faces(&model));
    // A normal that would have to turn more than allowed.
    let strict = RefineConfig {
        max_turn_rad: 0.05,
        ..RefineConfig::default()
    };
    let (kept, report) = refine_sample(&model, &geometry, &strict, &tilted);
    assert_eq!(report.moved, [false, false]);
    assert_eq!(report.kept_because, [Some(Kept::TurnTooLarge); 2]);
    assert_eq!(kept, tilted);
    // A face farther than a palm may be moved.
    let short = RefineConfig {
        max_shift_m: 0.02,
        ..RefineConfig::default()
    };
    let (kept, report) = refine_sample(&model, &geometry, &short, &tilted);
    assert_eq!(report.kept_because, [Some(Kept::FaceOutOfReach); 2]);
    assert_eq!(kept, tilted);
    // A palm whose level normal misses the object: the box moved 1 m away.
    let far = ObjectGeometry::upright_box(Vector3::new(1.45, 0.0, 0.125), [0.30, 0.40, 0.25], 0.0)
        .expect("box");
    let (kept, report) = refine_sample(&model, &far, &RefineConfig::default(), &tilted);
    assert_eq!(report.moved, [false, false], "{report:?}");
    assert_eq!(kept, tilted);
    // A non-finite sample is returned as it is: still invalid, never made into a pose.
    let mut broken = tilted.clone();
    broken.joints_rad[3] = f64::NAN;
    broken.invalid = Some("joint 3 is NaN".into());
    let (kept, report) = refine_sample(&model, &geometry, &RefineConfig::default(), &broken);
    assert_eq!(kept.invalid, broken.invalid);
    assert!(kept.joints_rad[3].is_nan());
    assert_eq!(report.moved, [false, false]);
    // No solid in the cloud: no copies.
    assert!(refined_samples(
        &model,
        &[[0.4, 0.0, 0.1]],
        &RefineConfig::default(),
        &[tilted]
    )
    .is_empty());
    // Bounds out of range are refused, naming the field.
    for (config, field) in [
        (
            RefineConfig {
                clearance_m: f64::NAN,
                ..RefineConfig::default()
            },
            "clearance_m",
        ),
        (
            RefineConfig {
                max_shift_m: -0.01,
                ..RefineConfig::default()
            },
            "max_shift_m",
        ),
    ] {
        let error = config.validate().expect_err(field);
        assert!(error.to_string().contains(field), "{error}");
    }
}
