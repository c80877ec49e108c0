//! The ranking on candidates built from geometry: the analytic grasp of a box (reachable,
//! opposed, on the surface) against candidates the executor could not run or that would hit
//! the table.

use super::*;
use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use nalgebra::Isometry3;
use nalgebra::Vector3;

/// The 30 × 40 × 25 cm box of the model's grasp tests, standing on a table at z = 0.
fn box_geometry(lowered_m: f64) -> ObjectGeometry {
    ObjectGeometry::upright_box(
        Vector3::new(0.45, 0.0, 0.125 - lowered_m),
        [0.30, 0.40, 0.25],
        0.0,
    )
    .expect("box")
}

/// Points on the box's top and four sides every 2 cm (what a full view would give).
fn box_cloud() -> Vec<[f32; 3]> {
    box_cloud_of_height(0.25)
}

/// The same footprint, `h` m tall.
fn box_cloud_of_height(h: f32) -> Vec<[f32; 3]> {
    let (cx, hx, hy) = (0.45f32, 0.15f32, 0.20f32);
    let steps = |length: f32| (0..=(length / 0.02).round() as usize).map(move |i| i as f32 * 0.02);
    let mut points = Vec::new();
    for x in steps(2.0 * hx) {
        for y in steps(2.0 * hy) {
            points.push([cx - hx + x, -hy + y, h]);
        }
    }
    for z in steps(h) {
        for x in steps(2.0 * hx) {
            points.push([cx - hx + x, -hy, z]);
            points.push([cx - hx + x, hy, z]);
        }
        for y in steps(2.0 * hy) {
            points.push([cx - hx, -hy + y, z]);
            points.push([cx + hx, -hy + y, z]);
        }
    }
    points
}

fn sample(joints_rad: [f64; DOF]) -> Sample {
    Sample {
        joints_rad,
        clipped: 0,
        invalid: None,
    }
}

fn model() -> RobotModel {
    RobotModel::own().expect("own model")
}

fn good_grasp(model: &RobotModel) -> [f64; DOF] {
    analytic_grasp(model, &box_geometry(0.0), &GraspRules::default())
        .expect("the box is graspable")
        .joints_rad
}

/// The analytic grasp of the box with its palms 5 cm off the faces.
fn grasp_off_the_faces(model: &RobotModel) -> [f64; DOF] {
    let rules = GraspRules {
        clearance_m: 0.05,
        ..GraspRules::default()
    };
    analytic_grasp(model, &box_geometry(0.0), &rules)
        .expect("palms 5 cm off the faces are reachable")
        .joints_rad
}

/// The executor's own test arm whose pregrasp it cannot plan (rt/tests/outcomes.rs).
const UNPLANNABLE_LEFT_ARM: [f64; 7] = [-0.97, 3.03, -2.64, 2.32, 0.46, -0.21, -1.22];

/// The good grasp with the right palm turned to face the way the left one does (its back to
/// the box), by IK at the same place.
fn same_way_grasp(model: &RobotModel, good: &[f64; DOF]) -> [f64; DOF] {
    let left = model.arm(Side::Left).palm_pose(&arm_q(Side::Left, good));
    let right_arm = model.arm(Side::Right);
    let right = right_arm.palm_pose(&arm_q(Side::Right, good));
    let target = Isometry3::from_parts(right.translation, left.rotation);
    let solution = right_arm
        .ik(&target, &arm_q(Side::Right, good), &IkParams::default())
        .expect("the right palm can turn its back to the box");
    let mut q = *good;
    q[Side::Right.arm()].copy_from_slice(&solution.q);
    q
}

fn rejection_of(ranked: &[RankedCandidate], index: usize) -> String {
    ranked
        .iter()
        .find(|c| c.sample == index)
        .and_then(|c| c.rejection.clone())
        .unwrap_or_default()
}

#[test]
fn a_reachable_opposed_grasp_ranks_above_unreachable_same_way_and_under_table_ones() {
    let model = model();
    let good = good_grasp(&model);
    let mut unreachable = good;
    unreachable[Side::Left.arm()].copy_from_slice(&UNPLANNABLE_LEFT_ARM);
    let same_way = same_way_grasp(&model, &good);
    // The same grasp of the same box 22 cm lower: palms 2 cm over the table, fingers under it.
    let under_table = analytic_grasp(&model, &box_geometry(0.22), &GraspRules::default())
        .expect("the lowered box is reachable")
        .joints_rad;
    // The good one last, so that it can only come first by its rank.
    let samples = [unreachable, same_way, under_table, good].map(sample);
    let ranked = rank(&model, &box_cloud(), &samples, &RankConfig::default()).expect("config");

    assert_eq!(ranked.len(), 4);
    assert_eq!(ranked[0].sample, 3, "{ranked:#?}");
    assert!(ranked[0].accepted(), "{:?}", ranked[0].rejection);
    let terms = ranked[0].terms.expect("measured");
    assert!(terms.palms_opposed_cos > 0.99, "{terms:?}");
    assert!(terms.facing_cos.iter().all(|&c| c > 0.9), "{terms:?}");
    // The analytic grasp stops its palms 1 cm off the faces.
    assert!(
        terms.surface_distance_m.iter().all(|&d| d < 0.03),
        "{terms:?}"
    );
    assert!(terms.hand_clearance_m.iter().all(|&h| h > 0.0), "{terms:?}");
    assert_eq!(terms.pregrasp_solved, [true, true]);
    for candidate in &ranked[1..] {
        assert!(!candidate.accepted(), "{candidate:?}");
        assert!(candidate.score.is_finite(), "{candidate:?}");
    }
    let why = rejection_of(&ranked, 0);
    assert!(why.contains("left pregrasp") && why.contains(" m"), "{why}");
    let why = rejection_of(&ranked, 1);
    assert!(why.contains("do not face each other"), "{why}");
    let why = rejection_of(&ranked, 2);
    assert!(
        why.contains("above the table") || why.contains("below the table"),
        "{why}"
    );
}

#[test]
fn among_accepted_grasps_the_one_on_the_surface_scores_higher() {
    let model = model();
    let good = good_grasp(&model);
    let off = grasp_off_the_faces(&model);
    let ranked = rank(
        &model,
        &box_cloud(),
        &[sample(off), sample(good)],
        &RankConfig::default(),
    )
    .expect("config");
    assert!(ranked.iter().all(RankedCandidate::accepted), "{ranked:#?}");
    assert_eq!(ranked[0].sample, 1, "{ranked:#?}");
    let far = ranked[1].terms.expect("measured").surface_distance_m;
    assert!(far.iter().all(|&d| d > 0.04), "{far:?}");
    assert!(ranked[0].score > ranked[1].score);
}

#[test]
fn a_palm_inside_the_object_is_rejected() {
    let model = model();
    // The grasp of a box half as wide and 10 cm lower, standing inside the seen one: its palms
    // are 9 cm inside the seen box's faces.
    let inner =
        ObjectGeometry::upright_box(Vector3::new(0.45, 0.0, 0.075), [0.30, 0.20, 0.15], 0.0)
            .expect("box");
    let inside = analytic_grasp(&model, &inner, &GraspRules::default())
        .expect("the inner box is graspable")
        .joints_rad;
    let good = good_grasp(&model);
    let ranked = rank(
        &model,
        &box_cloud(),
        &[sample(inside), sample(good)],
        &RankConfig::default(),
    )
    .expect("config");
    assert_eq!(ranked[0].sample, 1);
    assert!(ranked[0]
        .terms
        .expect("measured")
        .surface_ahead_m
        .iter()
        .all(|&a| a > 0.0));
    let why = rejection_of(&ranked, 0);
    assert!(
        why.contains("past the surface") && why.contains("inside the object"),
        "{why}"
    );
}

#[test]
fn a_non_finite_or_unclipped_sample_is_rejected_with_its_reason_and_ranks_last() {
    let model = model();
    let good = good_grasp(&model);
    let mut nan = good;
    nan[4] = f64::NAN;
    let invalid = Sample {
        joints_rad: nan,
        clipped: 0,
        invalid: Some("sample of joint left_wrist_roll_joint = NaN is not finite".into()),
    };
    let mut beyond = good;
    beyond[3] = 3.4;
    let samples = [invalid, sample(beyond), sample(good)];
    let ranked = rank(&model, &box_cloud(), &samples, &RankConfig::default()).expect("config");
    assert_eq!(ranked[0].sample, 2);
    assert!(ranked[0].accepted());
    let last = ranked.iter().find(|c| c.sample == 0).expect("ranked");
    assert!(last.terms.is_none());
    assert_eq!(last.score, f64::NEG_INFINITY);
    assert!(
        last.rejection
            .as_deref()
            .is_some_and(|why| why.contains("invalid") && why.contains("not finite")),
        "{last:?}"
    );
    let why = rejection_of(&ranked, 1);
    assert!(why.contains("above its limit 3.180 rad"), "{why}");
    // Neither of them ranks above a measured candidate.
    assert!(ranked[1..].iter().all(|c| c.terms.is_none()));
}

#[test]
fn the_table_is_the_clouds_lowest_points_unless_configured() {
    let model = model();
    let mut cloud = box_cloud();
    let ranker = Ranker::new(&model, RankConfig::default()).expect("config");
    let table = ranker.table_z_m(&cloud).expect("a table");
    assert!(table.abs() < 0.005, "{table}");
    // A box seen only from 10 cm up (its foot out of view) stands on no lower table than that.
    let cut: Vec<[f32; 3]> = cloud.iter().copied().filter(|p| p[2] >= 0.1).collect();
    let table_cut = ranker.table_z_m(&cut).expect("a table");
    assert!((0.1..0.13).contains(&table_cut), "{table_cut}");
    // One stray point far below does not drag the table down.
    cloud.push([0.45, 0.0, -0.5]);
    let table = ranker.table_z_m(&cloud).expect("a table");
    assert!(table.abs() < 0.005, "{table}");
    let configured = Ranker::new(
        &model,
        RankConfig {
            table_z_m: Some(0.3),
            ..RankConfig::default()
        },
    )
    .expect("config");
    assert_eq!(configured.table_z_m(&cloud), Some(0.3));
    // A table above the palms rejects the good grasp.
    let ranked = configured.rank(&cloud, &[sample(good_grasp(&model))]);
    assert!(ranked[0]
        .rejection
        .as_deref()
        .is_some_and(|w| w.contains("table")));
}

#[test]
fn the_table_under_a_ball_is_its_spheres_bottom_not_its_lowest_visible_point() {
    let model = model();
    // The upper half of a 15 cm ball resting on a table at z = 0: what a camera above sees.
    let (centre, radius) = (Vector3::new(0.45f64, 0.0, 0.15), 0.15f64);
    let mut cap = Vec::new();
    for i in 0..=12 {
        let elevation = std::f64::consts::FRAC_PI_2 * i as f64 / 12.0;
        for j in 0..36 {
            let azimuth = std::f64::consts::TAU * j as f64 / 36.0;
            let p = centre
                + radius
                    * Vector3::new(
                        elevation.cos() * azimuth.cos(),
                        elevation.cos() * azimuth.sin(),
                        elevation.sin(),
                    );
            cap.push([p.x as f32, p.y as f32, p.z as f32]);
        }
    }
    let lowest = cap.iter().map(|p| p[2]).fold(f32::INFINITY, f32::min);
    assert!((lowest - 0.15).abs() < 1e-3);
    let table = Ranker::new(&model, RankConfig::default())
        .expect("config")
        .table_z_m(&cap)
        .expect("a table");
    assert!(table.abs() < 0.01, "{table}");
}

#[test]
fn an_empty_or_non_finite_cloud_rejects_everything_and_a_bad_config_is_refused() {
    let model = model();
    let good = sample(good_grasp(&model));
    let ranked = rank(
        &model,
        &[],
        std::slice::from_ref(&good),
        &RankConfig::default(),
    )
    .expect("config");
    assert!(ranked[0]
        .rejection
        .as_deref()
        .is_some_and(|w| w.contains("empty")));
    let mut cloud = box_cloud();
    cloud[7][1] = f32::NAN;
    let ranked = rank(&model, &cloud, &[good], &RankConfig::default()).expect("config");
    assert!(ranked[0]
        .rejection
        .as_deref()
        .is_some_and(|w| w.contains("point 7") && w.contains("not finite")));
    let bad = RankConfig {
        min_facing_cos: f64::NAN,
        ..RankConfig::default()
    };
    let error = Ranker::new(&model, bad).expect_err("NaN threshold");
    assert!(error.to_string().contains("min_facing_cos"), "{error}");
    let bad = RankConfig {
        table_z_m: Some(f64::INFINITY),
        ..RankConfig::default()
    };
    assert!(Ranker::new(&model, bad).is_err());
}

#[test]
fn the_grasp_rules_are_the_executors_figures_the_ranking_holds_and_a_bad_roll_is_refused() {
    // The shipped figures give the executor's own rules (ExecutorConfig::grasp_rules).
    assert_eq!(RankConfig::default().grasp_rules(), GraspRules::default());
    let config = RankConfig {
        pregrasp_backoff_m: 0.06,
        lift_height_m: 0.12,
        squeeze_depth_m: 0.04,
        lateral_shoulder_roll_rad: 0.9,
        ..RankConfig::default()
    };
    let rules = config.grasp_rules();
    assert_eq!(
        (
            rules.pregrasp_backoff_m,
            rules.lift_height_m,
            rules.squeeze_depth_m
        ),
        (0.06, 0.12, 0.04)
    );
    assert_eq!(rules.approach_start_rad[1], 0.9);
    for roll in [f64::NAN, 3.5, -0.5] {
        let bad = RankConfig {
            lateral_shoulder_roll_rad: roll,
            ..RankConfig::default()
        };
        let error = bad
            .validate()
            .expect_err("outside the shoulder roll's limits");
        assert!(
            error.to_string().contains("lateral_shoulder_roll_rad"),
            "{error}"
        );
    }
}

/// The sampled goal bdg-inference ranked first on the held-out storage box's camera cloud
/// (30 × 40 × 25 cm at (0.455, −0.028) m, yaw 15.3°): its left wrist sits on its yaw limit and
/// the executor's lift, which holds the palm's orientation, needs the wrist roll past its own
/// limit — in the demo the Lift stage timed out with the box 6 cm up.
const STORAGE_BOX_UNLIFTABLE: [f64; DOF] = [
    -1.6257618333322323,
    0.7846879426748421,
    -2.0223232304734546,
    -0.3455432340763149,
    -2.785201155331026,
    -0.4625,
    1.27,
    -1.4558477585702614,
    -0.8782642631019788,
    1.7827437671265534,
    0.23631998443178814,
    2.204762188950903,
    0.4338087956310828,
    -0.5829719266089489,
    0.010295980468219779,
    0.033619754988174905,
    0.034450713949558065,
    0.05948658981149518,
    0.11739088898029618,
    0.0,
    0.156006558683844,
    0.13064067566174828,
    0.1030803443532749,
    0.1116073673578109,
    0.1984479047684079,
    7.284346476292685e-5,
];

/// [`box_cloud`] turned by `yaw_rad` about the box's axis and moved so that axis is at `xy`.
fn box_cloud_at(xy: [f32; 2], yaw_rad: f32) -> Vec<[f32; 3]> {
    let (sin, cos) = yaw_rad.sin_cos();
    box_cloud()
        .into_iter()
        .map(|[x, y, z]| {
            let (dx, dy) = (x - 0.45, y);
            [xy[0] + cos * dx - sin * dy, xy[1] + sin * dx + cos * dy, z]
        })
        .collect()
}

#[test]
fn a_goal_whose_lift_cannot_be_tracked_inside_the_joint_limits_is_rejected() {
    let model = model();
    let cloud = box_cloud_at([0.4555, -0.0279], 0.2676);
    let ranked = rank(
        &model,
        &cloud,
        &[sample(STORAGE_BOX_UNLIFTABLE)],
        &RankConfig::default(),
    )
    .expect("default config");
    let terms = ranked[0].terms.expect("measured");
    assert!(
        terms.pregrasp_solved[0] && terms.pregrasp_solved[1],
        "{terms:?}"
    );
    assert!(!terms.lift_tracked[0], "{terms:?}");
    let why = rejection_of(&ranked, 0);
    assert!(
        why.contains("left arm cannot follow the squeeze and the 0.100 m lift"),
        "{why}"
    );
    // The analytic grasp of the same box lifts.
    let geometry = ObjectGeometry::from_cloud(&cloud).expect("box geometry");
    let good = analytic_grasp(&model, &geometry, &GraspRules::default())
        .expect("graspable")
        .joints_rad;
    let ranked = rank(&model, &cloud, &[sample(good)], &RankConfig::default()).expect("config");
    assert!(ranked[0].accepted(), "{:?}", ranked[0].rejection);
}

#[test]
fn a_goal_whose_squeeze_meets_nothing_is_rejected() {
    let model = model();
    // The 25 cm box's grasp over a 4 cm slab of the same footprint: the palms squeeze 19 cm
    // above it and would travel the executor's whole allowance without being blocked.
    let good = good_grasp(&model);
    let slab = box_cloud_of_height(0.04);
    let ranked = rank(&model, &slab, &[sample(good)], &RankConfig::default()).expect("config");
    let why = rejection_of(&ranked, 0);
    assert!(
        why.contains("meets the object nowhere along the squeeze"),
        "{why}"
    );
    let terms = ranked[0].terms.expect("measured");
    assert!(
        terms.squeeze_contact_m.iter().any(|m| m.is_infinite()),
        "{terms:?}"
    );
    // On the box it grasps, each hand meets it within a few centimetres.
    let ranked = rank(
        &model,
        &box_cloud(),
        &[sample(good)],
        &RankConfig::default(),
    )
    .unwrap();
    assert!(ranked[0].accepted(), "{:?}", ranked[0].rejection);
    let contact = ranked[0].terms.expect("measured").squeeze_contact_m;
    assert!(contact.iter().all(|m| *m < 0.05), "{contact:?}");
}

#[test]
fn the_squeeze_is_traced_with_the_hands_open_as_the_executor_squeezes() {
    // The executor opens the fingers for the approach and closes them only once the palms are
    // blocked: a goal whose preshape curls the fingers meets the object where the open hand
    // does, not where its curled fingertips would already be inside the face.
    let model = model();
    // Palms 5 cm off the faces, so that the open hand has a way to go.
    let good = grasp_off_the_faces(&model);
    let mut curled = good;
    for side in Side::BOTH {
        let hand = side.hand();
        for j in hand.start..hand.end - 1 {
            curled[j] = 0.8 * JOINT_LIMITS[j].upper_rad;
        }
    }
    let ranked = rank(
        &model,
        &box_cloud(),
        &[sample(good), sample(curled)],
        &RankConfig::default(),
    )
    .expect("config");
    let terms_of = |index: usize| {
        ranked
            .iter()
            .find(|c| c.sample == index)
            .and_then(|c| c.terms)
            .expect("measured")
    };
    let (open, closed) = (terms_of(0), terms_of(1));
    assert_eq!(open.squeeze_contact_m, closed.squeeze_contact_m);
    assert_eq!(open.palm_standoff_m, closed.palm_standoff_m);
    assert!(
        open.squeeze_contact_m.iter().all(|&m| m > 0.01 && m < 0.06),
        "{open:?}"
    );
    assert!(
        open.palm_standoff_m
            .iter()
            .all(|&m| m.is_finite() && m >= 0.0),
        "{open:?}"
    );
}

#[test]
fn a_palm_on_a_face_the_camera_does_not_see_is_near_the_solid_not_the_points_seen() {
    // Palms 11 cm under the top of the box, on its side faces; a cloud that shows the top and
    // the front and back faces only, as a camera in front of it sees it: every point seen is
    // far from the palms, but the solid fitted to them has the faces the palms are on.
    let model = model();
    let low = analytic_grasp(&model, &box_geometry(0.10), &GraspRules::default())
        .expect("the lower box is graspable")
        .joints_rad;
    let seen: Vec<[f32; 3]> = box_cloud()
        .into_iter()
        .filter(|p| p[2] > 0.249 || p[1].abs() < 0.199)
        .collect();
    let config = RankConfig::default();
    let full = rank(&model, &box_cloud(), &[sample(low)], &config).expect("config");
    let partial = rank(&model, &seen, &[sample(low)], &config).expect("config");
    let (full_terms, partial_terms) = (
        full[0].terms.expect("measured"),
        partial[0].terms.expect("measured"),
    );
    // With every face seen the palms are on points too.
    assert!(
        full_terms.surface_distance_m.iter().all(|&d| d < 0.03),
        "{full_terms:?}"
    );
    assert!(
        partial_terms.surface_distance_m.iter().all(|&d| d > 0.1),
        "{partial_terms:?}"
    );
    assert!(
        partial_terms.solid_distance_m.iter().all(|&d| d < 0.02),
        "{partial_terms:?}"
    );
}

/// Index of the right arm's wrist pitch and shoulder pitch in the 26 joints.
const LEFT_WRIST_PITCH: usize = 5;
const RIGHT_WRIST_PITCH: usize = 12;
const RIGHT_SHOULDER_PITCH: usize = 7;

#[test]
fn palms_tilted_off_level_or_at_different_heights_score_below_the_level_pair_when_weighted() {
    let model = model();
    let level = good_grasp(&model);
    let mut tilted = level;
    tilted[RIGHT_WRIST_PITCH] -= 0.3;
    let mut uneven = level;
    uneven[RIGHT_SHOULDER_PITCH] += 0.08;
    let samples = [sample(tilted), sample(uneven), sample(level)];
    // The weights of the training-split experiment (off as shipped).
    let config = RankConfig {
        tilt_weight: 5.0,
        height_gap_weight_per_m: 20.0,
        ..RankConfig::default()
    };
    let ranked = rank(&model, &box_cloud(), &samples, &config).expect("config");
    assert!(ranked.iter().all(RankedCandidate::accepted), "{ranked:#?}");
    assert_eq!(ranked[0].sample, 2, "the level pair first: {ranked:#?}");
    let terms = |index: usize| {
        ranked
            .iter()
            .find(|c| c.sample == index)
            .and_then(|c| c.terms)
            .expect("measured")
    };
    let tilt = |t: &RankTerms| t.palm_normal_z[0].abs().max(t.palm_normal_z[1].abs());
    assert!(tilt(&terms(2)) < 0.02, "{:?}", terms(2).palm_normal_z);
    assert!(
        terms(2).palm_height_gap_m < 0.005,
        "{}",
        terms(2).palm_height_gap_m
    );
    assert!(tilt(&terms(0)) > 0.1, "{:?}", terms(0).palm_normal_z);
    assert!(
        terms(1).palm_height_gap_m > 0.01,
        "{}",
        terms(1).palm_height_gap_m
    );
    // The penalty is exactly each weight times its term: the same candidates ranked without
    // the two weights (the shipped ranking) score higher by that much.
    let plain = rank(&model, &box_cloud(), &samples, &RankConfig::default()).expect("config");
    assert!(plain.iter().all(|c| c.score > f64::NEG_INFINITY));
    for candidate in &ranked {
        let t = candidate.terms.expect("measured");
        let without = plain
            .iter()
            .find(|c| c.sample == candidate.sample)
            .expect("same samples")
            .score;
        let penalty =
            config.tilt_weight * tilt(&t) + config.height_gap_weight_per_m * t.palm_height_gap_m;
        assert!(
            (without - penalty - candidate.score).abs() < 1e-9,
            "sample {}: {without} - {penalty} != {}",
            candidate.sample,
            candidate.score
        );
    }
    let negative = RankConfig {
        tilt_weight: -1.0,
        ..RankConfig::default()
    };
    assert!(negative.validate().is_err());
}

mod refine;
