//! PNG histograms on a log-scale x axis (so the microsecond body and the millisecond tail of a
//! VM both show), one panel per condition, series overlaid as step outlines, with p99.9 marked.
//!
//! plotters draws the lines and encodes the PNG (bitmap backend only). Its text needs system
//! fonts (the `ttf` feature: fontconfig + freetype), so every label is drawn here from the
//! 8×8 bitmap font of `font8x8` instead: no system package is needed.

use std::path::Path;

use plotters::prelude::*;

use crate::samples::Summary;
use crate::BenchError;

/// One histogram of a panel.
#[derive(Debug, Clone)]
pub struct Series<'a> {
    /// Legend label.
    pub label: String,
    /// Line colour.
    pub color: RGBColor,
    /// Values, ns.
    pub values_ns: &'a [u64],
}

/// One panel: a condition, its series overlaid.
#[derive(Debug, Clone)]
pub struct Panel<'a> {
    /// Panel title.
    pub title: String,
    /// Series.
    pub series: Vec<Series<'a>>,
}

/// Series colours.
pub const BLUE_: RGBColor = RGBColor(31, 119, 180);
/// Series colours.
pub const ORANGE: RGBColor = RGBColor(230, 120, 10);
/// Series colours.
pub const GREEN_: RGBColor = RGBColor(30, 150, 30);
const GRID: RGBColor = RGBColor(225, 225, 225);
const INK: RGBColor = RGBColor(20, 20, 20);

const PANEL_W: i32 = 760;
const PANEL_H: i32 = 420;
const TITLE_H: i32 = 40;
const BINS_PER_DECADE: usize = 20;

/// A bitmap drawing area, as [`text`] draws on.
pub type Root<'a> = DrawingArea<BitMapBackend<'a>, plotters::coord::Shift>;

/// Draw `panels` in a grid of two columns under `title` and write the PNG at `path`.
pub fn histograms(
    path: &Path,
    title: &str,
    x_caption: &str,
    panels: &[Panel],
) -> Result<(), BenchError> {
    let failed = |message: String| BenchError::Plot {
        path: path.display().to_string(),
        message,
    };
    let cols = if panels.len() > 1 { 2 } else { 1 };
    let rows = panels.len().div_ceil(cols).max(1);
    let width = cols as i32 * PANEL_W;
    let height = TITLE_H + rows as i32 * PANEL_H;
    let root = BitMapBackend::new(path, (width as u32, height as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| failed(e.to_string()))?;
    text(&root, 12, 12, title, INK, 2).map_err(failed)?;
    for (index, panel) in panels.iter().enumerate() {
        let x0 = (index % cols) as i32 * PANEL_W;
        let y0 = TITLE_H + (index / cols) as i32 * PANEL_H;
        draw_panel(&root, x0, y0, x_caption, panel).map_err(failed)?;
    }
    root.present().map_err(|e| failed(e.to_string()))?;
    Ok(())
}

/// Decade-aligned log range covering every positive value.
fn x_range(panel: &Panel) -> (f64, f64) {
    let values = panel
        .series
        .iter()
        .flat_map(|s| s.values_ns.iter().copied());
    let (mut lo, mut hi) = (u64::MAX, 0u64);
    for value in values {
        lo = lo.min(value.max(1));
        hi = hi.max(value.max(1));
    }
    if hi == 0 {
        return (1e3, 1e6);
    }
    let lo = (lo as f64).log10().floor();
    let mut hi = (hi as f64).log10().ceil();
    if hi <= lo {
        hi = lo + 1.0;
    }
    (lo, hi)
}

fn draw_panel(root: &Root, x0: i32, y0: i32, caption: &str, panel: &Panel) -> Result<(), String> {
    let e = |error: DrawingAreaErrorKind<_>| error.to_string();
    let (left, right) = (x0 + 78, x0 + PANEL_W - 24);
    let (top, bottom) = (y0 + 34, y0 + PANEL_H - 104);
    let (log_lo, log_hi) = x_range(panel);
    let decades = (log_hi - log_lo).round() as usize;
    let bins = decades * BINS_PER_DECADE;
    let edge = |i: usize| 10f64.powf(log_lo + i as f64 / BINS_PER_DECADE as f64);
    let counts: Vec<Vec<u64>> = panel
        .series
        .iter()
        .map(|series| {
            let mut counts = vec![0u64; bins];
            for &value in series.values_ns {
                let position = ((value.max(1) as f64).log10() - log_lo) * BINS_PER_DECADE as f64;
                let bin = (position.floor().max(0.0) as usize).min(bins - 1);
                counts[bin] += 1;
            }
            counts
        })
        .collect();
    let max_count = counts.iter().flatten().copied().max().unwrap_or(1).max(1);
    let y_decades = ((max_count as f64).log10().ceil() as i32).max(1);
    let map_x = |value: f64| {
        left + (((value.log10() - log_lo) / (log_hi - log_lo)) * (right - left) as f64).round()
            as i32
    };
    // The y axis starts at half a sample, so a bin holding one sample (a tail) shows.
    let y_floor = 0.5f64.log10();
    let map_y = |count: u64| {
        if count == 0 {
            bottom
        } else {
            let fraction = ((count as f64).log10() - y_floor) / (y_decades as f64 - y_floor);
            bottom - (fraction * (bottom - top - 2) as f64).round() as i32 - 1
        }
    };

    text(root, left, y0 + 10, &panel.title, INK, 1)?;
    // Grid and ticks: every decade on x, every decade of counts on y.
    for decade in 0..=decades {
        let value = 10f64.powf(log_lo + decade as f64);
        let x = map_x(value);
        root.draw(&PathElement::new(vec![(x, top), (x, bottom)], GRID))
            .map_err(e)?;
        let label = format_ns(value);
        text(root, x - 4 * label.len() as i32, bottom + 6, &label, INK, 1)?;
        if decade < decades {
            for minor in 2..10 {
                let x = map_x(value * minor as f64);
                root.draw(&PathElement::new(vec![(x, bottom - 3), (x, bottom)], INK))
                    .map_err(e)?;
            }
        }
    }
    for decade in 0..=y_decades {
        let count = 10u64.pow(decade as u32);
        let y = map_y(count);
        root.draw(&PathElement::new(vec![(left, y), (right, y)], GRID))
            .map_err(e)?;
        let label = format_count(count);
        text(
            root,
            left - 8 - 8 * label.len() as i32,
            y - 4,
            &label,
            INK,
            1,
        )?;
    }
    root.draw(&Rectangle::new([(left, top), (right, bottom)], INK))
        .map_err(e)?;
    text(root, left, top - 12, "samples per bin (log)", INK, 1)?;
    text(
        root,
        (left + right) / 2 - 4 * caption.len() as i32,
        bottom + 20,
        caption,
        INK,
        1,
    )?;

    for (index, (series, counts)) in panel.series.iter().zip(&counts).enumerate() {
        let style = series.color.stroke_width(2);
        let mut points = Vec::with_capacity(2 * bins + 2);
        points.push((map_x(edge(0)), bottom));
        for (bin, &count) in counts.iter().enumerate() {
            let y = map_y(count);
            points.push((map_x(edge(bin)), y));
            points.push((map_x(edge(bin + 1)), y));
        }
        points.push((map_x(edge(bins)), bottom));
        root.draw(&PathElement::new(points, style)).map_err(e)?;
        let legend_y = bottom + 40 + 14 * index as i32;
        root.draw(&Rectangle::new(
            [(left, legend_y), (left + 14, legend_y + 8)],
            series.color.filled(),
        ))
        .map_err(e)?;
        let legend = match Summary::of(series.values_ns) {
            Some(s) => {
                // p99.9 as a dashed vertical line in the series colour.
                let x = map_x(s.p999_ns.max(1) as f64);
                let mut y = top;
                while y < bottom {
                    root.draw(&PathElement::new(
                        vec![(x, y), (x, (y + 6).min(bottom))],
                        style,
                    ))
                    .map_err(e)?;
                    y += 12;
                }
                format!(
                    "{}: p50 {}  p99 {}  p99.9 {} (dashed)  max {}  n={}",
                    series.label,
                    format_ns(s.p50_ns as f64),
                    format_ns(s.p99_ns as f64),
                    format_ns(s.p999_ns as f64),
                    format_ns(s.max_ns as f64),
                    s.count
                )
            }
            None => format!("{}: no samples", series.label),
        };
        text(root, left + 20, legend_y, &legend, INK, 1)?;
    }
    Ok(())
}

/// `1.5us`, `20ms`...
pub fn format_ns(ns: f64) -> String {
    let (value, unit) = if ns >= 1e9 {
        (ns / 1e9, "s")
    } else if ns >= 1e6 {
        (ns / 1e6, "ms")
    } else if ns >= 1e3 {
        (ns / 1e3, "us")
    } else {
        (ns, "ns")
    };
    if value >= 100.0 || (value - value.round()).abs() < 1e-9 {
        format!("{value:.0}{unit}")
    } else if value >= 10.0 {
        format!("{value:.1}{unit}")
    } else {
        format!("{value:.2}{unit}")
    }
}

fn format_count(count: u64) -> String {
    match count {
        c if c >= 1_000_000 => format!("{}M", c / 1_000_000),
        c if c >= 1_000 => format!("{}k", c / 1_000),
        c => c.to_string(),
    }
}

/// Draw `s` with its top-left corner at (x, y), each font pixel `scale`×`scale` (no system
/// font needed: `bdg show` labels its figures with it too).
pub fn text(
    root: &Root,
    x: i32,
    y: i32,
    s: &str,
    color: RGBColor,
    scale: i32,
) -> Result<(), String> {
    for (index, ch) in s.chars().enumerate() {
        let glyph = font8x8::legacy::BASIC_LEGACY
            .get(ch as usize)
            .copied()
            .unwrap_or(font8x8::legacy::BASIC_LEGACY[b'?' as usize]);
        let cx = x + index as i32 * 8 * scale;
        for (row, bits) in glyph.iter().enumerate() {
            for col in 0..8 {
                if bits & (1 << col) == 0 {
                    continue;
                }
                let px = cx + col * scale;
                let py = y + row as i32 * scale;
                for dy in 0..scale {
                    for dx in 0..scale {
                        root.draw_pixel((px + dx, py + dy), &color)
                            .map_err(|e| e.to_string())?;
                    }
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_read_naturally() {
        assert_eq!(format_ns(1e3), "1us");
        assert_eq!(format_ns(1.5e6), "1.50ms");
        assert_eq!(format_ns(23_400.0), "23.4us");
        assert_eq!(format_count(10_000), "10k");
    }

    #[test]
    fn a_png_is_written_without_system_fonts() {
        let dir = std::env::temp_dir().join(format!("bdg-bench-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("test.png");
        let a: Vec<u64> = (1..2000).map(|i| 10_000 + i * 37).collect();
        let b: Vec<u64> = vec![];
        histograms(
            &path,
            "test",
            "ns, log scale",
            &[Panel {
                title: "panel".into(),
                series: vec![
                    Series {
                        label: "a".into(),
                        color: BLUE_,
                        values_ns: &a,
                    },
                    Series {
                        label: "b".into(),
                        color: ORANGE,
                        values_ns: &b,
                    },
                ],
            }],
        )
        .expect("drawn");
        let bytes = std::fs::read(&path).expect("written");
        assert_eq!(&bytes[1..4], b"PNG");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
