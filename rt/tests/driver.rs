//! Behaviour of the real-time driver: absolute deadlines, the overrun policy, no busy waiting,
//! the timing statistics, the cycle wiring and the configuration file. Short periods; the tests
//! assert behaviour, not latency figures.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use bdg_model::sched::{RtSetup, RtStatusFields};
use bdg_model::timing::{sleep_for, PeriodicTimer};
use bdg_rt::driver::{
    drive, Control, CycleRunner, Histogram, LatenessStats, LoopExit, Pacing, RtFileConfig, RtPorts,
};
use bdg_rt::executor::{CommandOut, Observation};
use shm_schema::ports::{open_node, Publisher, Subscriber};
use shm_schema::{
    monotonic_now_ns, source, CommandMode, ExecutorState, ExecutorStatus, Header, JointCommand,
    JointState, ServiceNames, Zeroable,
};

const PERIOD: Duration = Duration::from_millis(5);
const PERIOD_NS: u64 = 5_000_000;

/// CPU time this thread has used, ns.
fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid timespec, clock id exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn unique_names(test: &str) -> ServiceNames {
    let prefix = format!(
        "test-driver-{test}-{}-{}",
        std::process::id(),
        monotonic_now_ns() % 1_000_000_000
    );
    ServiceNames::new(&prefix).expect("valid prefix")
}

#[test]
fn deadlines_stay_on_the_absolute_grid_despite_late_work() {
    const WAKES: u64 = 20;
    let first = monotonic_now_ns() + PERIOD_NS;
    let mut timer = PeriodicTimer::starting_at(first, PERIOD);
    // Deadlines the timer skipped so far because a wake-up came a period or more late (a VM
    // stall): each wake is checked, a skip only moves the grid point it must land on.
    let mut skipped = 0u64;
    for k in 0..WAKES {
        let wake = timer.wait_next();
        assert_eq!(
            wake.deadline_ns,
            first + (k + skipped) * PERIOD_NS,
            "wake {k} is on the grid ({skipped} deadlines skipped before it)"
        );
        assert!(wake.woke_ns >= wake.deadline_ns, "wake {k} is never early");
        assert_eq!(
            wake.lateness_ns,
            wake.woke_ns as i64 - wake.deadline_ns as i64
        );
        assert_eq!(
            wake.missed_periods,
            (wake.woke_ns - wake.deadline_ns) / PERIOD_NS,
            "wake {k}: every whole period of lateness is a skipped deadline"
        );
        skipped += wake.missed_periods;
        // Work taking part of a period must not push the next deadline.
        sleep_for(Duration::from_millis(2));
    }
    println!("{WAKES} wakes checked, {skipped} deadlines skipped by the timer");
    // Served and skipped deadlines add up to every grid point: none lost, none served twice.
    assert_eq!(
        timer.next_deadline_ns(),
        first + (WAKES + skipped) * PERIOD_NS,
        "{WAKES} wakes and {skipped} skipped deadlines"
    );
}

#[test]
fn an_overrun_skips_the_missed_deadlines_and_counts_them() {
    let mut timer = PeriodicTimer::new(PERIOD);
    let first = timer.wait_next();
    let mut stats = LatenessStats::new();
    stats.record_wake(&first);

    // Stall for 3.4 periods, as a VM stall or a long cycle would.
    sleep_for(Duration::from_micros(17_000));
    let late = timer.wait_next();
    // The deadline after the first wake's own (if a real stall made the first wake late, the
    // deadlines it skipped come in between).
    assert_eq!(
        late.deadline_ns,
        first.deadline_ns + (first.missed_periods + 1) * PERIOD_NS,
        "served the next deadline"
    );
    let late_ns = late.woke_ns - late.deadline_ns;
    assert_eq!(late.missed_periods, late_ns / PERIOD_NS);
    assert!(late.missed_periods >= 2, "{late:?}");
    stats.record_wake(&late);

    // No burst of catch-up cycles: the next deadline is the first one still in the future.
    let next = timer.next_deadline_ns();
    assert_eq!(
        next,
        late.deadline_ns + (late.missed_periods + 1) * PERIOD_NS
    );
    assert!(next > late.woke_ns);
    assert!(next - late.woke_ns <= PERIOD_NS);
    let after = timer.wait_next();
    assert_eq!(after.deadline_ns, next);
    assert_eq!((after.deadline_ns - first.deadline_ns) % PERIOD_NS, 0);
    stats.record_wake(&after);

    assert_eq!(
        stats.deadline_misses(),
        first.missed_periods + late.missed_periods + after.missed_periods
    );
    let mut status = ExecutorStatus::zeroed();
    stats.fill_status(&mut status);
    assert_eq!(status.deadline_misses, stats.deadline_misses());
    assert!(status.worst_lateness_ns >= late_ns as i64);
}

#[test]
fn the_timer_sleeps_instead_of_spinning() {
    let mut timer = PeriodicTimer::new(PERIOD);
    let cpu_before = thread_cpu_ns();
    let wall_before = monotonic_now_ns();
    for _ in 0..20 {
        timer.wait_next();
    }
    let wall_ns = monotonic_now_ns() - wall_before;
    let cpu_ns = thread_cpu_ns() - cpu_before;
    assert!(wall_ns >= 19 * PERIOD_NS, "{wall_ns}");
    assert!(
        cpu_ns < wall_ns / 10,
        "used {cpu_ns} ns of CPU in {wall_ns} ns: busy waiting"
    );
}

#[test]
fn lock_step_waits_block_with_a_timeout_and_run_no_cycle_without_an_event() {
    let names = unique_names("lockstep-timeout");
    let node = open_node("driver-test-lockstep").expect("node");
    let ports = RtPorts::open(&node, &names, true).expect("ports");
    let mut runner = CycleRunner::new(ports, Echo::default(), RtStatusFields::default());
    let mut pacing = Pacing::lock_step(&node, &names, Duration::from_millis(20)).expect("wait");
    static STOP: AtomicBool = AtomicBool::new(false);
    let stopper = std::thread::spawn(|| {
        std::thread::sleep(Duration::from_millis(150));
        STOP.store(true, Ordering::SeqCst);
    });
    let cpu_before = thread_cpu_ns();
    let exit = drive(&mut runner, &mut pacing, &STOP, None);
    let cpu_ns = thread_cpu_ns() - cpu_before;
    stopper.join().expect("stopper");

    assert_eq!(exit, LoopExit::Stopped);
    assert_eq!(runner.counters().cycles, 0, "no event, no cycle");
    let timeouts = runner.counters().lock_step_timeouts;
    assert!(
        (3..=10).contains(&timeouts),
        "{timeouts} timeouts of 20 ms in 150 ms"
    );
    assert!(
        cpu_ns < 30_000_000,
        "used {cpu_ns} ns of CPU waiting: busy waiting"
    );
}

/// Stand-in controller: commands the measured positions back (valid once a state arrived).
#[derive(Default)]
struct Echo {
    steps: u64,
}

impl Control for Echo {
    fn step(&mut self, observation: &Observation) -> CommandOut {
        self.steps += 1;
        let state = observation.joint_state;
        CommandOut {
            position_rad: state.map_or([0.0; shm_schema::DOF], |s| s.position_rad),
            mode: CommandMode::Position,
            state: ExecutorState::Idle,
            state_seq: state.map_or(0, |s| s.header.seq),
            valid: state.is_some(),
        }
    }

    fn fill_status(&self, status: &mut ExecutorStatus) {
        status.cycle = self.steps;
        status.state = ExecutorState::Idle as u32;
    }

    fn fault(&self) -> shm_schema::Reason {
        // Always Idle.
        shm_schema::Reason::NONE
    }
}

#[test]
fn a_cycle_publishes_the_command_for_the_newest_state_and_a_status() {
    let names = unique_names("cycle");
    let node = open_node("driver-test-cycle").expect("node");
    let ports = RtPorts::open(&node, &names, false).expect("ports");
    let rt = RtStatusFields {
        rt_priority: 80,
        cpu_core: 1,
        memory_locked: 1,
    };
    let mut runner = CycleRunner::new(ports, Echo::default(), rt);
    let robot_state = Publisher::<JointState>::for_topic(&node, &names).expect("publisher");
    let commands = Subscriber::<JointCommand>::for_topic(&node, &names).expect("subscriber");
    let statuses = Subscriber::<ExecutorStatus>::for_topic(&node, &names).expect("subscriber");
    let mut command = JointCommand::zeroed();
    let mut status = ExecutorStatus::zeroed();

    // Before any state: nothing commanded, but the status goes out.
    let outcome = runner.run_once(monotonic_now_ns());
    assert!(!outcome.published_command);
    assert!(!commands.latest_into(&mut command).expect("receive"));
    assert!(statuses.latest_into(&mut status).expect("receive"));
    assert_eq!(status.header.source, source::EXECUTOR);
    assert_eq!(
        (status.rt_priority, status.cpu_core, status.memory_locked),
        (80, 1, 1)
    );
    assert_eq!(status.lock_step, 0);

    // Three states arrive between cycles: the command answers the newest.
    for seq in 1..=3u64 {
        robot_state
            .publish_in_place(|state| {
                state.header = Header::now(seq, source::SIMULATOR);
                state.position_rad[0] = seq as f64 * 0.1;
            })
            .expect("publish");
    }
    let outcome = runner.run_once(monotonic_now_ns());
    assert!(outcome.published_command);
    assert!(commands.latest_into(&mut command).expect("receive"));
    assert_eq!(command.state_seq, 3);
    assert_eq!(command.position_rad[0], 3.0 * 0.1);
    assert_eq!(command.header.seq, 1);
    assert_eq!(command.header.source, source::EXECUTOR);
    assert_eq!(command.mode, CommandMode::Position as u32);

    // No new state: the controller still sees the persistent copy.
    runner.run_once(monotonic_now_ns());
    assert!(commands.latest_into(&mut command).expect("receive"));
    assert_eq!((command.header.seq, command.state_seq), (2, 3));
    assert!(statuses.latest_into(&mut status).expect("receive"));
    assert_eq!(status.header.seq, 3);
    assert_eq!(status.cycle, 3, "the controller's part is filled");
    assert!(status.worst_cycle_compute_ns > 0);
    assert_eq!(runner.counters().joint_states_received, 1);
    assert_eq!(runner.counters().commands_published, 2);
    assert_eq!(runner.counters().port_errors, 0);
}

#[test]
fn percentiles_of_uniform_data_are_within_a_bucket_and_never_optimistic() {
    let mut histogram = Histogram::new();
    for value in 1..=100_000i64 {
        histogram.record(value);
    }
    for (q, truth) in [(0.5, 50_000.0), (0.99, 99_000.0), (0.999, 99_900.0)] {
        let estimate = histogram.quantile_ns(q).expect("not empty") as f64;
        assert!(estimate >= truth, "p{q}: {estimate} < {truth}");
        assert!(
            estimate <= truth * (1.0 + 1.0 / 16.0),
            "p{q}: {estimate} vs {truth}"
        );
    }
    assert_eq!(histogram.quantile_ns(1.0), Some(100_000));
    assert_eq!(Histogram::new().quantile_ns(0.5), None);
}

#[test]
fn a_rare_long_stall_shows_in_the_worst_and_the_tail_not_the_median() {
    let mut stats = LatenessStats::new();
    for _ in 0..9_980 {
        stats.record_lateness(50_000, 0);
    }
    for _ in 0..20 {
        // 130 ms VM stalls at a 20 ms period: 6 skipped deadlines each.
        stats.record_lateness(130_000_000, 6);
    }
    stats.record_compute(200_000);
    stats.record_compute(900_000);
    let summary = stats.summary();
    assert_eq!(summary.wakes, 10_000);
    assert_eq!(summary.deadline_misses, 120);
    assert_eq!(summary.worst_lateness_ns, 130_000_000);
    assert!((50_000..=53_125).contains(&summary.p50_lateness_ns));
    assert!((50_000..=53_125).contains(&summary.p99_lateness_ns));
    assert!(summary.p999_lateness_ns >= 130_000_000 * 15 / 16);
    assert_eq!(
        summary.mean_lateness_ns,
        (9_980 * 50_000 + 20 * 130_000_000) / 10_000
    );
    assert_eq!(summary.worst_compute_ns, 900_000);
    let mut status = ExecutorStatus::zeroed();
    stats.fill_status(&mut status);
    assert_eq!(status.worst_cycle_compute_ns, 900_000);
    assert_eq!(status.last_lateness_ns, 130_000_000);
    assert_eq!(status.mean_lateness_ns, summary.mean_lateness_ns);
}

#[test]
fn impossible_rt_requests_warn_and_carry_on() {
    let report = RtSetup::NONE.apply();
    assert!(report.warnings.is_empty());
    assert_eq!(report.status_fields(), RtStatusFields::default());

    let report = RtSetup {
        core: Some(100_000),
        fifo_priority: Some(1_000),
        lock_memory: false,
        prefault_stack_bytes: 256 * 1024,
    }
    .apply();
    assert_eq!(report.pinned_core, None);
    assert_eq!(report.fifo_priority, None);
    assert_eq!(report.warnings.len(), 2, "{:?}", report.warnings);
    assert!(report.warnings[0].contains("100000"));
    assert!(report.warnings[1].contains("1000"));
    assert_eq!(report.prefaulted_stack_bytes, 256 * 1024);
}

#[test]
fn the_shipped_stack_config_gives_bdg_rt_its_tables() {
    let text = include_str!("../../config/bdg.toml");
    let config = RtFileConfig::from_toml_str(text, "config/bdg.toml").expect("valid");
    assert_eq!(config.rt.fifo_priority, 80);
    assert!(config.rt.lock_memory);
    assert_eq!(config.executor.contact_force_n, 2.9);
    let setup = config.rt.setup();
    assert_eq!(setup.fifo_priority, Some(80));

    let defaults = RtFileConfig::from_toml_str("", "empty").expect("all defaults");
    assert_eq!(defaults, RtFileConfig::default());

    let err = RtFileConfig::from_toml_str("[rt]\nfifo_prio = 80\n", "typo.toml")
        .expect_err("unknown key");
    assert!(err.to_string().contains("typo.toml"), "{err}");
}

/// A bdg-rt child that is killed (and reaped) if the test fails before it ends.
struct Child(Option<std::process::Child>);

impl Child {
    fn spawn(command: &mut std::process::Command) -> Self {
        Child(Some(
            command
                .stdout(std::process::Stdio::piped())
                .spawn()
                .expect("start bdg-rt"),
        ))
    }

    fn id(&self) -> u32 {
        self.0.as_ref().map_or(0, std::process::Child::id)
    }

    fn has_exited(&mut self) -> bool {
        self.0
            .as_mut()
            .is_some_and(|child| matches!(child.try_wait(), Ok(Some(_))))
    }

    /// Wait for the exit (killing it and failing after `limit`); its status and stdout. The
    /// stdout is one summary line, far below what a pipe holds, so it is read after the exit.
    fn finish(mut self, limit: Duration) -> (std::process::ExitStatus, String) {
        use std::io::Read;
        let mut child = self.0.take().expect("running");
        let started = std::time::Instant::now();
        let status = loop {
            if let Some(status) = child.try_wait().expect("wait for bdg-rt") {
                break status;
            }
            if started.elapsed() > limit {
                let _ = child.kill();
                let _ = child.wait();
                panic!("bdg-rt did not exit within {limit:?}");
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        let mut stdout = String::new();
        if let Some(mut pipe) = child.stdout.take() {
            pipe.read_to_string(&mut stdout)
                .expect("read bdg-rt's stdout");
        }
        (status, stdout)
    }
}

impl Drop for Child {
    fn drop(&mut self) {
        if let Some(mut child) = self.0.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// A config that asks for nothing real-time, so tests never run SCHED_FIFO.
fn quiet_config(test: &str) -> std::path::PathBuf {
    let path = std::env::temp_dir().join(format!("bdg-rt-{test}-{}.toml", std::process::id()));
    std::fs::write(&path, "[rt]\nfifo_priority = 0\nlock_memory = false\n").expect("write");
    path
}

#[test]
fn bdg_rt_answers_every_lock_step_state_and_exits_after_max_cycles() {
    use shm_schema::ports::{EventQos, Listener, Notifier};
    let names = unique_names("bin-lockstep");
    let config = quiet_config("lockstep");
    let node = open_node("driver-test-bin-robot").expect("node");
    let state = Publisher::<JointState>::for_topic(&node, &names).expect("publisher");
    let sense = Publisher::<shm_schema::HandSense>::for_topic(&node, &names).expect("publisher");
    let state_ready =
        Notifier::create(&node, &names.robot_state_event(), &EventQos::LOCK_STEP).expect("n");
    let command_ready =
        Listener::create(&node, &names.command_event(), &EventQos::LOCK_STEP).expect("l");
    let commands = Subscriber::<JointCommand>::for_topic(&node, &names).expect("subscriber");

    let mut child = Child::spawn(
        std::process::Command::new(env!("CARGO_BIN_EXE_bdg-rt"))
            .args(["--lock-step", "--max-cycles", "30", "--prefix"])
            .arg(names.prefix())
            .arg("--config")
            .arg(&config),
    );

    // Hand-shakes until bdg-rt has run its 30 cycles. A state published before bdg-rt's
    // subscribers exist, or a notification before its listener does, is lost (no history),
    // so an unanswered step is simply published and notified again, as the simulator does.
    // Every command bdg-rt publishes is read (not only the newest) and must answer the state
    // in flight; a re-published state may be answered twice, and that is counted.
    let started = std::time::Instant::now();
    let mut answered = 0u64;
    let mut commands_seen = 0u64;
    'steps: for seq in 1..=40u64 {
        loop {
            if child.has_exited() {
                break 'steps;
            }
            state
                .publish_in_place(|s| s.header = Header::now(seq, source::SIMULATOR))
                .expect("publish");
            sense
                .publish_in_place(|s| s.header = Header::now(seq, source::SIMULATOR))
                .expect("publish");
            let listeners = state_ready.notify().expect("notify");
            let wait = Duration::from_millis(if listeners == 0 { 10 } else { 500 });
            let notified = command_ready.wait_timeout(wait).expect("wait") > 0;
            let mut answered_this = false;
            while let Some(command) = commands.raw().receive().expect("receive") {
                let command = *command.payload();
                commands_seen += 1;
                assert_eq!(
                    command.header.seq, commands_seen,
                    "bdg-rt's commands arrive one by one, none lost"
                );
                assert_eq!(command.state_seq, seq, "the answer is for this state");
                assert_eq!(command.header.source, source::EXECUTOR);
                answered_this = true;
            }
            if notified && answered_this {
                break;
            }
            assert!(
                started.elapsed() < Duration::from_secs(30),
                "bdg-rt never answered state {seq}"
            );
        }
        answered += 1;
    }
    let (status, stdout) = child.finish(Duration::from_secs(20));
    let _ = std::fs::remove_file(&config);
    assert!(status.success(), "{stdout}");
    assert!(stdout.contains("max cycles: 30 cycles"), "{stdout}");
    // bdg-rt's own count of the commands it published: the test saw every one of them.
    let published: u64 = stdout
        .split(" commands,")
        .next()
        .and_then(|head| head.rsplit(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no command count in {stdout:?}"));
    assert_eq!(commands_seen, published, "{stdout}");
    // The 30 cycles: one command each once a state had arrived (each answering the state in
    // flight, states 1..=answered in order), none before. Only the start-up hand-shakes may
    // have run a cycle on a lost state.
    let without_state = 30 - published;
    println!(
        "30 cycles: {published} commands answering {answered} states, {without_state} cycles before a state"
    );
    assert!(
        without_state <= 5,
        "{without_state} cycles without a state: {stdout}"
    );
    assert!(
        answered <= published && answered + 5 >= published,
        "{answered} states answered by {published} commands"
    );
}

#[test]
fn bdg_rt_leaves_its_loop_on_sigterm_and_exits_cleanly() {
    let names = unique_names("bin-sigterm");
    let config = quiet_config("sigterm");
    let child = Child::spawn(
        std::process::Command::new(env!("CARGO_BIN_EXE_bdg-rt"))
            .args(["--prefix", names.prefix()])
            .arg("--config")
            .arg(&config),
    );
    let node = open_node("driver-test-bin-status").expect("node");
    let statuses = Subscriber::<ExecutorStatus>::for_topic(&node, &names).expect("subscriber");
    let mut status = ExecutorStatus::zeroed();
    let started = std::time::Instant::now();
    while !statuses.latest_into(&mut status).expect("receive") || status.cycle < 5 {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "no status from bdg-rt"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    assert_eq!(status.lock_step, 0);
    // SAFETY: plain kill(2) of our own child.
    assert_eq!(
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) },
        0
    );
    let (status, stdout) = child.finish(Duration::from_secs(20));
    let _ = std::fs::remove_file(&config);
    assert!(status.success(), "{stdout}");
    assert!(stdout.starts_with("bdg-rt: stopped: "), "{stdout}");
    assert_eq!(stdout.lines().count(), 1, "one line: {stdout}");
}
