//! Test support: the protocol peer (`tests/hand_peer.py`, a pymodbus server standing in for
//! one RH56DFTP on 127.0.0.1), the register image it serves, and `bdg-hand-bridge` as a child
//! process. Used by this crate's tests and by the workspace test with the real executor.
//!
//! The image's addresses are written here from the vendor's register map, not taken from
//! [`crate::registers`], so a wrong entry in the bridge's table fails the tests.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// The peer script.
pub const PEER_SCRIPT: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/hand_peer.py");
/// The pymodbus the peer is written against (installed by `.ci/run`).
pub const PYMODBUS_PIN: &str = "pymodbus==3.11.2";

/// ANGLE_SET's address in the vendor's map.
pub const ANGLE_SET_ADDR: u16 = 1486;
/// FORCE_SET's.
pub const FORCE_SET_ADDR: u16 = 1498;
/// SPEED_SET's.
pub const SPEED_SET_ADDR: u16 = 1522;
/// ANGLE_ACT's.
pub const ANGLE_ACT_ADDR: u16 = 1546;
/// FORCE_ACT's.
pub const FORCE_ACT_ADDR: u16 = 1582;
/// ERROR's, STATUS's and TEMP's (three registers each).
pub const BYTE_BLOCK_ADDRS: [u16; 3] = [1606, 1612, 1618];
/// The 17 tactile blocks (start, registers), in the vendor's order.
pub const TACTILE_BLOCKS: [(u16, u16); 17] = [
    (3000, 9),
    (3018, 96),
    (3210, 80),
    (3370, 9),
    (3388, 96),
    (3580, 80),
    (3740, 9),
    (3758, 96),
    (3950, 80),
    (4110, 9),
    (4128, 96),
    (4320, 80),
    (4480, 9),
    (4498, 96),
    (4690, 9),
    (4708, 96),
    (4900, 112),
];

/// Registers a peer serves: start address → values (as the wire's u16).
pub type Image = BTreeMap<u16, Vec<u16>>;

/// The pattern hand `hand` (0 left, 1 right) serves: ANGLE_ACT `angles`, FORCE_ACT `forces_gf`
/// (signed), ERROR/STATUS/TEMP bytes `10·hand + 1 …`, and taxel `k` of the hand (counting
/// through the blocks in order) = `1000·hand + k + 1`.
pub fn image(hand: u16, angles: [u16; 6], forces_gf: [i16; 6]) -> Image {
    let mut image = Image::new();
    for addr in [ANGLE_SET_ADDR, FORCE_SET_ADDR, SPEED_SET_ADDR] {
        image.insert(addr, vec![0; 6]);
    }
    image.insert(ANGLE_ACT_ADDR, angles.to_vec());
    image.insert(
        FORCE_ACT_ADDR,
        forces_gf.iter().map(|&f| f as u16).collect(),
    );
    for (block, addr) in BYTE_BLOCK_ADDRS.iter().enumerate() {
        let bytes: Vec<u16> = (0..6).map(|i| expected_byte(hand, block, i)).collect();
        // Actuator 2i in the low byte of register i.
        image.insert(
            *addr,
            (0..3)
                .map(|i| bytes[2 * i] | (bytes[2 * i + 1] << 8))
                .collect(),
        );
    }
    let mut taxel = 0u16;
    for (addr, words) in TACTILE_BLOCKS {
        image.insert(
            addr,
            (0..words)
                .map(|i| expected_taxel(hand, taxel + i))
                .collect(),
        );
        taxel += words;
    }
    image
}

/// Byte `actuator` of byte block `block` (0 ERROR, 1 STATUS, 2 TEMP) in [`image`].
pub fn expected_byte(hand: u16, block: usize, actuator: usize) -> u16 {
    10 * hand + 3 * block as u16 + actuator as u16 + 1
}

/// Taxel `k` of hand `hand` in [`image`].
pub fn expected_taxel(hand: u16, k: u16) -> u16 {
    1000 * hand + k + 1
}

/// The interpreter with pymodbus: `$BDG_PYTHON`, else `target/py/bin/python` of the checkout,
/// else `python3`. Panics, with how to install it, when it lacks the pinned pymodbus.
pub fn python() -> String {
    let checkout_venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/py/bin/python");
    let python = std::env::var("BDG_PYTHON").unwrap_or_else(|_| {
        if checkout_venv.exists() {
            checkout_venv.display().to_string()
        } else {
            "python3".to_string()
        }
    });
    let version = PYMODBUS_PIN.trim_start_matches("pymodbus==");
    let probe = Command::new(&python)
        .args([
            "-c",
            "import pymodbus, sys; sys.stdout.write(pymodbus.__version__)",
        ])
        .output();
    match probe {
        Ok(output) if output.status.success() && output.stdout == version.as_bytes() => python,
        found => panic!(
            "the hand bridge's protocol peer needs Python with {PYMODBUS_PIN} at BDG_PYTHON={python} \
             (found: {}): run `python3 -m venv target/py && target/py/bin/pip install \
             {PYMODBUS_PIN}` and BDG_PYTHON=target/py/bin/python (.ci/run does both)",
            match found {
                Ok(output) if output.status.success() => {
                    format!("pymodbus {}", String::from_utf8_lossy(&output.stdout))
                }
                Ok(output) => String::from_utf8_lossy(&output.stderr).trim().to_string(),
                Err(error) => error.to_string(),
            }
        ),
    }
}

/// A free TCP port on 127.0.0.1 (asked of the kernel, then released for the peer).
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|listener| listener.local_addr())
        .map(|addr| addr.port())
        .expect("a free port on 127.0.0.1")
}

type Lines = Arc<Mutex<Vec<(Instant, String)>>>;

fn collect_lines(pipe: impl std::io::Read + Send + 'static, echo: &'static str) -> Lines {
    let lines: Lines = Arc::default();
    let sink = Arc::clone(&lines);
    std::thread::spawn(move || {
        for line in BufReader::new(pipe).lines().map_while(Result::ok) {
            if !line.starts_with("WRITE") && !line.starts_with("DONE") {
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

/// One running protocol peer.
pub struct Peer {
    child: Child,
    stdin: ChildStdin,
    lines: Lines,
    /// Its port on 127.0.0.1.
    pub port: u16,
    _image_dir: tempdir::Dir,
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

impl Peer {
    /// Start a peer serving `image` on a free port; returns once it listens.
    pub fn start(name: &'static str, image: &Image) -> Peer {
        let python = python();
        let port = free_port();
        let dir = std::env::temp_dir().join(format!("bdg-hand-peer-{}-{port}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("peer directory");
        let json: Vec<String> = image
            .iter()
            .map(|(addr, values)| format!("\"{addr}\": {values:?}"))
            .collect();
        let image_path = dir.join("image.json");
        std::fs::write(&image_path, format!("{{{}}}", json.join(", "))).expect("image file");
        let mut child = Command::new(python)
            .arg(PEER_SCRIPT)
            .args(["--port", &port.to_string(), "--image"])
            .arg(&image_path)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("the peer starts");
        let stdin = child.stdin.take().expect("stdin");
        let lines = collect_lines(child.stdout.take().expect("stdout"), name);
        let peer = Peer {
            child,
            stdin,
            lines,
            port,
            _image_dir: tempdir::Dir(dir),
        };
        wait_for(
            &peer.lines,
            "the peer listening",
            Duration::from_secs(20),
            |l| l.starts_with("READY"),
        );
        peer
    }

    /// Send a command (`stall`, `exception`, `ok`, `set ADDR V…`, `close`, `reopen`) and wait
    /// until the peer has carried it out.
    pub fn send(&mut self, command: &str) {
        let before = self.lines().len();
        writeln!(self.stdin, "{command}").expect("peer stdin");
        self.stdin.flush().expect("peer stdin");
        let verb = command
            .split_whitespace()
            .next()
            .unwrap_or_default()
            .to_string();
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

    /// Every write it took: (when, address, values).
    pub fn writes(&self) -> Vec<(Instant, u16, Vec<u16>)> {
        self.lines()
            .into_iter()
            .filter_map(|(at, line)| {
                let mut words = line.strip_prefix("WRITE ")?.split_whitespace();
                let addr = words.next()?.parse().ok()?;
                Some((at, addr, words.filter_map(|w| w.parse().ok()).collect()))
            })
            .collect()
    }

    /// Wait until it took a write of `values` at `addr`; returns when it was read.
    pub fn wait_for_write(&self, addr: u16, values: &[u16], timeout: Duration) -> Instant {
        let expected = format!(
            "WRITE {addr} {}",
            values
                .iter()
                .map(u16::to_string)
                .collect::<Vec<_>>()
                .join(" ")
        );
        wait_for(&self.lines, &expected, timeout, |l| l == expected)
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// `bdg-hand-bridge` as a child process.
pub struct Bridge {
    child: Child,
    lines: Lines,
    _dir: tempdir::Dir,
}

impl Bridge {
    /// Start `binary` on the peers' ports under `prefix`, with `extra` lines for its
    /// `[hand_bridge]` table; `live` passes `--i-know-the-robot-is-live`.
    pub fn start(binary: &Path, prefix: &str, ports: [u16; 2], extra: &str, live: bool) -> Bridge {
        let dir = std::env::temp_dir().join(format!("bdg-hand-bridge-{prefix}"));
        std::fs::create_dir_all(&dir).expect("bridge directory");
        let config: PathBuf = dir.join("bridge.toml");
        std::fs::write(
            &config,
            format!(
                "[hand_bridge]\nleft = {{ address = \"127.0.0.1\", port = {} }}\n\
                 right = {{ address = \"127.0.0.1\", port = {} }}\n{extra}\n",
                ports[0], ports[1]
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
            .expect("bdg-hand-bridge starts");
        let lines = collect_lines(child.stderr.take().expect("stderr"), "bdg-hand-bridge");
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
                // Let the reader thread take the last lines.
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
