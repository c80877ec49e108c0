//! Every shipped scene is grasped: `bdg demo --scripted --lock-step --no-perception --scene S`
//! across the real `bdg-sim` and `bdg-rt` processes succeeds (object lifted ≥ 5 cm and held 2 s,
//! executor Done) for each `.toml` in `tools/sim/scenes/` — every object kind, boxes at yaws up
//! to ±45° — so a scene added there is covered without touching this file.

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use bdg_tests::{binary, repo_root, run_with_deadline, unique_prefix};

/// A number following `label` in `line` ("lifted 0.083 m" → 0.083).
fn number_after(line: &str, label: &str) -> Option<f64> {
    line.split(label)
        .nth(1)?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

fn shipped_scenes() -> Vec<PathBuf> {
    let dir = repo_root().join("tools/sim/scenes");
    let mut scenes: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| entry.expect("directory entry").path())
        .filter(|path| path.extension().is_some_and(|e| e == "toml"))
        .collect();
    scenes.sort();
    scenes
}

#[test]
fn the_scripted_grasp_lifts_and_holds_the_object_of_every_shipped_scene_in_lock_step() {
    let scenes = shipped_scenes();
    assert!(
        scenes.len() >= 10,
        "only {} scenes in tools/sim/scenes",
        scenes.len()
    );
    let config = repo_root().join("config/bdg.toml");
    let mut failures = Vec::new();
    let mut report = Vec::new();
    // One demo at a time: each pins its processes to the same cores.
    for path in &scenes {
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("scene")
            .to_owned();
        let started = Instant::now();
        let mut command = Command::new(binary("bdg"));
        // The grasp is the subject, and the scripted grasp does not use the cloud: without
        // perception no frame is rendered (a vessel's frame takes 90-190 ms here, 5× the demo).
        command
            .args([
                "demo",
                "--scripted",
                "--lock-step",
                "--no-perception",
                "--prefix",
            ])
            .arg(unique_prefix(&stem))
            .arg("--config")
            .arg(&config)
            .arg("--scene")
            .arg(path);
        let output = match run_with_deadline(&mut command, Duration::from_secs(240)) {
            Ok(output) => output,
            Err(timed_out) => {
                failures.push(format!("{stem}: {timed_out}"));
                continue;
            }
        };
        let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
        let result = stdout
            .lines()
            .rev()
            .find(|line| line.contains("SUCCESS") || line.contains("FAILURE"))
            .unwrap_or("(no result line)")
            .to_owned();
        let lift = number_after(&result, "lifted ").unwrap_or(f64::NAN);
        let hold = number_after(&result, "held ").unwrap_or(f64::NAN);
        report.push(format!(
            "{stem:20} {} lift {lift:.3} m, hold {hold:.2} s ({:.1} s wall)",
            if result.contains("SUCCESS") {
                "SUCCESS"
            } else {
                "FAILURE"
            },
            started.elapsed().as_secs_f64()
        ));
        let code = output.status.code().unwrap_or(-1);
        if code != 0 || !result.contains("SUCCESS") || !(lift >= 0.05 && hold >= 2.0) {
            failures.push(format!(
                "{stem}: exit {code}: {result}\n{stdout}\n{}",
                String::from_utf8_lossy(&output.stderr)
            ));
        }
    }
    println!("{}", report.join("\n"));
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}
