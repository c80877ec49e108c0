//! Test support: child processes, whether a bridge binary or a Python protocol peer standing
//! in for the robot. Their output is read line by line on a thread of its own (so a full pipe
//! never stalls them) and every line keeps the instant it was read, for timing assertions.
//! Everything here panics on failure: it is for tests, where a panic is the report.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// The lines a child printed on one pipe, each with when it was read.
#[derive(Debug, Clone, Default)]
pub struct Output(Arc<Mutex<Vec<(Instant, String)>>>);

impl Output {
    /// Read `pipe` on a thread of its own; each line is echoed to stderr as `[echo] line`,
    /// except those starting with one of `quiet` (a peer's per-period chatter).
    pub fn collect(
        pipe: impl std::io::Read + Send + 'static,
        echo: &'static str,
        quiet: &'static [&'static str],
    ) -> Output {
        let output = Output::default();
        let sink = output.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                if !quiet.iter().any(|prefix| line.starts_with(prefix)) {
                    eprintln!("[{echo}] {line}");
                }
                sink.lock().push((Instant::now(), line));
            }
        });
        output
    }

    fn lock(&self) -> MutexGuard<'_, Vec<(Instant, String)>> {
        self.0.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Every line so far, with when it was read.
    pub fn lines(&self) -> Vec<(Instant, String)> {
        self.lock().clone()
    }

    /// Everything so far, one line each.
    pub fn text(&self) -> String {
        self.lock()
            .iter()
            .map(|(_, l)| l.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// Wait until a line satisfies `found`; returns when it was read. Panics, naming `what`,
    /// after `timeout`.
    pub fn wait_for(&self, what: &str, timeout: Duration, found: impl Fn(&str) -> bool) -> Instant {
        let until = Instant::now() + timeout;
        loop {
            if let Some((at, _)) = self.lock().iter().find(|(_, line)| found(line)) {
                return *at;
            }
            assert!(
                Instant::now() < until,
                "{what} did not happen within {timeout:?}"
            );
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

/// A directory removed on drop.
#[derive(Debug)]
pub struct TempDir(pub PathBuf);

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A child killed (SIGKILL) and reaped on drop, so a failing test leaves nothing running.
#[derive(Debug)]
pub struct KillOnDrop(pub Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A Python package a protocol peer needs, pinned.
#[derive(Debug, Clone, Copy)]
pub struct PythonPackage {
    /// `name==version`, as pip takes it.
    pub pin: &'static str,
    /// Python that writes the installed version to stdout (and fails without the package).
    pub probe: &'static str,
    /// Who needs it, for the panic, e.g. "the hand bridge's protocol peer".
    pub needed_by: &'static str,
}

/// The interpreter with `package`: `$BDG_PYTHON`, else `target/py/bin/python` of the checkout,
/// else `python3`. Panics, with how to install it, when it lacks the pinned version: a test
/// that needs the peer must fail loudly, never skip.
pub fn python_with(package: &PythonPackage) -> String {
    let checkout_venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/py/bin/python");
    let python = std::env::var("BDG_PYTHON").unwrap_or_else(|_| {
        if checkout_venv.exists() {
            checkout_venv.display().to_string()
        } else {
            "python3".to_string()
        }
    });
    let (name, version) = package.pin.split_once("==").unwrap_or((package.pin, ""));
    let probe = Command::new(&python).args(["-c", package.probe]).output();
    match probe {
        Ok(output) if output.status.success() && output.stdout == version.as_bytes() => python,
        found => panic!(
            "{} needs Python with {pin} at BDG_PYTHON={python} (found: {}): run `python3 -m \
             venv target/py && target/py/bin/pip install {pin}` and \
             BDG_PYTHON=target/py/bin/python (.ci/run does both)",
            package.needed_by,
            match found {
                Ok(output) if output.status.success() => {
                    format!("{name} {}", String::from_utf8_lossy(&output.stdout))
                }
                Ok(output) => String::from_utf8_lossy(&output.stderr).trim().to_string(),
                Err(error) => error.to_string(),
            },
            pin = package.pin,
        ),
    }
}

/// A protocol peer: a child that takes one command a line on stdin and answers `DONE VERB`
/// on stdout once it has carried it out.
pub struct Peer {
    stdin: ChildStdin,
    output: Output,
    child: KillOnDrop,
}

impl Peer {
    /// Spawn `command` with piped stdin and stdout (stderr inherited); its stdout is echoed
    /// as `[name] …` but for lines starting with one of `quiet`.
    pub fn spawn(
        command: &mut Command,
        name: &'static str,
        quiet: &'static [&'static str],
    ) -> Peer {
        let mut child = command
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("the peer starts");
        let stdin = child.stdin.take().expect("stdin");
        let output = Output::collect(child.stdout.take().expect("stdout"), name, quiet);
        Peer {
            stdin,
            output,
            child: KillOnDrop(child),
        }
    }

    /// What it printed.
    pub fn output(&self) -> &Output {
        &self.output
    }

    /// Every line it printed, with when it was read.
    pub fn lines(&self) -> Vec<(Instant, String)> {
        self.output.lines()
    }

    /// Write one line to its stdin, not waiting for an answer.
    pub fn write_line(&mut self, line: &str) -> std::io::Result<()> {
        writeln!(self.stdin, "{line}")?;
        self.stdin.flush()
    }

    /// Send `command` and wait (at most 10 s) until the peer answers `DONE` with its verb.
    pub fn send(&mut self, command: &str) {
        let verb = command.split_whitespace().next().unwrap_or_default();
        let done = format!("DONE {verb}");
        let before = self.lines().len();
        self.write_line(command).expect("peer stdin");
        let until = Instant::now() + Duration::from_secs(10);
        while !self.lines()[before.min(self.lines().len())..]
            .iter()
            .any(|(_, l)| *l == done)
        {
            assert!(Instant::now() < until, "the peer did not do {command:?}");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Its process id.
    pub fn id(&self) -> u32 {
        self.child.0.id()
    }
}

/// A bridge binary as a child, on a configuration file of its own.
pub struct BridgeProcess {
    child: KillOnDrop,
    output: Output,
    _dir: TempDir,
}

impl BridgeProcess {
    /// Start `binary` (called `name`, e.g. "bdg-hand-bridge") under `prefix` with `config` as
    /// its `--config` file; `live` passes `--i-know-the-robot-is-live`. Its stderr is read
    /// and echoed but for lines starting with one of `quiet`.
    pub fn start(
        binary: &Path,
        name: &'static str,
        prefix: &str,
        config: &str,
        live: bool,
        quiet: &'static [&'static str],
    ) -> BridgeProcess {
        let dir = std::env::temp_dir().join(format!("{name}-{prefix}"));
        std::fs::create_dir_all(&dir).expect("bridge directory");
        let config_path = dir.join("bridge.toml");
        std::fs::write(&config_path, config).expect("bridge config");
        let mut command = Command::new(binary);
        command
            .args(["--prefix", prefix, "--config"])
            .arg(&config_path);
        if live {
            command.arg("--i-know-the-robot-is-live");
        }
        command
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let mut child = spawn_retrying_busy(&mut command)
            .unwrap_or_else(|error| panic!("{name} starts: {error}"));
        let output = Output::collect(child.stderr.take().expect("stderr"), name, quiet);
        BridgeProcess {
            child: KillOnDrop(child),
            output,
            _dir: TempDir(dir),
        }
    }

    /// Wait until it printed a line containing `text`; returns when it was read.
    pub fn wait_for_line(&self, text: &str, timeout: Duration) -> Instant {
        self.output.wait_for(text, timeout, |l| l.contains(text))
    }

    /// Everything it printed so far.
    pub fn text(&self) -> String {
        self.output.text()
    }

    /// Send SIGTERM.
    pub fn terminate(&self) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.child.0.id() as libc::pid_t, libc::SIGTERM);
        }
    }

    /// Wait for it to exit, at most `timeout`; its exit code (None when killed or still
    /// running, then killed).
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<i32> {
        let child = &mut self.child.0;
        let until = Instant::now() + timeout;
        loop {
            if let Ok(Some(status)) = child.try_wait() {
                // Let the reader thread take the last lines.
                std::thread::sleep(Duration::from_millis(50));
                return status.code();
            }
            if Instant::now() >= until {
                let _ = child.kill();
                let _ = child.wait();
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// Spawn `command`, retrying for up to a second while the kernel says the file is busy.
///
/// An executable written by this process (a test's stand-in script) is refused with ETXTBSY
/// while any child forked meanwhile by another test thread still holds the inherited write
/// descriptor, until that child execs; the refusal is transient, so it is retried, and any
/// other error is returned at once.
fn spawn_retrying_busy(command: &mut Command) -> std::io::Result<Child> {
    let until = Instant::now() + Duration::from_secs(1);
    loop {
        match command.spawn() {
            Err(error)
                if error.kind() == std::io::ErrorKind::ExecutableFileBusy
                    && Instant::now() < until =>
            {
                std::thread::sleep(Duration::from_millis(10));
            }
            result => return result,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sh(script: &str) -> Command {
        let mut command = Command::new("sh");
        command.args(["-c", script]);
        command
    }

    #[test]
    fn a_peer_answers_done_per_verb_and_its_lines_are_kept_in_order() {
        let script = "echo READY; while read verb rest; do echo \"GOT $verb\"; \
                      echo \"DONE $verb\"; done";
        let mut peer = Peer::spawn(&mut sh(script), "sh peer", &["DONE"]);
        peer.output()
            .wait_for("ready", Duration::from_secs(5), |l| l == "READY");
        peer.send("stall 3");
        peer.send("ok");
        let lines: Vec<String> = peer.lines().into_iter().map(|(_, l)| l).collect();
        assert_eq!(
            lines,
            ["READY", "GOT stall", "DONE stall", "GOT ok", "DONE ok"],
            "{lines:?}"
        );
        assert!(peer.id() > 0);
    }

    #[test]
    #[should_panic(expected = "never did not happen within")]
    fn waiting_for_a_line_that_never_comes_panics_naming_it() {
        let mut child = sh("echo one")
            .stdout(Stdio::piped())
            .spawn()
            .expect("sh starts");
        let output = Output::collect(child.stdout.take().expect("stdout"), "sh", &[]);
        let _child = KillOnDrop(child);
        output.wait_for("never", Duration::from_millis(100), |l| l == "two");
    }

    #[test]
    fn a_bridge_process_gets_its_config_and_sigterm_and_its_exit_code_is_read() {
        // A stand-in binary: `--prefix P --config FILE --i-know-the-robot-is-live` are $1..$5.
        let script = std::env::temp_dir().join(format!("bdg-support-{}.sh", std::process::id()));
        std::fs::write(
            &script,
            "#!/bin/sh\necho \"prefix $2\" >&2; cat \"$4\" >&2; echo \"live $5\" >&2\n\
             trap 'echo bye >&2; exit 3' TERM\nwhile true; do sleep 0.01; done\n",
        )
        .expect("script");
        std::fs::set_permissions(&script, std::os::unix::fs::PermissionsExt::from_mode(0o755))
            .expect("chmod");
        let mut bridge =
            BridgeProcess::start(&script, "bdg-probe", "probe-1", "[probe]\nk = 1", true, &[]);
        bridge.wait_for_line("live --i-know-the-robot-is-live", Duration::from_secs(5));
        assert!(
            bridge.text().contains("prefix probe-1\n[probe]\nk = 1"),
            "{}",
            bridge.text()
        );
        bridge.terminate();
        assert_eq!(bridge.wait_exit(Duration::from_secs(5)), Some(3));
        assert!(bridge.text().ends_with("bye"), "{}", bridge.text());
        let _ = std::fs::remove_file(script);
    }
}
