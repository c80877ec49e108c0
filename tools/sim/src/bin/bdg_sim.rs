//! `bdg-sim`: the physics stand-in for the robot. Publishes `JointState`, `HandSense` and
//! `ObjectTruth` every 20 ms period with one seq, notifies `robot_state_event`, and tracks the
//! newest `JointCommand`, either on the wall clock (absolute 20 ms deadlines) or in lock-step with
//! the executor (one period per command, as fast as both can go). The head camera's `RgbdFrame`
//! goes out at 15 Hz of simulated time (a phase accumulator over the 50 Hz periods: frames 3 or
//! 4 periods apart), with the seq and stamp of the `JointState` of the physics instant it shows,
//! rendered only while the frame service has a subscriber. It is rendered on a thread of its own
//! from a snapshot of that instant (`bdg_sim::camera_stream`): on the wall clock the loop never
//! waits for it (a frame due while the previous one still renders is skipped and counted); in
//! lock-step the loop waits for the frame before publishing the state, so a frame is never
//! skipped and every run gives the same frames.
//!
//! It also subscribes `SimFault` (tests and drills) and applies each fault from the next period
//! on: frozen or missing state, non-finite values, force spikes, dead pads, stuck fingers, a
//! slipping object (see `bdg_sim::fault`). In lock-step a period whose state is not published
//! (a missing frame) is stepped without waiting for an answer: the executor runs no cycle then.
//!
//! `--hands modbus` (wall clock only): the hands are Modbus TCP servers of the RH56DFTP's
//! registers (`bdg_sim::hand_server`) for `bdg-hand-bridge`, which then publishes HandSense as on
//! the robot; bdg-sim publishes none. The fingers' targets come from each hand's ANGLE_SET,
//! never from JointCommand (whose arm targets still apply), and JointState's hand slots carry
//! the measured angles quantised through ANGLE_ACT, velocity and torque 0: what the robot's arm
//! bridge copies from the hand bridge's HandState.
//!
//! On the wall clock it schedules itself like the robot's own real-time loop: SCHED_FIFO
//! (`--fifo-priority`, default 70, below bdg-rt's 80) and locked memory when permitted, so a
//! busy machine cannot delay a state past the executor's staleness limit. Its loop only ever
//! blocks (absolute-deadline sleep, event waits), never polls.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Parser;

use bdg_model::sched::RtSetup;
use bdg_model::signal::install_stop_handler;
use bdg_model::timing::PeriodicTimer;
use bdg_sim::{
    CameraStream, CameraStreamConfig, FaultInjector, FrameOffer, HandServers, SceneConfig,
    SimWorld, CONTROL_PERIOD_S,
};
use shm_schema::{source, Header, JointCommand, ObjectTruth, ServiceNames, Zeroable};

/// The H1-2 + RH56DFTP physics simulator of the bimanual grasp stack.
#[derive(Debug, Parser)]
#[command(name = "bdg-sim", version, about)]
struct Args {
    /// Scene TOML (bdg_sim::SceneConfig); the default box scene otherwise.
    #[arg(long, value_name = "FILE.toml")]
    scene: Option<PathBuf>,
    /// Step one period per executor command instead of on the wall clock.
    #[arg(long)]
    lock_step: bool,
    /// In lock-step, how long to wait for the executor's command before stepping anyway with
    /// the last targets (the hardware keeps going too), ms.
    #[arg(long, value_name = "MS", default_value_t = 2000)]
    lock_step_timeout_ms: u64,
    /// In lock-step, after the first camera frame, wait for the first grasp set before stepping
    /// on: perception and synthesis then take no simulated time, and the period the goal
    /// reaches the executor does not depend on how fast this machine ran them (a run is the
    /// same run on a loaded machine). For trials that send a goal (`bdg demo`, `bdg eval`).
    #[arg(long, requires = "lock_step")]
    wait_for_goal: bool,
    /// With --wait-for-goal: give up waiting after this long without a grasp set (a warning says
    /// the run's timing is the machine's from then on), ms.
    #[arg(long, value_name = "MS", default_value_t = 10_000)]
    goal_wait_timeout_ms: u64,
    /// With --wait-for-goal: render no camera frame once a grasp set has gone out. For a trial
    /// whose goal is the first set (`bdg eval`): its later frames would feed nobody but a
    /// recorder, and they are most of a trial's wall time (a vessel frame takes 300–400 ms).
    #[arg(long, requires = "wait_for_goal")]
    frames_until_goal: bool,
    /// Pin the process to this CPU core (a warning, not an error, if that fails).
    #[arg(long, value_name = "N")]
    core: Option<usize>,
    /// SCHED_FIFO priority on the wall clock, below bdg-rt's (80), so the simulated robot keeps
    /// its period on a loaded machine as the real one does; 0 stays SCHED_OTHER. Needs root or
    /// CAP_SYS_NICE (a warning otherwise). Memory is locked with it when permitted. Lock-step
    /// runs SCHED_OTHER: it steps as fast as it can, and under SCHED_FIFO would starve its core.
    #[arg(long, value_name = "P", default_value_t = DEFAULT_FIFO_PRIORITY,
          value_parser = clap::value_parser!(i32).range(0..=99))]
    fifo_priority: i32,
    /// Service prefix (else $BDG_SERVICE_PREFIX, else "bdg").
    #[arg(long, value_name = "P")]
    prefix: Option<String>,
    /// Exit after this many periods (tests).
    #[arg(long, value_name = "N")]
    max_periods: Option<u64>,
    /// Print the object's ground truth every N periods.
    #[arg(long, value_name = "N")]
    print_truth_every: Option<u64>,
    /// Print the scene as TOML (a template to edit) and exit.
    #[arg(long)]
    print_scene: bool,
    /// Do not open the camera service or render frames.
    #[arg(long)]
    no_camera: bool,
    /// Camera frame rate in simulated time, Hz (1 to 50).
    #[arg(long, value_name = "HZ", default_value_t = 15,
          value_parser = clap::value_parser!(u32).range(1..=50))]
    camera_hz: u32,
    /// Pin the camera's render thread (SCHED_OTHER) to this CPU core (a warning, not an error,
    /// if that fails); otherwise the scheduler places it.
    #[arg(long, value_name = "N")]
    camera_core: Option<usize>,
    /// Tests: the render thread holds each frame this much longer, a slow camera (which must
    /// cost frames, never periods).
    #[arg(long, value_name = "MS", default_value_t = 0, hide = true)]
    camera_delay_ms: u64,
    /// How the hands reach the stack: `shm` (HandSense published here, finger targets from
    /// JointCommand) or `modbus` (one Modbus TCP server per hand for bdg-hand-bridge; wall
    /// clock only).
    #[arg(long, value_enum, default_value_t = Hands::Shm)]
    hands: Hands,
    /// With `--hands modbus`: the left and the right hand's server addresses, loopback only
    /// (port 0: a free one, printed).
    #[arg(
        long,
        value_name = "ADDR:PORT,ADDR:PORT",
        value_delimiter = ',',
        default_value = "127.0.0.1:6000,127.0.0.2:6000"
    )]
    hand_listen: Vec<SocketAddr>,
}

/// Where the hands' sensing goes and their targets come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Hands {
    /// HandSense on shared memory, targets from JointCommand.
    Shm,
    /// The RH56DFTP registers over Modbus TCP.
    Modbus,
}

#[path = "bdg_sim/ports.rs"]
mod ports;
use ports::Ports;

/// bdg-sim's SCHED_FIFO priority unless told otherwise: below bdg-rt's 80, above perception.
const DEFAULT_FIFO_PRIORITY: i32 = 70;

/// Counts for the report at exit.
#[derive(Debug, Default)]
struct Stats {
    periods: u64,
    commands_applied: u64,
    commands_rejected: u64,
    lock_step_timeouts: u64,
    answers_without_command: u64,
    /// `--wait-for-goal`: how long the world waited for the first grasp set.
    goal_wait: Option<Duration>,
    /// `--wait-for-goal`: none came in time.
    goal_wait_timed_out: bool,
    /// `--frames-until-goal`: the first state rendered without its frame.
    frames_stopped_at: Option<u64>,
    missed_deadlines: u64,
    /// Latest wake-up past its deadline on the wall clock, and the period it began.
    wake_worst_ns: i64,
    wake_worst_period: u64,
    step_total: Duration,
    step_worst: Duration,
}

/// Takes the newest command, if any, into the world. Returns the command's `state_seq`.
fn take_newest_command(
    ports: &Ports,
    world: &mut SimWorld,
    command: &mut JointCommand,
    stats: &mut Stats,
) -> Result<Option<u64>> {
    if !ports.command.latest_into(command)? {
        return Ok(None);
    }
    match world.apply_command(command) {
        Ok(()) => stats.commands_applied += 1,
        Err(error) => {
            stats.commands_rejected += 1;
            if stats.commands_rejected <= 10 {
                tracing::warn!(
                    "command seq {} (for state {}) rejected, previous targets kept: {error}",
                    command.header.seq,
                    command.state_seq
                );
            }
        }
    }
    Ok(Some(command.state_seq))
}

fn step(world: &mut SimWorld, stats: &mut Stats) -> Result<()> {
    let started = Instant::now();
    world.step_period(CONTROL_PERIOD_S)?;
    let took = started.elapsed();
    stats.step_total += took;
    stats.step_worst = stats.step_worst.max(took);
    stats.periods += 1;
    Ok(())
}

fn print_truth(world: &SimWorld, seq: u64) {
    let mut truth = ObjectTruth::zeroed();
    world.fill_object_truth(&mut truth);
    let p = truth.object_in_torso.translation_m;
    let p0 = truth.initial_object_in_torso.translation_m;
    println!(
        "truth seq {seq} t {:.2} s: object at ({:.3}, {:.3}, {:.3}) m, lifted {:+.3} m, \
         on table {}, robot contacts {}",
        truth.sim_time_s,
        p[0],
        p[1],
        p[2],
        p[2] - p0[2],
        truth.object_on_table,
        truth.robot_contacts
    );
}

/// Waits until a lock-step executor listens for our state events (or we are stopped).
fn wait_for_executor(ports: &Ports, stop: &AtomicBool) -> Result<bool> {
    let mut announced = false;
    while !stop.load(Ordering::Relaxed) {
        if ports.state_listeners()? > 0 {
            return Ok(true);
        }
        if !announced {
            eprintln!("bdg-sim: waiting for the executor (bdg-rt --lock-step) to appear");
            announced = true;
        }
        bdg_model::timing::sleep_for(Duration::from_millis(20));
    }
    Ok(false)
}

/// What one lock-step period published.
#[derive(Clone, Copy, Debug)]
struct Published {
    /// A robot-state stream went out and the executor was woken.
    notified: bool,
    /// A camera frame went out with it.
    frame: bool,
}

/// Lock-step: the frame due at this state (if any) is rendered before the state goes out, so
/// whoever reads state `seq` finds its frame already published, and no frame is ever skipped.
/// `render` false: no frame at all (`--frames-until-goal` once the goal is out).
fn publish_lock_step(
    ports: &Ports,
    camera: &mut Option<CameraStream>,
    render: bool,
    world: &SimWorld,
    seq: u64,
    faults: &mut FaultInjector,
) -> Result<Published> {
    let header = Header::now(seq, source::SIMULATOR);
    let mut frame = false;
    if let Some(camera) = camera.as_mut().filter(|_| render) {
        if camera.on_state(world, seq, header.stamp_ns)? == FrameOffer::HandedOver {
            camera.wait_rendered()?;
            frame = true;
        }
    }
    let notified = ports.publish(world, header, faults)?;
    Ok(Published { notified, frame })
}

/// `--wait-for-goal`: after the first frame and the executor's answer to its state, wait for
/// the first grasp set (at most `timeout`, then warned: the run's timing is this machine's)
/// before the world steps on.
fn wait_for_goal(
    ports: &Ports,
    seq: u64,
    timeout: Duration,
    stop: &AtomicBool,
    stats: &mut Stats,
) -> Result<()> {
    let started = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        if ports.goal_published()? {
            stats.goal_wait = Some(started.elapsed());
            return Ok(());
        }
        if started.elapsed() >= timeout {
            tracing::warn!(
                "no grasp set within {timeout:?} of the frame of state {seq}: stepping on \
                 without waiting for one (the goal's period now depends on this machine's speed)"
            );
            stats.goal_wait_timed_out = true;
            return Ok(());
        }
        // Lock-step runs SCHED_OTHER: a short sleep, never a spin.
        bdg_model::timing::sleep_for(Duration::from_millis(1));
    }
    Ok(())
}

/// On the wall clock: the state goes out first, then the frame due at it (if any) is handed to
/// the render thread, never waited for.
fn publish_real_time(
    ports: &Ports,
    camera: &mut Option<CameraStream>,
    world: &SimWorld,
    seq: u64,
    faults: &mut FaultInjector,
) -> Result<()> {
    let header = Header::now(seq, source::SIMULATOR);
    ports.publish(world, header, faults)?;
    if let Some(camera) = camera.as_mut() {
        camera.on_state(world, seq, header.stamp_ns)?;
    }
    Ok(())
}

fn run_lock_step(
    ports: &Ports,
    camera: &mut Option<CameraStream>,
    world: &mut SimWorld,
    faults: &mut FaultInjector,
    args: &Args,
    stop: &AtomicBool,
    stats: &mut Stats,
) -> Result<()> {
    let Some(listener) = &ports.command_ready else {
        bail!("lock-step needs the command-ready listener");
    };
    if !wait_for_executor(ports, stop)? {
        return Ok(());
    }
    let timeout = Duration::from_millis(args.lock_step_timeout_ms.max(1));
    let goal_timeout = Duration::from_millis(args.goal_wait_timeout_ms.max(1));
    // Only at the first frame: once waited for, the goal has gone out (or never will).
    let mut awaiting_goal = args.wait_for_goal;
    // `--frames-until-goal`: cleared once a grasp set is seen to have gone out.
    let mut render = true;
    let mut command = JointCommand::zeroed();
    let mut seq = 1;
    ports.connect()?;
    listener.try_drain()?;
    let mut published = publish_lock_step(ports, camera, render, world, seq, faults)?;
    loop {
        let notified = published.notified;
        if stop.load(Ordering::Relaxed) || args.max_periods.is_some_and(|n| stats.periods >= n) {
            return Ok(());
        }
        // The executor answers every state event, with or without a command for it; a period
        // whose state was not published (a missing frame) has nothing to answer.
        if notified {
            let deadline = Instant::now() + timeout;
            loop {
                let left = deadline.saturating_duration_since(Instant::now());
                if left.is_zero() {
                    stats.lock_step_timeouts += 1;
                    if stats.lock_step_timeouts <= 10 {
                        tracing::warn!(
                            "no answer to state {seq} within {timeout:?}; stepping with the last targets"
                        );
                    }
                    break;
                }
                match listener.wait_timeout(left) {
                    Ok(0) => continue,
                    Ok(_) => {
                        match take_newest_command(ports, world, &mut command, stats)? {
                            Some(state_seq) if state_seq >= seq => {}
                            _ => stats.answers_without_command += 1,
                        }
                        break;
                    }
                    Err(error) if error.is_interrupt() => {
                        if stop.load(Ordering::Relaxed) {
                            return Ok(());
                        }
                    }
                    Err(error) => return Err(error.into()),
                }
            }
        }
        if awaiting_goal && published.frame {
            wait_for_goal(ports, seq, goal_timeout, stop, stats)?;
            awaiting_goal = false;
        }
        if args.frames_until_goal && render && !awaiting_goal {
            // After a timed-out wait the goal may still come: looked for every period.
            if stats.goal_wait.is_some() || ports.goal_published()? {
                render = false;
                stats.frames_stopped_at = Some(seq + 1);
            }
        }
        ports.take_faults(faults, seq + 1)?;
        faults.begin_period(world);
        step(world, stats)?;
        seq += 1;
        // Wake-ups that arrive late belong to an old state.
        listener.try_drain()?;
        published = publish_lock_step(ports, camera, render, world, seq, faults)?;
        faults.end_period();
        if let Some(every) = args.print_truth_every.filter(|n| *n > 0) {
            if seq % every == 0 {
                print_truth(world, seq);
            }
        }
    }
}

fn run_real_time(
    ports: &Ports,
    camera: &mut Option<CameraStream>,
    world: &mut SimWorld,
    faults: &mut FaultInjector,
    args: &Args,
    stop: &AtomicBool,
    stats: &mut Stats,
) -> Result<()> {
    let mut command = JointCommand::zeroed();
    let mut seq = 1;
    ports.connect()?;
    // Deadlines count from the first state, whatever sending it costs.
    let mut timer = PeriodicTimer::new(Duration::from_secs_f64(CONTROL_PERIOD_S));
    publish_real_time(ports, camera, world, seq, faults)?;
    loop {
        if stop.load(Ordering::Relaxed) || args.max_periods.is_some_and(|n| stats.periods >= n) {
            return Ok(());
        }
        let wake = timer.wait_next();
        stats.missed_deadlines += wake.missed_periods;
        if wake.lateness_ns > stats.wake_worst_ns {
            stats.wake_worst_ns = wake.lateness_ns;
            stats.wake_worst_period = seq + 1;
        }
        ports.take_faults(faults, seq + 1)?;
        faults.begin_period(world);
        take_newest_command(ports, world, &mut command, stats)?;
        if let Some(servers) = &ports.hand_servers {
            servers.take_targets(world);
        }
        step(world, stats)?;
        seq += 1;
        publish_real_time(ports, camera, world, seq, faults)?;
        faults.end_period();
        if let Some(every) = args.print_truth_every.filter(|n| *n > 0) {
            if seq % every == 0 {
                print_truth(world, seq);
            }
        }
    }
}

/// The scheduling bdg-sim asks for: on the wall clock that of a real-time loop (SCHED_FIFO,
/// locked memory, a pre-faulted stack); in lock-step only the pinning.
fn rt_setup(args: &Args) -> RtSetup {
    let real_time = !args.lock_step;
    RtSetup {
        core: args.core,
        fifo_priority: (real_time && args.fifo_priority > 0).then_some(args.fifo_priority),
        lock_memory: real_time,
        prefault_stack_bytes: if real_time { 256 * 1024 } else { 0 },
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);

    let scene = match &args.scene {
        Some(path) => SceneConfig::from_toml_file(path)?,
        None => SceneConfig::default(),
    };
    if args.print_scene {
        print!("{}", scene.to_toml_string());
        return Ok(());
    }
    let names = match &args.prefix {
        Some(prefix) => ServiceNames::new(prefix),
        None => ServiceNames::from_env(),
    }
    .context("invalid service prefix (letters, digits, '_', '-', '/'; at most 64)")?;
    let stop = install_stop_handler().context("cannot install the SIGINT/SIGTERM handler")?;
    if args.hands == Hands::Modbus && args.lock_step {
        bail!(
            "--hands modbus runs on the wall clock only: bdg-hand-bridge polls the hands at its \
             own 50 Hz, which cannot be stepped with the executor"
        );
    }
    let mut world = SimWorld::new(scene).context("cannot build the simulated world")?;
    // Before the loop's scheduling is set, which the server thread must not inherit.
    let hand_servers = match args.hands {
        Hands::Shm => None,
        Hands::Modbus => {
            let &[left, right] = args.hand_listen.as_slice() else {
                bail!(
                    "--hand-listen takes two addresses, the left hand's and the right's \
                     (ADDR:PORT,ADDR:PORT); got {}",
                    args.hand_listen.len()
                );
            };
            let listen = [left, right];
            let servers = HandServers::spawn(listen, &world)?;
            let [left, right] = servers.addresses();
            eprintln!(
                "bdg-sim: hands over Modbus TCP: left {left}, right {right} (HandSense not \
                 published; finger targets from ANGLE_SET)"
            );
            Some(servers)
        }
    };
    let ports = Ports::open(names, args.lock_step, args.wait_for_goal, hand_servers)?;
    // Before the loop's scheduling is set, which the render thread must not inherit.
    let mut camera = if args.no_camera {
        None
    } else {
        let config = CameraStreamConfig {
            core: args.camera_core,
            extra_delay: Duration::from_millis(args.camera_delay_ms),
        };
        let stream = CameraStream::spawn(&world, &ports.names, args.camera_hz, config)
            .context("cannot start the camera")?;
        for warning in stream.warnings() {
            eprintln!("bdg-sim: warning: {warning}");
        }
        Some(stream)
    };
    // After the world and the ports exist, so their memory is locked too.
    let rt_report = rt_setup(&args).apply();
    for warning in &rt_report.warnings {
        eprintln!("bdg-sim: warning: {warning}");
    }
    eprintln!(
        "bdg-sim: scene '{}', {}, physics {:.0} Hz × {} solver substeps, period {:.0} ms, \
         camera {}, services under '{}', {}",
        world.scene().name,
        if args.lock_step {
            format!(
                "lock-step (timeout {} ms{})",
                args.lock_step_timeout_ms,
                if args.wait_for_goal {
                    format!(
                        ", waiting up to {} ms for the first goal",
                        args.goal_wait_timeout_ms
                    )
                } else {
                    String::new()
                }
            )
        } else {
            "real time".to_owned()
        },
        world.physics_rate_hz(),
        world.scene().physics.solver_iterations,
        CONTROL_PERIOD_S * 1e3,
        match &camera {
            Some(stream) => format!(
                "{} Hz when subscribed (render thread {})",
                args.camera_hz,
                stream.placement()
            ),
            None => "off".to_owned(),
        },
        ports.names.prefix(),
        rt_report.placement(),
    );

    let mut stats = Stats::default();
    let mut faults = FaultInjector::new();
    let started = Instant::now();
    let result = if args.lock_step {
        run_lock_step(
            &ports,
            &mut camera,
            &mut world,
            &mut faults,
            &args,
            stop,
            &mut stats,
        )
    } else {
        run_real_time(
            &ports,
            &mut camera,
            &mut world,
            &mut faults,
            &args,
            stop,
            &mut stats,
        )
    };
    let mean_ms = if stats.periods > 0 {
        stats.step_total.as_secs_f64() * 1e3 / stats.periods as f64
    } else {
        0.0
    };
    eprintln!(
        "bdg-sim: {} periods ({:.2} s simulated) in {:.2} s; physics {:.2} ms mean, {:.2} ms worst \
         per period; {} commands applied, {} rejected; {} lock-step timeouts, {} answers without \
         a command; {} missed deadlines (worst wake-up {:.2} ms late, period {}); {} faults \
         injected, {} refused",
        stats.periods,
        world.sim_time_s(),
        started.elapsed().as_secs_f64(),
        mean_ms,
        stats.step_worst.as_secs_f64() * 1e3,
        stats.commands_applied,
        stats.commands_rejected,
        stats.lock_step_timeouts,
        stats.answers_without_command,
        stats.missed_deadlines,
        stats.wake_worst_ns as f64 / 1e6,
        stats.wake_worst_period,
        faults.injected(),
        faults.rejected(),
    );
    if args.wait_for_goal {
        match (stats.goal_wait, stats.goal_wait_timed_out) {
            (Some(waited), _) => eprintln!(
                "bdg-sim: the world waited {:.0} ms of wall time at the first frame for the goal",
                waited.as_secs_f64() * 1e3
            ),
            (None, true) => eprintln!(
                "bdg-sim: warning: no goal came within {} ms of the first frame: this run's \
                 timing is the machine's",
                args.goal_wait_timeout_ms
            ),
            (None, false) => {
                eprintln!("bdg-sim: the run ended before a goal came")
            }
        }
    }
    if let Some(state) = stats.frames_stopped_at {
        eprintln!(
            "bdg-sim: no camera frame from state {state} on: the goal had gone out \
             (--frames-until-goal)"
        );
    }
    if let Some(servers) = &ports.hand_servers {
        let [left, right] = servers.angle_set_writes();
        eprintln!(
            "bdg-sim: finger targets from ANGLE_SET in {} of {} periods; ANGLE_SET writes over \
             Modbus: left {left}, right {right}",
            servers.periods_taken(),
            stats.periods
        );
    }
    if let Some(stream) = camera {
        let report = stream.finish();
        eprintln!(
            "bdg-sim: camera {} frames sent, {} skipped (render thread busy), {} without a \
             subscriber, {} failed, of {} due; render + send {:.2} ms mean, {:.2} ms worst{}",
            report.sent,
            report.skipped_busy,
            report.unwatched,
            report.failed,
            report.due,
            report.render_mean_ms,
            report.render_worst_ms,
            if report.thread_died {
                "; the render thread died"
            } else {
                ""
            },
        );
    }
    result
}
