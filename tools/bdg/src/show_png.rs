//! `bdg show --png`: `frames.png`, a strip of the recorded camera frames, and `trial.png`, palm
//! distance, finger forces and object height over time with the executor's state changes
//! marked. Drawn with plotters' bitmap backend and the bench's 8×8 bitmap font (no system fonts).

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use bdg_benches::plot::{text, Root, BLUE_, GREEN_, ORANGE};
use bdg_record::reader::RawMessage;
use bdg_record::visual::decode_rgb;
use plotters::prelude::*;

use crate::show::Series;

const INK: RGBColor = RGBColor(20, 20, 20);
const GRID: RGBColor = RGBColor(225, 225, 225);
const MARK: RGBColor = RGBColor(160, 160, 160);
const RED_: RGBColor = RGBColor(200, 40, 40);

/// Frames in the strip.
const STRIP_FRAMES: usize = 6;
/// Each frame is shrunk by this factor.
const SHRINK: usize = 2;

/// Write both figures into `dir`; returns their paths.
pub fn write(
    dir: &Path,
    name: &str,
    series: &Series,
    frames: &[RawMessage],
    frame_times_s: &[f64],
) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut written = Vec::new();
    if frames.is_empty() {
        println!("{name}: no camera frame recorded: frames.png not written");
    } else {
        let path = dir.join("frames.png");
        frame_strip(&path, name, frames, frame_times_s)?;
        written.push(path);
    }
    let path = dir.join("trial.png");
    trial_plot(&path, name, series)?;
    written.push(path);
    Ok(written)
}

fn failed(path: &Path) -> impl Fn(String) -> anyhow::Error + '_ {
    move |message| anyhow!("cannot draw {}: {message}", path.display())
}

fn frame_strip(path: &Path, name: &str, frames: &[RawMessage], times_s: &[f64]) -> Result<()> {
    let picks: Vec<usize> = if frames.len() <= STRIP_FRAMES {
        (0..frames.len()).collect()
    } else {
        (0..STRIP_FRAMES)
            .map(|i| i * (frames.len() - 1) / (STRIP_FRAMES - 1))
            .collect()
    };
    let mut tiles = Vec::new();
    for &index in &picks {
        let frame = &frames[index];
        let (width, height, rgb) = decode_rgb(&frame.data)
            .map_err(|e| anyhow!("{name}: camera frame {index} is malformed: {e}"))?;
        let t_s = times_s.get(index).copied().unwrap_or(0.0);
        tiles.push((frame, t_s, width / SHRINK, height / SHRINK, width, rgb));
    }
    let tile_w = tiles.iter().map(|t| t.2).max().unwrap_or(1) as i32;
    let tile_h = tiles.iter().map(|t| t.3).max().unwrap_or(1) as i32;
    let cols = tiles.len().min(3) as i32;
    let rows = (tiles.len() as i32 + cols - 1) / cols;
    let label_h = 16;
    let (width, height) = (cols * tile_w, rows * (tile_h + label_h));
    let root = BitMapBackend::new(path, (width as u32, height as u32)).into_drawing_area();
    let fail = failed(path);
    root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
    for (slot, (frame, t_s, w, h, full_w, rgb)) in tiles.iter().enumerate() {
        let x0 = (slot as i32 % cols) * tile_w;
        let y0 = (slot as i32 / cols) * (tile_h + label_h);
        for y in 0..*h {
            for x in 0..*w {
                // The mean of each SHRINK × SHRINK block.
                let mut sum = [0u32; 3];
                for dy in 0..SHRINK {
                    for dx in 0..SHRINK {
                        let at = ((y * SHRINK + dy) * full_w + x * SHRINK + dx) * 3;
                        for (channel, value) in sum.iter_mut().enumerate() {
                            *value += u32::from(rgb[at + channel]);
                        }
                    }
                }
                let n = (SHRINK * SHRINK) as u32;
                let color = RGBColor((sum[0] / n) as u8, (sum[1] / n) as u8, (sum[2] / n) as u8);
                root.draw_pixel((x0 + x as i32, y0 + label_h + y as i32), &color)
                    .map_err(|e| fail(e.to_string()))?;
            }
        }
        let label = format!("t {t_s:.2} s, frame {}", frame.sequence);
        text(&root, x0 + 4, y0 + 4, &label, INK, 1).map_err(&fail)?;
    }
    root.present().map_err(|e| fail(e.to_string()))?;
    Ok(())
}

/// A tick step of 1, 2 or 5 × 10^k giving about five ticks over `span`.
fn tick_step(span: f64) -> f64 {
    let raw = (span / 5.0).max(1e-9);
    let magnitude = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * magnitude)
        .find(|step| *step >= raw)
        .unwrap_or(10.0 * magnitude)
}

fn label(value: f64, step: f64) -> String {
    // A tick a rounding error away from 0 reads "0", not "-0.00".
    let value = if value.abs() < 1e-6 * step {
        0.0
    } else {
        value
    };
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10().floor()) as usize
    };
    format!("{value:.decimals$}")
}

struct Line<'a> {
    label: &'a str,
    color: RGBColor,
    points: &'a [(f64, f64)],
}

struct Panel<'a> {
    title: &'a str,
    lines: Vec<Line<'a>>,
    /// Horizontal reference lines (value, label).
    marks: Vec<(f64, String)>,
}

const PLOT_W: i32 = 1100;
const PANEL_H: i32 = 230;
const LEFT: i32 = 80;
const RIGHT: i32 = 24;

fn trial_plot(path: &Path, name: &str, series: &Series) -> Result<()> {
    let panels = [
        Panel {
            title: "palm distance (m), from FK of the measured joints",
            lines: vec![Line {
                label: "palms",
                color: BLUE_,
                points: &series.palm_distance_m,
            }],
            marks: Vec::new(),
        },
        Panel {
            title: "largest force on a closing digit (N)",
            lines: vec![
                Line {
                    label: "left hand",
                    color: BLUE_,
                    points: &series.finger_force_n[0],
                },
                Line {
                    label: "right hand",
                    color: ORANGE,
                    points: &series.finger_force_n[1],
                },
            ],
            marks: vec![(
                series.contact_force_n,
                format!("contact {:.1} N", series.contact_force_n),
            )],
        },
        Panel {
            title: "object height over its start (m), ground truth",
            lines: vec![Line {
                label: "object",
                color: GREEN_,
                points: &series.lift_m,
            }],
            marks: vec![(
                series.criterion_lift_m,
                format!("success {:.2} m", series.criterion_lift_m),
            )],
        },
    ];
    let title_h = 44;
    let height = title_h + panels.len() as i32 * PANEL_H + 30;
    let root = BitMapBackend::new(path, (PLOT_W as u32, height as u32)).into_drawing_area();
    let fail = failed(path);
    root.fill(&WHITE).map_err(|e| fail(e.to_string()))?;
    text(&root, 12, 10, name, INK, 1).map_err(&fail)?;
    let t_max = panels
        .iter()
        .flat_map(|p| p.lines.iter().flat_map(|l| l.points.iter().map(|p| p.0)))
        .fold(1.0f64, f64::max);
    for (index, panel) in panels.iter().enumerate() {
        let top = title_h + index as i32 * PANEL_H;
        draw_panel(&root, top, panel, t_max, series, index == 0).map_err(&fail)?;
    }
    text(
        &root,
        PLOT_W / 2 - 120,
        height - 18,
        "executor time (s): (cycle - 1) x period",
        INK,
        1,
    )
    .map_err(&fail)?;
    root.present().map_err(|e| fail(e.to_string()))?;
    Ok(())
}

fn draw_panel(
    root: &Root,
    top: i32,
    panel: &Panel,
    t_max: f64,
    series: &Series,
    label_states: bool,
) -> Result<(), String> {
    let e = |error: DrawingAreaErrorKind<_>| error.to_string();
    let (left, right) = (LEFT, PLOT_W - RIGHT);
    let (plot_top, bottom) = (top + 40, top + PANEL_H - 22);
    let values = panel
        .lines
        .iter()
        .flat_map(|l| l.points.iter().map(|p| p.1))
        .chain(panel.marks.iter().map(|m| m.0))
        .filter(|v| v.is_finite());
    let (mut lo, mut hi) = values.fold((0.0f64, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    });
    if !hi.is_finite() || hi <= lo {
        hi = lo + 1.0;
    }
    let pad = 0.05 * (hi - lo);
    lo -= pad;
    hi += pad;
    let map_x = |t: f64| left + ((t / t_max) * (right - left) as f64).round() as i32;
    let map_y =
        |v: f64| bottom - (((v - lo) / (hi - lo)) * (bottom - plot_top) as f64).round() as i32;

    text(root, left, top + 8, panel.title, INK, 1)?;
    let y_step = tick_step(hi - lo);
    let mut tick = (lo / y_step).ceil() * y_step;
    while tick <= hi {
        let y = map_y(tick);
        root.draw(&PathElement::new(vec![(left, y), (right, y)], GRID))
            .map_err(e)?;
        let text_value = label(tick, y_step);
        text(
            root,
            left - 8 - 8 * text_value.len() as i32,
            y - 4,
            &text_value,
            INK,
            1,
        )?;
        tick += y_step;
    }
    let x_step = tick_step(t_max);
    let mut t = 0.0;
    while t <= t_max + 1e-9 {
        let x = map_x(t);
        root.draw(&PathElement::new(vec![(x, bottom), (x, bottom + 4)], INK))
            .map_err(e)?;
        let text_value = label(t, x_step);
        text(
            root,
            x - 4 * text_value.len() as i32,
            bottom + 8,
            &text_value,
            INK,
            1,
        )?;
        t += x_step;
    }
    for (index, span) in series.states.iter().enumerate() {
        let x = map_x(span.t_s);
        let mut y = plot_top;
        while y < bottom {
            root.draw(&PathElement::new(
                vec![(x, y), (x, (y + 4).min(bottom))],
                MARK,
            ))
            .map_err(e)?;
            y += 8;
        }
        if label_states {
            let row = (index % 2) as i32;
            let name = span.state.name();
            // Near the right edge the name goes to the left of its line.
            let width = 8 * name.len() as i32;
            let at = if x + 2 + width > right {
                x - 2 - width
            } else {
                x + 2
            };
            text(root, at, top + 20 + 10 * row, name, MARK, 1)?;
        }
    }
    for (value, name) in &panel.marks {
        let y = map_y(*value);
        root.draw(&PathElement::new(vec![(left, y), (right, y)], RED_))
            .map_err(e)?;
        text(
            root,
            right - 8 * name.len() as i32 - 4,
            y + 4,
            name,
            RED_,
            1,
        )?;
    }
    root.draw(&Rectangle::new([(left, plot_top), (right, bottom)], INK))
        .map_err(e)?;
    for (index, line) in panel.lines.iter().enumerate() {
        let points: Vec<(i32, i32)> = line
            .points
            .iter()
            .filter(|p| p.1.is_finite())
            .map(|&(t, v)| (map_x(t), map_y(v)))
            .collect();
        root.draw(&PathElement::new(points, line.color.stroke_width(2)))
            .map_err(e)?;
        let legend_x = left + 8 + 130 * index as i32;
        root.draw(&Rectangle::new(
            [(legend_x, plot_top + 6), (legend_x + 12, plot_top + 14)],
            line.color.filled(),
        ))
        .map_err(e)?;
        text(root, legend_x + 16, plot_top + 6, line.label, INK, 1)?;
    }
    Ok(())
}
