//! Helpers for the workspace integration tests: locating the stack's binaries (built by
//! `cargo build --release --workspace`, which the README's test command runs first) and running
//! them with a deadline; [`stack::Stack`], the real processes of one stack driven from a test
//! (goals, re-arm, simulator faults, kill and restart); [`reliability`], the rows of the README's
//! reliability table the fault tests write.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

pub mod inproc;
pub mod reliability;
pub mod stack;

pub use stack::{GraspResult, Proc, Stack, StackOptions};

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."))
}

/// Path of a workspace binary in the same target profile as this test.
pub fn binary(name: &str) -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    // target/<profile>/deps/<test> → target/<profile>/<name>
    let profile_dir = exe
        .parent()
        .and_then(Path::parent)
        .map(Path::to_path_buf)
        .unwrap_or_default();
    let path = profile_dir.join(name);
    assert!(
        path.exists(),
        "{} is missing: run `cargo build --release --workspace` before the tests",
        path.display()
    );
    path
}

/// Run `command` to completion, killing it after `limit`. Returns its output, or None on timeout.
pub fn run_with_deadline(command: &mut Command, limit: Duration) -> Option<Output> {
    let mut child = command
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the binary starts");
    let started = Instant::now();
    loop {
        match child.try_wait() {
            Ok(Some(_)) => return child.wait_with_output().ok(),
            Ok(None) if started.elapsed() > limit => {
                let _ = child.kill();
                let _ = child.wait();
                return None;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(50)),
            Err(_) => return None,
        }
    }
}

/// A service prefix unique to this test process and `tag`.
pub fn unique_prefix(tag: &str) -> String {
    format!("bdg-test-{}-{tag}", std::process::id())
}
