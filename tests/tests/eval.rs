//! `bdg eval` through the real processes with the shipped model: `--quick` (two held-out
//! objects, one placement, one trial, three variants) writes its table, JSON, chart and one
//! record per trial; every failure has a cause, and the trials made to fail a known way get
//! that cause (without the squeeze the palms only touch the box: no load after the lift; an
//! object too small to segment: perception). A second run of the same command resumes (runs
//! nothing) and gives the same table; the folder run with fewer variants keeps the others
//! aside and takes them back; shards merged give the table of the whole; a second
//! evaluation with the same seed, rendering every camera frame where the first stopped at the
//! goal, gives the same table and the same outcome for every trial, a success at the same
//! simulated instant (on a loaded machine too: the world waits for the goal).
//!
//! Whether the full system succeeds is not asserted: that is the model's quality, measured by
//! the full run in the README, not a property of the harness.

use std::path::Path;
use std::time::Duration;

use bdg_tests::{require_release, run_bdg};

const LIMIT: Duration = Duration::from_secs(900);

fn records(dir: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("trials.jsonl")).expect("trials.jsonl");
    text.lines()
        .map(|line| serde_json::from_str(line).expect("a JSON record per line"))
        .collect()
}

fn quick(out: &Path) -> bdg_tests::BdgRun {
    let out = out.display().to_string();
    let run = run_bdg(&["eval", "--quick", "--seed", "2026", "--out", &out], LIMIT);
    assert_eq!(run.code, Some(0), "{}\n{}", run.stdout, run.stderr);
    run
}

#[test]
fn quick_evaluation_tables_causes_resume_merge_and_determinism() {
    require_release("bdg eval");
    let scratch = tempfile::tempdir().expect("scratch dir");
    let first = scratch.path().join("first");
    quick(&first);
    let table = std::fs::read_to_string(first.join("table.md")).expect("table.md");
    assert!(
        table.contains("| variant | storage_box | cardboard_box | total |"),
        "{table}"
    );
    for variant in ["full", "no_squeeze", "no_planning"] {
        assert!(table.contains(&format!("| {variant} |")), "{table}");
    }
    assert!(table.contains("Failures by cause"), "{table}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(first.join("table.json")).unwrap()).unwrap();
    assert_eq!(json["rows"].as_array().map(Vec::len), Some(3), "{json}");
    let png = std::fs::read(first.join("chart.png")).expect("chart.png");
    assert_eq!(&png[1..4], b"PNG");

    let trials = records(&first);
    assert_eq!(trials.len(), 6);
    assert_eq!(
        first.join("logs").read_dir().unwrap().count(),
        6,
        "a log per trial"
    );
    for record in &trials {
        let success = record["success"].as_bool().unwrap();
        assert_eq!(success, record["cause"].is_null(), "{record}");
        if record["variant"] == "no_squeeze" {
            // Made to fail: palms placed against the box but never pressed into it.
            assert!(!success, "{record}");
            assert_eq!(record["cause"], "no_load_after_lift", "{record}");
        }
    }

    // The same command again: nothing left to run, the same table.
    let again = quick(&first);
    assert!(again.stdout.contains("6 already done"), "{}", again.stdout);
    assert_eq!(
        std::fs::read_to_string(first.join("table.md")).unwrap(),
        table
    );

    // The folder with one variant: nothing to run, the other two kept aside; with all three
    // again they are taken back, and the table is the first one.
    let first_arg = first.display().to_string();
    let args = ["eval", "--quick", "--seed", "2026", "--out", &first_arg];
    let one = run_bdg(&[&args[..], &["--variants", "full"]].concat(), LIMIT);
    assert_eq!(one.code, Some(0), "{}\n{}", one.stdout, one.stderr);
    assert!(
        one.stdout.contains("2 trials (") && one.stdout.contains("2 already done"),
        "{}",
        one.stdout
    );
    assert!(
        one.stdout
            .contains("4 records of trials this plan does not hold"),
        "{}",
        one.stdout
    );
    assert_eq!(records(&first).len(), 2);
    let back = quick(&first);
    assert!(back.stdout.contains("6 already done"), "{}", back.stdout);
    assert_eq!(
        std::fs::read_to_string(first.join("table.md")).unwrap(),
        table
    );

    // Shards merged: split the records into two parts as `--shard 0/2` and `1/2` would.
    let settings = std::fs::read_to_string(first.join("settings.json")).unwrap();
    let lines: Vec<String> = std::fs::read_to_string(first.join("trials.jsonl"))
        .unwrap()
        .lines()
        .map(str::to_string)
        .collect();
    let mut parts = Vec::new();
    for shard in 0..2 {
        let part = scratch.path().join(format!("part{shard}"));
        std::fs::create_dir_all(&part).unwrap();
        std::fs::write(part.join("settings.json"), &settings).unwrap();
        let mine: Vec<&String> = lines
            .iter()
            .filter(|line| {
                let record: serde_json::Value = serde_json::from_str(line).unwrap();
                record["index"].as_u64().unwrap() % 2 == shard
            })
            .collect();
        let text: String = mine.iter().map(|l| format!("{l}\n")).collect();
        std::fs::write(part.join("trials.jsonl"), text).unwrap();
        parts.push(part.display().to_string());
    }
    let merged = scratch.path().join("merged");
    let merged_arg = merged.display().to_string();
    let run = run_bdg(
        &["eval", "merge", "--out", &merged_arg, &parts[1], &parts[0]],
        LIMIT,
    );
    assert_eq!(run.code, Some(0), "{}\n{}", run.stdout, run.stderr);
    assert_eq!(
        std::fs::read_to_string(merged.join("table.md")).unwrap(),
        table
    );

    // A second evaluation with the same seed, rendering the camera through every trial
    // (`--every-frame`) where the first stopped at the goal: the same table.
    let second = scratch.path().join("second");
    let second_arg = second.display().to_string();
    let run = run_bdg(
        &[
            "eval",
            "--quick",
            "--seed",
            "2026",
            "--out",
            &second_arg,
            "--every-frame",
        ],
        LIMIT,
    );
    assert_eq!(run.code, Some(0), "{}\n{}", run.stdout, run.stderr);
    let stopped = "(--frames-until-goal)";
    let sim_logs = |dir: &Path| -> Vec<String> {
        let mut logs: Vec<String> = dir
            .join("logs")
            .read_dir()
            .expect("logs/")
            .map(|entry| std::fs::read_to_string(entry.expect("entry").path()).expect("log"))
            .collect();
        logs.sort();
        logs
    };
    // Every trial whose goal was a grasp set the executor took (not a flagged one, which
    // ends the trial before the world steps on).
    let with_goal: Vec<String> = sim_logs(&first)
        .into_iter()
        .filter(|log| log.contains("goal from bdg-inference"))
        .collect();
    assert!(!with_goal.is_empty(), "no trial of --quick had a goal");
    for log in with_goal {
        assert!(
            log.contains(stopped),
            "the frames did not stop at the goal:\n{log}"
        );
    }
    for log in sim_logs(&second) {
        assert!(
            !log.contains(stopped),
            "--every-frame stopped the frames:\n{log}"
        );
    }
    assert_eq!(
        std::fs::read_to_string(second.join("table.md")).unwrap(),
        table,
        "two runs with the same seed, one with --every-frame, gave different tables"
    );
    // … and the same trials: the world waits for the goal, the judge starts at the goal's
    // frame and stops at the sample that decides a success, so neither the outcome nor a
    // success's figures (its time from the goal, lift, hold, drift and turn, to the bit)
    // depend on how fast this machine ran the processes. A failure's figures are those of the
    // poll that saw the executor end, and are not compared.
    let judged = |record: &serde_json::Value| -> Vec<String> {
        let mut keys = vec!["index", "success", "cause"];
        if record["success"] == true {
            keys.extend([
                "elapsed_s",
                "max_lift_m",
                "hold_s",
                "max_drift_m",
                "max_rotation_deg",
            ]);
        }
        keys.iter()
            .map(|key| format!("{key}={}", record[*key]))
            .collect()
    };
    let by_index = |dir: &Path| {
        let mut all: Vec<Vec<String>> = records(dir).iter().map(judged).collect();
        all.sort();
        all
    };
    assert_eq!(
        by_index(&second),
        by_index(&first),
        "two runs judged a trial differently (the second rendered every frame)"
    );
}

#[test]
fn an_object_too_small_to_see_fails_in_perception() {
    require_release("bdg eval");
    let scratch = tempfile::tempdir().expect("scratch dir");
    let objects = scratch.path().join("tiny.toml");
    std::fs::write(
        &objects,
        r#"
[[object]]
name = "dice"
split = "test"
shape = { kind = "box", size_m = [0.012, 0.012, 0.012] }
mass_kg = 0.01
friction = 0.6
x_m = [0.45, 0.45]
y_m = [0.0, 0.0]
yaw_deg = [0.0, 0.0]
"#,
    )
    .unwrap();
    let out = scratch.path().join("eval");
    let (objects_arg, out_arg) = (objects.display().to_string(), out.display().to_string());
    let run = run_bdg(
        &[
            "eval",
            "--objects",
            &objects_arg,
            "--placements",
            "1",
            "--trials",
            "1",
            "--variants",
            "full",
            "--out",
            &out_arg,
        ],
        LIMIT,
    );
    assert_eq!(run.code, Some(0), "{}\n{}", run.stdout, run.stderr);
    let trials = records(&out);
    assert_eq!(trials.len(), 1);
    assert_eq!(trials[0]["success"], false, "{}", trials[0]);
    assert_eq!(trials[0]["cause"], "perception", "{}", trials[0]);
}
