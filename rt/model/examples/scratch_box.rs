use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use bdg_model::RobotModel;
use nalgebra::Vector3;
fn main() -> anyhow::Result<()> {
    let model = RobotModel::own()?;
    let a: Vec<f64> = std::env::args()
        .skip(1)
        .map(|s| s.parse().unwrap())
        .collect();
    let (sx, sy, sz, yaw_deg) = (a[0], a[1], a[2], a[3]);
    for yi in 0..5 {
        let y = a[4] + 0.03 * yi as f64;
        let mut row = format!("yaw {yaw_deg:+3.0} y {y:+.2}: ");
        for xi in 0..10 {
            let x = 0.36 + 0.03 * xi as f64;
            let g = ObjectGeometry::upright_box(
                Vector3::new(x, y, sz / 2.0),
                [sx, sy, sz],
                yaw_deg.to_radians(),
            )?;
            row.push(match analytic_grasp(&model, &g, &GraspRules::default()) {
                Ok(gr) => {
                    if gr.across_axis == 1 {
                        '#'
                    } else {
                        'o'
                    }
                }
                Err(_) => '.',
            });
        }
        println!("{row}  (x 0.36..0.63)");
    }
    Ok(())
}
