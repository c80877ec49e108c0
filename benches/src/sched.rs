//! Where and how a measured thread runs: core pinning and scheduling policy, applied to the
//! calling thread and described for the report. Every child process starts from a clean
//! SCHED_OTHER, all-cores state ([`plain_command`]) and sets its own, so a policy never leaks
//! from the thread that happened to spawn it.

use std::fmt;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::Command;

use bdg_model::sched::RtSetup;

/// What a measured thread asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Placement {
    /// Core to pin to.
    pub core: Option<usize>,
    /// SCHED_FIFO priority; None: SCHED_OTHER (required for anything that busy-polls, which
    /// under SCHED_FIFO would hit RT throttling and stall the core).
    pub fifo_priority: Option<i32>,
}

/// What the OS granted, as printed beside each figure.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Applied {
    /// Pinned core.
    pub core: Option<usize>,
    /// SCHED_FIFO priority in effect (None: SCHED_OTHER).
    pub fifo_priority: Option<i32>,
    /// Steps that were refused (not root, no CAP_SYS_NICE).
    pub warnings: Vec<String>,
}

impl fmt::Display for Applied {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.fifo_priority {
            Some(priority) => write!(f, "SCHED_FIFO {priority}")?,
            None => write!(f, "SCHED_OTHER")?,
        }
        match self.core {
            Some(core) => write!(f, ", core {core}"),
            None => write!(f, ", unpinned"),
        }
    }
}

impl Placement {
    /// Pin and set the policy of the calling thread; never fails (refusals become warnings).
    pub fn apply_to_this_thread(&self) -> Applied {
        // A thread inherits its creator's mask (the bench's main thread is pinned to the
        // other core), and RtSetup only pins to a core inside the current mask.
        if self.core.is_some() {
            allow_every_cpu();
        }
        let report = RtSetup {
            core: self.core,
            fifo_priority: self.fifo_priority,
            lock_memory: false,
            prefault_stack_bytes: 256 * 1024,
        }
        .apply();
        if self.fifo_priority.is_none() {
            set_other();
        }
        Applied {
            core: report.pinned_core,
            fifo_priority: report.fifo_priority,
            warnings: report.warnings,
        }
    }

    /// As `key=value` arguments for a peer process.
    pub fn to_args(&self) -> Vec<String> {
        let mut args = Vec::new();
        if let Some(core) = self.core {
            args.push(format!("core={core}"));
        }
        if let Some(priority) = self.fifo_priority {
            args.push(format!("fifo={priority}"));
        }
        args
    }
}

/// Let the calling thread run on every CPU.
fn allow_every_cpu() {
    // SAFETY: cpu_set_t is plain old data; the mask is a valid, exclusively borrowed set.
    unsafe {
        let mut all: libc::cpu_set_t = core::mem::zeroed();
        for cpu in 0..libc::CPU_SETSIZE as usize {
            libc::CPU_SET(cpu, &mut all);
        }
        libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &all);
    }
}

/// Online CPUs of the machine (not just those this thread may use).
pub fn online_cpus() -> usize {
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    usize::try_from(n).unwrap_or(0)
}

/// Back to SCHED_OTHER, priority 0, for the calling thread.
fn set_other() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: valid policy and parameter; pid 0 is the calling thread.
    unsafe {
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
    }
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`; true when granted (root or CAP_IPC_LOCK).
pub fn lock_memory() -> bool {
    // SAFETY: mlockall takes only flags.
    unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) == 0 }
}

/// Whether SCHED_FIFO can be had here (root or CAP_SYS_NICE), probed on a short-lived thread.
pub fn fifo_permitted() -> bool {
    std::thread::spawn(|| {
        let param = libc::sched_param { sched_priority: 1 };
        // SAFETY: valid policy and parameter; pid 0 is this probe thread, which exits next.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
    })
    .join()
    .unwrap_or(false)
}

/// A `Command` whose process starts SCHED_OTHER on every core, whatever the spawning thread's
/// policy and affinity (fork inherits both), and gets SIGTERM if the spawning thread dies.
pub fn plain_command(program: &Path) -> Command {
    let mut command = Command::new(program);
    // SAFETY: the closure runs between fork and exec and calls only async-signal-safe
    // syscalls on local data.
    unsafe {
        command.pre_exec(|| {
            let param = libc::sched_param { sched_priority: 0 };
            libc::sched_setscheduler(0, libc::SCHED_OTHER, &param);
            let mut all: libc::cpu_set_t = core::mem::zeroed();
            for cpu in 0..libc::CPU_SETSIZE as usize {
                libc::CPU_SET(cpu, &mut all);
            }
            libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &all);
            // A bench killed outright must not leave a lock-step bdg-rt or a hog behind.
            // (Fires when the spawning thread exits; every child is reaped before that.)
            libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
            Ok(())
        });
    }
    command
}
