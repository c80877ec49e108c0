//! What the learned pipeline offers on one scene, and what each offer would do: a tool for
//! tuning the ranking, not part of the stack.
//!
//! ```sh
//! cargo run --release -p bdg_tests --example heldout_probe -- --scene FILE.toml
//!     [--sampler ddim-20] [--candidates 16] [--seed 0] [--trials all|accepted|top|none]
//!     [--refine]
//! ```
//!
//! Renders the head camera's first frame, perceives it, samples the candidates exactly as
//! bdg-inference does (one generator seeded with `--seed`, the cloud's resampling and then the
//! sampler drawing from it), ranks them with the default `RankConfig`, and prints each
//! candidate's terms, score and rejection, and the analytic grasp of the cloud's geometry on the
//! same terms; `--refine` adds each sample's refined copy (`rank::refine_sample`, numbered after
//! the samples; the probe ranks copies and samples together, without the serving rule that a
//! copy accepted replaces its sample). `--trials` then runs candidates through the in-process lock-step trial
//! (`bdg_dataset::trial`) and prints each outcome, judged by the simulator's truth, with where
//! the palms were against the object when the lift began (the truth is read here, by the
//! tool, never by the ranking).
use anyhow::{bail, Context};
use bdg_dataset::trial::{run_trial_observed, TrialLimits};
use bdg_inference::rank::{refined_samples, RankConfig, RankTerms, Ranker, RefineConfig};
use bdg_inference::{checkpoint, Sample, Sampler};
use bdg_model::grasp::{analytic_grasp, ObjectGeometry};
use bdg_model::{arm_q, RobotModel};
use bdg_perception::{Perception, PerceptionConfig};
use bdg_rt::executor::ExecutorConfig;
use bdg_sim::{SceneConfig, SimWorld};
use bdg_tests::repo_root;
use candle_core::Device;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use shm_schema::{ExecutorState, Pose, RgbdFrame, Side, Zeroable, JOINT_LIMITS, JOINT_NAMES};

/// One squeeze cycle: the measured palms in the object's frame, the object and the commanded
/// palms in the torso frame.
#[derive(Clone, Copy)]
struct SqueezeSnapshot {
    palms_in_object: [Vector3<f64>; 2],
    object_in_torso: Vector3<f64>,
    commanded_in_torso: [Vector3<f64>; 2],
}

fn terms_line(t: &RankTerms) -> String {
    format!(
        "opp {:.2} face {:.2}/{:.2} surf {:.3}/{:.3} ahead {:+.3}/{:+.3} palmz {:.3}/{:.3} \
         handz {:+.3}/{:+.3} margin {:.2} contact {:.3}/{:.3} standoff {:.3}/{:.3} solid {:.3}/{:.3} \
         tilt {:+.2}/{:+.2} gap {:.3}",
        t.palms_opposed_cos,
        t.facing_cos[0],
        t.facing_cos[1],
        t.surface_distance_m[0],
        t.surface_distance_m[1],
        t.surface_ahead_m[0],
        t.surface_ahead_m[1],
        t.palm_clearance_m[0],
        t.palm_clearance_m[1],
        t.hand_clearance_m[0],
        t.hand_clearance_m[1],
        t.joint_margin_rad,
        t.squeeze_contact_m[0],
        t.squeeze_contact_m[1],
        t.palm_standoff_m[0],
        t.palm_standoff_m[1],
        t.solid_distance_m[0],
        t.solid_distance_m[1],
        t.palm_normal_z[0],
        t.palm_normal_z[1],
        t.palm_height_gap_m
    )
}

/// The arm joints of `q` within 0.01 rad of a limit.
fn at_limits(q: &[f64; shm_schema::DOF]) -> String {
    Side::BOTH
        .iter()
        .flat_map(|side| side.arm())
        .filter(|&j| {
            q[j] - JOINT_LIMITS[j].lower_rad < 0.01 || JOINT_LIMITS[j].upper_rad - q[j] < 0.01
        })
        .map(|j| format!("{}={:.2}", JOINT_NAMES[j], q[j]))
        .collect::<Vec<_>>()
        .join(" ")
}

fn isometry(pose: &Pose) -> Isometry3<f64> {
    let [x, y, z, w] = pose.rotation_xyzw;
    Isometry3::from_parts(
        Translation3::from(Vector3::from(pose.translation_m)),
        UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
    )
}

fn main() -> anyhow::Result<()> {
    let mut scene_path = None;
    let mut sampler: Sampler = "ddim-20".parse()?;
    let (mut candidates, mut seed, mut trials) = (16usize, 0u64, "accepted".to_string());
    let mut frames = 1usize;
    let mut refine = false;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        let mut value = || args.next().with_context(|| format!("{arg} wants a value"));
        match arg.as_str() {
            "--scene" => scene_path = Some(value()?),
            "--sampler" => sampler = value()?.parse()?,
            "--candidates" => candidates = value()?.parse()?,
            "--seed" => seed = value()?.parse()?,
            "--trials" => trials = value()?,
            "--frame" => frames = value()?.parse()?,
            "--refine" => refine = true,
            other => bail!("unknown argument {other}"),
        }
    }
    let scene_path = scene_path.context("--scene FILE.toml")?;
    let scene = SceneConfig::from_toml_file(std::path::Path::new(&scene_path))?;
    let robot = RobotModel::own()?;
    let config = ExecutorConfig::default();
    let ranker = Ranker::new(&robot, RankConfig::default())?;
    let (model, _) = checkpoint::load(
        &repo_root().join("inference/models/cpu.safetensors"),
        &Device::Cpu,
    )?;

    let mut world = SimWorld::new(scene.clone())?;
    let mut frame = Box::new(core::mem::MaybeUninit::<RgbdFrame>::uninit());
    let frame = RgbdFrame::zero_in_place(&mut frame);
    // Frames at 15 Hz: 3 or 4 periods apart; each render draws new depth noise.
    for index in 0..frames {
        if index > 0 {
            for _ in 0..3 + index % 3 / 2 {
                world.step_period(0.02)?;
            }
        }
        world.render_camera(frame);
    }
    frame.header.seq = 1;
    let perceived = Perception::new(PerceptionConfig::default())?.perceive(frame)?;
    let cloud = &perceived.points_in_torso;
    let geometry = ObjectGeometry::from_cloud(cloud)?;
    println!(
        "cloud {} points, table seen {:+.3} m, geometry {geometry:?}",
        cloud.len(),
        ranker.table_z_m(cloud).unwrap_or(f64::NAN)
    );

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let prepared = model.prepare(cloud, &mut rng)?;
    let mut samples = model.sample(&prepared, candidates, sampler, &mut rng)?;
    if refine {
        let refined = refined_samples(&robot, cloud, &RefineConfig::default(), &samples);
        for r in refined {
            let m = r.refinement;
            println!(
                "refine #{:02} from #{:02} moved {:?} shift {:+.3}/{:+.3} m turn {:.2}/{:.2} rad kept {:?}",
                samples.len(), r.from, m.moved, m.shift_m[0], m.shift_m[1], m.turn_rad[0], m.turn_rad[1], m.kept_because
            );
            samples.push(r.sample);
        }
    }
    let candidates = samples.len();
    let analytic = analytic_grasp(&robot, &geometry, &config.grasp_rules())
        .map(|g| g.joints_rad)
        .ok();
    if let Some(goal) = analytic {
        samples.push(Sample {
            joints_rad: goal,
            clipped: 0,
            invalid: None,
        });
    }
    let ranked = ranker.rank(cloud, &samples);
    for (place, c) in ranked.iter().enumerate() {
        let label = if c.sample == candidates {
            "analytic".to_string()
        } else {
            format!("#{:02}", c.sample)
        };
        let q = &samples[c.sample].joints_rad;
        let features: Vec<String> = Side::BOTH
            .iter()
            .map(|&side| {
                let palm = robot.arm(side).palm_pose(&arm_q(side, q));
                let n = palm.rotation * Vector3::z();
                let f = palm.rotation * Vector3::x();
                let h = side.hand().start;
                format!(
                    "{}: below top {:+.3} n.z {:+.2} f.z {:+.2} curl {:.2} thumb {:.2}/{:.2}",
                    side.prefix(),
                    geometry.top_z_m - palm.translation.z,
                    n.z,
                    f.z,
                    q[h..h + 4].iter().sum::<f64>(),
                    q[h + 4],
                    q[h + 5]
                )
            })
            .collect();
        println!("feat {label:8} {}", features.join(" | "));
        println!(
            "rank {place:2} {label:8} score {:7.3} {} {}",
            c.score,
            c.terms.as_ref().map_or(String::new(), terms_line),
            c.rejection.as_deref().unwrap_or("ACCEPTED")
        );
    }
    let chosen: Vec<usize> = match trials.as_str() {
        "none" => Vec::new(),
        "goals" => {
            for (i, s) in samples.iter().enumerate() {
                println!("goal #{i:02} {:?}", s.joints_rad);
            }
            Vec::new()
        }
        "all" => ranked.iter().map(|c| c.sample).collect(),
        // What the executor would run: the best accepted sample (the analytic grasp is only
        // shown for comparison).
        "top" => ranked
            .iter()
            .filter(|c| c.accepted() && c.sample != candidates)
            .take(1)
            .map(|c| c.sample)
            .collect(),
        "accepted" => ranked
            .iter()
            .filter(|c| c.accepted() || c.sample == candidates)
            .map(|c| c.sample)
            .collect(),
        list => list
            .split(',')
            .map(|s| s.parse().context("--trials all|accepted|top|none|I,J,…"))
            .collect::<Result<_, _>>()?,
    };
    for index in chosen {
        let goal = samples[index].joints_rad;
        // Where each palm sits in the object's frame when the lift begins, and the commanded
        // palm separation's excess then (what the executor's load check reads after the lift).
        let mut at_lift: Option<[Vector3<f64>; 2]> = None;
        let mut last_command = goal;
        let mut contact = String::new();
        // The squeeze: each palm in the object's frame and the object's position in the torso
        // frame, at its first and its last cycle (a palm that never meets the object shows here).
        let mut squeeze: Option<SqueezeSnapshot> = None;
        let mut squeeze_end: Option<SqueezeSnapshot> = None;
        println!(
            "goal #{index:02} at limits: {}; {:?}",
            at_limits(&goal),
            goal
        );
        let outcome = run_trial_observed(
            scene.clone(),
            config,
            &goal,
            TrialLimits::default(),
            None,
            |view| {
                if view.out.valid && view.out.state == ExecutorState::Lift {
                    last_command = view.out.position_rad;
                }
                if view.out.state == ExecutorState::Squeeze {
                    let object = isometry(&view.truth.object_in_torso);
                    let palms = Side::BOTH.map(|side| {
                        let q = arm_q(side, &view.joint_state.position_rad);
                        let palm = robot.arm(side).palm_pose(&q).translation.vector;
                        object.inverse_transform_vector(&(palm - object.translation.vector))
                    });
                    let commanded = Side::BOTH.map(|side| {
                        let q = arm_q(side, &view.out.position_rad);
                        robot.arm(side).palm_pose(&q).translation.vector
                    });
                    let now = SqueezeSnapshot {
                        palms_in_object: palms,
                        object_in_torso: object.translation.vector,
                        commanded_in_torso: commanded,
                    };
                    squeeze.get_or_insert(now);
                    squeeze_end = Some(now);
                }
                if at_lift.is_none() && view.out.state == ExecutorState::Lift {
                    let object = isometry(&view.truth.object_in_torso);
                    for side in Side::BOTH {
                        let taxels = &view.hand_sense.tactile[side.index()];
                        let q = arm_q(side, &view.joint_state.position_rad);
                        let palm = robot.arm(side).palm_pose(&q);
                        let n = object.inverse_transform_vector(&(palm.rotation * Vector3::z()));
                        let f = object.inverse_transform_vector(&(palm.rotation * Vector3::x()));
                        contact += &format!(
                            " {}: taxels L/R/M/I/T/P {:?} n {:+.2} {:+.2} {:+.2} fingers {:+.2} {:+.2} {:+.2};",
                            side.prefix(),
                            { use shm_schema::Digit::*; [Little, Ring, Middle, Index, Thumb, Palm].map(|d| shm_schema::max_taxel_on(taxels, d)) },
                            n.x, n.y, n.z, f.x, f.y, f.z
                        );
                    }
                    at_lift = Some(Side::BOTH.map(|side| {
                        let q = arm_q(side, &view.joint_state.position_rad);
                        let palm = robot.arm(side).palm_pose(&q).translation.vector;
                        object.inverse_transform_vector(&(palm - object.translation.vector))
                    }));
                }
            },
        )?;
        let palms = at_lift.map_or("never lifted".into(), |p| {
            format!(
                "palms in object at lift L {:+.3} {:+.3} {:+.3} R {:+.3} {:+.3} {:+.3}",
                p[0].x, p[0].y, p[0].z, p[1].x, p[1].y, p[1].z
            )
        });
        let label = if index == candidates {
            "analytic".to_string()
        } else {
            format!("#{index:02}")
        };
        println!(
            "trial {label:8} {}: {:?}, lift {:.3} m, held {:.2} s; {palms}; {}",
            if outcome.lifted_and_held() {
                "SUCCESS"
            } else {
                "FAILURE"
            },
            outcome.state,
            outcome.max_lift_m,
            outcome.held_s,
            outcome.reason
        );
        println!(
            "  last lift command at limits: {}",
            at_limits(&last_command)
        );
        println!("  hands {:.2?} /{contact}", &goal[14..]);
        if let (Some(start), Some(end)) = (squeeze, squeeze_end) {
            let (p0, o0, c0) = (
                start.palms_in_object,
                start.object_in_torso,
                start.commanded_in_torso,
            );
            let (p1, o1, c1) = (
                end.palms_in_object,
                end.object_in_torso,
                end.commanded_in_torso,
            );
            let moved = o1 - o0;
            let commanded = [c1[0] - c0[0], c1[1] - c0[1]];
            println!(
                "  squeeze: commanded palms moved L {:+.3} {:+.3} {:+.3} R {:+.3} {:+.3} {:+.3} m (torso)",
                commanded[0].x, commanded[0].y, commanded[0].z,
                commanded[1].x, commanded[1].y, commanded[1].z
            );
            println!(
                "  squeeze: palms in object L {:+.3} {:+.3} {:+.3} → {:+.3} {:+.3} {:+.3}, R {:+.3} \
                 {:+.3} {:+.3} → {:+.3} {:+.3} {:+.3}; object moved {:+.3} {:+.3} {:+.3} m",
                p0[0].x, p0[0].y, p0[0].z, p1[0].x, p1[0].y, p1[0].z,
                p0[1].x, p0[1].y, p0[1].z, p1[1].x, p1[1].y, p1[1].z,
                moved.x, moved.y, moved.z
            );
        }
    }
    Ok(())
}
