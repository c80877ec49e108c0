//! The foundation's acceptance: the scripted bimanual grasp lifts and holds the 40 × 30 × 25 cm,
//! 2 kg box with the real `bdg-sim` and `bdg-rt` processes in lock-step, and without the
//! squeeze and the finger closing the same box is not held; `bdg demo` finds its shipped
//! configuration from any working directory; and the real-time path (both processes on the
//! wall clock at 50 Hz, as `bdg demo --scripted` runs for a person) completes the grasp.

use std::path::Path;
use std::process::Command;
use std::sync::Mutex;
use std::time::Duration;

use bdg_tests::{binary, repo_root, run_with_deadline, unique_prefix};

/// The demos pin processes to the same cores: run them one at a time.
static ONE_DEMO_AT_A_TIME: Mutex<()> = Mutex::new(());

/// How one `bdg demo --scripted` is started.
struct Demo<'a> {
    tag: &'a str,
    lock_step: bool,
    /// `--config config/bdg.toml` (else the default the binary ships with).
    repo_config: bool,
    /// Working directory (else this test's).
    cwd: Option<&'a Path>,
    extra: &'a [&'a str],
}

impl Demo<'_> {
    fn lock_step<'a>(tag: &'a str, extra: &'a [&'a str]) -> Demo<'a> {
        Demo {
            tag,
            lock_step: true,
            repo_config: true,
            cwd: None,
            extra,
        }
    }

    /// Exit code and stdout (both streams are printed for the test log).
    fn run(&self) -> (i32, String) {
        let _guard = ONE_DEMO_AT_A_TIME
            .lock()
            .unwrap_or_else(|poisoned| poisoned.into_inner());
        let mut command = Command::new(binary("bdg"));
        command
            .args(["demo", "--scripted", "--prefix"])
            .arg(unique_prefix(self.tag));
        if self.lock_step {
            command.arg("--lock-step");
        }
        if self.repo_config {
            command
                .arg("--config")
                .arg(repo_root().join("config/bdg.toml"));
        }
        if let Some(cwd) = self.cwd {
            command.current_dir(cwd);
        }
        command.args(self.extra);
        let output = run_with_deadline(&mut command, Duration::from_secs(240))
            .unwrap_or_else(|timed_out| panic!("bdg demo ({}): {timed_out}", self.tag));
        let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
        let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
        println!("{stdout}\n{stderr}");
        (output.status.code().unwrap_or(-1), stdout)
    }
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

fn assert_lifted_and_held(code: i32, stdout: &str) {
    let line = result_line(stdout);
    assert_eq!(code, 0, "demo failed: {line}");
    assert!(line.contains("SUCCESS"), "{line}");
    assert!(lifted_m(line) >= 0.05, "{line}");
}

#[test]
fn scripted_grasp_lifts_and_holds_the_box_across_real_processes_in_lock_step() {
    let (code, stdout) = Demo::lock_step("full", &[]).run();
    assert_lifted_and_held(code, &stdout);
}

#[test]
fn without_squeeze_and_finger_closing_the_box_is_not_held() {
    let (code, stdout) =
        Demo::lock_step("no-refinement", &["--disable", "squeeze,finger_close"]).run();
    let line = result_line(&stdout);
    assert_eq!(code, 1, "expected a failed trial: {line}");
    assert!(line.contains("FAILURE"), "{line}");
    assert!(lifted_m(line) < 0.05, "{line}");
}

#[test]
fn bdg_demo_runs_from_the_root_directory_on_its_shipped_config() {
    // No --config, and a working directory where no config/bdg.toml exists.
    assert!(
        !Path::new("/config/bdg.toml").exists(),
        "/config/bdg.toml exists here"
    );
    let (code, stdout) = Demo {
        tag: "from-root",
        lock_step: true,
        repo_config: false,
        cwd: Some(Path::new("/")),
        extra: &[],
    }
    .run();
    assert!(
        stdout.contains("configuration: built-in"),
        "the launcher names the configuration it used:\n{stdout}"
    );
    assert_lifted_and_held(code, &stdout);
}

#[test]
fn scripted_grasp_lifts_and_holds_the_box_in_real_time() {
    // The path a person runs: simulator and executor on the wall clock at 50 Hz. Timing is
    // reported by the result line, never asserted (the VM stalls for 40-130 ms now and then).
    let (code, stdout) = Demo {
        tag: "real-time",
        lock_step: false,
        repo_config: true,
        cwd: None,
        extra: &[],
    }
    .run();
    assert!(stdout.contains("(real time,"), "{stdout}");
    assert_lifted_and_held(code, &stdout);
}
