//! Test support: the CycloneDDS protocol peer (`tests/arm_peer.py`, standing in for the H1-2's
//! DDS side on 127.0.0.1), what it reports, and `bdg-arm-bridge` as a child process.
//!
//! The peer checks each command's CRC with its own implementation (the SDK's C packing
//! format through Python's `struct`, then a table-driven CRC-32/MPEG-2), so a wrong layout or
//! CRC here fails the tests.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The peer script.
pub const PEER_SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/arm_peer.py");
/// The CycloneDDS the peer is written against (installed by `.ci/run`).
pub const CYCLONEDDS_PIN: &str = "cyclonedds==11.0.1";
/// The `mode_machine` the peer reports in its LowState.
pub const PEER_MODE_MACHINE: u8 = 6;

/// CycloneDDS configuration for the peer: the loopback interface only, no multicast, and
/// 127.0.0.1 as the one unicast discovery peer.
pub const CYCLONEDDS_LOOPBACK: &str = "<CycloneDDS><Domain id=\"any\"><General><Interfaces>\
<NetworkInterface address=\"127.0.0.1\"/></Interfaces><AllowMulticast>false</AllowMulticast>\
</General><Discovery><Peers><Peer address=\"127.0.0.1\"/></Peers>\
<ParticipantIndex>auto</ParticipantIndex></Discovery></Domain></CycloneDDS>";

/// The q the peer reports for motor `motor` until told otherwise (as f32, as it sends it).
pub fn peer_default_q(motor: usize) -> f32 {
    (0.05 * (motor as f64 - 20.0)) as f32
}

/// The interpreter with cyclonedds: `$BDG_PYTHON`, else `target/py/bin/python` of the
/// checkout, else `python3`. Panics, with how to install it, when it lacks the pinned version.
pub fn python() -> String {
    let checkout_venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/py/bin/python");
    let python = std::env::var("BDG_PYTHON").unwrap_or_else(|_| {
        if checkout_venv.exists() {
            checkout_venv.display().to_string()
        } else {
            "python3".to_string()
        }
    });
    let version = CYCLONEDDS_PIN.trim_start_matches("cyclonedds==");
    let probe = Command::new(&python)
        .args([
            "-c",
            "import cyclonedds.domain, importlib.metadata as m, sys; \
             sys.stdout.write(m.version('cyclonedds'))",
        ])
        .output();
    match probe {
        Ok(output) if output.status.success() && output.stdout == version.as_bytes() => python,
        found => panic!(
            "the arm bridge's protocol peer needs Python with {CYCLONEDDS_PIN} at \
             BDG_PYTHON={python} (found: {}): run `python3 -m venv target/py && \
             target/py/bin/pip install {CYCLONEDDS_PIN}` and BDG_PYTHON=target/py/bin/python \
             (.ci/run does both)",
            match found {
                Ok(output) if output.status.success() => {
                    format!("cyclonedds {}", String::from_utf8_lossy(&output.stdout))
                }
                Ok(output) => String::from_utf8_lossy(&output.stderr).trim().to_string(),
                Err(error) => error.to_string(),
            }
        ),
    }
}

/// A DDS domain for one test: distinct per `slot` (0..10) and per test process, so runs side
/// by side never meet (at most 209, inside the RTPS port range).
pub fn domain_for(slot: u16) -> u16 {
    10 + (std::process::id() % 20) as u16 * 10 + slot % 10
}

type Lines = Arc<Mutex<Vec<(Instant, String)>>>;

fn collect_lines(pipe: impl std::io::Read + Send + 'static, echo: &'static str) -> Lines {
    let lines: Lines = Arc::default();
    let sink = Arc::clone(&lines);
    std::thread::spawn(move || {
        for line in BufReader::new(pipe).lines().map_while(Result::ok) {
            if !line.starts_with("CMD") && !line.starts_with("DONE") {
                eprintln!("[{echo}] {line}");
            }
            sink.lock()
                .unwrap_or_else(|p| p.into_inner())
                .push((Instant::now(), line));
        }
    });
    lines
}

fn wait_for(lines: &Lines, what: &str, timeout: Duration, found: impl Fn(&str) -> bool) -> Instant {
    let until = Instant::now() + timeout;
    loop {
        if let Some((at, _)) = lines
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .iter()
            .find(|(_, line)| found(line))
        {
            return *at;
        }
        assert!(
            Instant::now() < until,
            "{what} did not happen within {timeout:?}"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// One command as the peer received it.
#[derive(Debug, Clone, PartialEq)]
pub struct Received {
    /// When the test read the line.
    pub at: Instant,
    /// `rt/arm_sdk` or `rt/lowcmd`.
    pub topic: String,
    /// Whether the peer's own CRC matched the message's.
    pub crc_ok: bool,
    /// `motor_cmd[27].q`.
    pub weight: f32,
    /// `mode_machine`.
    pub mode_machine: u8,
    /// Slots with a non-zero mode.
    pub enabled: Vec<usize>,
    /// q of motors 13..=26.
    pub q: Vec<f32>,
    /// kp of motors 13..=26.
    pub kp: Vec<f32>,
    /// kd of motors 13..=26.
    pub kd: Vec<f32>,
}

fn parse_received(at: Instant, line: &str) -> Option<Received> {
    let mut words = line.strip_prefix("CMD ")?.split_whitespace();
    let topic = words.next()?.to_string();
    let crc_ok = words.next()? == "1";
    let weight = words.next()?.parse().ok()?;
    let mode_machine = words.next()?.parse().ok()?;
    let list =
        |word: &str| -> Option<Vec<f32>> { word.split(',').map(|v| v.parse().ok()).collect() };
    let enabled = match words.next()? {
        "-" => Vec::new(),
        word => word
            .split(',')
            .map(|v| v.parse().ok())
            .collect::<Option<_>>()?,
    };
    Some(Received {
        at,
        topic,
        crc_ok,
        weight,
        mode_machine,
        enabled,
        q: list(words.next()?)?,
        kp: list(words.next()?)?,
        kd: list(words.next()?)?,
    })
}

/// One running protocol peer.
pub struct Peer {
    child: Child,
    stdin: ChildStdin,
    lines: Lines,
    /// Its DDS domain.
    pub domain: u16,
}

impl Peer {
    /// Start a peer on `domain`; returns once its entities exist.
    pub fn start(domain: u16) -> Peer {
        let python = python();
        let mut child = Command::new(python)
            .arg(PEER_SCRIPT)
            .args(["--domain", &domain.to_string()])
            .env("CYCLONEDDS_URI", CYCLONEDDS_LOOPBACK)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("the peer starts");
        let stdin = child.stdin.take().expect("stdin");
        let lines = collect_lines(child.stdout.take().expect("stdout"), "arm peer");
        let peer = Peer {
            child,
            stdin,
            lines,
            domain,
        };
        wait_for(
            &peer.lines,
            "the peer ready",
            Duration::from_secs(30),
            |l| l == "READY",
        );
        peer
    }

    /// Send a command (`stop`, `start`, `badcrc`, `goodcrc`, `q MOTOR RAD`) and wait until
    /// the peer has carried it out.
    pub fn send(&mut self, command: &str) {
        let verb = command
            .split_whitespace()
            .next()
            .unwrap_or_default()
            .to_string();
        let before = self.lines().len();
        writeln!(self.stdin, "{command}").expect("peer stdin");
        self.stdin.flush().expect("peer stdin");
        let until = Instant::now() + Duration::from_secs(10);
        while !self.lines()[before.min(self.lines().len())..]
            .iter()
            .any(|(_, l)| *l == format!("DONE {verb}"))
        {
            assert!(Instant::now() < until, "the peer did not do {command:?}");
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// Every line it printed, with when it was read.
    pub fn lines(&self) -> Vec<(Instant, String)> {
        self.lines.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }

    /// Every command it received, in order. Panics on a line it cannot read.
    pub fn received(&self) -> Vec<Received> {
        self.lines()
            .into_iter()
            .filter(|(_, line)| line.starts_with("CMD "))
            .map(|(at, line)| {
                parse_received(at, &line).unwrap_or_else(|| panic!("bad peer line {line:?}"))
            })
            .collect()
    }

    /// Wait until a received command satisfies `found` (at most `timeout`); returns it.
    pub fn wait_for_command(
        &self,
        what: &str,
        timeout: Duration,
        found: impl Fn(&Received) -> bool,
    ) -> Received {
        let until = Instant::now() + timeout;
        loop {
            if let Some(hit) = self.received().into_iter().find(|r| found(r)) {
                return hit;
            }
            assert!(
                Instant::now() < until,
                "{what} within {timeout:?}; last received: {:?}",
                self.received().last()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = writeln!(self.stdin, "quit");
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

mod tempdir {
    /// A directory removed on drop.
    pub struct Dir(pub std::path::PathBuf);
    impl Drop for Dir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

/// `bdg-arm-bridge` as a child process.
pub struct Bridge {
    child: Child,
    lines: Lines,
    _dir: tempdir::Dir,
}

impl Bridge {
    /// Start `binary` on `domain` under `prefix`, loopback only, with `extra` lines for its
    /// `[arm_bridge]` table; `live` passes `--i-know-the-robot-is-live`.
    pub fn start(binary: &Path, prefix: &str, domain: u16, extra: &str, live: bool) -> Bridge {
        let dir = std::env::temp_dir().join(format!("bdg-arm-bridge-{prefix}"));
        std::fs::create_dir_all(&dir).expect("bridge directory");
        let config: PathBuf = dir.join("bridge.toml");
        std::fs::write(
            &config,
            format!(
                "[arm_bridge]\ndomain_id = {domain}\ninterface_address = \"127.0.0.1\"\n{extra}\n"
            ),
        )
        .expect("bridge config");
        let mut command = Command::new(binary);
        command.args(["--prefix", prefix, "--config"]).arg(&config);
        if live {
            command.arg("--i-know-the-robot-is-live");
        }
        let mut child = command
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("bdg-arm-bridge starts");
        let lines = collect_lines(child.stderr.take().expect("stderr"), "bdg-arm-bridge");
        Bridge {
            child,
            lines,
            _dir: tempdir::Dir(dir),
        }
    }

    /// Wait until it printed a line containing `text`; returns when it was read.
    pub fn wait_for_line(&self, text: &str, timeout: Duration) -> Instant {
        wait_for(&self.lines, text, timeout, |l| l.contains(text))
    }

    /// Everything it printed so far.
    pub fn text(&self) -> String {
        let lines = self.lines.lock().unwrap_or_else(|p| p.into_inner());
        lines
            .iter()
            .map(|(_, l)| l.as_str())
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// Send SIGTERM.
    pub fn terminate(&self) {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM);
        }
    }

    /// Wait for it to exit, at most `timeout`; its exit code (None when killed or still
    /// running, then killed).
    pub fn wait_exit(&mut self, timeout: Duration) -> Option<i32> {
        let until = Instant::now() + timeout;
        loop {
            if let Ok(Some(status)) = self.child.try_wait() {
                std::thread::sleep(Duration::from_millis(50));
                return status.code();
            }
            if Instant::now() >= until {
                let _ = self.child.kill();
                let _ = self.child.wait();
                return None;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
