//! Prints the palm pose of the left arm for joint values given on the command line
//! (7 numbers, rad): a tool for choosing poses.
use bdg_model::RobotModel;
use shm_schema::Side;

fn main() -> anyhow::Result<()> {
    let model = RobotModel::own()?;
    let values: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse::<f64>())
        .collect::<Result<_, _>>()?;
    anyhow::ensure!(values.len() == 7, "give 7 joint values");
    let mut q = [0.0; 7];
    q.copy_from_slice(&values);
    let arm = model.arm(Side::Left);
    let palm = arm.palm_pose(&q);
    let poses = arm.link_poses(&q);
    println!(
        "palm at {:.3?}, normal {:.3?}",
        palm.translation.vector.as_slice(),
        arm.palm_normal(&q).as_slice()
    );
    for (index, pose) in poses.iter().enumerate() {
        println!("link {index}: {:.3?}", pose.translation.vector.as_slice());
    }
    Ok(())
}
