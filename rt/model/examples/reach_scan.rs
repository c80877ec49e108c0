//! Scans box centroids for which the analytic hug is reachable (a tool for choosing scenes).
use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use bdg_model::RobotModel;
use nalgebra::Vector3;

fn main() -> anyhow::Result<()> {
    let model = RobotModel::own()?;
    let half_width_m: f64 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(0.2);
    for zi in 0..9 {
        let z = -0.2 + 0.05 * zi as f64;
        let mut row = format!("z={z:+.2}: ");
        for xi in 0..8 {
            let x = 0.2 + 0.05 * xi as f64;
            let target = ObjectGeometry::upright_box(
                Vector3::new(x, 0.0, z),
                [0.30, 2.0 * half_width_m, 0.25],
                0.0,
            )?;
            row.push(
                if analytic_grasp(&model, &target, &GraspRules::default()).is_ok() {
                    '#'
                } else {
                    '.'
                },
            );
        }
        println!("{row}   (x from 0.20 to 0.55)");
    }
    Ok(())
}
