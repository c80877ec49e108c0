//! The paper's "without arm squeezing" ablation as it is meant: the palms placed in light
//! contact with the box's faces (not a centimetre short of them, which would decide the
//! outcome by geometry), then no squeeze. What happens is reported and asserted from the
//! simulator's truth, and the executor must say the same: Done if and only if the box was
//! lifted ≥ 5 cm and held 2 s.
//!
//! Light contact is found, not assumed: the analytic goal's palm clearance is stepped inward
//! until both palm pads read contact when the insertion ends. The same placement with the
//! squeeze on is the control: it must lift and hold the box, so the ablation's outcome is the
//! squeeze's doing, not the placement's.

use std::fmt::Write as _;

use bdg_dataset::trial::{run_trial, TrialOutcome};
use bdg_model::grasp::{analytic_grasp, GraspRules, ObjectGeometry};
use bdg_model::RobotModel;
use bdg_rt::executor::{ExecutorConfig, StageSwitches};
use bdg_sim::SceneConfig;
use nalgebra::Vector3;
use shm_schema::{ExecutorState, DOF};

/// The default scene's box: 0.30 × 0.40 × 0.25 m at x = 0.45 m, resting on the table at z = 0.
fn default_box() -> ObjectGeometry {
    ObjectGeometry::upright_box(Vector3::new(0.45, 0.0, 0.125), [0.30, 0.40, 0.25], 0.0)
        .expect("the default box")
}

fn goal(model: &RobotModel, clearance_m: f64) -> [f64; DOF] {
    let rules = GraspRules {
        clearance_m,
        ..ExecutorConfig::default().grasp_rules()
    };
    analytic_grasp(model, &default_box(), &rules)
        .expect("the hug is reachable")
        .joints_rad
}

fn config(squeeze: bool, finger_close: bool) -> ExecutorConfig {
    ExecutorConfig {
        stages: StageSwitches {
            squeeze,
            finger_close,
            ..StageSwitches::default()
        },
        ..ExecutorConfig::default()
    }
}

fn trial(goal: &[f64; DOF], config: ExecutorConfig) -> TrialOutcome {
    run_trial(SceneConfig::default(), config, goal, 2.5, 30.0).expect("the trial runs")
}

fn describe(name: &str, clearance_m: f64, outcome: &TrialOutcome) -> String {
    format!(
        "| {name} | {:+.1} mm | {:.1} / {:.1} N | {:.3} m | {:.2} s | {} | {} |",
        clearance_m * 1e3,
        outcome.palm_force_at_contact_n[0],
        outcome.palm_force_at_contact_n[1],
        outcome.max_lift_m,
        outcome.held_s,
        outcome.state.name(),
        if outcome.reason.is_some() {
            outcome.reason.to_string()
        } else {
            "-".to_string()
        }
    )
}

#[test]
fn palms_in_light_contact_without_the_squeeze_and_the_executor_reports_what_the_box_did() {
    let model = RobotModel::own().expect("own model");
    // Find light contact: the outermost placement at which both palm pads touch when the
    // insertion ends (no squeeze, no fingers, no lift: only the placement).
    let placement_only = ExecutorConfig {
        stages: StageSwitches {
            squeeze: false,
            finger_close: false,
            lift: false,
            hold: false,
            ..StageSwitches::default()
        },
        ..ExecutorConfig::default()
    };
    let contact_raw = ExecutorConfig::default().tactile_threshold_raw;
    let mut light = None;
    let mut probes = String::new();
    for step in 0..=20 {
        let clearance_m = -0.002 * f64::from(step);
        let outcome = trial(&goal(&model, clearance_m), placement_only);
        let _ = write!(
            probes,
            " {:+.0} mm: taxels {:?}, {:.1}/{:.1} N;",
            clearance_m * 1e3,
            outcome.palm_taxel_at_contact,
            outcome.palm_force_at_contact_n[0],
            outcome.palm_force_at_contact_n[1]
        );
        if outcome
            .palm_taxel_at_contact
            .iter()
            .all(|&raw| raw > contact_raw)
        {
            light = Some((clearance_m, outcome));
            break;
        }
    }
    let Some((clearance_m, placed)) = light else {
        panic!("no placement down to -40 mm put both palm pads in contact:{probes}");
    };
    println!("light contact at {:+.1} mm:{probes}", clearance_m * 1e3);

    let goal = goal(&model, clearance_m);
    let rows = [
        ("control: squeeze on", trial(&goal, config(true, true))),
        ("no squeeze", trial(&goal, config(false, true))),
        (
            "no squeeze, no finger closing",
            trial(&goal, config(false, false)),
        ),
    ];
    let mut table = String::from(
        "| variant | palm clearance | palm force at contact (L / R) | max lift | held ≥ 5 cm | \
         executor | reason |\n|---|---|---|---|---|---|---|\n",
    );
    for (name, outcome) in &rows {
        table.push_str(&describe(name, clearance_m, outcome));
        table.push('\n');
    }
    println!("{table}");
    let dir = bdg_tests::repo_root().join("target/ablation");
    std::fs::create_dir_all(&dir).expect("target/ablation");
    std::fs::write(dir.join("light_contact.md"), &table).expect("write the table");

    // The placement is light: the palms touch, with a fraction of what the squeeze presses.
    assert!(
        placed.palm_force_at_contact_n.iter().all(|&f| f < 15.0),
        "not light contact: {:?}",
        placed.palm_force_at_contact_n
    );
    // The control lifts and holds: the placement itself is graspable.
    let control = &rows[0].1;
    assert!(control.lifted_and_held(), "control: {control:?}");
    assert_eq!(control.state, ExecutorState::Done, "{}", control.reason);
    // Each ablation: whatever the box did, the executor reports it.
    for (name, outcome) in &rows[1..] {
        assert_eq!(
            outcome.state == ExecutorState::Done,
            outcome.lifted_and_held(),
            "{name}: executor {} ({}) but the box lifted {:.3} m, held {:.2} s",
            outcome.state.name(),
            outcome.reason,
            outcome.max_lift_m,
            outcome.held_s
        );
        assert!(
            matches!(outcome.state, ExecutorState::Done | ExecutorState::Failed),
            "{name}: {:?} {}",
            outcome.state,
            outcome.reason
        );
    }
}
