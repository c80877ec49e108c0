//! Wake-up lateness of the real `bdg-rt` wall-clock loop beside `cyclictest`, same core, same
//! SCHED_FIFO priority, same interval, idle and with a memory hog on the other core.
//!
//! The `bdg-rt` figures come from the real binary: the bench starts it with a generated
//! config (`[executor] period_s`, `[rt] core / fifo_priority / lock_memory`) and
//! `--max-cycles`, and reads every cycle's `ExecutorStatus.last_lateness_ns` (the lateness of
//! that cycle's wake-up past its absolute deadline, as `PeriodicTimer` measures it) through a
//! subscriber whose buffer holds a second of statuses, drained every few ms from the other
//! core. No robot-state publisher runs: the executor idles (no state, no command), so a cycle
//! is the driver's own work: receive on four ports, step, publish the status.
//!
//! cyclictest measures the same quantity (`clock_nanosleep(TIMER_ABSTIME)` wake-up minus the
//! deadline); it runs with `--laptop` so that, like `bdg-rt`, it does not pin
//! `/dev/cpu_dma_latency` to 0. The same collector thread runs during its rounds (on a service
//! nobody publishes), so the bench does the same on the other core for both tools.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use shm_schema::ports::{open_node, Qos, Subscriber};
use shm_schema::{ExecutorStatus, ServiceNames};

use crate::environment::StealMeter;
use crate::peer::{unique_tag, Hog, PeerLauncher};
use crate::sched::plain_command;
use crate::BenchError;

/// Where the lateness figures come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tool {
    /// The real `bdg-rt` binary.
    BdgRt,
    /// `cyclictest` from rt-tests.
    Cyclictest,
}

impl Tool {
    /// Name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Tool::BdgRt => "bdg-rt",
            Tool::Cyclictest => "cyclictest",
        }
    }
}

/// How long and where.
#[derive(Debug, Clone)]
pub struct LatenessSettings {
    /// Cycles per tool and load condition (split over the rounds).
    pub cycles: u64,
    /// Loop period, µs (the stack runs 20000; shorter gets 10⁴ samples in seconds).
    pub period_us: u64,
    /// Core of the measured loop.
    pub core: Option<usize>,
    /// Core of the hog and of the bench's own collector.
    pub other_core: Option<usize>,
    /// SCHED_FIFO priority (None: SCHED_OTHER, when not permitted).
    pub fifo_priority: Option<i32>,
    /// Alternating rounds (bdg-rt, cyclictest, then cyclictest, bdg-rt, ...), so a slow
    /// stretch of the VM does not land on one tool only.
    pub rounds: usize,
    /// The `bdg-rt` binary (None: not built; the bdg-rt rows are skipped).
    pub bdg_rt: Option<PathBuf>,
    /// The `cyclictest` binary (None: not installed; its rows are skipped).
    pub cyclictest: Option<PathBuf>,
    /// Folder for the generated config and the raw logs.
    pub work_dir: PathBuf,
}

/// All samples of one tool under one load condition.
#[derive(Debug, Clone)]
pub struct LatenessRun {
    /// The tool.
    pub tool: Tool,
    /// With the hog running.
    pub loaded: bool,
    /// Lateness of each wake-up, ns.
    pub samples_ns: Vec<u64>,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles whose lateness the bench did not get (bdg-rt: statuses lost).
    pub lost: u64,
    /// Periods skipped because a wake-up came a whole period late (bdg-rt's own count).
    pub deadline_misses: u64,
    /// Scheduling in effect, as the tool reported it.
    pub placement: String,
    /// bdg-rt's own end-of-run summary lines.
    pub own_summaries: Vec<String>,
    /// Hypervisor steal time on the measured core, ms.
    pub steal_ms: Option<u64>,
}

/// The whole measurement.
#[derive(Debug, Clone)]
pub struct Lateness {
    /// Per tool and load condition that ran.
    pub runs: Vec<LatenessRun>,
    /// Why a tool's rows are missing.
    pub skipped: Vec<String>,
    /// The hog's description.
    pub load: String,
}

/// Find `name` on PATH (and in the sbin folders, which a non-root PATH may lack).
pub fn find_program(name: &str) -> Option<PathBuf> {
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain(["/usr/sbin", "/usr/bin", "/sbin", "/bin"].map(PathBuf::from))
        .map(|dir| dir.join(name))
        .find(|candidate| candidate.is_file())
}

/// Run every tool idle and loaded.
pub fn measure(
    settings: &LatenessSettings,
    launcher: &PeerLauncher,
) -> Result<Lateness, BenchError> {
    let mut skipped = Vec::new();
    let mut tools = Vec::new();
    match &settings.bdg_rt {
        Some(_) => tools.push(Tool::BdgRt),
        None => skipped.push(
            "bdg-rt: the binary is not next to bdg (build it: cargo build --release -p bdg_rt)"
                .to_string(),
        ),
    }
    match &settings.cyclictest {
        Some(_) => tools.push(Tool::Cyclictest),
        None => skipped.push(
            "cyclictest: not found on PATH (Debian package rt-tests) or left out with \
             --no-cyclictest; its column is skipped"
                .to_string(),
        ),
    }
    let rounds = settings.rounds.max(1);
    let per_round = (settings.cycles / rounds as u64).max(1);
    let mut runs: Vec<LatenessRun> = Vec::new();
    for loaded in [false, true] {
        if tools.is_empty() {
            break;
        }
        let seconds_needed =
            (per_round * settings.period_us * tools.len() as u64 * rounds as u64) / 1_000_000;
        let _hog = match loaded {
            true => Some(Hog::start(
                launcher,
                settings.other_core,
                3 * seconds_needed + 120,
            )?),
            false => None,
        };
        for round in 0..rounds {
            let mut order = tools.clone();
            if round % 2 == 1 {
                order.reverse();
            }
            for &tool in &order {
                eprintln!(
                    "bench: lateness {} {} round {}/{rounds}, {per_round} cycles of {} µs",
                    tool.name(),
                    if loaded { "loaded" } else { "idle" },
                    round + 1,
                    settings.period_us
                );
                let steal = StealMeter::start(settings.core);
                let mut part = match tool {
                    Tool::BdgRt => run_bdg_rt(settings, per_round, loaded)?,
                    Tool::Cyclictest => run_cyclictest(settings, per_round, loaded)?,
                };
                part.steal_ms = steal.elapsed_ms();
                match runs
                    .iter_mut()
                    .find(|run| run.tool == tool && run.loaded == loaded)
                {
                    Some(run) => {
                        run.samples_ns.extend(part.samples_ns);
                        run.cycles += part.cycles;
                        run.lost += part.lost;
                        run.deadline_misses += part.deadline_misses;
                        run.own_summaries.extend(part.own_summaries);
                        run.steal_ms = match (run.steal_ms, part.steal_ms) {
                            (Some(a), Some(b)) => Some(a + b),
                            _ => None,
                        };
                    }
                    None => runs.push(part),
                }
            }
        }
    }
    Ok(Lateness {
        runs,
        skipped,
        load: format!(
            "a 64 MiB memcpy hog (bench peer), SCHED_OTHER, {}",
            settings
                .other_core
                .map_or("unpinned".to_string(), |core| format!(
                    "pinned to core {core}"
                ))
        ),
    })
}

pub(crate) fn log_file(dir: &Path, name: &str) -> Result<(PathBuf, File), BenchError> {
    let path = dir.join(name);
    let file = File::create(&path)
        .map_err(|error| BenchError::io(format!("cannot create {}", path.display()), error))?;
    Ok((path, file))
}

pub(crate) fn read_log(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

/// Wait for `child` up to `limit` (kill it then); true when it exited successfully.
pub(crate) fn wait_child(child: &mut std::process::Child, limit: Duration) -> bool {
    let deadline = Instant::now() + limit;
    loop {
        match child.try_wait() {
            Ok(Some(status)) => return status.success(),
            Ok(None) if Instant::now() > deadline => {
                let _ = child.kill();
                let _ = child.wait();
                return false;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(10)),
            Err(_) => return false,
        }
    }
}

/// Cycle budget for a healthy run, with slack for VM stalls and start-up.
pub(crate) fn run_limit(cycles: u64, period_us: u64) -> Duration {
    Duration::from_micros(cycles * period_us) * 3 + Duration::from_secs(30)
}

/// What the collector took from one status.
#[derive(Debug, Clone, Copy)]
pub(crate) struct StatusSample {
    pub(crate) seq: u64,
    pub(crate) lateness_ns: i64,
    pub(crate) deadline_misses: u64,
}

/// Statuses a collector keeps in its subscriber buffer: one second at 1 kHz, so a VM stall
/// of the collector loses nothing.
const STATUS_BUFFER: usize = 1024;

fn run_bdg_rt(
    settings: &LatenessSettings,
    cycles: u64,
    loaded: bool,
) -> Result<LatenessRun, BenchError> {
    let binary = settings
        .bdg_rt
        .clone()
        .ok_or_else(|| BenchError::Peer("no bdg-rt".to_string()))?;
    let prefix = unique_tag("rt");
    let names = ServiceNames::new(&prefix)
        .map_err(|error| BenchError::Peer(format!("bad service prefix {prefix}: {error:?}")))?;
    let config = write_rt_config(
        &settings.work_dir,
        "bdg-rt-wall-clock.toml",
        settings,
        Some(settings.period_us),
    )?;

    let collector = Collector::start(&names)?;

    let tag = if loaded { "loaded" } else { "idle" };
    let (out_path, out_file) = log_file(
        &settings.work_dir,
        &format!("{prefix}-bdg-rt-{tag}.stdout.log"),
    )?;
    let (err_path, err_file) = log_file(
        &settings.work_dir,
        &format!("{prefix}-bdg-rt-{tag}.stderr.log"),
    )?;
    let spawned = plain_command(&binary)
        .arg("--config")
        .arg(&config)
        .args([
            "--prefix",
            names.prefix(),
            "--max-cycles",
            &cycles.to_string(),
        ])
        .stdin(Stdio::null())
        .stdout(out_file)
        .stderr(err_file)
        .spawn();
    let ok = match spawned {
        Ok(mut child) => wait_child(&mut child, run_limit(cycles, settings.period_us)),
        Err(error) => {
            let _ = collector.finish();
            return Err(BenchError::io(
                format!("cannot start {}", binary.display()),
                error,
            ));
        }
    };
    let statuses = collector.finish()?;
    let stdout = read_log(&out_path);
    let stderr = read_log(&err_path);
    if !ok {
        return Err(BenchError::Peer(format!(
            "bdg-rt failed or ran past its time:\n{stderr}{stdout}"
        )));
    }

    let mut seen = std::collections::BTreeSet::new();
    let mut samples_ns = Vec::with_capacity(statuses.len());
    for status in &statuses {
        if seen.insert(status.seq) {
            samples_ns.push(status.lateness_ns.max(0) as u64);
        }
    }
    Ok(LatenessRun {
        tool: Tool::BdgRt,
        loaded,
        cycles,
        lost: cycles.saturating_sub(seen.len() as u64),
        deadline_misses: statuses
            .iter()
            .map(|s| s.deadline_misses)
            .max()
            .unwrap_or(0),
        samples_ns,
        placement: rt_placement(&stderr),
        own_summaries: stdout
            .lines()
            .filter(|line| line.contains(" cycles, "))
            .map(|line| line.trim().to_string())
            .collect(),
        steal_ms: None,
    })
}

/// `[rt]` and `[executor]` for a generated bdg-rt config; `period_us` None keeps the
/// executor's own period (lock-step).
pub fn write_rt_config(
    dir: &Path,
    name: &str,
    settings: &LatenessSettings,
    period_us: Option<u64>,
) -> Result<PathBuf, BenchError> {
    let mut text = String::from("# Written by `bdg bench`.\n[rt]\n");
    if let Some(core) = settings.core {
        text.push_str(&format!("core = {core}\n"));
    }
    text.push_str(&format!(
        "fifo_priority = {}\nlock_memory = true\n",
        settings.fifo_priority.unwrap_or(0)
    ));
    if let Some(period_us) = period_us {
        text.push_str(&format!(
            "\n[executor]\nperiod_s = {}\n",
            period_us as f64 / 1e6
        ));
    }
    let path = dir.join(name);
    std::fs::write(&path, text)
        .map_err(|error| BenchError::io(format!("cannot write {}", path.display()), error))?;
    Ok(path)
}

/// Scheduling from bdg-rt's start-up line (`..., core 1, SCHED_FIFO 80, memory locked`).
pub fn rt_placement(stderr: &str) -> String {
    stderr
        .lines()
        .find(|line| line.contains("services under"))
        .and_then(|line| line.find(", core ").map(|at| line[at + 2..].to_string()))
        .unwrap_or_else(|| "unknown".to_string())
}

fn collect_statuses(
    names: &ServiceNames,
    stop: &AtomicBool,
    ready: &mpsc::Sender<Result<(), BenchError>>,
) -> Result<Vec<StatusSample>, BenchError> {
    let opened = (|| {
        let node = open_node(&format!("{}-collector", names.prefix()))?;
        // Created before bdg-rt starts, so the service exists with this larger buffer;
        // bdg-rt's publisher (asking for Qos::STREAM) opens it as it is.
        let qos = Qos {
            subscriber_max_buffer_size: STATUS_BUFFER,
            ..Qos::STREAM
        };
        let subscriber =
            Subscriber::<ExecutorStatus>::create(&node, &names.executor_status(), &qos)?;
        Ok::<_, BenchError>((node, subscriber))
    })();
    let (_node, subscriber) = match opened {
        Ok(ports) => {
            let _ = ready.send(Ok(()));
            ports
        }
        Err(error) => {
            let _ = ready.send(Err(error));
            return Ok(Vec::new());
        }
    };
    let mut samples = Vec::new();
    loop {
        let stopping = stop.load(Ordering::Relaxed);
        loop {
            match subscriber.raw().receive() {
                Ok(Some(sample)) => {
                    let status = sample.payload();
                    samples.push(StatusSample {
                        seq: status.header.seq,
                        lateness_ns: status.last_lateness_ns,
                        deadline_misses: status.deadline_misses,
                    });
                }
                Ok(None) => break,
                Err(error) => {
                    return Err(BenchError::Peer(format!(
                        "status receive failed: {error:?}"
                    )))
                }
            }
        }
        if stopping {
            return Ok(samples);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// The status collector of a bdg-rt run, started for a cyclictest run too (on a service no one
/// publishes), so both tools are measured with the same bench activity on the other core.
pub(crate) struct Collector {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<Result<Vec<StatusSample>, BenchError>>,
}

impl Collector {
    /// Start collecting `names`' statuses; returns once the subscriber exists.
    pub(crate) fn start(names: &ServiceNames) -> Result<Self, BenchError> {
        let (ready_tx, ready_rx) = mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let stop = Arc::clone(&stop);
            let names = names.clone();
            std::thread::spawn(move || collect_statuses(&names, &stop, &ready_tx))
        };
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Collector { stop, thread }),
            Ok(Err(error)) => {
                let _ = thread.join();
                Err(error)
            }
            Err(_) => Err(BenchError::Peer("the status collector died".to_string())),
        }
    }

    /// Take the last statuses and stop.
    pub(crate) fn finish(self) -> Result<Vec<StatusSample>, BenchError> {
        // The last statuses are in the buffer already; one more drain takes them.
        std::thread::sleep(Duration::from_millis(20));
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .join()
            .map_err(|_| BenchError::Peer("the status collector panicked".to_string()))?
    }
}

fn run_cyclictest(
    settings: &LatenessSettings,
    cycles: u64,
    loaded: bool,
) -> Result<LatenessRun, BenchError> {
    let binary = settings
        .cyclictest
        .clone()
        .ok_or_else(|| BenchError::Peer("no cyclictest".to_string()))?;
    let prefix = unique_tag("ct");
    let names = ServiceNames::new(&prefix)
        .map_err(|error| BenchError::Peer(format!("bad service prefix {prefix}: {error:?}")))?;
    let collector = Collector::start(&names)?;
    let tag = if loaded { "loaded" } else { "idle" };
    let (out_path, out_file) = log_file(
        &settings.work_dir,
        &format!("{}-cyclictest-{tag}.log", unique_tag("ct")),
    )?;
    let mut command = plain_command(&binary);
    command.args([
        "--mlockall",
        "--threads=1",
        "--distance=0",
        "--verbose",
        "--nsecs",
        "--laptop",
    ]);
    command.arg(format!("--interval={}", settings.period_us));
    command.arg(format!("--loops={cycles}"));
    if let Some(core) = settings.core {
        command.arg(format!("--affinity={core}"));
    }
    if let Some(core) = settings.other_core {
        command.arg(format!("--mainaffinity={core}"));
    }
    if let Some(priority) = settings.fifo_priority {
        command.arg(format!("--priority={priority}"));
    }
    let mut child = command
        .stdin(Stdio::null())
        .stdout(
            out_file
                .try_clone()
                .map_err(|error| BenchError::io("log file", error))?,
        )
        .stderr(out_file)
        .spawn()
        .map_err(|error| BenchError::io(format!("cannot start {}", binary.display()), error))?;
    let ok = wait_child(&mut child, run_limit(cycles, settings.period_us));
    collector.finish()?;
    let output = read_log(&out_path);
    let samples_ns = parse_cyclictest_verbose(&output);
    if !ok || samples_ns.is_empty() {
        return Err(BenchError::Peer(format!(
            "cyclictest failed:\n{}",
            tail(&output, 20)
        )));
    }
    Ok(LatenessRun {
        tool: Tool::Cyclictest,
        loaded,
        cycles,
        lost: cycles.saturating_sub(samples_ns.len() as u64),
        deadline_misses: 0,
        samples_ns,
        placement: format!(
            "{}, core {}, memory locked",
            settings
                .fifo_priority
                .map_or("SCHED_OTHER".to_string(), |p| format!("SCHED_FIFO {p}")),
            settings
                .core
                .map_or("unpinned".to_string(), |c| c.to_string())
        ),
        own_summaries: Vec::new(),
        steal_ms: None,
    })
}

/// The last `lines` lines of `text` (a log quoted in an error or a failed test's message).
pub fn tail(text: &str, lines: usize) -> String {
    let all: Vec<&str> = text.lines().collect();
    all[all.len().saturating_sub(lines)..].join("\n")
}

/// The per-loop values of `cyclictest --verbose --nsecs` (`thread: loop: latency_ns`).
pub fn parse_cyclictest_verbose(output: &str) -> Vec<u64> {
    output
        .lines()
        .filter_map(|line| {
            let mut fields = line.split(':').map(str::trim);
            let (thread, index, value) = (fields.next()?, fields.next()?, fields.next()?);
            if fields.next().is_some() {
                return None;
            }
            thread.parse::<u32>().ok()?;
            index.parse::<u64>().ok()?;
            value.parse::<u64>().ok()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cyclictest_verbose_lines_are_parsed_and_the_rest_ignored() {
        let output = "WARN: not setting cpu_dma_latency to save battery power\nMax CPUs = 2\n\
                      Thread 0 Interval: 1000\n       0:       0:      48\n       0:       1:   26123\n";
        assert_eq!(parse_cyclictest_verbose(output), vec![48, 26_123]);
    }

    #[test]
    fn placement_comes_from_the_start_up_line() {
        let stderr =
            "bdg-rt: services under 'p', wall clock 1.0 ms, core 1, SCHED_FIFO 80, memory locked\n";
        assert_eq!(rt_placement(stderr), "core 1, SCHED_FIFO 80, memory locked");
        assert_eq!(rt_placement(""), "unknown");
    }
}
