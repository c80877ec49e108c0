//! The real-time demo on a loaded machine: `bdg demo --scripted` on the wall clock, N times in a
//! row, while a busy loop runs at SCHED_OTHER on every core and a writer fsyncs to disk. The
//! stack must not care: bdg-sim and bdg-rt run SCHED_FIFO (when permitted) and never poll, so
//! every run must succeed. A run that fails is counted, its output kept in `raw/`.
//!
//! Each run is the real launcher (the bench binary is `bdg`), with the config the user runs
//! (`config/bdg.toml`), under a service prefix of its own.

use std::collections::BTreeSet;
use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::Stdio;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::environment::StealMeter;
use crate::peer::{unique_tag, Hog, PeerLauncher};
use crate::sched::{online_cpus, plain_command};
use crate::BenchError;

/// How many runs, with what.
#[derive(Debug, Clone)]
pub struct DemoLoadSettings {
    /// Demo runs (0: the section is not run).
    pub runs: usize,
    /// The stack configuration the demo runs with.
    pub config: PathBuf,
    /// Folder for the run logs and the disk writer's file.
    pub work_dir: PathBuf,
    /// Wall-clock limit of one run, s (a healthy run takes about 12 s).
    pub run_timeout_s: u64,
    /// Scenes the runs go through in turn (run i takes scene i mod n); empty: the default box.
    pub scenes: Vec<PathBuf>,
}

impl DemoLoadSettings {
    /// The scene of run `index` (1-based), if scenes were given.
    pub fn scene_of(&self, index: usize) -> Option<&PathBuf> {
        if self.scenes.is_empty() {
            None
        } else {
            self.scenes.get((index - 1) % self.scenes.len())
        }
    }
}

/// One demo run.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoRun {
    /// 1-based.
    pub index: usize,
    /// The scene's file stem ("default box" without one).
    pub scene: String,
    /// The demo's exit code (0 success, 1 failed trial, 2 a process broke; None: killed).
    pub exit_code: Option<i32>,
    /// Wall time of the run, s.
    pub wall_s: f64,
    /// The demo's `SUCCESS — …` or `FAILURE — …` line.
    pub verdict: String,
    /// bdg-sim's own count of missed 20 ms deadlines.
    pub sim_missed_deadlines: Option<u64>,
    /// bdg-sim's worst physics step, ms.
    pub sim_worst_step_ms: Option<f64>,
    /// bdg-sim's latest wake-up past a deadline, ms.
    pub sim_worst_wake_ms: Option<f64>,
    /// bdg-sim's scheduling, from its start-up line.
    pub sim_placement: String,
    /// Hypervisor steal time during the run on each core, ms (a stalled virtual CPU delays
    /// even a SCHED_FIFO process).
    pub steal_ms: Vec<Option<u64>>,
    /// SCHED_FIFO / SCHED_RR threads of other processes seen during the run (on a shared
    /// machine one of them on the stack's cores delays it like a stall).
    pub foreign_rt: Vec<String>,
    /// The run's log.
    pub log: PathBuf,
}

impl DemoRun {
    /// Exit code 0 and a SUCCESS line.
    pub fn succeeded(&self) -> bool {
        self.exit_code == Some(0) && self.verdict.starts_with("SUCCESS")
    }
}

/// The whole section.
#[derive(Debug, Clone)]
pub struct DemoLoad {
    /// Every run, in order.
    pub runs: Vec<DemoRun>,
    /// What loaded the machine.
    pub load: String,
    /// The loaders still ran when the last demo ended.
    pub load_held: bool,
}

impl DemoLoad {
    /// Runs that succeeded.
    pub fn successes(&self) -> usize {
        self.runs.iter().filter(|run| run.succeeded()).count()
    }
}

/// Start the load, run the demo `settings.runs` times, stop the load.
pub fn measure(
    settings: &DemoLoadSettings,
    launcher: &PeerLauncher,
) -> Result<DemoLoad, BenchError> {
    if !settings.config.is_file() {
        return Err(BenchError::Peer(format!(
            "{} not found: run the bench from the repository root",
            settings.config.display()
        )));
    }
    let seconds = settings.runs as u64 * (settings.run_timeout_s + 5) + 60;
    let cpus = online_cpus().max(1);
    let mut hogs = Vec::new();
    for core in 0..cpus {
        hogs.push(Hog::start_role(
            launcher,
            &["spin".to_string()],
            Some(core),
            seconds,
        )?);
    }
    let disk_file = settings
        .work_dir
        .join(format!("{}-disk-load.bin", unique_tag("demo")));
    hogs.push(Hog::start_role(
        launcher,
        &[
            "disk".to_string(),
            format!("file={}", disk_file.display()),
            "mib=256".to_string(),
            "chunk_kib=1024".to_string(),
        ],
        None,
        seconds,
    )?);
    let load = format!(
        "a busy loop at SCHED_OTHER pinned to each of the {cpus} cores, and a writer \
         (1 MiB + fdatasync, in a loop over a 256 MiB file in the report's raw/ folder) \
         unpinned at SCHED_OTHER"
    );
    let mut runs = Vec::with_capacity(settings.runs);
    for index in 1..=settings.runs {
        eprintln!("bench: demo under load, run {index}/{}", settings.runs);
        runs.push(run_demo(settings, launcher, index)?);
    }
    let load_held = hogs.iter_mut().all(Hog::is_running);
    drop(hogs);
    let _ = std::fs::remove_file(&disk_file);
    Ok(DemoLoad {
        runs,
        load,
        load_held,
    })
}

fn run_demo(
    settings: &DemoLoadSettings,
    launcher: &PeerLauncher,
    index: usize,
) -> Result<DemoRun, BenchError> {
    let log = settings.work_dir.join(format!("demo-load-{index:02}.log"));
    let file = std::fs::File::create(&log)
        .map_err(|error| BenchError::io(format!("cannot create {}", log.display()), error))?;
    let err = file
        .try_clone()
        .map_err(|error| BenchError::io("log file", error))?;
    let steal: Vec<StealMeter> = (0..online_cpus().max(1))
        .map(|cpu| StealMeter::start(Some(cpu)))
        .collect();
    let started = Instant::now();
    let mut command = plain_command(&launcher.program);
    command
        .args(["demo", "--scripted", "--config"])
        .arg(&settings.config)
        .args(["--prefix", &unique_tag("demo")]);
    let scene = settings.scene_of(index);
    if let Some(scene) = scene {
        command.arg("--scene").arg(scene);
    }
    let scene = scene
        .and_then(|path| path.file_stem())
        .map_or("default box".to_string(), |stem| {
            stem.to_string_lossy().into_owned()
        });
    let mut child = command
        .arg("--wall-timeout-s")
        .arg(settings.run_timeout_s.to_string())
        .stdin(Stdio::null())
        .stdout(file)
        .stderr(err)
        .spawn()
        .map_err(|error| {
            BenchError::io(
                format!("cannot start {}", launcher.program.display()),
                error,
            )
        })?;
    let watch = RtWatch::start(child.id());
    // The demo gives up at its own wall timeout; this is the backstop.
    let limit = Duration::from_secs(settings.run_timeout_s + 20);
    let exit_code = loop {
        match child.try_wait() {
            Ok(Some(status)) => break status.code(),
            Ok(None) if started.elapsed() > limit => {
                let _ = child.kill();
                let _ = child.wait();
                break None;
            }
            Ok(None) => std::thread::sleep(Duration::from_millis(50)),
            Err(error) => return Err(BenchError::io("cannot wait for bdg demo", error)),
        }
    };
    let wall_s = started.elapsed().as_secs_f64();
    let foreign_rt = watch.finish();
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    Ok(DemoRun {
        index,
        scene,
        exit_code,
        wall_s,
        verdict: parse_verdict(&text),
        sim_missed_deadlines: parse_sim_missed(&text),
        sim_worst_step_ms: parse_sim_worst_step_ms(&text),
        sim_worst_wake_ms: parse_sim_worst_wake_ms(&text),
        sim_placement: parse_sim_placement(&text),
        steal_ms: steal.iter().map(StealMeter::elapsed_ms).collect(),
        foreign_rt,
        log,
    })
}

/// Samples, ten times a second, the real-time threads of processes other than the bench and
/// the demo run it watches.
struct RtWatch {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<BTreeSet<String>>,
}

impl RtWatch {
    fn start(demo_pid: u32) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let stop = Arc::clone(&stop);
            std::thread::spawn(move || {
                let mut seen = BTreeSet::new();
                while !stop.load(Ordering::Relaxed) {
                    scan_rt_threads(demo_pid, &mut seen);
                    std::thread::sleep(Duration::from_millis(100));
                }
                seen
            })
        };
        RtWatch { stop, thread }
    }

    fn finish(self) -> Vec<String> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .join()
            .map(|seen| seen.into_iter().collect())
            .unwrap_or_default()
    }
}

/// Add to `seen` each SCHED_FIFO / SCHED_RR user thread that belongs neither to this process
/// nor to `demo_pid` and its children, as "comm (pid P) FIFO 80 on core 1".
fn scan_rt_threads(demo_pid: u32, seen: &mut BTreeSet<String>) {
    let own_pid = std::process::id();
    let Ok(procs) = std::fs::read_dir("/proc") else {
        return;
    };
    for proc_entry in procs.flatten() {
        let Some(pid) = proc_entry
            .file_name()
            .to_str()
            .and_then(|n| n.parse::<u32>().ok())
        else {
            continue;
        };
        if pid == own_pid || pid == demo_pid {
            continue;
        }
        let Ok(tasks) = std::fs::read_dir(proc_entry.path().join("task")) else {
            continue;
        };
        for task in tasks.flatten() {
            let Ok(stat) = std::fs::read_to_string(task.path().join("stat")) else {
                continue;
            };
            if let Some(thread) = parse_rt_thread(&stat) {
                // Kernel threads (children of kthreadd) and our own run's processes are not
                // foreign.
                if thread.ppid == 2 || thread.ppid == demo_pid || pid == 2 {
                    continue;
                }
                seen.insert(format!(
                    "{} (pid {pid}) {} {} on core {}",
                    thread.comm,
                    if thread.policy == 2 { "RR" } else { "FIFO" },
                    thread.priority,
                    thread.core
                ));
            }
        }
    }
}

/// What /proc/<pid>/task/<tid>/stat says of a real-time thread.
#[derive(Debug, PartialEq, Eq)]
struct RtThread {
    comm: String,
    ppid: u32,
    core: u32,
    priority: u32,
    policy: u32,
}

/// A thread's stat line, when its policy is SCHED_FIFO (1) or SCHED_RR (2).
fn parse_rt_thread(stat: &str) -> Option<RtThread> {
    let open = stat.find('(')?;
    let close = stat.rfind(')')?;
    let comm = stat.get(open + 1..close)?.to_string();
    // Fields after the command, numbered from 3 (state) as in proc(5).
    let fields: Vec<&str> = stat.get(close + 1..)?.split_whitespace().collect();
    let field = |n: usize| fields.get(n - 3).and_then(|f| f.parse::<u32>().ok());
    let policy = field(41)?;
    (policy == 1 || policy == 2).then_some(RtThread {
        comm,
        ppid: field(4)?,
        core: field(39)?,
        priority: field(40)?,
        policy,
    })
}

/// The text after `bdg demo: ` on its SUCCESS or FAILURE line.
pub fn parse_verdict(log: &str) -> String {
    log.lines()
        .filter_map(|line| line.strip_prefix("bdg demo: "))
        .find(|rest| rest.starts_with("SUCCESS") || rest.starts_with("FAILURE"))
        .map_or_else(|| "no verdict printed".to_string(), str::to_string)
}

/// `N missed deadlines` from bdg-sim's exit report.
pub fn parse_sim_missed(log: &str) -> Option<u64> {
    let line = log
        .lines()
        .find(|line| line.starts_with("bdg-sim: ") && line.contains(" missed deadlines"))?;
    let before = &line[..line.find(" missed deadlines")?];
    before.rsplit(' ').next()?.parse().ok()
}

/// The worst physics step from bdg-sim's exit report (`…, 3.21 ms worst per period`).
pub fn parse_sim_worst_step_ms(log: &str) -> Option<f64> {
    let line = log
        .lines()
        .find(|line| line.starts_with("bdg-sim: ") && line.contains(" ms worst per period"))?;
    let before = &line[..line.find(" ms worst per period")?];
    before.rsplit(' ').next()?.parse().ok()
}

/// bdg-sim's latest wake-up from its exit report (`(worst wake-up 0.21 ms late, …`).
pub fn parse_sim_worst_wake_ms(log: &str) -> Option<f64> {
    let line = log
        .lines()
        .find(|line| line.starts_with("bdg-sim: ") && line.contains("(worst wake-up "))?;
    let after = &line[line.find("(worst wake-up ")? + "(worst wake-up ".len()..];
    after.split(' ').next()?.parse().ok()
}

/// bdg-sim's scheduling from its start-up line (`…, core 0, SCHED_FIFO 70, memory locked`).
pub fn parse_sim_placement(log: &str) -> String {
    log.lines()
        .find(|line| line.starts_with("bdg-sim: scene"))
        .and_then(|line| line.rfind(", core ").map(|at| line[at + 2..].to_string()))
        .unwrap_or_else(|| "unknown".to_string())
}

/// Section 4 of the report; `heading` is its title line.
pub fn markdown(
    result: &Result<DemoLoad, String>,
    settings: &DemoLoadSettings,
    heading: &str,
) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "{heading}\n");
    if settings.runs == 0 {
        let _ = writeln!(
            md,
            "Not run (0 runs asked; a full bench runs 20): `bdg bench --quick --demo-runs 20` \
             runs only this section at length, with quick figures elsewhere.\n"
        );
        return md;
    }
    let load = match result {
        Ok(load) => load,
        Err(error) => {
            let _ = writeln!(md, "Failed: {error}\n");
            return md;
        }
    };
    let _ = writeln!(
        md,
        "`bdg demo --scripted --config {}` on the wall clock, {} times in a row, while the \
         machine runs {}. Every process of the stack is the real binary; each run has its own \
         service prefix. Logs: `raw/demo-load-NN.log`.\n",
        settings.config.display(),
        settings.runs,
        load.load
    );
    let _ = writeln!(
        md,
        "**{}/{} runs succeeded.**{}\n",
        load.successes(),
        load.runs.len(),
        if load.load_held {
            ""
        } else {
            " (A load process ended before the last run: the load did not hold throughout.)"
        }
    );
    let _ = writeln!(
        md,
        "| run | scene | exit | wall s | bdg-sim missed deadlines | bdg-sim latest wake-up ms | bdg-sim worst step ms | steal ms per core | bdg-sim scheduling | other real-time threads seen | result |"
    );
    let _ = writeln!(md, "|---:|---|---:|---:|---:|---:|---:|---|---|---|---|");
    let or_dash = |value: Option<String>| value.unwrap_or_else(|| "—".to_string());
    for run in &load.runs {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.1} | {} | {} | {} | {} | {} | {} | {} |",
            run.index,
            run.scene,
            or_dash(run.exit_code.map(|c| c.to_string())),
            run.wall_s,
            or_dash(run.sim_missed_deadlines.map(|n| n.to_string())),
            or_dash(run.sim_worst_wake_ms.map(|ms| format!("{ms:.2}"))),
            or_dash(run.sim_worst_step_ms.map(|ms| format!("{ms:.2}"))),
            run.steal_ms
                .iter()
                .map(|ms| or_dash(ms.map(|ms| ms.to_string())))
                .collect::<Vec<_>>()
                .join(" / "),
            run.sim_placement,
            if run.foreign_rt.is_empty() {
                "none".to_string()
            } else {
                run.foreign_rt.join("; ")
            },
            run.verdict.replace('|', "/"),
        );
    }
    md.push('\n');
    md
}

/// The failure line for the bench's summary, when a run failed.
pub fn failure(result: &Result<DemoLoad, String>, settings: &DemoLoadSettings) -> Option<String> {
    if settings.runs == 0 {
        return None;
    }
    match result {
        Err(error) => Some(error.clone()),
        Ok(load) if load.successes() < load.runs.len() || !load.load_held => Some(format!(
            "{}/{} runs succeeded{}",
            load.successes(),
            load.runs.len(),
            if load.load_held {
                ""
            } else {
                "; the load did not hold"
            }
        )),
        Ok(_) => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LOG: &str = "bdg demo: starting bdg-sim and bdg-rt (real time, services under 'x')\n\
        bdg-sim: scene 'box', real time, physics 1000 Hz × 4 solver substeps, period 20 ms, \
        camera 15 Hz when subscribed, services under 'x', core 0, SCHED_FIFO 70, memory locked\n\
        bdg demo: SUCCESS — object lifted 0.083 m, held 2.64 s\n\
        bdg-sim: 700 periods (14.00 s simulated) in 14.01 s; physics 2.10 ms mean, 6.54 ms worst \
        per period; 690 commands applied, 0 rejected; 0 lock-step timeouts, 0 answers without a \
        command; 3 missed deadlines (worst wake-up 41.20 ms late, period 312); 0 faults \
        injected, 0 refused\n";

    #[test]
    fn the_demo_and_simulator_lines_are_parsed() {
        assert_eq!(
            parse_verdict(LOG),
            "SUCCESS — object lifted 0.083 m, held 2.64 s"
        );
        assert_eq!(parse_sim_missed(LOG), Some(3));
        assert_eq!(parse_sim_worst_step_ms(LOG), Some(6.54));
        assert_eq!(parse_sim_worst_wake_ms(LOG), Some(41.2));
        assert_eq!(
            parse_sim_placement(LOG),
            "core 0, SCHED_FIFO 70, memory locked"
        );
        assert_eq!(parse_verdict("nothing"), "no verdict printed");
        assert_eq!(parse_sim_missed("nothing"), None);
    }

    #[test]
    fn real_time_threads_are_read_from_their_stat_line() {
        // A stat line of a SCHED_FIFO 80 thread on core 1 whose command has a space and a ')'.
        let mut fields = vec!["0"; 50];
        fields[0] = "S"; // 3: state
        fields[1] = "4242"; // 4: ppid
        fields[36] = "1"; // 39: processor
        fields[37] = "80"; // 40: rt_priority
        fields[38] = "1"; // 41: policy
        let stat = format!("777 (bdg rt) x) {}", fields.join(" "));
        assert_eq!(
            parse_rt_thread(&stat),
            Some(RtThread {
                comm: "bdg rt) x".to_string(),
                ppid: 4242,
                core: 1,
                priority: 80,
                policy: 1,
            })
        );
        fields[38] = "0"; // SCHED_OTHER
        let stat = format!("777 (bash) {}", fields.join(" "));
        assert_eq!(parse_rt_thread(&stat), None);
    }

    #[test]
    fn a_run_succeeds_only_with_exit_zero_and_a_success_line() {
        let mut run = DemoRun {
            index: 1,
            scene: "default box".to_string(),
            exit_code: Some(0),
            wall_s: 12.0,
            verdict: "SUCCESS — lifted".to_string(),
            sim_missed_deadlines: Some(0),
            sim_worst_step_ms: None,
            sim_worst_wake_ms: None,
            sim_placement: String::new(),
            steal_ms: Vec::new(),
            foreign_rt: Vec::new(),
            log: PathBuf::new(),
        };
        assert!(run.succeeded());
        run.exit_code = Some(1);
        assert!(!run.succeeded());
        run.exit_code = Some(0);
        run.verdict = "FAILURE — executor Fault".to_string();
        assert!(!run.succeeded());
        let settings = DemoLoadSettings {
            runs: 2,
            config: PathBuf::new(),
            work_dir: PathBuf::new(),
            run_timeout_s: 60,
            scenes: Vec::new(),
        };
        let mut ok = run.clone();
        ok.verdict = "SUCCESS".to_string();
        let result = Ok(DemoLoad {
            runs: vec![ok, run],
            load: String::new(),
            load_held: true,
        });
        assert_eq!(
            failure(&result, &settings).as_deref(),
            Some("1/2 runs succeeded")
        );
    }
}
