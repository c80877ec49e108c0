//! Real-time scheduling setup: CPU pinning, SCHED_FIFO, locked memory, a pre-faulted stack.
//!
//! Each step is attempted and, when the process lacks the permission (not root, no
//! CAP_SYS_NICE / CAP_IPC_LOCK, a container), reported as a warning: the loop still runs, only
//! with worse jitter, which the timing statistics then show.

/// What to ask of the operating system. Apply after the ports are open (so their shared memory
/// is locked too) and before the loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtSetup {
    /// CPU core to pin the calling thread to (None: leave the affinity alone).
    pub core: Option<usize>,
    /// SCHED_FIFO priority, 1..=99 (None: stay SCHED_OTHER).
    pub fifo_priority: Option<i32>,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`: no page fault ever stalls the loop.
    pub lock_memory: bool,
    /// Bytes of stack to touch now, so the loop never faults a new stack page in.
    pub prefault_stack_bytes: usize,
}

impl Default for RtSetup {
    /// SCHED_FIFO 80 and locked memory when permitted, no pinning, 512 KiB of stack.
    fn default() -> Self {
        RtSetup {
            core: None,
            fifo_priority: Some(80),
            lock_memory: true,
            prefault_stack_bytes: 512 * 1024,
        }
    }
}

impl RtSetup {
    /// Nothing real-time at all (tests, developer machines).
    pub const NONE: RtSetup = RtSetup {
        core: None,
        fifo_priority: None,
        lock_memory: false,
        prefault_stack_bytes: 0,
    };

    /// Apply every step to the calling thread / process; never fails, warns instead.
    pub fn apply(&self) -> RtReport {
        let mut report = RtReport::default();

        if let Some(core) = self.core {
            match core_affinity::get_core_ids() {
                Some(ids) if ids.iter().any(|id| id.id == core) => {
                    if core_affinity::set_for_current(core_affinity::CoreId { id: core }) {
                        report.pinned_core = Some(core);
                    } else {
                        report
                            .warnings
                            .push(format!("could not pin the loop to core {core}"));
                    }
                }
                Some(ids) => {
                    let allowed: Vec<usize> = ids.iter().map(|id| id.id).collect();
                    report.warnings.push(format!(
                        "core {core} is not available to this process (allowed: {allowed:?}); not pinned"
                    ));
                }
                None => report.warnings.push(format!(
                    "could not list the CPU cores; core {core} not pinned"
                )),
            }
        }

        if let Some(priority) = self.fifo_priority {
            // SAFETY: plain libc queries with a valid policy constant.
            let (min, max) = unsafe {
                (
                    libc::sched_get_priority_min(libc::SCHED_FIFO),
                    libc::sched_get_priority_max(libc::SCHED_FIFO),
                )
            };
            if priority < min || priority > max {
                report.warnings.push(format!(
                    "SCHED_FIFO priority {priority} is outside {min}..={max}; staying SCHED_OTHER"
                ));
            } else {
                let param = libc::sched_param {
                    sched_priority: priority,
                };
                // SAFETY: `param` is a valid sched_param; pid 0 is the calling thread.
                let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
                if rc == 0 {
                    report.fifo_priority = Some(priority);
                } else {
                    let err = std::io::Error::last_os_error();
                    report.warnings.push(format!(
                        "SCHED_FIFO priority {priority} not permitted ({err}); staying SCHED_OTHER \
                         (run as root or grant CAP_SYS_NICE / an rtprio limit)"
                    ));
                }
            }
        }

        if self.fifo_priority.is_some() {
            // SCHED_FIFO sleeps get no timer slack; a SCHED_OTHER thread gets 50 µs by default,
            // which an absolute-deadline wake-up then adds to its lateness. Ask for the least
            // (1 ns; 0 would mean "the default") so the loop wakes on time even where
            // SCHED_FIFO was refused. Permitted to every process.
            // SAFETY: prctl with PR_SET_TIMERSLACK takes one integer argument.
            let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong, 0, 0, 0) };
            if rc == 0 {
                report.timer_slack_ns = Some(current_timer_slack_ns());
            } else {
                let err = std::io::Error::last_os_error();
                report.warnings.push(format!(
                    "timer slack not reduced ({err}); wake-ups may be up to 50 µs late"
                ));
            }
        }

        if self.lock_memory {
            // SAFETY: mlockall takes only flags.
            let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
            if rc == 0 {
                report.memory_locked = true;
            } else {
                let err = std::io::Error::last_os_error();
                report.warnings.push(format!(
                    "mlockall failed ({err}); memory may be paged (run as root or raise RLIMIT_MEMLOCK)"
                ));
            }
        }

        if self.prefault_stack_bytes > 0 {
            prefault_stack(self.prefault_stack_bytes);
            report.prefaulted_stack_bytes = self.prefault_stack_bytes;
        }
        report
    }
}

/// What [`RtSetup::apply`] achieved.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct RtReport {
    /// Core the thread is pinned to.
    pub pinned_core: Option<usize>,
    /// SCHED_FIFO priority in effect.
    pub fifo_priority: Option<i32>,
    /// mlockall succeeded.
    pub memory_locked: bool,
    /// Stack bytes touched.
    pub prefaulted_stack_bytes: usize,
    /// The thread's timer slack after the setup, ns (None: not asked for, no SCHED_FIFO
    /// priority requested).
    pub timer_slack_ns: Option<u64>,
    /// Steps that could not be applied, for people (printed before the loop starts).
    pub warnings: Vec<String>,
}

impl RtReport {
    /// "core 1, SCHED_FIFO 80, memory locked": what each real-time process prints at start-up
    /// (the bench reads it back).
    pub fn placement(&self) -> String {
        format!(
            "core {}, {}, memory {}",
            self.pinned_core
                .map_or("unpinned".to_string(), |core| core.to_string()),
            self.fifo_priority
                .map_or("SCHED_OTHER".to_string(), |p| format!("SCHED_FIFO {p}")),
            if self.memory_locked {
                "locked"
            } else {
                "not locked"
            }
        )
    }

    /// The scheduling fields of [`shm_schema::ExecutorStatus`], as plain numbers the loop copies.
    pub fn status_fields(&self) -> RtStatusFields {
        RtStatusFields {
            rt_priority: self.fifo_priority.unwrap_or(0),
            cpu_core: self
                .pinned_core
                .and_then(|core| i32::try_from(core).ok())
                .unwrap_or(-1),
            memory_locked: u32::from(self.memory_locked),
        }
    }
}

/// Scheduling facts published in every status message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtStatusFields {
    /// SCHED_FIFO priority, 0 when not real-time.
    pub rt_priority: i32,
    /// Pinned core, -1 when unpinned.
    pub cpu_core: i32,
    /// 1 when memory is locked.
    pub memory_locked: u32,
}

impl Default for RtStatusFields {
    fn default() -> Self {
        RtStatusFields {
            rt_priority: 0,
            cpu_core: -1,
            memory_locked: 0,
        }
    }
}

/// The calling thread's timer slack, ns (`prctl(PR_GET_TIMERSLACK)`).
pub fn current_timer_slack_ns() -> u64 {
    // SAFETY: PR_GET_TIMERSLACK takes no argument and returns the slack.
    let slack = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
    u64::try_from(slack).unwrap_or(0)
}

/// Touch `bytes` of stack below the caller, page by page, so the pages are mapped (and locked,
/// after mlockall) before the loop needs them.
pub fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 4096;
    #[inline(never)]
    fn touch(remaining: usize) {
        let mut page = [0u8; CHUNK];
        // Keep the page from being optimised away.
        std::hint::black_box(&mut page);
        if remaining > CHUNK {
            touch(remaining - CHUNK);
        }
        // Using the page after the call keeps the recursion from becoming a loop.
        std::hint::black_box(&page);
    }
    touch(bytes);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_loop_asking_for_real_time_gets_the_least_timer_slack_even_as_sched_other() {
        // On its own thread: the slack and the policy are per thread.
        let (before, report, after) = std::thread::spawn(|| {
            let before = current_timer_slack_ns();
            // An impossible priority: the policy stays SCHED_OTHER, where slack applies.
            let report = RtSetup {
                core: None,
                fifo_priority: Some(1_000),
                lock_memory: false,
                prefault_stack_bytes: 0,
            }
            .apply();
            (before, report, current_timer_slack_ns())
        })
        .join()
        .expect("thread");
        assert_eq!(report.fifo_priority, None, "{report:?}");
        assert!(
            before > 1,
            "a new thread has the default slack ({before} ns)"
        );
        assert_eq!(after, 1, "{report:?}");
        assert_eq!(report.timer_slack_ns, Some(1));
        assert_eq!(RtSetup::NONE.apply().timer_slack_ns, None);
        assert_eq!(
            report.placement(),
            "core unpinned, SCHED_OTHER, memory not locked"
        );
    }
}
