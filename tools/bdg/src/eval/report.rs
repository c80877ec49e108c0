//! The evaluation's tables from its trial records: success per object and in total, one row
//! per variant, in the paper's form; the failure taxonomy; the same as JSON; a bar chart.
//! Built only from the records (sorted by plan index), so a merged set of shards gives the
//! table an unsharded run gives, and wall-clock figures stay out of the tables.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{anyhow, Context, Result};
use bdg_benches::plot::{text, BLUE_};
use plotters::prelude::*;
use serde::Serialize;

use super::plan::TrialRecord;
use super::variant::VARIANTS;
use crate::outcome::Cause;

/// Successes of so many trials.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Cell {
    /// Trials that succeeded.
    pub successes: usize,
    /// Trials run.
    pub trials: usize,
}

impl Cell {
    fn add(&mut self, success: bool) {
        self.trials += 1;
        self.successes += usize::from(success);
    }

    /// Success rate, 0–1 (None with no trial).
    pub fn rate(&self) -> Option<f64> {
        (self.trials > 0).then(|| self.successes as f64 / self.trials as f64)
    }

    fn markdown(&self) -> String {
        match self.rate() {
            Some(rate) => format!("{}/{} ({:.0} %)", self.successes, self.trials, rate * 100.0),
            None => "–".to_string(),
        }
    }
}

/// One variant's row.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Row {
    /// Variant name.
    pub variant: String,
    /// Per object, in the table's object order.
    pub per_object: Vec<Cell>,
    /// All objects.
    pub total: Cell,
    /// Failures by cause.
    pub failures: BTreeMap<&'static str, usize>,
    /// Median simulated time from the goal to success over the successful trials, s.
    pub median_success_s: Option<f64>,
}

/// The whole table.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Table {
    /// Objects, in plan order.
    pub objects: Vec<String>,
    /// Rows, in the variants' table order.
    pub rows: Vec<Row>,
}

fn median(mut values: Vec<f64>) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(f64::total_cmp);
    let n = values.len();
    Some(if n % 2 == 1 {
        values[n / 2]
    } else {
        (values[n / 2 - 1] + values[n / 2]) / 2.0
    })
}

/// The table of `records` (any order).
pub fn table(records: &[TrialRecord]) -> Table {
    let mut sorted: Vec<&TrialRecord> = records.iter().collect();
    sorted.sort_by_key(|r| r.index);
    let mut objects: Vec<String> = Vec::new();
    for record in &sorted {
        if !objects.contains(&record.object) {
            objects.push(record.object.clone());
        }
    }
    let mut variants: Vec<String> = Vec::new();
    for record in &sorted {
        if !variants.contains(&record.variant) {
            variants.push(record.variant.clone());
        }
    }
    let order = |name: &String| {
        VARIANTS
            .iter()
            .position(|v| v.name == name)
            .unwrap_or(usize::MAX)
    };
    variants.sort_by_key(order);
    let rows = variants
        .iter()
        .map(|variant| {
            let mine: Vec<&&TrialRecord> =
                sorted.iter().filter(|r| &r.variant == variant).collect();
            let mut per_object = vec![Cell::default(); objects.len()];
            let mut total = Cell::default();
            let mut failures = BTreeMap::new();
            for record in &mine {
                if let Some(column) = objects.iter().position(|o| o == &record.object) {
                    per_object[column].add(record.success);
                }
                total.add(record.success);
                if let Some(cause) = record.cause {
                    *failures.entry(cause.name()).or_insert(0) += 1;
                }
            }
            let times = mine
                .iter()
                .filter(|r| r.success)
                .map(|r| r.elapsed_s)
                .collect();
            Row {
                variant: variant.clone(),
                per_object,
                total,
                failures,
                median_success_s: median(times),
            }
        })
        .collect();
    Table { objects, rows }
}

impl Table {
    /// The success table and the failure taxonomy in Markdown.
    pub fn markdown(&self) -> String {
        let mut out = String::new();
        out.push_str("| variant |");
        for object in &self.objects {
            out.push_str(&format!(" {object} |"));
        }
        out.push_str(" total |\n|---|");
        for _ in 0..=self.objects.len() {
            out.push_str("---:|");
        }
        out.push('\n');
        for row in &self.rows {
            out.push_str(&format!("| {} |", row.variant));
            for cell in &row.per_object {
                out.push_str(&format!(" {} |", cell.markdown()));
            }
            out.push_str(&format!(" **{}** |\n", row.total.markdown()));
        }
        out.push_str("\nFailures by cause (one per failed trial):\n\n| variant |");
        let causes: Vec<Cause> = Cause::ALL
            .into_iter()
            .filter(|c| self.rows.iter().any(|r| r.failures.contains_key(c.name())))
            .collect();
        for cause in &causes {
            out.push_str(&format!(" {} |", cause.name()));
        }
        out.push_str(" failed |\n|---|");
        for _ in 0..=causes.len() {
            out.push_str("---:|");
        }
        out.push('\n');
        for row in &self.rows {
            out.push_str(&format!("| {} |", row.variant));
            for cause in &causes {
                out.push_str(&format!(
                    " {} |",
                    row.failures.get(cause.name()).copied().unwrap_or(0)
                ));
            }
            out.push_str(&format!(" {} |\n", row.total.trials - row.total.successes));
        }
        out
    }

    /// Median simulated time to success per variant, Markdown.
    pub fn timing_markdown(&self) -> String {
        let mut out = String::from("| variant | median trial to success (sim) |\n|---|---:|\n");
        for row in &self.rows {
            let median = row
                .median_success_s
                .map_or("–".to_string(), |s| format!("{s:.1} s"));
            out.push_str(&format!("| {} | {median} |\n", row.variant));
        }
        out
    }

    /// Bar chart of each variant's total success rate.
    pub fn chart(&self, path: &Path, title: &str) -> Result<()> {
        let failed = |e: String| anyhow!("cannot draw {}: {e}", path.display());
        let (width, row_height) = (900i32, 26i32);
        let height = 70 + row_height * self.rows.len().max(1) as i32;
        let root = BitMapBackend::new(path, (width as u32, height as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| failed(e.to_string()))?;
        text(&root, 20, 12, title, BLACK, 2).map_err(failed)?;
        let (label_w, left, right) = (20, 220, width - 120);
        for (i, row) in self.rows.iter().enumerate() {
            let top = 50 + i as i32 * row_height;
            text(&root, label_w, top + 6, &row.variant, BLACK, 1).map_err(failed)?;
            let rate = row.total.rate().unwrap_or(0.0);
            let end = left + ((right - left) as f64 * rate) as i32;
            root.draw(&Rectangle::new(
                [(left, top + 2), (end.max(left + 1), top + row_height - 4)],
                BLUE_.filled(),
            ))
            .map_err(|e| failed(e.to_string()))?;
            root.draw(&Rectangle::new(
                [(left, top + 2), (right, top + row_height - 4)],
                BLACK,
            ))
            .map_err(|e| failed(e.to_string()))?;
            let label = format!("{:.0} % of {}", rate * 100.0, row.total.trials);
            text(&root, right + 8, top + 6, &label, BLACK, 1).map_err(failed)?;
        }
        root.present().map_err(|e| failed(e.to_string()))?;
        Ok(())
    }

    /// Write table.md, table.json and chart.png into `dir`.
    pub fn write(&self, dir: &Path, header: &str) -> Result<()> {
        let md = dir.join("table.md");
        std::fs::write(&md, format!("{header}\n\n{}", self.markdown()))
            .with_context(|| format!("cannot write {}", md.display()))?;
        let json = dir.join("table.json");
        std::fs::write(&json, serde_json::to_string_pretty(self)?)
            .with_context(|| format!("cannot write {}", json.display()))?;
        self.chart(
            &dir.join("chart.png"),
            "bdg eval: success over the held-out trials",
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(index: usize, variant: &str, object: &str, cause: Option<Cause>) -> TrialRecord {
        TrialRecord {
            index,
            variant: variant.into(),
            object: object.into(),
            placement_index: 0,
            placement_xy_yaw: [0.45, 0.0, 0.0],
            trial: index,
            seed: 1,
            success: cause.is_none(),
            cause,
            summary: String::new(),
            max_lift_m: 0.08,
            hold_s: 2.0,
            elapsed_s: index as f64,
            max_drift_m: 0.0,
            max_rotation_deg: 0.0,
            wall_s: 10.0 + index as f64,
            recording: None,
            revision: "0123456789abcdef".into(),
        }
    }

    #[test]
    fn rows_count_per_object_and_causes_and_do_not_depend_on_order() {
        let records = vec![
            record(0, "full", "bucket", None),
            record(1, "no_squeeze", "bucket", Some(Cause::NoLoadAfterLift)),
            record(2, "full", "barrel", Some(Cause::Dropped)),
            record(3, "no_squeeze", "barrel", Some(Cause::NoLoadAfterLift)),
            record(4, "full", "bucket", None),
        ];
        let table = table(&records);
        assert_eq!(table.objects, ["bucket", "barrel"]);
        assert_eq!(table.rows[0].variant, "full");
        assert_eq!(
            table.rows[0].per_object[0],
            Cell {
                successes: 2,
                trials: 2
            }
        );
        assert_eq!(
            table.rows[0].per_object[1],
            Cell {
                successes: 0,
                trials: 1
            }
        );
        assert_eq!(
            table.rows[0].total,
            Cell {
                successes: 2,
                trials: 3
            }
        );
        assert_eq!(table.rows[0].failures.get("dropped"), Some(&1));
        assert_eq!(table.rows[1].failures.get("no_load_after_lift"), Some(&2));
        assert_eq!(table.rows[0].median_success_s, Some(2.0));
        let markdown = table.markdown();
        assert!(
            markdown.contains("| full | 2/2 (100 %) | 0/1 (0 %) | **2/3 (67 %)** |"),
            "{markdown}"
        );
        // Shards come back in any order; wall times differ between runs: same table.
        let mut shuffled: Vec<TrialRecord> = records.iter().rev().cloned().collect();
        for r in &mut shuffled {
            r.wall_s *= 3.0;
        }
        assert_eq!(super::table(&shuffled).markdown(), markdown);
    }
}
