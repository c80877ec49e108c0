//! The Markdown report and its two figures.

use std::fmt::Write;
use std::path::PathBuf;

use crate::cycle_cost::CycleCost;
use crate::demo_load::{self, DemoLoad, DemoLoadSettings};
use crate::e2e::E2e;
use crate::environment::Environment;
use crate::grasp_latency::{self, GraspLatency, GraspLatencySettings};
use crate::ipc::{IpcResult, Payload, Transport, Variant, WakeMode};
use crate::lateness::{Lateness, LatenessRun, Tool};
use crate::plot::{self, Panel, Series, BLUE_, GREEN_, ORANGE};
use crate::record_load::RecordLoad;
use crate::samples::{ratio, us, Summary};
use crate::{BenchConfig, BenchError};

/// Everything measured, each part either its result or why it failed.
pub struct Input<'a> {
    /// The configuration.
    pub config: &'a BenchConfig,
    /// The machine.
    pub environment: &'a Environment,
    /// Section 1.
    pub ipc: &'a [(Variant, Result<IpcResult, String>)],
    /// Section 2.
    pub lateness: &'a Result<Lateness, String>,
    /// Section 2b.
    pub record_load: &'a Result<RecordLoad, String>,
    /// Section 3, in-process.
    pub cycle_cost: &'a Result<CycleCost, String>,
    /// Section 3, through bdg-rt (None: bdg-rt not built).
    pub e2e: Option<&'a Result<E2e, String>>,
    /// Section 4.
    pub demo_load: &'a Result<DemoLoad, String>,
    /// Section 4's settings.
    pub demo_settings: &'a DemoLoadSettings,
    /// Section 5.
    pub grasp_latency: &'a Result<GraspLatency, String>,
    /// Section 5's settings.
    pub grasp_settings: &'a GraspLatencySettings,
    /// Hypervisor steal time during the whole run, ms.
    pub steal_ms: Option<u64>,
}

/// Section headings, in order (the quick test checks each is present).
pub const SECTIONS: [&str; 9] = [
    "## Environment",
    "## 1. IPC one-way latency",
    "## 2. Executor loop lateness",
    "### 2b. Executor lateness while recording",
    "## 3. Cycle cost",
    "### 3b. End-to-end: JointState in, JointCommand out",
    "## 4. Real-time demo under load",
    "## 5. Frame → first arm command (learned pipeline)",
    "## Reproduce",
];

impl Input<'_> {
    /// One line per failed measurement.
    pub fn failures(&self) -> Vec<String> {
        let mut failures = Vec::new();
        for (variant, result) in self.ipc {
            if let Err(error) = result {
                failures.push(format!("IPC {}: {error}", label(variant)));
            }
        }
        if let Err(error) = self.lateness {
            failures.push(format!("lateness: {error}"));
        }
        if let Err(error) = self.record_load {
            failures.push(format!("lateness while recording: {error}"));
        }
        if let Err(error) = self.cycle_cost {
            failures.push(format!("cycle cost: {error}"));
        }
        if let Some(Err(error)) = self.e2e {
            failures.push(format!("end-to-end: {error}"));
        }
        if let Some(failure) = demo_load::failure(self.demo_load, self.demo_settings) {
            failures.push(format!("demo under load: {failure}"));
        }
        if let Some(failure) = grasp_latency::failure(self.grasp_latency, self.grasp_settings) {
            failures.push(format!("frame → first arm command: {failure}"));
        }
        failures
    }

    fn ipc_result(
        &self,
        transport: Transport,
        payload: Payload,
        wake: WakeMode,
    ) -> Option<&IpcResult> {
        self.ipc.iter().find_map(|(v, r)| {
            (v.transport == transport && v.payload == payload && v.wake == wake)
                .then_some(r.as_ref().ok())
                .flatten()
        })
    }
}

fn label(variant: &Variant) -> String {
    format!(
        "{} {} {}",
        variant.transport.name(),
        variant.payload.name(),
        variant.wake.name()
    )
}

/// Write latency.png and lateness.png; returns their paths.
pub fn draw_figures(input: &Input) -> Result<Vec<PathBuf>, BenchError> {
    let out = &input.config.out_dir;
    let mut panels = Vec::new();
    for payload in [Payload::JointState, Payload::RgbdFrame] {
        for wake in [WakeMode::BusyPoll, WakeMode::Event] {
            let mut series = Vec::new();
            for (transport, color) in [(Transport::Iceoryx2, BLUE_), (Transport::Uds, ORANGE)] {
                if let Some(result) = input.ipc_result(transport, payload, wake) {
                    series.push(Series {
                        label: transport.name().to_string(),
                        color,
                        values_ns: &result.samples_ns,
                    });
                }
            }
            panels.push(Panel {
                title: format!(
                    "{} ({} B), {}",
                    payload.name(),
                    payload.bytes(),
                    wake.name()
                ),
                series,
            });
        }
    }
    let latency = out.join("latency.png");
    plot::histograms(
        &latency,
        "IPC one-way latency, iceoryx2 vs Unix socket",
        "one-way latency (log scale)",
        &panels,
    )?;

    let mut panels = Vec::new();
    if let Ok(lateness) = input.lateness {
        for loaded in [false, true] {
            let mut series = Vec::new();
            for (tool, color) in [(Tool::BdgRt, BLUE_), (Tool::Cyclictest, GREEN_)] {
                if let Some(run) = lateness
                    .runs
                    .iter()
                    .find(|r| r.tool == tool && r.loaded == loaded)
                {
                    series.push(Series {
                        label: tool.name().to_string(),
                        color,
                        values_ns: &run.samples_ns,
                    });
                }
            }
            panels.push(Panel {
                title: format!(
                    "{} µs period, {}",
                    input.config.period_us,
                    if loaded {
                        "hog on the other core"
                    } else {
                        "idle"
                    }
                )
                .replace('µ', "u"),
                series,
            });
        }
    }
    let lateness_png = out.join("lateness.png");
    plot::histograms(
        &lateness_png,
        "Wake-up lateness past the deadline, bdg-rt vs cyclictest",
        "lateness (log scale)",
        &panels,
    )?;
    Ok(vec![latency, lateness_png])
}

/// `| n | p50 | p99 | p99.9 | max |` cells (µs), or dashes.
pub(crate) fn cells(summary: Option<Summary>) -> String {
    match summary {
        Some(s) => format!(
            "{} | {} | {} | {} | {}",
            s.count,
            us(s.p50_ns),
            us(s.p99_ns),
            us(s.p999_ns),
            us(s.max_ns)
        ),
        None => "0 | — | — | — | —".to_string(),
    }
}

/// The whole report.
pub fn render(input: &Input) -> String {
    let config = input.config;
    let mut md = String::new();
    let _ = writeln!(md, "# Latency and jitter report\n");
    let _ = writeln!(
        md,
        "`{}` — {} run. Every figure is p50 / p99 / p99.9 / max of exact order statistics \
         (nearest rank) over the samples counted beside it, in µs; every comparison was \
         measured in this one invocation.{}\n",
        config.command_line,
        if config.quick { "**quick**" } else { "full" },
        if config.quick {
            " Quick mode takes few samples: the tails are not meaningful."
        } else {
            ""
        }
    );
    let failures = input.failures();
    if !failures.is_empty() {
        let _ = writeln!(md, "**Failed measurements:**\n");
        for failure in &failures {
            let _ = writeln!(md, "- {}", failure.replace('\n', " "));
        }
        md.push('\n');
    }

    let _ = writeln!(md, "{}\n", SECTIONS[0]);
    md.push_str(&input.environment.markdown(input.steal_ms));
    let _ = writeln!(
        md,
        "- cores: measured thread / loop on core {}, peers, load and bookkeeping on core {}\n",
        core(config.rt_core),
        core(config.other_core)
    );

    render_ipc(input, &mut md);
    render_lateness(input, &mut md);
    render_record_load(input, &mut md);
    render_cycle_cost(input, &mut md);
    md.push_str(&demo_load::markdown(
        input.demo_load,
        input.demo_settings,
        SECTIONS[6],
    ));
    md.push_str(&grasp_latency::markdown(
        input.grasp_latency,
        input.grasp_settings,
        SECTIONS[7],
    ));
    render_reproduce(input, &mut md);
    md
}

fn steal(ms: Option<u64>) -> String {
    ms.map_or("?".to_string(), |ms| ms.to_string())
}

fn core(core: Option<usize>) -> String {
    core.map_or("(unpinned)".to_string(), |c| c.to_string())
}

fn render_ipc(input: &Input, md: &mut String) {
    let config = input.config;
    let _ = writeln!(md, "{}\n", SECTIONS[1]);
    let _ = writeln!(
        md,
        "The sender (a second process, `bdg bench-peer`) rebuilds the message (zeroes it: \
         `publish_in_place` for iceoryx2, `fill(0)` of the buffer for the socket), writes \
         `header.stamp_ns = monotonic_now_ns()` last and sends it; the receiver (a thread of \
         the bench) subtracts the stamp from its CLOCK_MONOTONIC when the message is in hand. \
         iceoryx2: the receiver reads the header in shared memory (zero copy). Unix socket \
         (SOCK_STREAM): the same bytes, `write_all` / `read_exact` of the whole message into \
         the receiver's buffer. The receiver busy-polls at SCHED_OTHER (a spinning SCHED_FIFO \
         thread would be RT-throttled) or sleeps in the kernel at SCHED_FIFO when permitted; \
         the sender sleeps on an absolute timer between messages and runs SCHED_FIFO (when permitted) \
         in every row, so only the receiver's wake-up differs between rows. \
         JointState every {} µs, RgbdFrame every {} µs; the first {} messages of each row are \
         not counted.\n",
        config.small_interval_us, config.frame_interval_us, config.ipc_warmup
    );
    let _ = writeln!(
        md,
        "| payload | wake-up | transport | n | p50 | p99 | p99.9 | max | lost | steal ms | receiver | sender |"
    );
    let _ = writeln!(
        md,
        "|---|---|---|---:|---:|---:|---:|---:|---:|---:|---|---|"
    );
    for (variant, result) in input.ipc {
        let wake = variant.wake.describe(variant.transport);
        match result {
            Ok(r) => {
                let _ = writeln!(
                    md,
                    "| {} ({} B) | {} | {} | {} | {} | {} | {} | {} |",
                    variant.payload.name(),
                    variant.payload.bytes(),
                    wake,
                    variant.transport.name(),
                    cells(Summary::of(&r.samples_ns)),
                    r.lost,
                    steal(r.steal_ms),
                    r.rx,
                    r.tx
                );
            }
            Err(error) => {
                let _ = writeln!(
                    md,
                    "| {} | {} | {} | failed: {} ||||||||",
                    variant.payload.name(),
                    wake,
                    variant.transport.name(),
                    error.replace('\n', " ").replace('|', "/")
                );
            }
        }
    }
    let _ = writeln!(
        md,
        "\nRatio UDS / iceoryx2 (above 1: iceoryx2 is faster):\n"
    );
    let _ = writeln!(md, "| payload | wake-up | p50 | p99 | p99.9 | max |");
    let _ = writeln!(md, "|---|---|---:|---:|---:|---:|");
    for payload in [Payload::JointState, Payload::RgbdFrame] {
        for wake in [WakeMode::BusyPoll, WakeMode::Event] {
            let iox = input
                .ipc_result(Transport::Iceoryx2, payload, wake)
                .and_then(|r| Summary::of(&r.samples_ns));
            let uds = input
                .ipc_result(Transport::Uds, payload, wake)
                .and_then(|r| Summary::of(&r.samples_ns));
            let pick = |s: Option<Summary>, f: fn(&Summary) -> u64| s.as_ref().map(f);
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} |",
                payload.name(),
                wake.name(),
                ratio(pick(uds, |s| s.p50_ns), pick(iox, |s| s.p50_ns)),
                ratio(pick(uds, |s| s.p99_ns), pick(iox, |s| s.p99_ns)),
                ratio(pick(uds, |s| s.p999_ns), pick(iox, |s| s.p999_ns)),
                ratio(pick(uds, |s| s.max_ns), pick(iox, |s| s.max_ns)),
            );
        }
    }
    let _ = writeln!(md, "\n![IPC one-way latency](latency.png)\n");
}

fn render_lateness(input: &Input, md: &mut String) {
    let config = input.config;
    let _ = writeln!(md, "{}\n", SECTIONS[2]);
    let _ = writeln!(
        md,
        "Source: the **real `bdg-rt` binary** on the wall clock (`PeriodicTimer`, \
         `clock_nanosleep(TIMER_ABSTIME)`), started with a generated config and \
         `--max-cycles`; the lateness of every cycle's wake-up is read from its \
         `ExecutorStatus.last_lateness_ns` (a collector on core {} drains a 1024-deep \
         subscriber buffer). **Period {} µs**, not the stack's 20000 µs, so that the {} cycles \
         per tool and load take {:.1} s instead of {:.0} s at 50 Hz: the same binary, driver \
         and code path, only `[executor] period_s` differs. No robot state is \
         published, so the executor idles and a cycle is the driver's own work (four \
         receives, one step, the status publish). Beside it `cyclictest` (rt-tests) on the \
         same core, same SCHED_FIFO priority, same interval: `cyclictest --mlockall \
         --threads=1 --distance=0 --verbose --nsecs --laptop --interval={} \
         --affinity={} --priority={}` (`--laptop`: like bdg-rt it leaves \
         /dev/cpu_dma_latency alone). Load: {}. The rounds alternate the order of the two \
         tools ({} round(s)).\n",
        core(config.other_core),
        config.period_us,
        config.lateness_cycles,
        config.lateness_cycles as f64 * config.period_us as f64 / 1e6,
        config.lateness_cycles as f64 * 0.02,
        config.period_us,
        core(config.rt_core),
        config.fifo_priority,
        match input.lateness {
            Ok(l) => l.load.clone(),
            Err(_) => "—".to_string(),
        },
        config.lateness_rounds
    );
    let lateness = match input.lateness {
        Ok(lateness) => lateness,
        Err(error) => {
            let _ = writeln!(md, "Failed: {error}\n");
            return;
        }
    };
    for note in &lateness.skipped {
        let _ = writeln!(md, "- skipped: {note}");
    }
    if !lateness.skipped.is_empty() {
        md.push('\n');
    }
    let _ = writeln!(
        md,
        "| load | source | n | p50 | p99 | p99.9 | max | cycles | not read | deadline misses | steal ms | scheduling |"
    );
    let _ = writeln!(
        md,
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"
    );
    for run in &lateness.runs {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            if run.loaded { "hog" } else { "idle" },
            run.tool.name(),
            cells(Summary::of(&run.samples_ns)),
            run.cycles,
            run.lost,
            if run.tool == Tool::BdgRt {
                run.deadline_misses.to_string()
            } else {
                "—".to_string()
            },
            steal(run.steal_ms),
            run.placement
        );
    }
    let find = |tool: Tool, loaded: bool| -> Option<&LatenessRun> {
        lateness
            .runs
            .iter()
            .find(|r| r.tool == tool && r.loaded == loaded)
    };
    let _ = writeln!(
        md,
        "\nRatio bdg-rt / cyclictest (1 = as good as the reference):\n"
    );
    let _ = writeln!(md, "| load | p50 | p99.9 | max |");
    let _ = writeln!(md, "|---|---:|---:|---:|");
    for loaded in [false, true] {
        let rt = find(Tool::BdgRt, loaded).and_then(|r| Summary::of(&r.samples_ns));
        let ct = find(Tool::Cyclictest, loaded).and_then(|r| Summary::of(&r.samples_ns));
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} |",
            if loaded { "hog" } else { "idle" },
            ratio(rt.map(|s| s.p50_ns), ct.map(|s| s.p50_ns)),
            ratio(rt.map(|s| s.p999_ns), ct.map(|s| s.p999_ns)),
            ratio(rt.map(|s| s.max_ns), ct.map(|s| s.max_ns)),
        );
    }
    let summaries: Vec<&String> = lateness
        .runs
        .iter()
        .flat_map(|r| &r.own_summaries)
        .collect();
    if !summaries.is_empty() {
        let _ = writeln!(
            md,
            "\nbdg-rt's own end-of-run lines (its histogram covers every cycle):\n"
        );
        for line in summaries {
            let _ = writeln!(md, "    {line}");
        }
    }
    let _ = writeln!(md, "\n![Wake-up lateness](lateness.png)\n");
}

fn render_record_load(input: &Input, md: &mut String) {
    let config = input.config;
    md.push_str(&crate::record_load::markdown(
        input.record_load,
        SECTIONS[3],
        &core(config.rt_core),
        &core(config.other_core),
        config.record_cycles,
    ));
}

fn render_cycle_cost(input: &Input, md: &mut String) {
    let _ = writeln!(md, "{}\n", SECTIONS[4]);
    let _ = writeln!(md, "### 3a. Executor step per state (in-process)\n");
    match input.cycle_cost {
        Ok(cost) => {
            let _ = writeln!(
                md,
                "`Executor::step` alone, timed with CLOCK_MONOTONIC around each call, over {} \
                 whole grasp episodes against the kinematic fake robot (`bdg_benches::rig`), \
                 grouped by the state the step ran in; {} (a 2 ms sleep after each \
                 episode keeps SCHED_FIFO clear of RT throttling). The criterion bench `benches/benches/executor.rs` times the \
                 same steps from a snapshot of each state.\n",
                cost.episodes, cost.placement
            );
            let _ = writeln!(md, "| state | n | p50 | p99 | p99.9 | max |");
            let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|");
            for state in &cost.states {
                let _ = writeln!(
                    md,
                    "| {} | {} |",
                    state.state.name(),
                    cells(Summary::of(&state.samples_ns))
                );
            }
            md.push('\n');
        }
        Err(error) => {
            let _ = writeln!(md, "Failed: {error}\n");
        }
    }

    let _ = writeln!(md, "{}\n", SECTIONS[5]);
    let config = input.config;
    match input.e2e {
        None => {
            let _ = writeln!(
                md,
                "Skipped: bdg-rt is not next to bdg (cargo build --release -p bdg_rt).\n"
            );
        }
        Some(Err(error)) => {
            let _ = writeln!(md, "Failed: {}\n", error.replace('\n', " "));
        }
        Some(Ok(e2e)) => {
            let _ = writeln!(
                md,
                "The real `bdg-rt --lock-step` ({}); the bench plays the robot ({}) with the \
                 kinematic fake robot, one step every {} µs, through a whole scripted grasp \
                 (then Done). Each step: publish HandSense and a stamped JointState, notify \
                 `robot_state_event`, wait on `command_event` for the JointCommand whose \
                 `state_seq` echoes the state. {} steps timed out (200 ms).\n",
                e2e.rt_placement, e2e.robot, config.e2e_interval_us, e2e.timeouts
            );
            let _ = writeln!(md, "| interval | n | p50 | p99 | p99.9 | max |");
            let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|");
            let _ = writeln!(
                md,
                "| state stamp → command stamp (bdg-rt wake-up + cycle) | {} |",
                cells(Summary::of(&e2e.state_to_command_ns))
            );
            let _ = writeln!(
                md,
                "| state stamp → command in the robot's hands (round trip) | {} |",
                cells(Summary::of(&e2e.round_trip_ns))
            );
            let _ = writeln!(
                md,
                "\nState stamp → command stamp by the state that produced the command:\n"
            );
            let _ = writeln!(md, "| state | n | p50 | p99 | p99.9 | max |");
            let _ = writeln!(md, "|---|---:|---:|---:|---:|---:|");
            for (state, samples) in &e2e.per_state {
                let _ = writeln!(md, "| {} | {} |", state.name(), cells(Summary::of(samples)));
            }
            if let Some(line) = &e2e.own_summary {
                let _ = writeln!(md, "\nbdg-rt's own end-of-run line:\n\n    {line}");
            }
            md.push('\n');
        }
    }
}

fn render_reproduce(input: &Input, md: &mut String) {
    let _ = writeln!(md, "{}\n", SECTIONS[8]);
    let _ = writeln!(
        md,
        "```sh\ncargo build --release --workspace\n\
         sudo apt-get install -y rt-tests   # optional: the cyclictest column\n\
         sudo target/release/bdg bench --out target/bench-report   # root: SCHED_FIFO, mlockall\n\
         target/release/bdg bench --quick --out /tmp/bench-quick    # seconds, numbers not meaningful\n\
         sudo target/release/bdg bench --quick --demo-runs 20       # section 4 at length (≈ 5 min)\n\
         sudo target/release/bdg bench --quick --grasp-runs 20      # section 5 at length (≈ 1 min)\n\
         cargo bench -p bdg_benches --bench executor                # criterion, per-state step cost\n```\n"
    );
    let _ = writeln!(
        md,
        "This run: `{}`. Raw logs (bdg-rt, cyclictest, generated configs) are in `raw/`.",
        input.config.command_line
    );
}
