//! The other process of a measurement: the bench binary re-executes itself with a hidden
//! subcommand (`bdg bench-peer ROLE key=value...`), so sender and receiver are two separate,
//! separately pinned processes, as in the real stack.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::str::FromStr;
use std::time::{Duration, Instant};

use crate::sched::{plain_command, Placement};
use crate::BenchError;

/// How to start a peer: the program (the bench binary itself) and the arguments that select
/// its hidden peer subcommand.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PeerLauncher {
    /// The program, normally `std::env::current_exe()`.
    pub program: PathBuf,
    /// Arguments before the role, e.g. `["bench-peer"]`.
    pub leading_args: Vec<String>,
}

impl PeerLauncher {
    /// A peer command for `role_args` (SCHED_OTHER on every core until it places itself),
    /// stdout piped for its one-line report.
    pub fn command(&self, role_args: &[String]) -> Command {
        let mut command = plain_command(&self.program);
        command
            .args(&self.leading_args)
            .args(role_args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped());
        command
    }

    /// Start a peer.
    pub fn spawn(&self, role_args: &[String]) -> Result<Child, BenchError> {
        self.command(role_args).spawn().map_err(|error| {
            BenchError::io(format!("cannot start {}", self.program.display()), error)
        })
    }
}

/// `key=value` arguments of a peer role.
#[derive(Debug, Clone, Default)]
pub struct PeerArgs {
    values: BTreeMap<String, String>,
}

impl PeerArgs {
    /// Parse `key=value` words.
    pub fn parse(words: &[String]) -> Result<Self, BenchError> {
        let mut values = BTreeMap::new();
        for word in words {
            let (key, value) = word
                .split_once('=')
                .ok_or_else(|| BenchError::Peer(format!("expected key=value, got {word:?}")))?;
            values.insert(key.to_string(), value.to_string());
        }
        Ok(PeerArgs { values })
    }

    /// A required value.
    pub fn get<T: FromStr>(&self, key: &str) -> Result<T, BenchError> {
        let text = self
            .values
            .get(key)
            .ok_or_else(|| BenchError::Peer(format!("missing {key}=")))?;
        text.parse()
            .map_err(|_| BenchError::Peer(format!("bad value {key}={text}")))
    }

    /// An optional value.
    pub fn opt<T: FromStr>(&self, key: &str) -> Result<Option<T>, BenchError> {
        match self.values.contains_key(key) {
            true => self.get(key).map(Some),
            false => Ok(None),
        }
    }

    /// The placement (`core=`, `fifo=`).
    pub fn placement(&self) -> Result<Placement, BenchError> {
        Ok(Placement {
            core: self.opt("core")?,
            fifo_priority: self.opt("fifo")?,
        })
    }
}

/// Run the peer role named by `words[0]`; `bdg bench-peer` calls this.
pub fn peer_main(words: &[String]) -> Result<(), BenchError> {
    let (role, rest) = words
        .split_first()
        .ok_or_else(|| BenchError::Peer("no role given".to_string()))?;
    let args = PeerArgs::parse(rest)?;
    match role.as_str() {
        "ipc-send" => crate::ipc::send(&args),
        "hog" => hog(&args),
        "spin" => spin(&args),
        "disk" => disk(&args),
        other => Err(BenchError::Peer(format!("unknown role {other:?}"))),
    }
}

/// Keep one core busy with memory traffic (two buffers copied back and forth, evicting the
/// shared cache) until `seconds` pass or the parent goes away.
fn hog(args: &PeerArgs) -> Result<(), BenchError> {
    let placement = args.placement()?.apply_to_this_thread();
    let mib: usize = args.get("mib")?;
    let seconds: u64 = args.get("seconds")?;
    let half = (mib.max(2) / 2) << 20;
    let mut a = vec![1u8; half];
    let mut b = vec![0u8; half];
    // SAFETY: getppid has no preconditions.
    let parent = unsafe { libc::getppid() };
    let deadline = Instant::now() + Duration::from_secs(seconds);
    let mut passes = 0u64;
    // SAFETY: as above.
    while Instant::now() < deadline && unsafe { libc::getppid() } == parent {
        b.copy_from_slice(&a);
        a.copy_from_slice(&b);
        a[passes as usize % half] = a[passes as usize % half].wrapping_add(1);
        passes += 1;
    }
    println!("placement: {placement}; {passes} passes over {mib} MiB");
    Ok(())
}

/// Whether the process that started this peer is still there (a peer must not outlive it).
fn parent_alive(parent: libc::pid_t) -> bool {
    // SAFETY: getppid has no preconditions.
    unsafe { libc::getppid() == parent }
}

/// Keep one core busy with plain arithmetic (SCHED_OTHER: a CPU hog such as a compiler or
/// `stress-ng --cpu`) until `seconds` pass or the parent goes away.
fn spin(args: &PeerArgs) -> Result<(), BenchError> {
    let placement = args.placement()?.apply_to_this_thread();
    let seconds: u64 = args.get("seconds")?;
    // SAFETY: getppid has no preconditions.
    let parent = unsafe { libc::getppid() };
    let deadline = Instant::now() + Duration::from_secs(seconds);
    let mut x = 1u64;
    let mut rounds = 0u64;
    while Instant::now() < deadline && parent_alive(parent) {
        for _ in 0..1_000_000 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
        rounds += 1;
    }
    println!("placement: {placement}; {rounds} million rounds");
    Ok(())
}

/// Write `chunk_kib` blocks to `file` and fsync each, wrapping at `mib` (like
/// `dd oflag=sync` in a loop: the page cache and the block layer stay busy) until `seconds`
/// pass or the parent goes away; the file is removed at the end.
fn disk(args: &PeerArgs) -> Result<(), BenchError> {
    use std::io::{Seek, SeekFrom, Write};
    let placement = args.placement()?.apply_to_this_thread();
    let path: PathBuf = args.get("file")?;
    let mib: u64 = args.get("mib")?;
    let chunk_kib: usize = args.get("chunk_kib")?;
    let seconds: u64 = args.get("seconds")?;
    let mut file = std::fs::File::create(&path)
        .map_err(|error| BenchError::io(format!("cannot create {}", path.display()), error))?;
    let chunk = vec![0x5au8; chunk_kib.max(4) << 10];
    let wrap = (mib.max(1) << 20).max(chunk.len() as u64);
    // SAFETY: getppid has no preconditions.
    let parent = unsafe { libc::getppid() };
    let deadline = Instant::now() + Duration::from_secs(seconds);
    let mut written = 0u64;
    let mut offset = 0u64;
    let mut result = Ok(());
    while Instant::now() < deadline && parent_alive(parent) {
        let step = file
            .write_all(&chunk)
            .and_then(|()| file.sync_data())
            .and_then(|()| {
                offset += chunk.len() as u64;
                if offset + chunk.len() as u64 > wrap {
                    offset = 0;
                    file.seek(SeekFrom::Start(0)).map(|_| ())
                } else {
                    Ok(())
                }
            });
        if let Err(error) = step {
            result = Err(BenchError::io(
                format!("cannot write {}", path.display()),
                error,
            ));
            break;
        }
        written += chunk.len() as u64;
    }
    let _ = std::fs::remove_file(&path);
    result?;
    println!(
        "placement: {placement}; {} MiB written with an fsync every {chunk_kib} KiB",
        written >> 20
    );
    Ok(())
}

/// Wait for `child` up to `limit`, then kill it; its exit status and its stdout.
pub fn finish(mut child: Child, limit: Duration) -> Result<(bool, String), BenchError> {
    let deadline = Instant::now() + limit;
    let exited_ok = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status.success(),
            Ok(None) if Instant::now() > deadline => {
                let _ = child.kill();
                let _ = child.wait();
                break false;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(5)),
            Err(error) => return Err(BenchError::io("cannot wait for a peer", error)),
        }
    };
    let mut stdout = String::new();
    if let Some(mut pipe) = child.stdout.take() {
        use std::io::Read;
        let _ = pipe.read_to_string(&mut stdout);
    }
    Ok((exited_ok, stdout))
}

/// The `placement: ...` line a peer printed, or "unknown".
pub fn reported_placement(stdout: &str) -> String {
    stdout
        .lines()
        .find_map(|line| line.strip_prefix("placement: "))
        .map(|rest| rest.split(';').next().unwrap_or(rest).trim().to_string())
        .unwrap_or_else(|| "unknown".to_string())
}

/// A name unique to this process and call, for service prefixes and socket paths.
pub fn unique_tag(kind: &str) -> String {
    use std::sync::atomic::{AtomicU32, Ordering};
    static NEXT: AtomicU32 = AtomicU32::new(0);
    format!(
        "bdg-bench-{}-{kind}-{}",
        std::process::id(),
        NEXT.fetch_add(1, Ordering::Relaxed)
    )
}

/// A running hog, killed and reaped on drop.
pub struct Hog {
    child: Option<Child>,
}

impl Hog {
    /// Start a memory hog pinned to `core`, for at most `seconds`.
    pub fn start(
        launcher: &PeerLauncher,
        core: Option<usize>,
        seconds: u64,
    ) -> Result<Self, BenchError> {
        Self::start_role(
            launcher,
            &["hog".to_string(), "mib=64".to_string()],
            core,
            seconds,
        )
    }

    /// Start the peer `role` (its role word and key=value arguments) at SCHED_OTHER, pinned
    /// to `core`, for at most `seconds`.
    pub fn start_role(
        launcher: &PeerLauncher,
        role: &[String],
        core: Option<usize>,
        seconds: u64,
    ) -> Result<Self, BenchError> {
        let mut args = role.to_vec();
        args.push(format!("seconds={seconds}"));
        args.extend(
            Placement {
                core,
                fifo_priority: None,
            }
            .to_args(),
        );
        let child = launcher.spawn(&args)?;
        // Let it allocate and reach its steady state before measuring.
        std::thread::sleep(Duration::from_millis(200));
        Ok(Hog { child: Some(child) })
    }

    /// Whether it is still running (a hog that died would leave the machine unloaded).
    pub fn is_running(&mut self) -> bool {
        self.child
            .as_mut()
            .is_some_and(|child| matches!(child.try_wait(), Ok(None)))
    }
}

impl Drop for Hog {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}
