//! Temporary experiment: what the executor can sense about a carried load.
use bdg_model::grasp::{analytic_grasp, HugShape, HugTarget};
use bdg_model::{arm_q, RobotModel};
use bdg_rt::executor::{Executor, ExecutorConfig, Observation};
use bdg_sim::{SceneConfig, SimWorld, CONTROL_PERIOD_S};
use shm_schema::*;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let model = RobotModel::own()?;
    let mut config = ExecutorConfig::default();
    if args.iter().any(|a| a == "--no-refine") {
        config.stages.squeeze = false;
        config.stages.finger_close = false;
    }
    if args.iter().any(|a| a == "--no-squeeze") {
        config.stages.squeeze = false;
    }
    let slip = args.iter().any(|a| a == "--slip");
    let mut scene = SceneConfig::default();
    if let Some(pos) = args.iter().position(|a| a == "--scene") {
        scene = SceneConfig::from_toml_file(std::path::Path::new(&args[pos + 1]))?;
    }
    if let Some(pos) = args.iter().position(|a| a == "--yaw") {
        scene.object.rpy_rad[2] = args[pos + 1].parse::<f64>()?.to_radians();
    }
    if let Some(pos) = args.iter().position(|a| a == "--clearance") {
        let _ = pos;
    }
    let clearance: f64 = args
        .iter()
        .position(|a| a == "--clearance")
        .map(|p| args[p + 1].parse().unwrap())
        .unwrap_or(0.01);
    let mut executor = Executor::new(&model, config)?;
    let mut world = SimWorld::new(scene)?;
    let mut state = JointState::zeroed();
    let mut sense = HandSense::zeroed();
    let mut truth = ObjectTruth::zeroed();
    let mut command = JointCommand::zeroed();
    let mut slipped = false;
    let mut last = ExecutorState::Idle;
    for cycle in 1..=1100u64 {
        world.fill_joint_state(&mut state);
        world.fill_hand_sense(&mut sense);
        world.fill_object_truth(&mut truth);
        state.header.seq = cycle;
        sense.header.seq = cycle;
        let mut set = GraspSet::zeroed();
        let grasp = if cycle == 3 {
            let target = HugTarget::from_object_truth(&truth);
            set.header.seq = 1;
            set.count = 1;
            let shape = HugShape {
                clearance_m: clearance,
                ..HugShape::default()
            };
            set.candidates[0].joints_rad = analytic_grasp(&model, &target, &shape)?;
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
        if slip && !slipped && out.state == ExecutorState::Hold {
            world.set_object_friction(Some(0.0));
            slipped = true;
            println!("---- friction 0");
        }
        let st = out.state;
        if matches!(
            st,
            ExecutorState::FingerClose
                | ExecutorState::Lift
                | ExecutorState::Hold
                | ExecutorState::Done
                | ExecutorState::Squeeze
                | ExecutorState::HandPreshape
        ) && (cycle % 5 == 0)
        {
            let pm: Vec<_> = Side::BOTH
                .iter()
                .map(|s| {
                    model
                        .arm(*s)
                        .palm_pose(&arm_q(*s, &state.position_rad))
                        .translation
                        .vector
                })
                .collect();
            let pc: Vec<_> = Side::BOTH
                .iter()
                .map(|s| {
                    model
                        .arm(*s)
                        .palm_pose(&arm_q(*s, &out.position_rad))
                        .translation
                        .vector
                })
                .collect();
            let sep_m = (pm[0] - pm[1]).norm();
            let sep_c = (pc[0] - pc[1]).norm();
            let sag = [pc[0].z - pm[0].z, pc[1].z - pm[1].z];
            let eff: f64 = state.effort_nm[0..4].iter().map(|e| e.abs()).sum::<f64>();
            let mut fz = [0.0; 2];
            for s in Side::BOTH {
                let q = arm_q(s, &state.position_rad);
                let j = model.arm(s).jacobian(&q);
                let tau = nalgebra::SVector::<f64, 7>::from_column_slice(&state.effort_nm[s.arm()]);
                let jjt = j * j.transpose();
                let w = -(jjt.try_inverse().unwrap() * (j * tau));
                fz[s.index()] = w[2];
            }
            let palm_pad = PADS.iter().find(|p| p.digit == Digit::Palm).unwrap();
            let mut pinfo = String::new();
            for s in Side::BOTH {
                let tax =
                    &sense.tactile[s.index()][palm_pad.offset..palm_pad.offset + palm_pad.len()];
                let total: f64 = tax.iter().map(|&v| v as f64).sum();
                let (mut r, mut c) = (0.0, 0.0);
                for (i, &v) in tax.iter().enumerate() {
                    r += (i / palm_pad.cols) as f64 * v as f64;
                    c += (i % palm_pad.cols) as f64 * v as f64;
                }
                if total > 0.0 {
                    r /= total;
                    c /= total;
                }
                let pmax = tax.iter().max().copied().unwrap_or(0);
                let fmax_other = sense.tactile[s.index()][..palm_pad.offset]
                    .iter()
                    .max()
                    .copied()
                    .unwrap_or(0);
                let _ = (r, c);
                pinfo += &format!(
                    " P{} {:6.0} max {:4} other {:4}",
                    s.index(),
                    total,
                    pmax,
                    fmax_other
                );
            }
            let fmax = sense.force_n.iter().flatten().cloned().fold(0.0, f64::max);
            let fsum: f64 = sense.force_n.iter().flatten().sum();
            let taxmax = sense.tactile.iter().flatten().cloned().max().unwrap_or(0);
            println!(
                "{cycle:4} {:12} z {:+.3}{} Fz {:+6.2} {:+6.2} sepgap {:+.4} sag {:+.4} {:+.4} eff0-3 {:6.2} e {:?} fmax {:5.2} fsum {:5.2} tax {:4} objz {:.3} contacts {}",
                st.name(), truth.object_in_torso.translation_m[2] - truth.initial_object_in_torso.translation_m[2], pinfo, fz[0], fz[1], sep_m - sep_c, sag[0], sag[1], eff,
                state.effort_nm[0..4].iter().map(|e| (e*10.0).round()/10.0).collect::<Vec<_>>(),
                fmax, fsum, taxmax,
                truth.object_in_torso.translation_m[2] - truth.initial_object_in_torso.translation_m[2],
                truth.robot_contacts
            );
        }
        if out.state != last
            && matches!(
                out.state,
                ExecutorState::Fault
                    | ExecutorState::Failed
                    | ExecutorState::Done
                    | ExecutorState::Hold
            )
        {
            println!(
                "STATE {} at {cycle}: {} load {:.1} N",
                out.state.name(),
                executor.fault(),
                executor.carried_load_n()
            );
        }
        last = out.state;
        if out.state == ExecutorState::Fault {
            break;
        }
        command.position_rad = out.position_rad;
        command.mode = out.mode as u32;
        world.apply_command(&command)?;
        world.step_period(CONTROL_PERIOD_S)?;
    }
    Ok(())
}
