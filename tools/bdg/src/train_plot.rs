//! The loss curve of `bdg train` as a PNG: train and validation loss against step, log scale.

use std::path::Path;

use anyhow::{anyhow, Result};
use bdg_benches::plot::{text, BLUE_, ORANGE};
use plotters::prelude::*;

/// Draw `(step, train, validation)` rows into `path`.
pub fn plot_losses(path: &Path, title: &str, rows: &[(usize, f64, Option<f64>)]) -> Result<()> {
    let failed = |e: String| anyhow!("cannot draw {}: {e}", path.display());
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| failed(e.to_string()))?;
    let positive: Vec<f64> = rows
        .iter()
        .flat_map(|(_, t, v)| [Some(*t), *v])
        .flatten()
        .filter(|v| v.is_finite() && *v > 0.0)
        .collect();
    let low = positive.iter().copied().fold(f64::INFINITY, f64::min);
    let high = positive.iter().copied().fold(0.0, f64::max);
    let last_step = rows.last().map(|r| r.0).unwrap_or(1).max(1);
    text(&root, 20, 10, title, BLACK, 2).map_err(failed)?;
    if positive.is_empty() {
        return root.present().map_err(|e| failed(e.to_string()));
    }
    let (left, top, right, bottom) = (70, 50, 880, 460);
    let area = root.margin(top, 500 - bottom, left, 900 - right);
    let (ylow, yhigh) = (
        low.log10().floor(),
        high.log10().ceil().max(low.log10().floor() + 1.0),
    );
    let mut chart = ChartBuilder::on(&area)
        .build_cartesian_2d(0.0..last_step as f64, ylow..yhigh)
        .map_err(|e| failed(e.to_string()))?;
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(0)
        .y_labels(0)
        .draw()
        .map_err(|e| failed(e.to_string()))?;
    let train: Vec<(f64, f64)> = rows
        .iter()
        .filter(|r| r.1 > 0.0)
        .map(|r| (r.0 as f64, r.1.log10()))
        .collect();
    let validation: Vec<(f64, f64)> = rows
        .iter()
        .filter_map(|r| r.2.filter(|v| *v > 0.0).map(|v| (r.0 as f64, v.log10())))
        .collect();
    chart
        .draw_series(LineSeries::new(train, BLUE_.stroke_width(2)))
        .map_err(|e| failed(e.to_string()))?;
    chart
        .draw_series(LineSeries::new(validation, ORANGE.stroke_width(2)))
        .map_err(|e| failed(e.to_string()))?;
    let ink: RGBColor = BLACK;
    for decade in (ylow as i32)..=(yhigh as i32) {
        let y = bottom - ((decade as f64 - ylow) / (yhigh - ylow) * (bottom - top) as f64) as i32;
        text(&root, 8, y - 4, &format!("1e{decade}"), ink, 1).map_err(failed)?;
    }
    text(&root, left, bottom + 12, "0", ink, 1).map_err(failed)?;
    text(
        &root,
        right - 60,
        bottom + 12,
        &format!("{last_step} steps"),
        ink,
        1,
    )
    .map_err(failed)?;
    text(&root, left + 20, top + 8, "train loss", BLUE_, 1).map_err(failed)?;
    text(
        &root,
        left + 20,
        top + 20,
        "validation loss (held-out objects)",
        ORANGE,
        1,
    )
    .map_err(failed)?;
    root.present().map_err(|e| failed(e.to_string()))
}
