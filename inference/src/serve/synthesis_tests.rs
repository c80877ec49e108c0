//! Synthesis on a random-weight network (no trained model needed): a tiny network whose joint
//! normalisation is centred, 0.01 rad wide, on the analytic grasp of a box, so that its
//! samples land next to a grasp the executor can run — and every way of not having a grasp.

use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use bdg_model::RobotModel;
use candle_core::{Device, Tensor};
use nalgebra::Vector3;
use rand::SeedableRng;
use shm_schema::{source, Side, Zeroable};

use super::*;
use crate::config::ModelConfig;
use crate::normalise::{Normalisation, MIN_JOINT_STD_RAD};
use crate::rank::{RankConfig, RefineConfig};

fn box_geometry() -> ObjectGeometry {
    ObjectGeometry::upright_box(Vector3::new(0.45, 0.0, 0.125), [0.30, 0.40, 0.25], 0.0)
        .expect("box")
}

fn centred_model(robot: &RobotModel) -> GraspModel {
    let goal = analytic_grasp(robot, &box_geometry(), &GraspRules::default())
        .expect("graspable")
        .joints_rad;
    centred_on(goal)
}

/// A random-weight network whose samples land within about 0.01 rad of `goal`.
fn centred_on(goal: [f64; DOF]) -> GraspModel {
    let normalisation = Normalisation {
        cloud_centre_m: [0.45, 0.0, 0.125],
        cloud_scale_m: 0.3,
        joint_mean_rad: goal.to_vec(),
        joint_std_rad: vec![MIN_JOINT_STD_RAD; DOF],
    };
    GraspModel::new(&ModelConfig::tiny(), normalisation, 5, &Device::Cpu).expect("model")
}

/// The box's top and its two faces along the torso's y every 2 cm, as a cloud message.
fn box_cloud(seq: u64) -> Box<ObjectCloud> {
    let mut cloud = Box::new(ObjectCloud::zeroed());
    cloud.header.seq = seq;
    cloud.status = CloudStatus::Valid as u32;
    let mut n = 0;
    let mut push = |p: [f32; 3]| {
        cloud.points_in_torso[n] = p;
        n += 1;
    };
    for i in 0..=15 {
        for j in 0..=20 {
            let (x, y) = (0.30 + 0.02 * i as f32, -0.20 + 0.02 * j as f32);
            push([x, y, 0.25]);
            if j % 10 == 0 {
                for k in 0..12 {
                    push([x, y, 0.02 * k as f32]);
                }
            }
        }
    }
    cloud.count = n as u32;
    cloud
}

fn synthesiser<'a>(robot: &'a RobotModel, model: Result<GraspModel, String>) -> Synthesiser<'a> {
    synthesiser_sampling(robot, model, 8)
}

/// DDIM-5, the default ranking, generator seeded with [`SAMPLING_SEED`], `candidates` per cloud.
fn synthesiser_sampling<'a>(
    robot: &'a RobotModel,
    model: Result<GraspModel, String>,
    candidates: usize,
) -> Synthesiser<'a> {
    let ranker = Ranker::new(robot, RankConfig::default()).expect("rank config");
    Synthesiser::new(
        model,
        ranker,
        Sampler::Ddim(5),
        candidates,
        ChaCha8Rng::seed_from_u64(SAMPLING_SEED),
    )
}

const SAMPLING_SEED: u64 = 3;

fn filled(answer: &Answer, cloud_seq: u64) -> Box<GraspSet> {
    let mut set = Box::new(GraspSet::zeroed());
    answer.fill(Header::now(7, source::INFERENCE), cloud_seq, &mut set);
    set
}

/// `cloud` is answered with a set flagged `reason` (its detail naming `words`) that holds no
/// candidate and that the executor's validation refuses.
fn assert_flagged_as(
    synthesiser: &mut Synthesiser<'_>,
    cloud: &ObjectCloud,
    reason: GraspSetReason,
    words: &str,
) {
    let answer = synthesiser.answer(cloud);
    let (got, detail) = answer.flagged.clone().expect("flagged");
    assert_eq!(got, reason, "{detail}");
    assert!(detail.contains(words), "{detail}");
    let set = filled(&answer, cloud.header.seq);
    assert_eq!(set.count, 0);
    assert_eq!(set.invalid_reason, reason as u32);
    assert_eq!(set.cloud_seq, cloud.header.seq);
    assert!(shm_schema::validate_grasp_set(&set).is_err());
}

#[test]
fn a_valid_cloud_gives_ranked_candidates_inside_the_limits_flagged_by_the_ranking() {
    let robot = RobotModel::own().expect("robot");
    let mut synthesiser = synthesiser(&robot, Ok(centred_model(&robot)));
    let answer = synthesiser.answer(&box_cloud(41));
    assert_eq!(answer.flagged, None, "{answer:#?}");
    assert_eq!(answer.sampled, 8);
    assert!(answer.accepted() >= 1, "{answer:#?}");
    let set = filled(&answer, 41);
    assert_eq!(set.cloud_seq, 41);
    assert_eq!(set.header.source, source::INFERENCE);
    assert_eq!(set.header.seq, 7);
    assert_eq!(set.invalid_reason, GraspSetReason::None as u32);
    assert_eq!(set.count as usize, answer.offered.len());
    // What the executor checks passes, and the set's best is the ranking's best.
    let ranked = shm_schema::validate_grasp_set(&set).expect("executable");
    assert_eq!(ranked.best_first()[0], 0);
    for (candidate, offered) in set.candidates.iter().zip(&answer.offered) {
        assert!(validate_goal(&candidate.joints_rad).is_ok());
        assert_eq!(candidate.flags & grasp_flags::VALID != 0, offered.valid);
        assert!(candidate.score.is_finite());
    }
    let scores: Vec<f64> = answer.offered.iter().map(|o| o.score).collect();
    let accepted = answer.accepted();
    assert!(
        scores[..accepted].windows(2).all(|w| w[0] >= w[1]),
        "{scores:?}"
    );
    // The samples are the network's: near, not equal to, the grasp it is centred on.
    let centred = centred_model(&robot);
    let mean = &centred.normalisation().joint_mean_rad;
    let arm = Side::Left.arm();
    let differs = answer.offered[0].joints_rad[arm.clone()]
        .iter()
        .zip(&mean[arm])
        .any(|(a, b)| (a - b).abs() > 1e-6);
    assert!(differs);
}

#[test]
fn every_cloud_that_cannot_be_grasped_gives_a_flagged_set_with_nothing_to_run() {
    let robot = RobotModel::own().expect("robot");
    let mut synthesiser = synthesiser(&robot, Ok(centred_model(&robot)));
    let mut flagged = box_cloud(1);
    flagged.status = CloudStatus::NoObject as u32;
    let mut small = box_cloud(2);
    small.count = 40;
    let mut empty = box_cloud(3);
    empty.count = 0;
    let mut nan = box_cloud(4);
    nan.points_in_torso[17][2] = f32::NAN;
    for (cloud, reason, words) in [
        (&flagged, GraspSetReason::CloudFlagged, "NoObject"),
        (&small, GraspSetReason::CloudTooSmall, "40 points"),
        (&empty, GraspSetReason::CloudTooSmall, "0 points"),
        (&nan, GraspSetReason::CloudNonFinite, "point 17"),
    ] {
        assert_flagged_as(&mut synthesiser, cloud, reason, words);
    }
}

#[test]
fn no_model_and_a_network_that_outputs_nan_give_flagged_sets_and_no_pose() {
    let robot = RobotModel::own().expect("robot");
    let mut without = synthesiser(&robot, Err("checkpoint x.json: cannot read it".into()));
    let answer = without.answer(&box_cloud(1));
    let (reason, detail) = answer.flagged.clone().expect("flagged");
    assert_eq!(reason, GraspSetReason::ModelUnavailable);
    assert!(detail.contains("x.json"), "{detail}");

    let model = centred_model(&robot);
    for (_, var) in model.params().vars() {
        let nan = Tensor::full(f32::NAN, var.shape(), &Device::Cpu).expect("tensor");
        var.set(&nan).expect("set");
    }
    let mut broken = synthesiser(&robot, Ok(model));
    let answer = broken.answer(&box_cloud(2));
    let (reason, detail) = answer.flagged.clone().expect("flagged");
    assert_eq!(reason, GraspSetReason::NonFiniteOutput, "{detail}");
    assert!(answer.offered.is_empty());
    let set = filled(&answer, 2);
    assert_eq!(set.count, 0);
    // Nothing was written into the candidate slots: all zero, never NaN.
    assert!(set
        .candidates
        .iter()
        .all(|c| c.joints_rad.iter().all(|v| *v == 0.0)));
}

#[test]
fn a_set_whose_candidates_the_ranking_rejects_carries_them_unflagged_and_is_flagged() {
    let robot = RobotModel::own().expect("robot");
    // Centred on the executor's q1, arms raised out to the sides: nowhere near the box.
    let mut raised = [0.0; DOF];
    let start = GraspRules::default().approach_start_rad;
    raised[Side::Left.arm()].copy_from_slice(&start);
    raised[Side::Right.arm()].copy_from_slice(&start);
    raised[Side::Right.arm()][1] = -start[1];
    let rest = Normalisation {
        cloud_centre_m: [0.45, 0.0, 0.125],
        cloud_scale_m: 0.3,
        joint_mean_rad: raised.to_vec(),
        joint_std_rad: vec![MIN_JOINT_STD_RAD; DOF],
    };
    let model = GraspModel::new(&ModelConfig::tiny(), rest, 5, &Device::Cpu).expect("model");
    let mut synthesiser = synthesiser(&robot, Ok(model));
    let answer = synthesiser.answer(&box_cloud(9));
    let (reason, detail) = answer.flagged.clone().expect("flagged");
    assert_eq!(reason, GraspSetReason::NoFeasibleCandidate, "{detail}");
    assert_eq!(answer.offered.len(), 8);
    let set = filled(&answer, 9);
    assert_eq!(set.count, 8);
    assert!(set.candidates[..8]
        .iter()
        .all(|c| c.flags & grasp_flags::VALID == 0 && validate_goal(&c.joints_rad).is_ok()));
    assert!(matches!(
        shm_schema::validate_grasp_set(&set),
        Err(shm_schema::ValidationError::SetFlaggedInvalid { .. })
    ));
}

/// The palms' positions `[left, right]` of a goal by the robot model's FK, torso frame, m.
fn palms_in_torso(robot: &RobotModel, joints_rad: &[f64; DOF]) -> [Vector3<f64>; 2] {
    Side::BOTH.map(|side| {
        let q = bdg_model::arm_q(side, joints_rad);
        robot.arm(side).palm_pose(&q).translation.vector
    })
}

fn centroid(cloud: &ObjectCloud) -> Vector3<f64> {
    let points = &cloud.points_in_torso[..cloud.count as usize];
    points
        .iter()
        .map(|p| Vector3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .sum::<Vector3<f64>>()
        / points.len() as f64
}

#[test]
fn the_analytic_baseline_answers_a_box_cloud_with_open_hands_and_palms_symmetric_about_it() {
    let robot = RobotModel::own().expect("robot");
    let ranker = Ranker::new(&robot, RankConfig::default()).expect("rank config");
    let mut synthesiser = Synthesiser::analytic(ranker);
    assert!(!synthesiser.has_model());
    let cloud = box_cloud(41);
    let answer = synthesiser.answer(&cloud);
    assert_eq!(answer.flagged, None, "{answer:#?}");
    assert_eq!((answer.sampled, answer.offered.len()), (1, 1));
    let set = filled(&answer, 41);
    assert_eq!(
        (set.count, set.cloud_seq, set.header.source),
        (1, 41, source::INFERENCE)
    );
    shm_schema::validate_grasp_set(&set).expect("the executor would take it");
    let goal = set.candidates[0].joints_rad;
    assert_ne!(set.candidates[0].flags & grasp_flags::VALID, 0);
    // Both hands at the open end of every hand joint's range.
    for side in Side::BOTH {
        for index in side.hand() {
            assert_eq!(
                goal[index],
                shm_schema::JOINT_LIMITS[index].lower_rad,
                "{index}"
            );
        }
    }
    // The palms mirror each other across the cloud's centroid, on its two sides along y.
    let [left, right] = palms_in_torso(&robot, &goal);
    let centre = centroid(&cloud);
    let middle = (left + right) / 2.0;
    assert!(
        (middle.xy() - centre.xy()).norm() < 0.01,
        "palms {left:?} {right:?}, centroid {centre:?}"
    );
    assert!((left.z - right.z).abs() < 0.005, "{left:?} {right:?}");
    assert!(left.y - centre.y > 0.2 && centre.y - right.y > 0.2);
    assert!(((left.y - centre.y) - (centre.y - right.y)).abs() < 0.005);
}

#[test]
fn opening_the_hands_sets_every_hand_joint_open_and_leaves_the_arms() {
    let closed = [0.4; DOF];
    let open = crate::serve::analytic::with_hands_open(closed);
    for side in Side::BOTH {
        assert!(open[side.arm()].iter().all(|q| *q == 0.4));
        assert!(open[side.hand()].iter().all(|q| *q == 0.0));
        // 0 rad is the Inspire's normalised 1: fully open.
        for (joint, q) in open[side.hand()].iter().enumerate() {
            assert_eq!(shm_schema::normalised_from_hand_rad(*q, joint), 1.0);
        }
    }
}

#[test]
fn the_analytic_baseline_flags_small_non_finite_flat_and_unreachable_clouds() {
    let robot = RobotModel::own().expect("robot");
    let ranker = Ranker::new(&robot, RankConfig::default()).expect("rank config");
    let mut synthesiser = Synthesiser::analytic(ranker);
    let mut small = box_cloud(2);
    small.count = 40;
    let mut nan = box_cloud(4);
    nan.points_in_torso[17][0] = f32::NAN;
    // The top face alone: no height, so no geometry.
    let mut flat = box_cloud(5);
    let top: Vec<[f32; 3]> = flat.points_in_torso[..flat.count as usize]
        .iter()
        .copied()
        .filter(|p| p[2] == 0.25)
        .collect();
    flat.points_in_torso[..top.len()].copy_from_slice(&top);
    flat.count = top.len() as u32;
    // The box 1.5 m further ahead: out of the arms' reach.
    let mut far = box_cloud(6);
    for p in far.points_in_torso[..far.count as usize].iter_mut() {
        p[0] += 1.5;
    }
    for (cloud, reason, words) in [
        (&small, GraspSetReason::CloudTooSmall, "40 points"),
        (&nan, GraspSetReason::CloudNonFinite, "point 17"),
        (&flat, GraspSetReason::SynthesisFailed, "no object geometry"),
        (&far, GraspSetReason::SynthesisFailed, "no analytic grasp"),
    ] {
        assert_flagged_as(&mut synthesiser, cloud, reason, words);
    }
}

/// A 16 cm-rim, 26 cm bucket at (0.46, 0.05) as the head camera sees it: the outer wall facing
/// the camera, the inner wall beyond, the rim all round, as a cloud message.
fn bucket_cloud(seq: u64) -> Box<ObjectCloud> {
    let mut cloud = Box::new(ObjectCloud::zeroed());
    cloud.header.seq = seq;
    cloud.status = CloudStatus::Valid as u32;
    let (cx, cy, top_r, bottom_r, height) = (0.46f64, 0.05f64, 0.16f64, 0.13f64, 0.26f64);
    let mut n = 0;
    for i in 0..72 {
        let azimuth = std::f64::consts::TAU * i as f64 / 72.0;
        let (sin, cos) = azimuth.sin_cos();
        let mut push = |r: f64, z: f64| {
            cloud.points_in_torso[n] = [(cx + r * cos) as f32, (cy + r * sin) as f32, z as f32];
            n += 1;
        };
        for j in 0..=20 {
            let z = height * j as f64 / 20.0;
            let r = bottom_r + (top_r - bottom_r) * z / height;
            if cos < -0.2 {
                push(r, z);
            } else if z > 0.3 * height {
                push(r - 0.008, z);
            }
        }
        push(top_r - 0.004, height);
    }
    cloud.count = n as u32;
    cloud
}

#[test]
fn the_single_hand_baseline_answers_a_bucket_cloud_with_one_right_hand_pinch_and_the_left_at_rest()
{
    let robot = RobotModel::own().expect("robot");
    let ranker = Ranker::new(&robot, RankConfig::default()).expect("rank config");
    let mut synthesiser = Synthesiser::single_hand(ranker, Side::Right);
    assert!(!synthesiser.has_model());
    let cloud = bucket_cloud(5);
    let answer = synthesiser.answer(&cloud);
    assert_eq!(answer.flagged, None, "{answer:#?}");
    assert_eq!((answer.sampled, answer.offered.len()), (1, 1));
    let set = filled(&answer, 5);
    shm_schema::validate_grasp_set(&set).expect("the executor would take it");
    assert_ne!(set.candidates[0].flags & grasp_flags::VALID, 0);
    let goal = set.candidates[0].joints_rad;
    let rest = super::super::analytic::resting_goal_rad();
    assert_eq!(goal[Side::Left.arm()], rest[Side::Left.arm()]);
    assert_eq!(goal[Side::Left.hand()], rest[Side::Left.hand()]);
    // The right palm faces down over the right-hand side of the rim.
    let q = bdg_model::arm_q(Side::Right, &goal);
    let palm = robot.arm(Side::Right).palm_pose(&q);
    let normal = palm.rotation * Vector3::z();
    assert!(normal.z < -0.7, "normal {normal:?}");
    assert!(palm.translation.z > 0.26, "{:?}", palm.translation);
    assert!(palm.translation.y < 0.05, "{:?}", palm.translation);
    // The thumb turned across (the rotation at its closed end), the fingers open.
    let hand = &goal[Side::Right.hand()];
    assert_eq!(
        hand[5],
        shm_schema::JOINT_LIMITS[Side::Right.hand().end - 1].upper_rad
    );
    assert!(hand[..5].iter().all(|q| *q == 0.0), "{hand:?}");
}

#[test]
fn the_single_hand_baseline_flags_a_cloud_it_cannot_pinch_with_why() {
    let robot = RobotModel::own().expect("robot");
    let ranker = Ranker::new(&robot, RankConfig::default()).expect("rank config");
    let mut synthesiser = Synthesiser::single_hand(ranker, Side::Right);
    let mut cloud = bucket_cloud(6);
    // The same bucket 1.2 m further out: beyond the arm.
    for point in &mut cloud.points_in_torso[..cloud.count as usize] {
        point[0] += 1.2;
    }
    let answer = synthesiser.answer(&cloud);
    let (reason, detail) = answer.flagged.clone().expect("flagged");
    assert_eq!(reason, GraspSetReason::SynthesisFailed);
    assert!(detail.contains("Right-hand pinch"), "{detail}");
    assert!(answer.offered.is_empty());
}

#[test]
fn more_samples_than_a_set_holds_are_all_ranked_and_the_best_sixteen_offered() {
    let robot = RobotModel::own().expect("robot");
    let cloud = box_cloud(42);
    let answer = synthesiser_sampling(&robot, Ok(centred_model(&robot)), 40).answer(&cloud);
    assert_eq!(answer.flagged, None, "{answer:#?}");
    assert_eq!(answer.sampled, 40);
    assert_eq!(answer.offered.len(), MAX_GRASPS);
    // The same 40 samples drawn by hand (one generator, the same seed, cloud resampled first)
    // and ranked: the set holds the ranking's first 16 of all 40, in its order — not the first
    // 16 drawn, ranked among themselves.
    let points = &cloud.points_in_torso[..cloud.count as usize];
    let model = centred_model(&robot);
    let mut rng = ChaCha8Rng::seed_from_u64(SAMPLING_SEED);
    let prepared = model.prepare(points, &mut rng).expect("prepared");
    let samples = model
        .sample(&prepared, 40, Sampler::Ddim(5), &mut rng)
        .expect("sampled");
    let ranker = Ranker::new(&robot, RankConfig::default()).expect("rank config");
    let best: Vec<[f64; DOF]> = ranker
        .rank(points, &samples)
        .iter()
        .take(MAX_GRASPS)
        .map(|c| samples[c.sample].joints_rad)
        .collect();
    let offered: Vec<[f64; DOF]> = answer.offered.iter().map(|o| o.joints_rad).collect();
    assert_eq!(offered, best);
    let from_later_draws = answer.offered.iter().filter(|o| {
        samples[MAX_GRASPS..]
            .iter()
            .any(|s| s.joints_rad == o.joints_rad)
    });
    assert!(
        from_later_draws.count() > 0,
        "the test needs a pick past the 16th draw"
    );
    let set = filled(&answer, 42);
    assert_eq!(set.count as usize, MAX_GRASPS);
    shm_schema::validate_grasp_set(&set).expect("executable");
    // Asking for more than MAX_SAMPLES draws MAX_SAMPLES.
    let mut capped = synthesiser_sampling(&robot, Ok(centred_model(&robot)), 1000);
    assert_eq!(capped.answer(&box_cloud(43)).sampled, MAX_SAMPLES);
}

/// The wrist pitches of the two arms in the 26-vector.
const WRIST_PITCHES: [usize; 2] = [5, 12];

#[test]
fn a_refined_copy_the_ranking_accepts_takes_its_samples_place_and_none_is_made_when_off() {
    let robot = RobotModel::own().expect("robot");
    // The network's misses: palms 5 cm short of the faces, both wrists pitched down 0.3 rad.
    let rules = GraspRules {
        clearance_m: 0.05,
        ..GraspRules::default()
    };
    let mut tilted = analytic_grasp(&robot, &box_geometry(), &rules)
        .expect("reachable")
        .joints_rad;
    for joint in WRIST_PITCHES {
        tilted[joint] -= 0.3;
    }
    let steepest_normal_z = |q: &[f64; DOF]| {
        Side::BOTH
            .iter()
            .map(|&side| {
                let palm = robot.arm(side).palm_pose(&bdg_model::arm_q(side, q));
                (palm.rotation * Vector3::z()).z.abs()
            })
            .fold(0.0, f64::max)
    };
    let cloud = box_cloud(5);

    let plain = synthesiser(&robot, Ok(centred_on(tilted))).answer(&cloud);
    assert_eq!(plain.refined, 0);
    assert!(plain.offered.iter().all(|o| !o.refined));
    assert!(steepest_normal_z(&plain.offered[0].joints_rad) > 0.15);

    let answer = synthesiser(&robot, Ok(centred_on(tilted)))
        .with_refinement(RefineConfig::default())
        .answer(&cloud);
    assert_eq!(answer.flagged, None, "{answer:#?}");
    assert_eq!(answer.sampled, 8);
    assert_eq!(answer.refined, 8, "every sample's palms moved");
    let best = &answer.offered[0];
    assert!(best.refined && best.valid, "{best:#?}");
    assert!(steepest_normal_z(&best.joints_rad) < 0.012);
    // Each accepted copy removed its sample from the set, and only that.
    let accepted_copies = answer
        .offered
        .iter()
        .filter(|o| o.refined && o.valid)
        .count();
    assert!(accepted_copies >= 1);
    assert_eq!(
        answer.offered.len(),
        answer.sampled + answer.refined - accepted_copies,
        "{answer:#?}"
    );
    assert!(shm_schema::validate_grasp_set(&filled(&answer, 5)).is_ok());

    // Switched off (the no_refine variant), or for the analytic baseline: no copies.
    let off = RefineConfig {
        enabled: false,
        ..RefineConfig::default()
    };
    let unrefined = synthesiser(&robot, Ok(centred_on(tilted)))
        .with_refinement(off)
        .answer(&cloud);
    assert_eq!(
        unrefined,
        Answer {
            sample_time: unrefined.sample_time,
            rank_time: unrefined.rank_time,
            ..plain
        }
    );
    let ranker = Ranker::new(&robot, RankConfig::default()).expect("rank config");
    let baseline = Synthesiser::analytic(ranker)
        .with_refinement(RefineConfig::default())
        .answer(&cloud);
    assert_eq!(baseline.refined, 0);
}
