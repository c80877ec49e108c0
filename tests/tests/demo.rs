//! The foundation's acceptance: the scripted bimanual grasp lifts and holds the 40 × 30 × 25 cm,
//! 2 kg box with the real `bdg-sim` and `bdg-rt` processes in lock-step, and without the
//! squeeze and the finger closing the same box is not held.

use std::process::Command;
use std::sync::Mutex;
use std::time::Duration;

use bdg_tests::{binary, repo_root, run_with_deadline, unique_prefix};

/// The demos pin processes to the same cores: run them one at a time.
static ONE_DEMO_AT_A_TIME: Mutex<()> = Mutex::new(());

fn demo(tag: &str, extra: &[&str]) -> (i32, String) {
    let _guard = ONE_DEMO_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    let config = repo_root().join("config/bdg.toml");
    let mut command = Command::new(binary("bdg"));
    command
        .args(["demo", "--scripted", "--lock-step", "--prefix"])
        .arg(unique_prefix(tag))
        .arg("--config")
        .arg(&config)
        .args(extra);
    let output = run_with_deadline(&mut command, Duration::from_secs(240))
        .expect("bdg demo finishes within 240 s");
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    println!("{stdout}\n{stderr}");
    (output.status.code().unwrap_or(-1), stdout)
}

fn result_line(stdout: &str) -> &str {
    stdout
        .lines()
        .rev()
        .find(|line| line.contains("SUCCESS") || line.contains("FAILURE"))
        .unwrap_or("")
}

/// Lift in metres from the result line.
fn lifted_m(line: &str) -> f64 {
    line.split("lifted ")
        .nth(1)
        .and_then(|rest| rest.split(' ').next())
        .and_then(|value| value.parse().ok())
        .unwrap_or(f64::NAN)
}

#[test]
fn scripted_grasp_lifts_and_holds_the_box_across_real_processes_in_lock_step() {
    let (code, stdout) = demo("full", &[]);
    let line = result_line(&stdout);
    assert_eq!(code, 0, "demo failed: {line}");
    assert!(line.contains("SUCCESS"), "{line}");
    assert!(lifted_m(line) >= 0.05, "{line}");
}

#[test]
fn without_squeeze_and_finger_closing_the_box_is_not_held() {
    let (code, stdout) = demo("no-refinement", &["--disable", "squeeze,finger_close"]);
    let line = result_line(&stdout);
    assert_eq!(code, 1, "expected a failed trial: {line}");
    assert!(line.contains("FAILURE"), "{line}");
    assert!(lifted_m(line) < 0.05, "{line}");
}
