//! One scripted grasp trial with the executor and the simulator in one process, printing the
//! palms and forces each cycle: a tool for tuning, not part of the stack.
use bdg_model::grasp::{analytic_grasp, HugShape, HugTarget};
use bdg_model::{arm_q, RobotModel};
use bdg_rt::executor::{Executor, ExecutorConfig, Observation};
use bdg_sim::{SceneConfig, SimWorld, CONTROL_PERIOD_S};
use nalgebra::Vector3;
use shm_schema::*;

fn main() -> anyhow::Result<()> {
    let model = RobotModel::own()?;
    let mut config = ExecutorConfig::default();
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--no-refine") {
        config.stages.squeeze = false;
        config.stages.finger_close = false;
    }
    let mut executor = Executor::new(&model, config)?;
    let mut world = SimWorld::new(SceneConfig::default())?;
    let mut state = JointState::zeroed();
    let mut sense = HandSense::zeroed();
    let mut truth = ObjectTruth::zeroed();
    let mut command = JointCommand::zeroed();
    let mut last_state = ExecutorState::Idle;
    for cycle in 1..=900u64 {
        world.fill_joint_state(&mut state);
        world.fill_hand_sense(&mut sense);
        world.fill_object_truth(&mut truth);
        state.header.seq = cycle;
        sense.header.seq = cycle;
        let mut set = GraspSet::zeroed();
        let grasp = if cycle == 3 {
            let [x, y, z] = truth.object_in_torso.translation_m;
            let target = HugTarget {
                centroid_in_torso: Vector3::new(x, y, z),
                half_width_m: truth.object_extent_m[1] / 2.0,
                half_height_m: truth.object_extent_m[2] / 2.0,
            };
            set.header.seq = 1;
            set.count = 1;
            set.candidates[0].joints_rad = analytic_grasp(&model, &target, &HugShape::default())?;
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
        if out.state != last_state || cycle % 10 == 0 {
            let measured: Vec<f64> = Side::BOTH
                .iter()
                .map(|s| {
                    model
                        .arm(*s)
                        .palm_pose(&arm_q(*s, &state.position_rad))
                        .translation
                        .vector
                        .y
                })
                .collect();
            let commanded: Vec<f64> = Side::BOTH
                .iter()
                .map(|s| {
                    model
                        .arm(*s)
                        .palm_pose(&arm_q(*s, &out.position_rad))
                        .translation
                        .vector
                        .y
                })
                .collect();
            let palm_z = model
                .arm(Side::Left)
                .palm_pose(&arm_q(Side::Left, &state.position_rad))
                .translation
                .vector
                .z;
            println!(
                "{cycle:4} {:12} x {:.3} palm y meas {:+.3} {:+.3} cmd {:+.3} {:+.3} z {:.3} | force L {:?} | palm N {:.1} {:.1} | obj z {:.3}",
                out.state.name(), model.arm(Side::Right).palm_pose(&arm_q(Side::Right, &state.position_rad)).translation.vector.x, measured[0], measured[1], commanded[0], commanded[1], palm_z,
                sense.force_n[0].map(|f| (f * 10.0).round() / 10.0),
                world.palm_force_n()[0], world.palm_force_n()[1],
                truth.object_in_torso.translation_m[2]
            );
            last_state = out.state;
        }
        if cycle == 4 && executor.last_rejection().is_some() {
            println!("goal rejected: {}", executor.last_rejection());
        }
        if out.state == ExecutorState::Fault {
            println!("fault: {}", executor.fault());
            break;
        }
        command.position_rad = out.position_rad;
        command.mode = out.mode as u32;
        world.apply_command(&command)?;
        world.step_period(CONTROL_PERIOD_S)?;
    }
    Ok(())
}
