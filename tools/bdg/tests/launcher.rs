//! `bdg demo` refuses a bad configuration or scene before it starts anything: one line on
//! stderr naming the file, the field and the rule, exit code 2, no child process (the launcher
//! never got as far as announcing one, nor creating its run directory).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// A folder of this test's own, removed when dropped.
struct Scratch(PathBuf);

impl Scratch {
    fn new(tag: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("bdg-launcher-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch folder");
        Scratch(dir)
    }

    fn write(&self, name: &str, text: &str) -> PathBuf {
        let path = self.0.join(name);
        std::fs::write(&path, text).expect("write");
        path
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Run `bdg demo --scripted --lock-step` with `args`; asserts it was refused up front and
/// returns its one stderr line.
fn refused(args: &[&Path], flags: &[&str]) -> String {
    let mut command = Command::new(env!("CARGO_BIN_EXE_bdg"));
    command.args([
        "demo",
        "--scripted",
        "--lock-step",
        "--wall-timeout-s",
        "30",
    ]);
    for (flag, path) in flags.iter().zip(args) {
        command.arg(flag).arg(path);
    }
    let child = command
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("bdg starts");
    let pid = child.id();
    // A refusal takes milliseconds; a launch that gets past the checks ends within the wall
    // timeout and fails the assertions below.
    let output = child.wait_with_output().expect("bdg ends");
    let stdout = String::from_utf8_lossy(&output.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&output.stderr).into_owned();
    let run_dir = std::env::temp_dir().join(format!("bdg-demo-{pid}"));
    assert_eq!(
        output.status.code(),
        Some(2),
        "exit code\nstdout:\n{stdout}\nstderr:\n{stderr}"
    );
    assert!(
        !stdout.contains("starting") && !stderr.contains("starting"),
        "a process was started:\n{stdout}\n{stderr}"
    );
    assert!(
        !run_dir.exists(),
        "the launcher got as far as creating {}",
        run_dir.display()
    );
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(lines.len(), 1, "one line:\n{stderr}");
    assert!(stdout.trim().is_empty(), "nothing on stdout:\n{stdout}");
    lines[0].to_string()
}

#[test]
fn a_scene_field_out_of_range_is_refused_in_one_line_before_anything_starts() {
    let scratch = Scratch::new("scene-range");
    let scene = scratch.write(
        "heavy.toml",
        "name = \"negative\"\n\n[object]\nmass_kg = -1.0\nfriction = 0.5\n",
    );
    let line = refused(&[&scene], &["--scene"]);
    assert!(line.contains(&scene.display().to_string()), "{line}");
    assert!(line.contains("object.mass_kg"), "{line}");
    assert!(line.contains("must be"), "the rule: {line}");
}

#[test]
fn a_scene_syntax_error_is_refused_in_one_line_before_anything_starts() {
    let scratch = Scratch::new("scene-syntax");
    let scene = scratch.write(
        "broken.toml",
        "name = \"broken\"\n\n[object]\nfriction = 0.5\nmass_kg = = 2.0\n",
    );
    let line = refused(&[&scene], &["--scene"]);
    assert!(line.contains(&scene.display().to_string()), "{line}");
    assert!(line.contains("object.mass_kg (line 5, column "), "{line}");
}

#[test]
fn a_config_syntax_error_is_refused_in_one_line_before_anything_starts() {
    let scratch = Scratch::new("config-syntax");
    let shipped = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/bdg.toml"),
    )
    .expect("the shipped config");
    // The shipped file with one value broken: an unterminated string.
    let broken = shipped.replacen("hold_s = 2.0", "hold_s = \"2.0", 1);
    assert_ne!(broken, shipped, "the shipped config sets hold_s = 2.0");
    let config = scratch.write("bdg.toml", &broken);
    let line = refused(&[&config], &["--config"]);
    assert!(line.contains(&config.display().to_string()), "{line}");
    assert!(line.contains("executor.hold_s (line "), "{line}");
}

#[test]
fn a_config_value_out_of_range_is_refused_in_one_line_before_anything_starts() {
    let scratch = Scratch::new("config-range");
    let config = scratch.write("bdg.toml", "[executor]\ncontact_force_n = -2.9\n");
    let line = refused(&[&config], &["--config"]);
    assert!(line.contains(&config.display().to_string()), "{line}");
    assert!(line.contains("contact_force_n"), "{line}");
    assert!(line.contains("must be"), "the rule: {line}");
}

#[test]
fn a_missing_scene_file_is_refused_naming_it() {
    let scratch = Scratch::new("scene-missing");
    let scene = scratch.0.join("absent.toml");
    let line = refused(&[&scene], &["--scene"]);
    assert!(line.contains(&scene.display().to_string()), "{line}");
}
