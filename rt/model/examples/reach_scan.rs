//! Scans where on the table the analytic grasp finds a goal for a box (a tool for choosing
//! scenes): `cargo run --release -p bdg_model --example reach_scan -- [SX SY SZ YAW_DEG]`
//! (default the 30 × 40 × 25 cm box, yaw 0). `#` marks a grasp across the box's axis nearer the
//! torso's y, `o` one across the other axis, `.` none (out of reach, or no posture whose
//! approach, squeeze and lift the executor can run).
use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use bdg_model::RobotModel;
use nalgebra::Vector3;

fn main() -> anyhow::Result<()> {
    let model = RobotModel::own()?;
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|arg| arg.parse())
        .collect::<Result<_, _>>()?;
    let [sx, sy, sz, yaw_deg] = match args.as_slice() {
        [] => [0.30, 0.40, 0.25, 0.0],
        [sx, sy, sz, yaw] => [*sx, *sy, *sz, *yaw],
        _ => anyhow::bail!("usage: reach_scan [SX SY SZ YAW_DEG]"),
    };
    println!(
        "box {sx} × {sy} × {sz} m, yaw {yaw_deg}°, on a table at z = 0; x from 0.36 to 0.63 m"
    );
    for yi in 0..9 {
        let y = 0.16 - 0.04 * yi as f64;
        let mut row = format!("y={y:+.2}: ");
        for xi in 0..10 {
            let x = 0.36 + 0.03 * xi as f64;
            let centre = Vector3::new(x, y, sz / 2.0);
            let geometry = ObjectGeometry::upright_box(centre, [sx, sy, sz], yaw_deg.to_radians())?;
            row.push(
                match analytic_grasp(&model, &geometry, &GraspRules::default()) {
                    Ok(grasp) if grasp.across_axis == 1 => '#',
                    Ok(_) => 'o',
                    Err(_) => '.',
                },
            );
        }
        println!("{row}");
    }
    Ok(())
}
