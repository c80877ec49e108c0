//! `bdg-sim` schedules itself: on the wall clock SCHED_FIFO (default 70, below bdg-rt's 80) with
//! locked memory when permitted, as read from outside with sched_getscheduler(2) and
//! /proc/<pid>/status; SCHED_OTHER with `--fifo-priority 0` and in lock-step. Without the
//! permission (not root) it must say so and run as a normal process. Its camera render thread
//! runs SCHED_OTHER whatever the loop runs, on the core `--camera-core` names.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// Stops the simulator when the test ends, however it ends: SIGTERM (a clean exit that removes
/// its shared memory), SIGKILL if it has not gone within 5 s.
struct StopOnDrop(Child);

impl Drop for StopOnDrop {
    fn drop(&mut self) {
        // SAFETY: kill(2) on the pid of a child not yet reaped.
        unsafe { libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM) };
        for _ in 0..500 {
            if matches!(self.0.try_wait(), Ok(Some(_))) {
                return;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// What the kernel says about a running process.
#[derive(Debug)]
struct Seen {
    policy: i32,
    priority: i32,
    /// Cores the main thread may run on.
    cores: Vec<usize>,
    /// The thread named `bdg-sim-camera`, if there is one.
    camera_thread: Option<ThreadSeen>,
    locked_kib: u64,
    start_line: String,
    warnings: Vec<String>,
}

/// The cores thread (or process) `tid` may run on.
fn affinity(tid: libc::pid_t) -> Vec<usize> {
    // SAFETY: an all-zero cpu_set_t is a valid empty set.
    let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
    // SAFETY: `set` is a valid out-pointer of the size passed.
    let rc = unsafe { libc::sched_getaffinity(tid, std::mem::size_of_val(&set), &mut set) };
    assert_eq!(rc, 0, "sched_getaffinity({tid})");
    // SAFETY: CPU_ISSET reads the set filled above.
    (0..libc::CPU_SETSIZE as usize)
        .filter(|&cpu| unsafe { libc::CPU_ISSET(cpu, &set) })
        .collect()
}

/// What the kernel says about one thread.
#[derive(Clone, Debug)]
struct ThreadSeen {
    policy: i32,
    cores: Vec<usize>,
    /// Signals it blocks (`SigBlk` of /proc/<pid>/task/<tid>/status; bit n−1 is signal n).
    blocked_signals: u64,
}

/// The thread of `pid` named `name`.
fn thread_named(pid: libc::pid_t, name: &str) -> Option<ThreadSeen> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).ok()?;
    for task in tasks.flatten() {
        let comm = std::fs::read_to_string(task.path().join("comm")).unwrap_or_default();
        if comm.trim() != name {
            continue;
        }
        let tid: libc::pid_t = task.file_name().to_string_lossy().parse().ok()?;
        // SAFETY: a plain query on a thread of a child that is still running.
        let policy = unsafe { libc::sched_getscheduler(tid) };
        let status = std::fs::read_to_string(task.path().join("status")).unwrap_or_default();
        let blocked_signals = status
            .lines()
            .find_map(|line| line.strip_prefix("SigBlk:"))
            .and_then(|hex| u64::from_str_radix(hex.trim(), 16).ok())?;
        return Some(ThreadSeen {
            policy,
            cores: affinity(tid),
            blocked_signals,
        });
    }
    None
}

/// Start bdg-sim with `args`, wait for its start-up line (printed once its scheduling is set),
/// then read its policy, priority and locked memory.
fn observe(args: &[&str]) -> Seen {
    let prefix = format!(
        "test-sim-sched-{}-{}",
        std::process::id(),
        shm_schema::monotonic_now_ns() % 1_000_000_000
    );
    let child = Command::new(env!("CARGO_BIN_EXE_bdg-sim"))
        .args(["--prefix", &prefix])
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("bdg-sim starts");
    let mut child = StopOnDrop(child);
    let stderr = child.0.stderr.take().expect("stderr piped");
    let (lines_tx, lines_rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if lines_tx.send(line).is_err() {
                return;
            }
        }
    });
    let mut warnings = Vec::new();
    let start_line = loop {
        let line = lines_rx
            .recv_timeout(Duration::from_secs(60))
            .expect("bdg-sim prints its start-up line within 60 s");
        if line.contains("warning") {
            warnings.push(line.clone());
        }
        if line.contains("services under") {
            break line;
        }
    };
    let pid = child.0.id() as libc::pid_t;
    // SAFETY: plain queries on the pid of a child that is still running (not reaped).
    let policy = unsafe { libc::sched_getscheduler(pid) };
    let mut param = libc::sched_param { sched_priority: -1 };
    // SAFETY: as above; `param` is a valid out-pointer.
    let rc = unsafe { libc::sched_getparam(pid, &mut param) };
    assert_eq!(rc, 0, "sched_getparam on bdg-sim");
    let cores = affinity(pid);
    let camera_thread = thread_named(pid, "bdg-sim-camera");
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).expect("proc status");
    let locked_kib = status
        .lines()
        .find_map(|line| line.strip_prefix("VmLck:"))
        .and_then(|rest| rest.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("VmLck in /proc/<pid>/status");
    Seen {
        policy,
        priority: param.sched_priority,
        cores,
        camera_thread,
        locked_kib,
        start_line,
        warnings,
    }
}

fn fifo_permitted() -> bool {
    std::thread::spawn(|| {
        let param = libc::sched_param { sched_priority: 1 };
        // SAFETY: valid policy and parameter; pid 0 is this probe thread, which exits next.
        unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) == 0 }
    })
    .join()
    .unwrap_or(false)
}

#[test]
fn on_the_wall_clock_the_simulator_takes_sched_fifo_below_the_executor_and_locks_memory() {
    let seen = observe(&["--core", "0", "--camera-core", "1"]);
    // The render thread: SCHED_OTHER whatever the loop got, on its own core where there is one,
    // and deaf to SIGINT/SIGTERM, which must wake the loop's thread.
    let camera = seen.camera_thread.clone().expect("a camera thread");
    assert_eq!(camera.policy, libc::SCHED_OTHER, "{seen:?}");
    for signal in [libc::SIGINT, libc::SIGTERM] {
        let bit = 1u64 << (signal - 1);
        assert_ne!(camera.blocked_signals & bit, 0, "signal {signal}: {seen:?}");
    }
    let two_cores = std::thread::available_parallelism().map_or(1, |n| n.get()) >= 2;
    if two_cores {
        assert_eq!(seen.cores, vec![0], "{seen:?}");
        assert_eq!(camera.cores, vec![1], "{seen:?}");
        assert!(
            seen.start_line
                .contains("render thread core 1, SCHED_OTHER"),
            "{seen:?}"
        );
    } else {
        eprintln!("NOTICE: one CPU core here: the camera thread's pinning is not checked");
    }
    if fifo_permitted() {
        assert_eq!(seen.policy, libc::SCHED_FIFO, "{seen:?}");
        assert_eq!(seen.priority, 70, "below bdg-rt's 80: {seen:?}");
        assert!(seen.locked_kib > 0, "memory locked: {seen:?}");
        assert!(seen.start_line.contains("SCHED_FIFO 70"), "{seen:?}");
        assert!(seen.start_line.contains("memory locked"), "{seen:?}");
    } else {
        eprintln!(
            "NOTICE: SCHED_FIFO is not permitted here (not root, no CAP_SYS_NICE): checking \
             that bdg-sim warns and runs SCHED_OTHER instead"
        );
        assert_eq!(seen.policy, libc::SCHED_OTHER, "{seen:?}");
        assert!(
            seen.warnings.iter().any(|w| w.contains("SCHED_FIFO")),
            "{seen:?}"
        );
        assert!(seen.start_line.contains("SCHED_OTHER"), "{seen:?}");
    }
}

#[test]
fn the_priority_is_a_flag_and_zero_or_lock_step_stays_sched_other() {
    if fifo_permitted() {
        let seen = observe(&["--no-camera", "--fifo-priority", "42"]);
        assert_eq!(
            (seen.policy, seen.priority),
            (libc::SCHED_FIFO, 42),
            "{seen:?}"
        );
    }
    let seen = observe(&["--no-camera", "--fifo-priority", "0"]);
    assert_eq!(seen.policy, libc::SCHED_OTHER, "{seen:?}");
    // Lock-step waits for an executor that never comes: its scheduling is read meanwhile.
    let seen = observe(&["--no-camera", "--lock-step"]);
    assert_eq!(seen.policy, libc::SCHED_OTHER, "{seen:?}");
    assert_eq!(seen.locked_kib, 0, "{seen:?}");
    let refused = Command::new(env!("CARGO_BIN_EXE_bdg-sim"))
        .args(["--fifo-priority", "100", "--print-scene"])
        .output()
        .expect("bdg-sim runs");
    assert!(!refused.status.success(), "priority 100 is refused");
}
