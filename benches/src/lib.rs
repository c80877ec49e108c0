//! Latency, jitter and cycle-cost harnesses of the stack, and the `bdg bench` report.
//!
//! [`run`] takes every measurement in one invocation, so each comparison in the report is
//! between numbers taken minutes apart on the same machine, then writes `report.md`,
//! `latency.png` and `lateness.png` into the output folder:
//!
//! 1. [`ipc`]: one-way latency between two pinned processes, iceoryx2 versus a Unix socket,
//!    JointState and RgbdFrame, busy-poll and event wake-up;
//! 2. [`lateness`]: wake-up lateness of the real `bdg-rt` loop beside `cyclictest`, idle and
//!    with a hog on the other core; [`record_load`]: the same at the stack's 20 ms with the
//!    real simulator, without and with `bdg-record` recording it;
//! 3. [`cycle_cost`] and [`e2e`]: the executor's compute time per state, and state → command
//!    through the real `bdg-rt` in lock-step;
//! 4. [`demo_load`]: the real-time `bdg demo --scripted`, N runs on a machine loaded with busy
//!    loops on every core and an fsync writer (success count, not latency);
//! 5. [`grasp_latency`]: camera frame → first arm command through the real learned pipeline,
//!    both shapes, with the stage each process adds.
//!
//! The other process of a measurement is the bench binary itself, re-executed with a hidden
//! subcommand that calls [`peer::peer_main`].

pub mod cycle_cost;
pub mod demo_load;
pub mod e2e;
pub mod environment;
mod error;
pub mod grasp_latency;
pub mod ipc;
pub mod lateness;
pub mod peer;
pub mod plot;
pub mod record_load;
pub mod report;
pub mod rig;
pub mod samples;
pub mod sched;

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

pub use error::BenchError;
pub use peer::{peer_main, PeerLauncher};

use crate::environment::Environment;
use crate::grasp_latency::{GraspLatencySettings, StackStarter};
use crate::ipc::{IpcSettings, Variant};
use crate::lateness::LatenessSettings;
use crate::sched::Placement;

/// What to measure, how much, where.
#[derive(Debug, Clone)]
pub struct BenchConfig {
    /// Few samples: a behaviour check that finishes in seconds, not a measurement.
    pub quick: bool,
    /// Folder for report.md, the PNGs and the raw logs.
    pub out_dir: PathBuf,
    /// Wall-clock loop period of the lateness runs, µs (the stack's is 20000).
    pub period_us: u64,
    /// Lateness cycles per tool and load condition.
    pub lateness_cycles: u64,
    /// Alternating lateness rounds.
    pub lateness_rounds: usize,
    /// Measured messages per IPC variant.
    pub ipc_samples: usize,
    /// Unmeasured first messages per IPC variant.
    pub ipc_warmup: usize,
    /// Send period of JointState-sized messages, µs.
    pub small_interval_us: u64,
    /// Send period of RgbdFrame-sized messages, µs.
    pub frame_interval_us: u64,
    /// Measured lock-step steps through bdg-rt.
    pub e2e_steps: usize,
    /// Robot step period of the lock-step run, µs.
    pub e2e_interval_us: u64,
    /// In-process grasp episodes for the per-state cycle cost.
    pub cycle_cost_episodes: usize,
    /// Core of every measured loop / receiver.
    pub rt_core: Option<usize>,
    /// Core of peers, the hog and the bench's own bookkeeping.
    pub other_core: Option<usize>,
    /// SCHED_FIFO priority of the real-time sides (when permitted).
    pub fifo_priority: i32,
    /// The bdg-rt binary (None: skip what needs it).
    pub bdg_rt: Option<PathBuf>,
    /// The cyclictest binary (None: skip its column).
    pub cyclictest: Option<PathBuf>,
    /// How to start a peer process.
    pub launcher: PeerLauncher,
    /// The command line, for the report.
    pub command_line: String,
    /// Runs of the real-time demo under load (0: skipped).
    pub demo_runs: usize,
    /// The stack configuration those runs use.
    pub demo_config: PathBuf,
    /// Cycles per condition of the lateness-while-recording rows (20 ms each).
    pub record_cycles: u64,
    /// The bdg-sim binary (None: the recording rows fail, saying so).
    pub bdg_sim: Option<PathBuf>,
    /// The bdg-record binary (None: the recording rows fail, saying so).
    pub bdg_record: Option<PathBuf>,
    /// Scenes those runs go through in turn (empty: the default box).
    pub demo_scenes: Vec<PathBuf>,
    /// Measured frame → first arm command requests per pipeline shape (0: skipped).
    pub grasp_runs: usize,
    /// How to start the learned stack for them (None: the section fails, saying so).
    pub grasp_stacks: Option<Arc<dyn StackStarter>>,
}

impl BenchConfig {
    /// Defaults for a full (≥ 10⁴ samples per figure) or quick run; the real-time core is the
    /// last one this process may use, peers go on the first.
    pub fn new(quick: bool, out_dir: PathBuf, launcher: PeerLauncher) -> Self {
        let cores: Vec<usize> = core_affinity::get_core_ids()
            .map(|ids| ids.into_iter().map(|id| id.id).collect())
            .unwrap_or_default();
        BenchConfig {
            quick,
            out_dir,
            period_us: 1000,
            lateness_cycles: if quick { 300 } else { 10_000 },
            lateness_rounds: if quick { 1 } else { 4 },
            ipc_samples: if quick { 200 } else { 10_000 },
            ipc_warmup: if quick { 20 } else { 100 },
            small_interval_us: 500,
            frame_interval_us: 2000,
            e2e_steps: if quick { 300 } else { 10_000 },
            e2e_interval_us: 1000,
            cycle_cost_episodes: if quick { 2 } else { 500 },
            rt_core: cores.last().copied(),
            other_core: cores.first().copied(),
            fifo_priority: 80,
            bdg_rt: None,
            cyclictest: lateness::find_program("cyclictest"),
            launcher,
            command_line: String::new(),
            demo_runs: if quick { 0 } else { 20 },
            demo_config: PathBuf::from("config/bdg.toml"),
            record_cycles: if quick { 150 } else { 1500 },
            bdg_sim: None,
            bdg_record: None,
            demo_scenes: Vec::new(),
            grasp_runs: if quick { 2 } else { 20 },
            grasp_stacks: None,
        }
    }
}

impl BenchConfig {
    /// Section 4's settings; its logs go to `raw`.
    pub fn demo_settings(&self, raw: &std::path::Path) -> demo_load::DemoLoadSettings {
        demo_load::DemoLoadSettings {
            runs: self.demo_runs,
            config: self.demo_config.clone(),
            work_dir: raw.to_path_buf(),
            run_timeout_s: 60,
            scenes: self.demo_scenes.clone(),
        }
    }

    /// Section 5's settings; its logs and CSV go to `raw`.
    pub fn grasp_settings(&self, raw: &std::path::Path) -> GraspLatencySettings {
        GraspLatencySettings {
            requests: self.grasp_runs,
            work_dir: raw.to_path_buf(),
            startup_timeout: Duration::from_secs(60),
            set_timeout: Duration::from_secs(20),
            executor_timeout: Duration::from_secs(5),
        }
    }
}

/// What [`run`] wrote.
#[derive(Debug, Clone)]
pub struct Outputs {
    /// report.md.
    pub report: PathBuf,
    /// The PNGs.
    pub figures: Vec<PathBuf>,
    /// Measurements that failed (their sections in the report say why).
    pub failures: Vec<String>,
    /// Section 5's table, for the terminal (None: not run).
    pub grasp_table: Option<String>,
}

/// Take every measurement and write the report.
pub fn run(config: &BenchConfig) -> Result<Outputs, BenchError> {
    let out = &config.out_dir;
    let raw = out.join("raw");
    // Logs of an earlier run in the same folder would be mistaken for this one's.
    let _ = std::fs::remove_dir_all(&raw);
    std::fs::create_dir_all(&raw)
        .map_err(|error| BenchError::io(format!("cannot create {}", raw.display()), error))?;
    // The bench's own threads stay off the measured core unless they place themselves there.
    Placement {
        core: config.other_core,
        fifo_priority: None,
    }
    .apply_to_this_thread();
    let memory_locked = sched::lock_memory();
    let environment = Environment::probe(memory_locked);
    let fifo = environment.fifo_permitted.then_some(config.fifo_priority);
    let steal = environment::StealMeter::start(None);

    let ipc_settings = IpcSettings {
        samples: config.ipc_samples,
        warmup: config.ipc_warmup,
        small_interval_us: config.small_interval_us,
        frame_interval_us: config.frame_interval_us,
        rx_core: config.rt_core,
        tx_core: config.other_core,
        fifo_priority: fifo,
    };
    let mut ipc_results = Vec::new();
    for variant in Variant::all() {
        eprintln!(
            "bench: IPC {} {} {}",
            variant.transport.name(),
            variant.payload.name(),
            variant.wake.name()
        );
        let result = ipc::measure(variant, &ipc_settings, &config.launcher);
        ipc_results.push((variant, result.map_err(|error| error.to_string())));
    }

    let lateness_settings = LatenessSettings {
        cycles: config.lateness_cycles,
        period_us: config.period_us,
        core: config.rt_core,
        other_core: config.other_core,
        fifo_priority: fifo,
        rounds: config.lateness_rounds,
        bdg_rt: config.bdg_rt.clone(),
        cyclictest: config.cyclictest.clone(),
        work_dir: raw.clone(),
    };
    let lateness =
        lateness::measure(&lateness_settings, &config.launcher).map_err(|e| e.to_string());

    let record_load = record_load::measure(&record_load::RecordLoadSettings {
        cycles: config.record_cycles,
        rounds: 2,
        rt: lateness_settings.clone(),
        bdg_sim: config.bdg_sim.clone(),
        bdg_record: config.bdg_record.clone(),
    })
    .map_err(|e| e.to_string());

    eprintln!("bench: cycle cost, {} episodes", config.cycle_cost_episodes);
    let cycle_cost = cycle_cost::measure(config.cycle_cost_episodes, config.rt_core, fifo)
        .map_err(|e| e.to_string());

    let e2e = config.bdg_rt.clone().map(|binary| {
        eprintln!(
            "bench: end-to-end through bdg-rt --lock-step, {} steps",
            config.e2e_steps
        );
        e2e::measure(
            &e2e::E2eSettings {
                steps: config.e2e_steps,
                warmup: 20,
                interval_us: config.e2e_interval_us,
                rt: lateness_settings.clone(),
                robot_core: config.other_core,
            },
            binary,
        )
        .map_err(|e| e.to_string())
    });

    let demo_settings = config.demo_settings(&raw);
    let demo_load = if demo_settings.runs > 0 {
        demo_load::measure(&demo_settings, &config.launcher).map_err(|e| e.to_string())
    } else {
        Err("not run".to_string())
    };

    let grasp_settings = config.grasp_settings(&raw);
    let grasp_latency = match (&config.grasp_stacks, grasp_settings.requests) {
        (_, 0) => Err("not run".to_string()),
        (None, _) => Err("no way to start the learned stack was given".to_string()),
        (Some(stacks), _) => {
            grasp_latency::measure(&grasp_settings, stacks.as_ref()).map_err(|e| e.to_string())
        }
    };

    let input = report::Input {
        config,
        environment: &environment,
        ipc: &ipc_results,
        lateness: &lateness,
        record_load: &record_load,
        cycle_cost: &cycle_cost,
        e2e: e2e.as_ref(),
        demo_load: &demo_load,
        demo_settings: &demo_settings,
        grasp_latency: &grasp_latency,
        grasp_settings: &grasp_settings,
        steal_ms: steal.elapsed_ms(),
    };
    let figures = report::draw_figures(&input)?;
    let text = report::render(&input);
    let report_path = out.join("report.md");
    std::fs::write(&report_path, text).map_err(|error| {
        BenchError::io(format!("cannot write {}", report_path.display()), error)
    })?;
    Ok(Outputs {
        report: report_path,
        figures,
        failures: input.failures(),
        grasp_table: grasp_latency.as_ref().ok().map(grasp_latency::table),
    })
}
