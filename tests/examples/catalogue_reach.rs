//! Whether the analytic grasp (with the executor's rules) finds a goal for every catalogue
//! object at the corners and the centre of its placement range, from the truth of the object
//! resting there: a tool for choosing ranges (`tests/tests/catalogue.rs` checks the same after
//! the object settled, with the camera).
//!
//! ```sh
//! cargo run --release -p bdg_tests --example catalogue_reach -- [--grid N] [CATALOGUE.toml] [NAME...]
//! ```
//!
//! `--grid N` checks N × N × N placements spread over each range (lo to hi) instead.
use anyhow::Context;
use bdg_model::grasp::{analytic_grasp, ObjectGeometry};
use bdg_model::RobotModel;
use bdg_rt::executor::ExecutorConfig;
use bdg_sim::{Catalogue, SimWorld};
use bdg_tests::repo_root;
use shm_schema::{ObjectTruth, Zeroable};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1).peekable();
    let grid = if args.peek().is_some_and(|a| a == "--grid") {
        args.next();
        Some(args.next().context("--grid N")?.parse::<usize>()?.max(2))
    } else {
        None
    };
    let path = match args.peek() {
        Some(arg) if arg.ends_with(".toml") => args.next().map(Into::into),
        _ => None,
    }
    .unwrap_or_else(|| repo_root().join("objects/catalogue.toml"));
    let names: Vec<String> = args.collect();
    let catalogue = Catalogue::load(&path)?;
    let model = RobotModel::own()?;
    let rules = ExecutorConfig::default().grasp_rules();
    let mut failed = 0;
    for object in catalogue.objects() {
        if !names.is_empty() && !names.contains(&object.name) {
            continue;
        }
        let mut line = format!("{:<24}", object.name);
        let placements = match grid {
            None => object.corners_and_centre(),
            Some(n) => {
                let at = |r: [f64; 2], k: usize| r[0] + (r[1] - r[0]) * k as f64 / (n - 1) as f64;
                let mut all = Vec::new();
                for (i, j, k) in
                    (0..n).flat_map(|i| (0..n).flat_map(move |j| (0..n).map(move |k| (i, j, k))))
                {
                    all.push(bdg_sim::Placement {
                        x_m: at(object.x_m, i),
                        y_m: at(object.y_m, j),
                        yaw_rad: at(object.yaw_deg, k).to_radians(),
                    });
                }
                all
            }
        };
        for placement in placements {
            let world = SimWorld::new(object.scene(&placement)).context("builds")?;
            let mut truth = ObjectTruth::zeroed();
            world.fill_object_truth(&mut truth);
            let geometry = match ObjectGeometry::from_object_truth(&truth) {
                Ok(geometry) => geometry,
                Err(_) => ObjectGeometry::from_cloud(&world.object_surface_points_in_torso(0.01))?,
            };
            match analytic_grasp(&model, &geometry, &rules) {
                Ok(_) => line.push('#'),
                Err(error) => {
                    failed += 1;
                    line.push_str(&format!(
                        " [x {:.3} y {:+.3} yaw {:+.0}°: {error}] ",
                        placement.x_m,
                        placement.y_m,
                        placement.yaw_rad.to_degrees()
                    ));
                }
            }
        }
        println!("{line}");
    }
    println!("{failed} placements without a grasp");
    Ok(())
}
