//! One scripted grasp trial with the executor and the simulator in one process, lock-step: a
//! tool for tuning the analytic grasp, not part of the stack.
//!
//! ```sh
//! cargo run --release -p bdg_tests --example inproc_trial -- [--scene FILE.toml]
//!     [--cloud] [--no-refine] [--quiet] [--print-goal] [--set RULE=VALUE]...
//! ```
//!
//! `--cloud` takes the geometry from the head camera's cloud (`bdg_perception::perceive` on
//! one rendered frame) instead of the simulator's truth; `--set` overrides a field of
//! `GraspRules` (`clearance_m`, `fingers_down_rad.N`, `palm_below_top_m.N` of tilt N,
//! `ball_fingers_down_rad`, `ball_preshape_rad.N`). Judged by the simulator's truth as the demo
//! is: lifted ≥ 5 cm and held there 2 s. Prints the palms and forces every 10 cycles unless
//! `--quiet`, and one result line.
use anyhow::{bail, Context};
use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use bdg_model::{arm_q, RobotModel};
use bdg_perception::{perceive, PerceptionConfig};
use bdg_rt::executor::{Executor, ExecutorConfig, Observation};
use bdg_sim::{SceneConfig, SimWorld, CONTROL_PERIOD_S};
use shm_schema::*;

fn set_rule(rules: &mut GraspRules, assignment: &str) -> anyhow::Result<()> {
    let (name, value) = assignment
        .split_once('=')
        .context("--set wants RULE=VALUE")?;
    let value: f64 = value.parse().context("--set value")?;
    match name {
        "clearance_m" => rules.clearance_m = value,
        "approach_margin_m" => rules.approach_margin_m = value,
        "ball_fingers_down_rad" => rules.ball_fingers_down_rad = value,
        other => {
            let indexed =
                |prefix: &str| -> Option<usize> { other.strip_prefix(prefix)?.parse().ok() };
            if let Some(index) = indexed("ball_preshape_rad.") {
                *rules
                    .ball_preshape_rad
                    .get_mut(index)
                    .context("preshape index 0..6")? = value;
            } else if let Some(index) = indexed("fingers_down_rad.") {
                rules
                    .tilts
                    .get_mut(index)
                    .context("tilt index 0..5")?
                    .fingers_down_rad = value;
            } else if let Some(index) = indexed("palm_below_top_m.") {
                rules
                    .tilts
                    .get_mut(index)
                    .context("tilt index 0..5")?
                    .palm_below_top_m = value;
            } else {
                bail!("unknown rule {other}");
            }
        }
    }
    Ok(())
}

fn geometry_from_camera(world: &mut SimWorld) -> anyhow::Result<ObjectGeometry> {
    let mut frame = Box::new(core::mem::MaybeUninit::<RgbdFrame>::uninit());
    let frame = RgbdFrame::zero_in_place(&mut frame);
    world.render_camera(frame);
    frame.header.seq = 1;
    let perceived = perceive(frame, &PerceptionConfig::default())?;
    Ok(ObjectGeometry::from_cloud(&perceived.points_in_torso)?)
}

fn main() -> anyhow::Result<()> {
    let model = RobotModel::own()?;
    let mut config = ExecutorConfig::default();
    let mut rules = GraspRules::default();
    let mut scene = SceneConfig::default();
    let (mut quiet, mut from_cloud, mut print_goal) = (false, false, false);
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--no-refine" => {
                config.stages.squeeze = false;
                config.stages.finger_close = false;
            }
            "--quiet" => quiet = true,
            "--cloud" => from_cloud = true,
            "--print-goal" => print_goal = true,
            "--scene" => {
                let path = args.next().context("--scene FILE")?;
                scene = SceneConfig::from_toml_file(std::path::Path::new(&path))?;
            }
            "--set" => set_rule(&mut rules, &args.next().context("--set RULE=VALUE")?)?,
            other => bail!("unknown argument {other}"),
        }
    }
    let name = scene.name.clone();
    let mut executor = Executor::new(&model, config)?;
    let mut world = SimWorld::new(scene)?;
    let mut state = JointState::zeroed();
    let mut sense = HandSense::zeroed();
    let mut truth = ObjectTruth::zeroed();
    let mut command = JointCommand::zeroed();
    let mut last_state = ExecutorState::Idle;
    let (mut max_lift_m, mut lifted_since_s, mut hold_s) = (0.0f64, None::<f64>, 0.0f64);
    let mut done_at_s = None::<f64>;
    // During Hold: how far the object holds the palms apart beyond their command (what the
    // executor's coming load check reads), the smallest value, m.
    let mut held_apart_m = f64::INFINITY;
    for cycle in 1..=2000u64 {
        world.fill_joint_state(&mut state);
        world.fill_hand_sense(&mut sense);
        world.fill_object_truth(&mut truth);
        state.header.seq = cycle;
        sense.header.seq = cycle;
        let mut set = GraspSet::zeroed();
        let grasp = if cycle == 3 {
            let geometry = if from_cloud {
                geometry_from_camera(&mut world)?
            } else {
                ObjectGeometry::from_object_truth(&truth)?
            };
            println!("geometry: {geometry:?}");
            set.header.seq = 1;
            set.count = 1;
            let grasp = analytic_grasp(&model, &geometry, &rules)?;
            println!(
                "grasp: across axis {}, fingers down {:.0}° {:.0}°",
                grasp.across_axis,
                grasp.tilts[0].fingers_down_rad.to_degrees(),
                grasp.tilts[1].fingers_down_rad.to_degrees()
            );
            if print_goal {
                println!("goal: {:.2?}", &grasp.joints_rad[..14]);
            }
            set.candidates[0].joints_rad = grasp.joints_rad;
            set.candidates[0].flags = grasp_flags::VALID;
            Some(&set)
        } else {
            None
        };
        let out = executor.step(&Observation {
            joint_state: Some(&state),
            hand_sense: Some(&sense),
            grasp_set: grasp,
            operator: None,
        });
        let lift_m =
            truth.object_in_torso.translation_m[2] - truth.initial_object_in_torso.translation_m[2];
        max_lift_m = max_lift_m.max(lift_m);
        if lift_m >= 0.05 {
            let since = *lifted_since_s.get_or_insert(truth.sim_time_s);
            hold_s = hold_s.max(truth.sim_time_s - since);
        } else {
            lifted_since_s = None;
        }
        let palm = |side: Side, q: &[f64; DOF]| {
            model
                .arm(side)
                .palm_pose(&arm_q(side, q))
                .translation
                .vector
        };
        if out.state == ExecutorState::Hold {
            let separation = |q: &[f64; DOF]| (palm(Side::Left, q) - palm(Side::Right, q)).norm();
            held_apart_m =
                held_apart_m.min(separation(&state.position_rad) - separation(&out.position_rad));
        }
        if !quiet && (out.state != last_state || cycle % 10 == 0) {
            let (left, right) = (
                palm(Side::Left, &state.position_rad),
                palm(Side::Right, &state.position_rad),
            );
            let (left_cmd, right_cmd) = (
                palm(Side::Left, &out.position_rad),
                palm(Side::Right, &out.position_rad),
            );
            let mut status = ExecutorStatus::zeroed();
            executor.fill_status(&mut status);
            let finger_pads = |side: Side| {
                sense.tactile[side.index()]
                    .iter()
                    .enumerate()
                    .filter(|(index, _)| {
                        PADS.iter().any(|pad| {
                            pad.digit != Digit::Palm
                                && (pad.offset..pad.offset + pad.len()).contains(index)
                        })
                    })
                    .map(|(_, &raw)| raw)
                    .max()
                    .unwrap_or(0)
            };
            println!(
                "{cycle:4} load check: palm pads {:?} raw, finger pads [{}, {}] raw, load {:.1} N",
                status.palm_contact_raw,
                finger_pads(Side::Left),
                finger_pads(Side::Right),
                status.carried_load_n
            );
            println!(
                "{cycle:4} {:12} palms L {:+.3} {:+.3} {:+.3} R {:+.3} {:+.3} {:+.3} | sep meas {:.3} cmd {:.3} | force L {:?} R {:?} | palm N {:.1} {:.1} | obj {:+.3} {:+.3} lift {:+.3}",
                out.state.name(),
                left.x, left.y, left.z, right.x, right.y, right.z,
                (left - right).norm(),
                (left_cmd - right_cmd).norm(),
                sense.force_n[0].map(|f| (f * 10.0).round() / 10.0),
                sense.force_n[1].map(|f| (f * 10.0).round() / 10.0),
                world.palm_force_n()[0],
                world.palm_force_n()[1],
                truth.object_in_torso.translation_m[0],
                truth.object_in_torso.translation_m[1],
                lift_m,
            );
        }
        last_state = out.state;
        if cycle == 4 && executor.last_rejection().is_some() {
            println!("goal rejected: {}", executor.last_rejection());
            break;
        }
        if matches!(out.state, ExecutorState::Fault | ExecutorState::Failed) {
            println!("{}: {}", out.state.name(), executor.fault());
            break;
        }
        if out.state == ExecutorState::Done {
            let at = *done_at_s.get_or_insert(truth.sim_time_s);
            if truth.sim_time_s - at > 1.0 {
                break;
            }
        }
        command.position_rad = out.position_rad;
        command.mode = out.mode as u32;
        world.apply_command(&command)?;
        world.step_period(CONTROL_PERIOD_S)?;
    }
    let success = max_lift_m >= 0.05 && hold_s >= 2.0;
    println!(
        "{name}: {} — lifted {max_lift_m:.3} m, held {hold_s:.2} s, executor {}, palms held {:.1} mm apart beyond their command, object at ({:+.3}, {:+.3}) m",
        if success { "SUCCESS" } else { "FAILURE" },
        last_state.name(),
        held_apart_m * 1e3,
        truth.object_in_torso.translation_m[0],
        truth.object_in_torso.translation_m[1],
    );
    Ok(())
}
