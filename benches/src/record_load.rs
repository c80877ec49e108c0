//! Does recording disturb the real-time loop? The real `bdg-rt` on the wall clock at the
//! stack's 20 ms period with the real `bdg-sim` (camera on, 15 Hz), its wake-up lateness read
//! from every `ExecutorStatus`, without and with `bdg-record` recording the whole stack — frames,
//! compression and disk writes included — on the other core, rounds alternating, in one run.
//!
//! Both conditions have the same bench-side activity: the status collector and a subscriber
//! that drains the camera (so the simulator renders in both; it renders only when someone
//! subscribes). Only `bdg-record` differs.

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use std::fmt::Write as _;

use shm_schema::ports::{open_node, Subscriber};
use shm_schema::{RgbdFrame, ServiceNames};

use crate::lateness::{
    log_file, read_log, rt_placement, run_limit, wait_child, write_rt_config, Collector,
    LatenessSettings,
};
use crate::peer::unique_tag;
use crate::report::cells;
use crate::samples::{ratio, Summary};
use crate::sched::plain_command;
use crate::BenchError;

/// The stack's period, µs: the recorder is measured where it runs.
pub const STACK_PERIOD_US: u64 = 20_000;

/// What to run.
#[derive(Debug, Clone)]
pub struct RecordLoadSettings {
    /// Cycles per condition (split over the rounds).
    pub cycles: u64,
    /// Rounds; each runs both conditions, the order alternating.
    pub rounds: usize,
    /// Cores, priority, work folder and the bdg-rt binary (its period is not used: 20 ms).
    pub rt: LatenessSettings,
    /// The simulator binary.
    pub bdg_sim: Option<PathBuf>,
    /// The recorder binary.
    pub bdg_record: Option<PathBuf>,
}

/// One condition, all its rounds.
#[derive(Debug, Clone, Default)]
pub struct RecordLoadRun {
    /// With bdg-record running.
    pub recording: bool,
    /// Lateness of each cycle's wake-up, ns.
    pub samples_ns: Vec<u64>,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles whose status the bench did not get.
    pub lost: u64,
    /// Periods bdg-rt skipped (its own count).
    pub deadline_misses: u64,
    /// The recordings' sizes, bytes.
    pub file_bytes: u64,
    /// Messages the recorder wrote.
    pub messages: u64,
    /// Messages the recorder lost or dropped (its own count).
    pub recorder_lost: u64,
    /// bdg-rt's scheduling.
    pub placement: String,
}

/// Both conditions.
#[derive(Debug, Clone)]
pub struct RecordLoad {
    /// Without, then with the recorder.
    pub runs: [RecordLoadRun; 2],
}

/// A thread draining the camera frames of `names`, so the simulator renders them.
struct FrameDrain {
    stop: Arc<AtomicBool>,
    thread: std::thread::JoinHandle<u64>,
}

impl FrameDrain {
    fn start(names: &ServiceNames) -> Result<Self, BenchError> {
        let (ready_tx, ready_rx) = mpsc::channel();
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (stop, names) = (Arc::clone(&stop), names.clone());
            std::thread::spawn(move || {
                let opened = open_node(&format!("{}-frames", names.prefix())).and_then(|node| {
                    Ok((Subscriber::<RgbdFrame>::for_topic(&node, &names)?, node))
                });
                let (frames, _node) = match opened {
                    Ok(ports) => {
                        let _ = ready_tx.send(Ok(()));
                        ports
                    }
                    Err(error) => {
                        let _ = ready_tx.send(Err(BenchError::Peer(error.to_string())));
                        return 0;
                    }
                };
                let mut count = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    count += frames.for_each_new(|_| ()).unwrap_or(0) as u64;
                    std::thread::sleep(Duration::from_millis(5));
                }
                count
            })
        };
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(FrameDrain { stop, thread }),
            Ok(Err(error)) => Err(error),
            Err(_) => Err(BenchError::Peer("the frame drain died".to_string())),
        }
    }

    fn finish(self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().unwrap_or(0)
    }
}

fn binary(path: &Option<PathBuf>, name: &str) -> Result<PathBuf, BenchError> {
    path.clone().ok_or_else(|| {
        BenchError::Peer(format!(
            "{name} is not next to bdg (build it: cargo build --release --workspace)"
        ))
    })
}

/// SIGTERM `child` and wait up to `limit`; true when it exited successfully.
fn stop_child(child: &mut Child, limit: Duration) -> bool {
    // SAFETY: kill(2) on our own child, not yet reaped.
    unsafe {
        libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
    }
    wait_child(child, limit)
}

/// A number before `unit` in the recorder's `wrote` line ("..., 4567 messages, ...").
fn recorder_figure(line: &str, unit: &str) -> Option<f64> {
    let end = line.find(unit)?;
    line[..end].rsplit([' ', ':']).next()?.trim().parse().ok()
}

/// Run both conditions, rounds alternating.
pub fn measure(settings: &RecordLoadSettings) -> Result<RecordLoad, BenchError> {
    let rounds = settings.rounds.max(1);
    let per_round = (settings.cycles / rounds as u64).max(1);
    let mut runs = [
        RecordLoadRun::default(),
        RecordLoadRun {
            recording: true,
            ..RecordLoadRun::default()
        },
    ];
    for round in 0..rounds {
        let order = if round % 2 == 0 {
            [false, true]
        } else {
            [true, false]
        };
        for recording in order {
            eprintln!(
                "bench: lateness while recording: {} bdg-record, round {}/{rounds}, {per_round} \
                 cycles of 20 ms",
                if recording { "with" } else { "without" },
                round + 1
            );
            let part = run_once(settings, per_round, recording, round)?;
            let run = &mut runs[usize::from(recording)];
            run.samples_ns.extend(part.samples_ns);
            run.cycles += part.cycles;
            run.lost += part.lost;
            run.deadline_misses += part.deadline_misses;
            run.file_bytes += part.file_bytes;
            run.messages += part.messages;
            run.recorder_lost += part.recorder_lost;
            run.placement = part.placement;
        }
    }
    Ok(RecordLoad { runs })
}

fn run_once(
    settings: &RecordLoadSettings,
    cycles: u64,
    recording: bool,
    round: usize,
) -> Result<RecordLoadRun, BenchError> {
    let rt_binary = binary(&settings.rt.bdg_rt, "bdg-rt")?;
    let sim_binary = binary(&settings.bdg_sim, "bdg-sim")?;
    let record_binary = binary(&settings.bdg_record, "bdg-record")?;
    let prefix = unique_tag("rec");
    let names = ServiceNames::new(&prefix)
        .map_err(|error| BenchError::Peer(format!("bad service prefix {prefix}: {error:?}")))?;
    let dir = &settings.rt.work_dir;
    let config = write_rt_config(
        dir,
        "bdg-rt-recording.toml",
        &settings.rt,
        Some(STACK_PERIOD_US),
    )?;
    let collector = Collector::start(&names)?;
    let frames = FrameDrain::start(&names)?;
    let tag = if recording { "with" } else { "without" };
    let other_core = settings.rt.other_core.map(|c| c.to_string());

    let file = dir.join(format!("{prefix}.mcap"));
    let mut recorder = None;
    if recording {
        let mut command = plain_command(&record_binary);
        command.args(["--prefix", &prefix]).arg("--out").arg(&file);
        if let Some(core) = &other_core {
            command.args(["--core", core]);
        }
        let mut child = command
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|error| BenchError::io("cannot start bdg-record", error))?;
        let stdout = child.stdout.take();
        let mut lines = stdout.map(|out| BufReader::new(out).lines());
        let ready = lines
            .as_mut()
            .and_then(|lines| lines.next())
            .and_then(Result::ok)
            .unwrap_or_default();
        if !ready.starts_with("bdg-record: ready") {
            let _ = child.kill();
            let _ = child.wait();
            return Err(BenchError::Peer(format!(
                "bdg-record did not start: {ready}"
            )));
        }
        recorder = Some((child, lines));
    }

    let (err_path, err_file) =
        log_file(dir, &format!("{prefix}-bdg-rt-{tag}-recorder.stderr.log"))?;
    let mut rt = plain_command(&rt_binary)
        .arg("--config")
        .arg(&config)
        .args(["--prefix", &prefix, "--max-cycles", &cycles.to_string()])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(err_file)
        .spawn()
        .map_err(|error| BenchError::io("cannot start bdg-rt", error))?;
    let mut sim_command = plain_command(&sim_binary);
    sim_command.args(["--prefix", &prefix]);
    if let Some(core) = &other_core {
        sim_command.args(["--core", core]);
    }
    let mut sim = sim_command
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|error| BenchError::io("cannot start bdg-sim", error))?;

    let started = Instant::now();
    let rt_ok = wait_child(&mut rt, run_limit(cycles, STACK_PERIOD_US));
    let sim_ok = stop_child(&mut sim, Duration::from_secs(10));
    let mut file_bytes = 0;
    let mut messages = 0;
    let mut recorder_lost = 0;
    if let Some((mut child, lines)) = recorder {
        let finished = stop_child(&mut child, Duration::from_secs(120));
        let wrote = lines
            .into_iter()
            .flatten()
            .map_while(Result::ok)
            .find(|line| line.starts_with("bdg-record: wrote"))
            .unwrap_or_default();
        if !finished || wrote.is_empty() {
            return Err(BenchError::Peer(format!(
                "bdg-record did not finish its file (round {round}): {wrote}"
            )));
        }
        messages = recorder_figure(&wrote, " messages").unwrap_or(0.0) as u64;
        recorder_lost = recorder_figure(&wrote, " lost").unwrap_or(0.0) as u64;
        file_bytes = std::fs::metadata(&file).map(|m| m.len()).unwrap_or(0);
        let _ = std::fs::remove_file(&file);
    }
    let frames_drained = frames.finish();
    let statuses = collector.finish()?;
    let stderr = read_log(&err_path);
    if !rt_ok || !sim_ok {
        return Err(BenchError::Peer(format!(
            "bdg-rt or bdg-sim failed after {:.1} s (round {round}, {tag} the recorder):\n{stderr}",
            started.elapsed().as_secs_f64()
        )));
    }
    if frames_drained == 0 {
        return Err(BenchError::Peer(
            "the simulator rendered no camera frame: the recorder would have had no frames to write"
                .to_string(),
        ));
    }
    let mut seen = std::collections::BTreeSet::new();
    let mut samples_ns = Vec::with_capacity(statuses.len());
    for status in &statuses {
        if seen.insert(status.seq) {
            samples_ns.push(status.lateness_ns.max(0) as u64);
        }
    }
    Ok(RecordLoadRun {
        recording,
        cycles,
        lost: cycles.saturating_sub(seen.len() as u64),
        deadline_misses: statuses
            .iter()
            .map(|s| s.deadline_misses)
            .max()
            .unwrap_or(0),
        samples_ns,
        file_bytes,
        messages,
        recorder_lost,
        placement: rt_placement(&stderr),
    })
}

/// The report's section: the table, the ratio row, or why it failed.
pub fn markdown(
    result: &Result<RecordLoad, String>,
    heading: &str,
    rt_core: &str,
    other_core: &str,
    cycles: u64,
) -> String {
    let mut md = String::new();
    let _ = writeln!(md, "{heading}\n");
    let _ = writeln!(
        md,
        "The real `bdg-rt` on the wall clock at the stack's **20 ms** period (core {rt_core}, \
         same scheduling as above) with the real `bdg-sim` (camera on, 15 Hz; core \
         {other_core}), its wake-up lateness read from every `ExecutorStatus`, **without and \
         with `bdg-record`** recording every service of the stack (JSON + Foxglove protobuf, \
         zstd, a chunk closed every 0.5 s, written to `raw/` and deleted after) on core \
         {other_core}; {cycles} cycles per condition over 2 rounds in alternating order. A \
         subscriber of the bench drains the camera in both conditions (the simulator renders \
         only while someone subscribes), so only the recorder differs.\n"
    );
    let load = match result {
        Ok(load) => load,
        Err(error) => {
            let _ = writeln!(md, "Failed: {}\n", error.replace('\n', " "));
            return md;
        }
    };
    let _ = writeln!(
        md,
        "| recorder | n | p50 | p99 | p99.9 | max | cycles | not read | deadline misses | recorded |"
    );
    let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|");
    for run in &load.runs {
        let recorded = if run.recording {
            format!(
                "{:.1} MB, {} messages, {} lost",
                run.file_bytes as f64 / 1e6,
                run.messages,
                run.recorder_lost
            )
        } else {
            "—".to_string()
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {recorded} |",
            if run.recording {
                "with bdg-record"
            } else {
                "without bdg-record"
            },
            cells(Summary::of(&run.samples_ns)),
            run.cycles,
            run.lost,
            run.deadline_misses,
        );
    }
    let [without, with] = [&load.runs[0], &load.runs[1]].map(|r| Summary::of(&r.samples_ns));
    let _ = writeln!(
        md,
        "\nRatio with / without the recorder (1 = the recorder costs the loop nothing):\n"
    );
    let _ = writeln!(md, "| p50 | p99 | p99.9 | max |");
    let _ = writeln!(md, "|---:|---:|---:|---:|");
    let pick = |s: Option<Summary>, f: fn(&Summary) -> u64| s.as_ref().map(f);
    let _ = writeln!(
        md,
        "| {} | {} | {} | {} |\n",
        ratio(pick(with, |s| s.p50_ns), pick(without, |s| s.p50_ns)),
        ratio(pick(with, |s| s.p99_ns), pick(without, |s| s.p99_ns)),
        ratio(pick(with, |s| s.p999_ns), pick(without, |s| s.p999_ns)),
        ratio(pick(with, |s| s.max_ns), pick(without, |s| s.max_ns)),
    );
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_recorders_figures_come_from_its_last_line() {
        let line = "bdg-record: wrote /tmp/x.mcap: 4567 messages, 12.3 MB, 2 lost or dropped";
        assert_eq!(recorder_figure(line, " messages"), Some(4567.0));
        assert_eq!(recorder_figure(line, " MB"), Some(12.3));
        assert_eq!(recorder_figure(line, " lost"), Some(2.0));
        assert_eq!(recorder_figure(line, " frames"), None);
    }
}
