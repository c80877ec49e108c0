//! Section 5's text: the table (report and terminal), the section around it, the failure
//! line and the per-request CSV.

use std::fmt::Write as _;

use shm_schema::ExecutorState;

use super::{Figures, GraspLatency, GraspLatencySettings, Shape, ShapeResult, TARGET_MS};

/// The CSV columns, one row per request (warm-up included, request 0).
pub const CSV_HEADER: &str = "shape,request,frame_seq,frame_index,capture_ns,cloud_seq,\
cloud_frame_seq,cloud_ns,set_seq,set_cloud_seq,set_ns,goal_seq,goal_candidate,plan_command_seq,\
plan_previous_state,plan_ns,command_seq,command_state,command_ns,arm_step_rad";

pub(super) fn csv_text(shapes: &[(Shape, Result<ShapeResult, String>)]) -> String {
    let state = |s: Option<ExecutorState>| s.map_or("?", ExecutorState::name);
    let mut text = format!("{CSV_HEADER}\n");
    for (shape, result) in shapes {
        let Ok(result) = result else { continue };
        for s in std::iter::once(&result.warmup).chain(&result.samples) {
            let _ = writeln!(
                text,
                "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:.6}",
                shape.slug(),
                s.request,
                s.frame_seq,
                s.frame_index,
                s.capture_ns,
                s.cloud_seq,
                s.cloud_frame_seq,
                s.cloud_ns,
                s.set_seq,
                s.set_cloud_seq,
                s.set_ns,
                s.goal_seq,
                s.goal_candidate,
                s.plan_command_seq,
                state(s.plan_previous_state),
                s.plan_ns,
                s.command_seq,
                state(s.command_state),
                s.command_ns,
                s.arm_step_rad
            );
        }
    }
    text
}

fn ms(figures: Option<Figures>, pick: fn(&Figures) -> f64) -> String {
    figures.map_or("—".to_string(), |f| format!("{:.1}", pick(&f)))
}

/// The table (report and stdout): per shape, requests, median / p90 / max and the per-stage
/// medians in ms, the target beside them.
pub fn table(result: &GraspLatency) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| shape | requests | frame → first arm command median ms | p90 ms | max ms | \
         capture → cloud (render + perception) median ms | cloud → grasp set (encoder + \
         sampling + ranking) median ms | grasp set → first arm command (executor planning) \
         median ms | of which set → plan's first command median ms | target | warm-up ms |"
    );
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|");
    for (shape, outcome) in &result.shapes {
        let name = format!("{} ({})", shape.name(), shape.processes());
        match outcome {
            Ok(shape_result) => {
                let total = shape_result.total();
                let [perception, synthesis, planning, plan_ready] = shape_result.stages();
                let verdict = match total {
                    Some(f) if f.median_ms <= TARGET_MS => {
                        format!("≤ {TARGET_MS:.0} ms: median met")
                    }
                    Some(_) => format!("≤ {TARGET_MS:.0} ms: not met"),
                    None => format!("≤ {TARGET_MS:.0} ms"),
                };
                let _ = writeln!(
                    md,
                    "| {name} | {} | {} | {} | {} | {} | {} | {} | {} | {verdict} | {:.1} |",
                    shape_result.samples.len(),
                    ms(total, |f| f.median_ms),
                    ms(total, |f| f.p90_ms),
                    ms(total, |f| f.max_ms),
                    ms(perception, |f| f.median_ms),
                    ms(synthesis, |f| f.median_ms),
                    ms(planning, |f| f.median_ms),
                    ms(plan_ready, |f| f.median_ms),
                    shape_result.warmup.total_ns() as f64 / 1e6,
                );
            }
            Err(error) => {
                let _ = writeln!(
                    md,
                    "| {name} | 0 | — | — | — | — | — | — | — | ≤ {TARGET_MS:.0} ms | failed: {} |",
                    error.replace('|', "/")
                );
            }
        }
    }
    md
}

/// The report's section; `heading` is its title line.
pub fn markdown(
    result: &Result<GraspLatency, String>,
    settings: &GraspLatencySettings,
    heading: &str,
) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "{heading}\n");
    if settings.requests == 0 {
        let _ = writeln!(md, "Not run (`--grasp-runs 0`).\n");
        return md;
    }
    let result = match result {
        Ok(result) => result,
        Err(error) => {
            let _ = writeln!(md, "Failed: {error}\n");
            return md;
        }
    };
    let _ = writeln!(
        md,
        "The learned pipeline as `bdg demo` starts it, in real time ({}), {} requests per \
         shape after one warm-up request. Each request is a fresh frame → a new grasp set → a \
         new plan: when bdg-rt's first arm command of a plan is out, the bench aborts the grasp \
         and re-arms the executor (`OperatorCommand` Abort, then Rearm), and bdg-inference \
         answers the next new cloud once it sees the executor Idle. Every figure is a difference \
         of the messages' own CLOCK_MONOTONIC stamps: the frame's (the physics instant it \
         shows), the `ObjectCloud`'s, the `GraspSet`'s and the first `JointCommand`'s (each \
         stamped as it is published); the stages add up to the total exactly. The first arm \
         command is the plan's first that moves the arms: the plan's first command is its start \
         point (the hold repeated), so set → first arm command is bdg-rt's wait for its next \
         20 ms cycle, its planning (one candidate per cycle) and one cycle of interpolation. \
         Each request moves the arms that one step before the abort, so their start drifts by a \
         step per request. Per request: `{}`.\n",
        result.stack,
        settings.requests,
        result.csv.file_name().map_or_else(
            || result.csv.display().to_string(),
            |name| format!("raw/{}", name.to_string_lossy())
        ),
    );
    md.push_str(&table(result));
    md.push('\n');
    for (shape, outcome) in &result.shapes {
        if let Ok(shape_result) = outcome {
            let drift_rad: f64 = std::iter::once(&shape_result.warmup)
                .chain(&shape_result.samples)
                .map(|s| s.arm_step_rad)
                .sum();
            let _ = writeln!(
                md,
                "- {}: the arms' start drifted at most {drift_rad:.3} rad on any joint over the \
                 run (the sum of each request's largest arm step)",
                shape.name()
            );
            if !shape_result.refused.is_empty() {
                let _ = writeln!(
                    md,
                    "- {}: {} sets were not counted: {}",
                    shape.name(),
                    shape_result.refused.len(),
                    shape_result.refused.join("; ")
                );
            }
        }
    }
    md.push('\n');
    md
}

/// The failure line for the bench's summary, when a shape could not be measured.
pub fn failure(
    result: &Result<GraspLatency, String>,
    settings: &GraspLatencySettings,
) -> Option<String> {
    if settings.requests == 0 {
        return None;
    }
    match result {
        Err(error) => Some(error.clone()),
        Ok(result) => {
            let failed: Vec<String> = result
                .shapes
                .iter()
                .filter_map(|(shape, outcome)| {
                    outcome
                        .as_ref()
                        .err()
                        .map(|error| format!("{}: {error}", shape.name()))
                })
                .collect();
            (!failed.is_empty()).then(|| failed.join("; "))
        }
    }
}
