//! Starting, watching and stopping the stack's processes. Children are always reaped, so
//! iceoryx2 sees a dead process as dead and its resources can be cleaned up.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};

/// One started process.
struct Managed {
    name: String,
    child: Child,
}

/// The children of one launch.
#[derive(Default)]
pub struct Supervisor {
    children: Vec<Managed>,
    /// Where the children's stdout and stderr go (None: inherited); set only by the bench,
    /// whose children then also start SCHED_OTHER on every core.
    log: Option<std::fs::File>,
    /// Children start SCHED_OTHER on every core (the bench's).
    plain: bool,
}

/// Directory holding the stack's binaries: the one `bdg` itself runs from.
pub fn binary_dir() -> Result<PathBuf> {
    let exe = std::env::current_exe().context("cannot locate the bdg executable")?;
    exe.parent()
        .map(Path::to_path_buf)
        .context("the bdg executable has no parent directory")
}

impl Supervisor {
    /// The bench's supervisor: children write their output to `log` (kept in the report's raw
    /// folder) and start SCHED_OTHER on every core, not on the core the bench's measuring
    /// thread is pinned to (fork inherits it); each process places itself from there.
    pub fn for_bench(log: std::fs::File) -> Self {
        Supervisor {
            children: Vec::new(),
            log: Some(log),
            plain: true,
        }
    }

    /// A supervisor whose children write their output to `log` (an evaluation's trial log);
    /// each process places itself as its arguments say.
    pub fn logging_to(log: std::fs::File) -> Self {
        Supervisor {
            children: Vec::new(),
            log: Some(log),
            plain: false,
        }
    }

    /// Start `binary` (a file next to `bdg`) with `args`.
    pub fn spawn(&mut self, binary: &str, args: &[String]) -> Result<()> {
        let path = binary_dir()?.join(binary);
        if !path.exists() {
            bail!(
                "{} not found next to bdg: build the workspace first (cargo build --release --workspace)",
                path.display()
            );
        }
        let mut command = if self.plain {
            bdg_benches::sched::plain_command(&path)
        } else {
            Command::new(&path)
        };
        command.args(args);
        if let Some(log) = &self.log {
            let clone = || log.try_clone().context("cannot share the log file");
            command.stdout(clone()?).stderr(clone()?);
        }
        let child = command
            .spawn()
            .with_context(|| format!("cannot start {}", path.display()))?;
        self.children.push(Managed {
            name: binary.to_string(),
            child,
        });
        Ok(())
    }

    /// The first child found to have exited, with its status (it is reaped and forgotten).
    pub fn exited(&mut self) -> Option<(String, ExitStatus)> {
        let mut found = None;
        for (index, managed) in self.children.iter_mut().enumerate() {
            if let Ok(Some(status)) = managed.child.try_wait() {
                found = Some((index, status));
                break;
            }
        }
        found.map(|(index, status)| {
            let managed = self.children.remove(index);
            (managed.name, status)
        })
    }

    /// Ask every child to stop (SIGTERM), wait up to `grace`, then kill and reap the rest.
    pub fn shutdown(&mut self, grace: Duration) {
        for managed in &self.children {
            // SAFETY: plain kill(2) on a pid we started and have not reaped yet.
            unsafe {
                libc::kill(managed.child.id() as libc::pid_t, libc::SIGTERM);
            }
        }
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline
            && self
                .children
                .iter_mut()
                .any(|managed| matches!(managed.child.try_wait(), Ok(None)))
        {
            std::thread::sleep(Duration::from_millis(20));
        }
        for managed in &mut self.children {
            if matches!(managed.child.try_wait(), Ok(None)) {
                eprintln!(
                    "bdg: {} did not stop within {grace:?}; killing it",
                    managed.name
                );
                let _ = managed.child.kill();
            }
            let _ = managed.child.wait();
        }
        self.children.clear();
    }
}

impl Drop for Supervisor {
    fn drop(&mut self) {
        self.shutdown(Duration::from_secs(3));
    }
}
