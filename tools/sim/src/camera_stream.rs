//! The head camera on its own thread. Once per published state the control loop asks
//! [`CameraStream::on_state`] whether a frame is due (15 Hz of simulated time by default: a phase
//! accumulator over the 50 Hz periods, so frames come 3 or 4 states apart) and, if so, hands a
//! [`CameraSnapshot`] of that physics instant to the render thread through a one-slot
//! [`crate::handoff`]: a few dozen poses copied, no allocation, no lock, no waiting. When the
//! thread is still busy with the previous frame the loop keeps its period and the frame is
//! skipped (counted). The thread renders the snapshot, stamps the `RgbdFrame` with the instant's
//! seq and stamp (those of its `JointState`, so perception and the recorder can line them up) and
//! publishes it, only while the frame service has a subscriber.
//!
//! The render thread runs SCHED_OTHER whatever its process runs (rendering is heavy; under
//! SCHED_FIFO it would starve its core), optionally pinned to a core of its own. In lock-step
//! the loop calls [`CameraStream::wait_rendered`] after handing a frame over, so no frame is
//! ever skipped there and the frames (seqs, noise, pixels) are the same on every run.

use std::sync::mpsc;
use std::thread::{self, JoinHandle};
use std::time::{Duration, Instant};

use bdg_model::sched::RtSetup;
use shm_schema::ports::{open_node_with, PortError, Publisher, SignalHandlingMode};
use shm_schema::{source, Header, RgbdFrame, ServiceNames};

use crate::camera::{CameraRenderer, CameraSnapshot};
use crate::handoff::{handoff, Consumer, Producer};
use crate::{SimWorld, CONTROL_PERIOD_S};

/// The control rate (50 Hz): the frame schedule's phase accumulator counts in these units.
pub const CONTROL_RATE_HZ: u32 = (1.0 / CONTROL_PERIOD_S + 0.5) as u32;

/// Why the camera stream could not run.
#[derive(Debug, thiserror::Error)]
pub enum CameraStreamError {
    /// A frame rate the 50 Hz schedule cannot give.
    #[error("camera frame rate {0} Hz is outside 1..={CONTROL_RATE_HZ}")]
    BadRate(u32),
    /// The operating system refused the thread.
    #[error("cannot start the camera thread: {0}")]
    Spawn(#[source] std::io::Error),
    /// The thread could not open its node or the frame service.
    #[error("camera thread: {0}")]
    Ports(#[from] PortError),
    /// The thread ended (panicked) while the simulator still ran.
    #[error("the camera thread died")]
    Died,
}

/// Which states get a frame: a phase accumulator, +`rate_hz` per state, a frame due whenever it
/// reaches [`CONTROL_RATE_HZ`]; the first state gets one.
#[derive(Clone, Copy, Debug)]
pub struct FrameSchedule {
    rate_hz: u32,
    phase: u32,
    due: u64,
}

impl FrameSchedule {
    /// `rate_hz` frames per second of simulated time, 1..=50.
    pub fn new(rate_hz: u32) -> Result<Self, CameraStreamError> {
        if !(1..=CONTROL_RATE_HZ).contains(&rate_hz) {
            return Err(CameraStreamError::BadRate(rate_hz));
        }
        Ok(FrameSchedule {
            rate_hz,
            phase: CONTROL_RATE_HZ - rate_hz,
            due: 0,
        })
    }

    /// Called once per published state: `Some(k)` when frame k (from 0) is due at it.
    pub fn on_state(&mut self) -> Option<u64> {
        self.phase += self.rate_hz;
        if self.phase < CONTROL_RATE_HZ {
            return None;
        }
        self.phase -= CONTROL_RATE_HZ;
        self.due += 1;
        Some(self.due - 1)
    }

    /// Frames due so far.
    pub fn due(&self) -> u64 {
        self.due
    }
}

/// Where and how the render thread runs.
#[derive(Clone, Copy, Debug, Default)]
pub struct CameraStreamConfig {
    /// Core to pin the render thread to (None: wherever the scheduler puts it).
    pub core: Option<usize>,
    /// Extra time the thread holds each frame it rendered before taking the next (tests: a slow
    /// camera, which must cost frames, never periods).
    pub extra_delay: Duration,
}

/// What [`CameraStream::on_state`] did with a state.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameOffer {
    /// No frame due at this state.
    NotDue,
    /// The snapshot went to the render thread.
    HandedOver,
    /// A frame was due but the render thread was still busy: skipped.
    SkippedBusy,
}

/// Counts of the render thread.
#[derive(Clone, Copy, Debug, Default)]
struct RenderCounts {
    sent: u64,
    unwatched: u64,
    failed: u64,
    render_total: Duration,
    render_worst: Duration,
}

/// What the camera did, for the report at exit.
#[derive(Clone, Debug, Default)]
pub struct CameraReport {
    /// Frames the schedule made due.
    pub due: u64,
    /// Due frames skipped because the render thread was busy.
    pub skipped_busy: u64,
    /// Frames rendered and published.
    pub sent: u64,
    /// Due frames not rendered: no subscriber.
    pub unwatched: u64,
    /// Frames whose publishing failed.
    pub failed: u64,
    /// Mean render + send time per frame sent, ms.
    pub render_mean_ms: f64,
    /// Worst render + send time, ms.
    pub render_worst_ms: f64,
    /// Whether the render thread panicked.
    pub thread_died: bool,
}

/// The render thread and the loop's end of the hand-off.
pub struct CameraStream {
    producer: Producer<CameraSnapshot>,
    thread: Option<JoinHandle<RenderCounts>>,
    schedule: FrameSchedule,
    skipped_busy: u64,
    placement: String,
    warnings: Vec<String>,
}

impl CameraStream {
    /// Starts the render thread for `world`'s camera, publishing on `names`' frame service, and
    /// waits until it is ready (its node and publisher open). Call before the loop.
    pub fn spawn(
        world: &SimWorld,
        names: &ServiceNames,
        rate_hz: u32,
        config: CameraStreamConfig,
    ) -> Result<Self, CameraStreamError> {
        let schedule = FrameSchedule::new(rate_hz)?;
        let (producer, consumer) = handoff(world.camera_snapshot());
        let renderer = world.camera_renderer();
        let names = names.clone();
        let (ready_tx, ready_rx) = mpsc::sync_channel(1);
        let thread = thread::Builder::new()
            .name("bdg-sim-camera".to_owned())
            .spawn(move || render_thread(consumer, renderer, &names, config, ready_tx))
            .map_err(CameraStreamError::Spawn)?;
        let (placement, warnings) = match ready_rx.recv() {
            Ok(Ok(ready)) => ready,
            Ok(Err(error)) => return Err(error),
            Err(_) => return Err(CameraStreamError::Died),
        };
        Ok(CameraStream {
            producer,
            thread: Some(thread),
            schedule,
            skipped_busy: 0,
            placement,
            warnings,
        })
    }

    /// "core 1, SCHED_OTHER": where the render thread runs.
    pub fn placement(&self) -> &str {
        &self.placement
    }

    /// What the render thread could not set up (pinning), for people.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Called once per published state (seq `seq`, stamped `stamp_ns`): when a frame is due,
    /// hands the world's camera snapshot to the render thread, or skips the frame if it is still
    /// busy. Never blocks, never allocates. An error only when the render thread died.
    pub fn on_state(
        &mut self,
        world: &SimWorld,
        seq: u64,
        stamp_ns: u64,
    ) -> Result<FrameOffer, CameraStreamError> {
        let Some(noise_frame) = self.schedule.on_state() else {
            return Ok(FrameOffer::NotDue);
        };
        let handed = self.producer.try_hand_over(|snapshot| {
            world.snapshot_camera(snapshot);
            snapshot.seq = seq;
            snapshot.stamp_ns = stamp_ns;
            snapshot.noise_frame = noise_frame;
        });
        if handed {
            return Ok(FrameOffer::HandedOver);
        }
        if self.producer.consumer_gone() {
            return Err(CameraStreamError::Died);
        }
        self.skipped_busy += 1;
        Ok(FrameOffer::SkippedBusy)
    }

    /// Blocks until the render thread is done with the frame handed over last (published, or
    /// dropped for want of a subscriber). Lock-step only: never in a real-time loop.
    pub fn wait_rendered(&self) -> Result<(), CameraStreamError> {
        if self.producer.wait_free() {
            Ok(())
        } else {
            Err(CameraStreamError::Died)
        }
    }

    /// Stops the render thread (after the frame in hand) and returns the counts.
    pub fn finish(mut self) -> CameraReport {
        let thread = self.thread.take();
        let (due, skipped_busy) = (self.schedule.due(), self.skipped_busy);
        // Dropping the producer ends the thread's loop.
        drop(self);
        let (counts, thread_died) = match thread.map(JoinHandle::join) {
            Some(Ok(counts)) => (counts, false),
            Some(Err(_)) | None => (RenderCounts::default(), true),
        };
        let ms = |d: Duration| d.as_secs_f64() * 1e3;
        CameraReport {
            due,
            skipped_busy,
            sent: counts.sent,
            unwatched: counts.unwatched,
            failed: counts.failed,
            render_mean_ms: if counts.sent > 0 {
                ms(counts.render_total) / counts.sent as f64
            } else {
                0.0
            },
            render_worst_ms: ms(counts.render_worst),
            thread_died,
        }
    }
}

/// What the render thread reports once ready: its placement and warnings, or why it cannot run.
type Ready = Result<(String, Vec<String>), CameraStreamError>;

/// Keeps SIGINT and SIGTERM off the calling thread: they must reach the loop's thread, whose
/// waits they interrupt (a process signal goes to any thread that does not block it).
fn block_stop_signals() -> std::io::Result<()> {
    // SAFETY: sigset_t is plain data, initialised by sigemptyset before use; pthread_sigmask
    // only changes the calling thread's mask.
    let rc = unsafe {
        let mut set: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGINT);
        libc::sigaddset(&mut set, libc::SIGTERM);
        libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut())
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(std::io::Error::from_raw_os_error(rc))
    }
}

/// Drops the calling thread to SCHED_OTHER (threads inherit their creator's policy).
fn become_sched_other() -> std::io::Result<()> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: a valid policy and parameter; pid 0 is the calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

fn render_thread(
    mut consumer: Consumer<CameraSnapshot>,
    mut renderer: CameraRenderer,
    names: &ServiceNames,
    config: CameraStreamConfig,
    ready: mpsc::SyncSender<Ready>,
) -> RenderCounts {
    let mut counts = RenderCounts::default();
    let mut warnings = Vec::new();
    if let Err(error) = block_stop_signals() {
        warnings.push(format!(
            "camera thread could not block SIGINT/SIGTERM: {error}"
        ));
    }
    if let Err(error) = become_sched_other() {
        warnings.push(format!(
            "camera thread could not drop to SCHED_OTHER: {error}"
        ));
    }
    let pinning = RtSetup {
        core: config.core,
        ..RtSetup::NONE
    }
    .apply();
    warnings.extend(
        pinning
            .warnings
            .iter()
            .map(|w| format!("camera thread: {w}")),
    );
    let placement = format!(
        "{}, SCHED_OTHER",
        pinning
            .pinned_core
            .map_or("unpinned".to_owned(), |core| format!("core {core}"))
    );
    let opened = open_node_with("bdg-sim-camera", SignalHandlingMode::Disabled).and_then(|node| {
        let publisher = Publisher::<RgbdFrame>::for_topic(&node, names)?;
        publisher.update_connections()?;
        Ok((node, publisher))
    });
    let (_node, publisher) = match opened {
        Ok(ports) => {
            // The spawner waits for this message; if it is gone there is nobody to serve.
            if ready.send(Ok((placement, warnings))).is_err() {
                return counts;
            }
            ports
        }
        Err(error) => {
            let _ = ready.send(Err(error.into()));
            return counts;
        }
    };
    while consumer.take(|snapshot| {
        if publisher.subscriber_count() == 0 {
            counts.unwatched += 1;
            return;
        }
        let started = Instant::now();
        let sent = publisher.publish_in_place(|frame| {
            renderer.render(snapshot, frame);
            // A frame that fails to send leaves no gap: the next one takes its index.
            frame.frame_index = counts.sent + 1;
            frame.header = Header {
                seq: snapshot.seq,
                stamp_ns: snapshot.stamp_ns,
                source: source::SIMULATOR,
                reserved: 0,
            };
        });
        let took = started.elapsed();
        match sent {
            Ok(()) => {
                counts.sent += 1;
                counts.render_total += took;
                counts.render_worst = counts.render_worst.max(took);
            }
            Err(error) => {
                counts.failed += 1;
                if counts.failed <= 10 {
                    tracing::warn!("camera frame of state {} not sent: {error}", snapshot.seq);
                }
            }
        }
        if !config.extra_delay.is_zero() {
            thread::sleep(config.extra_delay);
        }
    }) {}
    counts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifteen_hertz_is_a_frame_every_third_or_fourth_state_from_the_first() {
        let mut schedule = FrameSchedule::new(15).expect("valid rate");
        let due: Vec<u64> = (1..=101u64)
            .filter(|_| schedule.on_state().is_some())
            .collect();
        assert_eq!(due.len(), 31, "1 + 100 · 15/50");
        assert_eq!(due[0], 1, "the first state gets a frame");
        assert!(due.windows(2).all(|w| w[1] - w[0] == 3 || w[1] - w[0] == 4));
        assert_eq!(schedule.due(), 31);
        let mut every = FrameSchedule::new(50).expect("valid rate");
        assert!((0..10).all(|_| every.on_state().is_some()));
        assert!(FrameSchedule::new(0).is_err());
        assert!(FrameSchedule::new(51).is_err());
    }
}
