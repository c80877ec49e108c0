//! The machine a report was measured on: numbers are meaningless without it.

use std::ffi::CStr;
use std::path::Path;

/// Facts printed at the top of the report.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Environment {
    /// `model name` from /proc/cpuinfo.
    pub cpu_model: String,
    /// Online CPUs.
    pub cpus: usize,
    /// `uname -srvm`.
    pub kernel: String,
    /// RT throttling: `sched_rt_runtime_us / sched_rt_period_us`.
    pub rt_throttling: String,
    /// The current clock source.
    pub clocksource: String,
    /// Effective uid 0.
    pub root: bool,
    /// `mlockall` granted to the bench process.
    pub memory_locked: bool,
    /// SCHED_FIFO can be set.
    pub fifo_permitted: bool,
    /// Load averages when the bench started.
    pub load_at_start: String,
}

impl Environment {
    /// Read everything from /proc, /sys and uname(2); unknown facts read "unknown".
    pub fn probe(memory_locked: bool) -> Self {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let cpu_model = cpuinfo
            .lines()
            .find(|line| line.starts_with("model name"))
            .and_then(|line| line.split_once(':'))
            .map(|(_, value)| value.trim().to_string())
            .unwrap_or_else(|| "unknown".to_string());
        let cpus = crate::sched::online_cpus();
        let read = |path: &str| {
            std::fs::read_to_string(Path::new(path))
                .map(|text| text.trim().to_string())
                .unwrap_or_else(|_| "unknown".to_string())
        };
        Environment {
            cpu_model,
            cpus,
            kernel: uname(),
            rt_throttling: format!(
                "{} µs per {} µs",
                read("/proc/sys/kernel/sched_rt_runtime_us"),
                read("/proc/sys/kernel/sched_rt_period_us")
            ),
            clocksource: read("/sys/devices/system/clocksource/clocksource0/current_clocksource"),
            // SAFETY: geteuid has no preconditions.
            root: unsafe { libc::geteuid() } == 0,
            memory_locked,
            fifo_permitted: crate::sched::fifo_permitted(),
            load_at_start: load_average(),
        }
    }

    /// Markdown bullet lines; `steal_ms` is the hypervisor steal time during the run.
    pub fn markdown(&self, steal_ms: Option<u64>) -> String {
        let yes = |b: bool| if b { "yes" } else { "no" };
        format!(
            "- machine: {} ({} CPUs online)\n- kernel: {}\n- clock source: {}\n\
             - RT throttling: {}\n- root: {}, SCHED_FIFO permitted: {}, bench memory locked: {}\n\
             - load average (1, 5, 15 min) at start: {}, at end: {} (other work on the machine \
             competes with every SCHED_OTHER row)\n- hypervisor steal during the run, all CPUs: {}\n",
            self.cpu_model,
            self.cpus,
            self.kernel,
            self.clocksource,
            self.rt_throttling,
            yes(self.root),
            yes(self.fifo_permitted),
            yes(self.memory_locked),
            self.load_at_start,
            load_average(),
            steal_ms.map_or("unknown".to_string(), |ms| format!("{ms} ms")),
        )
    }
}

/// `sysname release version machine`, as `uname -srvm` prints it.
fn uname() -> String {
    // SAFETY: utsname is plain old data; uname fills it with NUL-terminated strings.
    let mut name: libc::utsname = unsafe { core::mem::zeroed() };
    // SAFETY: `name` is a valid, exclusively borrowed utsname.
    if unsafe { libc::uname(&mut name) } != 0 {
        return "unknown".to_string();
    }
    let field = |chars: &[libc::c_char]| {
        // SAFETY: uname NUL-terminates every field within its array.
        unsafe { CStr::from_ptr(chars.as_ptr()) }
            .to_string_lossy()
            .into_owned()
    };
    format!(
        "{} {} {} {}",
        field(&name.sysname),
        field(&name.release),
        field(&name.version),
        field(&name.machine)
    )
}

/// Time the hypervisor kept `cpu` (None: all CPUs) from running this VM since boot, ms, from
/// the `steal` column of /proc/stat (10 ms resolution); None where the kernel does not say.
pub fn steal_ms(cpu: Option<usize>) -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let name = match cpu {
        Some(cpu) => format!("cpu{cpu}"),
        None => "cpu".to_string(),
    };
    let line = stat
        .lines()
        .find(|line| line.split_whitespace().next() == Some(name.as_str()))?;
    let steal_ticks: u64 = line.split_whitespace().nth(8)?.parse().ok()?;
    // SAFETY: sysconf has no preconditions.
    let ticks_per_s = u64::try_from(unsafe { libc::sysconf(libc::_SC_CLK_TCK) })
        .ok()
        .filter(|&t| t > 0)?;
    Some(steal_ticks * 1000 / ticks_per_s)
}

/// `/proc/loadavg`'s three load averages.
pub fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .map(|text| {
            text.split_whitespace()
                .take(3)
                .collect::<Vec<_>>()
                .join(" ")
        })
        .unwrap_or_else(|| "unknown".to_string())
}

/// Steal time on one CPU across a measurement.
#[derive(Debug, Clone, Copy)]
pub struct StealMeter {
    cpu: Option<usize>,
    start_ms: Option<u64>,
}

impl StealMeter {
    /// Start counting on `cpu`.
    pub fn start(cpu: Option<usize>) -> Self {
        StealMeter {
            cpu,
            start_ms: steal_ms(cpu),
        }
    }

    /// Steal since [`StealMeter::start`], ms.
    pub fn elapsed_ms(&self) -> Option<u64> {
        Some(steal_ms(self.cpu)?.saturating_sub(self.start_ms?))
    }
}
