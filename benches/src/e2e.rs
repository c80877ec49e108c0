//! End-to-end time through the real `bdg-rt` in lock-step: the bench plays the robot (the
//! kinematic stand-in of [`crate::rig`], so the executor goes through a whole grasp), stamps
//! and publishes `JointState` + `HandSense`, notifies `robot_state_event`, and waits on
//! `command_event` for the `JointCommand` whose `state_seq` echoes its state.
//!
//! Two figures per step: state stamp → command stamp (`JointCommand.header.stamp_ns`, taken by
//! bdg-rt as the command goes out: the executor's wake-up plus its cycle) and state stamp →
//! command in the robot's hands (the whole round trip, both wake-ups).

use std::fs::File;
use std::path::PathBuf;
use std::process::{Child, Stdio};
use std::time::{Duration, Instant};

use bdg_model::timing::{sleep_for, PeriodicTimer};
use shm_schema::ports::{open_node, EventQos, Listener, Notifier, Publisher, Subscriber};
use shm_schema::{
    monotonic_now_ns, ExecutorState, GraspSet, HandSense, JointCommand, JointState, ServiceNames,
};

use crate::lateness::{rt_placement, write_rt_config, LatenessSettings};
use crate::peer::unique_tag;
use crate::rig::{self, FakeRobot};
use crate::sched::{plain_command, Applied, Placement};
use crate::BenchError;

/// How many steps, how fast, where.
#[derive(Debug, Clone)]
pub struct E2eSettings {
    /// Measured steps.
    pub steps: usize,
    /// Steps before measuring.
    pub warmup: usize,
    /// Robot step period, µs.
    pub interval_us: u64,
    /// bdg-rt's core, priority, binary and the folder for its config and logs (the
    /// lateness settings carry all of them).
    pub rt: LatenessSettings,
    /// The robot stand-in's core.
    pub robot_core: Option<usize>,
}

/// What was measured.
#[derive(Debug, Clone)]
pub struct E2e {
    /// State stamp → command stamp, ns.
    pub state_to_command_ns: Vec<u64>,
    /// State stamp → command received by the robot, ns.
    pub round_trip_ns: Vec<u64>,
    /// State stamp → command stamp, by the executor state that produced the command.
    pub per_state: Vec<(ExecutorState, Vec<u64>)>,
    /// Steps whose command did not come within 200 ms.
    pub timeouts: u64,
    /// The robot stand-in's placement.
    pub robot: Applied,
    /// bdg-rt's placement, as it reported it.
    pub rt_placement: String,
    /// bdg-rt's own summary line.
    pub own_summary: Option<String>,
}

/// Run it (bdg-rt binary required).
pub fn measure(settings: &E2eSettings, binary: PathBuf) -> Result<E2e, BenchError> {
    let settings = settings.clone();
    std::thread::spawn(move || {
        // The robot side waits in the kernel (no polling), so it may run SCHED_FIFO, below
        // the executor.
        let robot = Placement {
            core: settings.robot_core,
            fifo_priority: settings.rt.fifo_priority.map(|p| (p - 10).max(1)),
        }
        .apply_to_this_thread();
        run(&settings, &binary, robot)
    })
    .join()
    .map_err(|_| BenchError::Peer("the end-to-end thread panicked".to_string()))?
}

struct RobotPorts {
    state: Publisher<JointState>,
    sense: Publisher<HandSense>,
    grasp: Publisher<GraspSet>,
    state_ready: Notifier,
    command_ready: Listener,
    command: Subscriber<JointCommand>,
}

/// bdg-rt, stopped with SIGTERM and reaped on drop.
struct RtChild(Option<Child>);

impl RtChild {
    fn stop(&mut self) {
        if let Some(mut child) = self.0.take() {
            // SAFETY: kill(2) on a pid we started and have not reaped.
            unsafe {
                libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
            }
            let deadline = Instant::now() + Duration::from_secs(5);
            while matches!(child.try_wait(), Ok(None)) && Instant::now() < deadline {
                sleep_for(Duration::from_millis(10));
            }
            let _ = child.kill();
            let _ = child.wait();
        }
    }

    fn exited(&mut self) -> bool {
        self.0
            .as_mut()
            .is_none_or(|child| !matches!(child.try_wait(), Ok(None)))
    }
}

impl Drop for RtChild {
    fn drop(&mut self) {
        self.stop();
    }
}

fn run(
    settings: &E2eSettings,
    binary: &std::path::Path,
    robot_placement: Applied,
) -> Result<E2e, BenchError> {
    let prefix = unique_tag("e2e");
    let names = ServiceNames::new(&prefix)
        .map_err(|error| BenchError::Peer(format!("bad service prefix {prefix}: {error:?}")))?;
    let node = open_node(&format!("{prefix}-robot"))?;
    let ports = RobotPorts {
        state: Publisher::for_topic(&node, &names)?,
        sense: Publisher::for_topic(&node, &names)?,
        grasp: Publisher::for_topic(&node, &names)?,
        state_ready: Notifier::create(&node, &names.robot_state_event(), &EventQos::LOCK_STEP)?,
        command_ready: Listener::create(&node, &names.command_event(), &EventQos::LOCK_STEP)?,
        command: Subscriber::for_topic(&node, &names)?,
    };

    let work_dir = &settings.rt.work_dir;
    let config = write_rt_config(work_dir, "bdg-rt-lock-step.toml", &settings.rt, None)?;
    let out_path = work_dir.join("bdg-rt-lock-step.stdout.log");
    let err_path = work_dir.join("bdg-rt-lock-step.stderr.log");
    let create = |path: &PathBuf| {
        File::create(path)
            .map_err(|error| BenchError::io(format!("cannot create {}", path.display()), error))
    };
    let child = plain_command(binary)
        .arg("--lock-step")
        .arg("--config")
        .arg(&config)
        .args(["--prefix", names.prefix()])
        .stdin(Stdio::null())
        .stdout(create(&out_path)?)
        .stderr(create(&err_path)?)
        .spawn()
        .map_err(|error| BenchError::io(format!("cannot start {}", binary.display()), error))?;
    let mut rt = RtChild(Some(child));

    let deadline = Instant::now() + Duration::from_secs(15);
    while !(ports.state.subscriber_count() >= 1
        && ports.sense.subscriber_count() >= 1
        && ports.grasp.subscriber_count() >= 1
        && ports.state_ready.listener_count() >= 1
        && ports.command_ready.notifier_count() >= 1
        && ports.command.publisher_count() >= 1)
    {
        if rt.exited() || Instant::now() > deadline {
            rt.stop();
            return Err(BenchError::Timeout(format!(
                "bdg-rt --lock-step never opened its ports:\n{}",
                std::fs::read_to_string(&err_path).unwrap_or_default()
            )));
        }
        sleep_for(Duration::from_millis(2));
    }
    ports.state.update_connections()?;
    ports.sense.update_connections()?;
    ports.grasp.update_connections()?;
    ports.state_ready.update_connections()?;
    ports.command.update_connections()?;

    let model = rig::model()?;
    let goal = rig::goal(&model)?;
    let mut robot = FakeRobot::with_object(&model, rig::FakeObject::DEFAULT_BOX);
    let grasp_at = settings.warmup + 10;
    let mut result = E2e {
        state_to_command_ns: Vec::with_capacity(settings.steps),
        round_trip_ns: Vec::with_capacity(settings.steps),
        per_state: Vec::new(),
        timeouts: 0,
        robot: robot_placement,
        rt_placement: String::new(),
        own_summary: None,
    };
    let mut timer = PeriodicTimer::new(Duration::from_micros(settings.interval_us));
    for step in 0..settings.steps + settings.warmup {
        timer.wait_next();
        if step == grasp_at {
            ports.grasp.publish(&rig::grasp_set(&goal, 1))?;
        }
        let (state, sense) = robot.state();
        ports.sense.publish(&sense)?;
        let mut stamp_ns = 0;
        ports.state.publish_in_place(|message| {
            *message = state;
            stamp_ns = monotonic_now_ns();
            message.header.stamp_ns = stamp_ns;
        })?;
        ports.state_ready.notify()?;
        let Some(command) = wait_command(&ports, state.header.seq)? else {
            result.timeouts += 1;
            if rt.exited() {
                break;
            }
            continue;
        };
        let received_ns = monotonic_now_ns();
        robot.follow_rad(&command.position_rad);
        if step < settings.warmup {
            continue;
        }
        let one_way = command.header.stamp_ns.saturating_sub(stamp_ns);
        result.state_to_command_ns.push(one_way);
        result
            .round_trip_ns
            .push(received_ns.saturating_sub(stamp_ns));
        if let Some(state) = ExecutorState::from_u32(command.executor_state) {
            match result.per_state.iter_mut().find(|(s, _)| *s == state) {
                Some((_, samples)) => samples.push(one_way),
                None => result.per_state.push((state, vec![one_way])),
            }
        }
    }
    rt.stop();
    let stdout = std::fs::read_to_string(&out_path).unwrap_or_default();
    result.own_summary = stdout
        .lines()
        .find(|line| line.contains(" cycles, "))
        .map(|line| line.trim().to_string());
    result.rt_placement = rt_placement(&std::fs::read_to_string(&err_path).unwrap_or_default());
    Ok(result)
}

/// The command for state `seq`, or None when none came within 200 ms.
fn wait_command(ports: &RobotPorts, seq: u64) -> Result<Option<JointCommand>, BenchError> {
    let deadline = Instant::now() + Duration::from_millis(200);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            return Ok(None);
        }
        match ports.command_ready.wait_timeout(left) {
            Ok(_) => {}
            Err(error) if error.is_interrupt() => {}
            Err(error) => return Err(error.into()),
        }
        if let Some(command) = ports.command.latest()? {
            if command.state_seq == seq {
                return Ok(Some(*command));
            }
        }
    }
}
