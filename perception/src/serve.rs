//! The perception process's loop, as a function: subscribe the head camera's `RgbdFrame`s and
//! publish one `ObjectCloud` per frame processed (newest frame first; frames that arrive while
//! one is processed are skipped), built in place in shared memory. A bad frame is reported in
//! the cloud's status and counted, never fatal.
//!
//! `bdg-perception` runs it as its whole process; `bdg-inference --perception` runs exactly the
//! same on a thread of its own beside synthesis, so the cloud is still published on its
//! service for the recorder and replay either way.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use shm_schema::ports::{open_node, PortError, Publisher, Subscriber};
use shm_schema::{
    monotonic_now_ns, source, CloudStatus, Header, ObjectCloud, RgbdFrame, ServiceNames,
};

use crate::{check_fresh, fill_object_cloud, Perceived, Perception, PerceptionError};

/// How the loop runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServeOptions {
    /// Stop after this many frames (tests).
    pub max_frames: Option<u64>,
    /// Frames older than this (CLOCK_MONOTONIC stamp) are answered with StaleFrame, ms.
    pub max_frame_age_ms: Option<f64>,
    /// How often to look for a new frame.
    pub poll: Duration,
    /// The CPU core the caller pinned the thread to, for the start-up line.
    pub core: Option<usize>,
}

impl Default for ServeOptions {
    fn default() -> Self {
        ServeOptions {
            max_frames: None,
            max_frame_age_ms: None,
            poll: Duration::from_millis(1),
            core: None,
        }
    }
}

/// Frames per outcome, and compute time.
#[derive(Debug, Default)]
pub struct ServeStats {
    /// Frames processed.
    pub frames: u64,
    /// Frames per [`CloudStatus`] (by its wire value).
    pub by_status: [u64; 7],
    /// Port errors (the first is printed, the rest counted).
    pub port_errors: u64,
    /// The last port error.
    pub last_port_error: Option<PortError>,
    compute_total: Duration,
    compute_worst: Duration,
}

const STATUS_NAMES: [&str; 7] = [
    "valid",
    "no_object",
    "all_depth_invalid",
    "bad_intrinsics",
    "mask_too_small",
    "stale",
    "bad_camera_pose",
];

impl ServeStats {
    fn record(&mut self, status: CloudStatus, compute: Duration) {
        self.frames += 1;
        if let Some(n) = self.by_status.get_mut(status as usize) {
            *n += 1;
        }
        self.compute_total += compute;
        self.compute_worst = self.compute_worst.max(compute);
    }

    fn port_error(&mut self, error: PortError) {
        self.port_errors += 1;
        if self.last_port_error.is_none() {
            eprintln!("bdg-perception: warning: {error} (further port errors are only counted)");
        }
        self.last_port_error = Some(error);
    }

    /// One line: frames by outcome, port errors, compute mean and worst.
    pub fn summary(&self) -> String {
        let statuses: Vec<String> = STATUS_NAMES
            .iter()
            .zip(self.by_status)
            .map(|(name, n)| format!("{name} {n}"))
            .collect();
        let mean_ms = if self.frames > 0 {
            self.compute_total.as_secs_f64() * 1e3 / self.frames as f64
        } else {
            0.0
        };
        format!(
            "frames {}, {}, port errors {}, compute mean {:.2} ms, worst {:.2} ms",
            self.frames,
            statuses.join(", "),
            self.port_errors,
            mean_ms,
            self.compute_worst.as_secs_f64() * 1e3
        )
    }
}

/// Why [`serve`] returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stopped {
    /// SIGINT/SIGTERM (iceoryx2's handler), or the caller's stop flag.
    Stopped,
    /// [`ServeOptions::max_frames`] frames were processed.
    MaxFrames,
}

impl Stopped {
    /// For the summary line.
    pub fn name(self) -> &'static str {
        match self {
            Stopped::Stopped => "stopped",
            Stopped::MaxFrames => "max frames",
        }
    }
}

/// Perceive one frame; a failure becomes a cloud with the failure's status.
fn process(perception: &Perception, frame: &RgbdFrame, max_age_ms: Option<f64>) -> Perceived {
    let result = match max_age_ms {
        Some(max_age_ms) => check_fresh(frame, monotonic_now_ns(), max_age_ms),
        None => Ok(()),
    }
    .and_then(|()| perception.perceive(frame));
    match result {
        Ok(perceived) => perceived,
        Err(error) => {
            log_when_it_changes(frame.header.seq, &error);
            Perceived::failed(frame.header.seq, &error)
        }
    }
}

/// Log a failure when its kind changes from the previous failure's, so a stream of identical
/// bad frames at 15 Hz logs once.
fn log_when_it_changes(seq: u64, error: &PerceptionError) {
    use std::sync::atomic::AtomicU32;
    static LAST: AtomicU32 = AtomicU32::new(u32::MAX);
    let status = error.cloud_status() as u32;
    if LAST.swap(status, Ordering::Relaxed) != status {
        eprintln!("bdg-perception: frame {seq}: {error}");
    }
}

/// Run the perception loop on this thread until SIGINT/SIGTERM, `stop`, or
/// `options.max_frames`. Opens its own node (iceoryx2 ports belong to one thread).
pub fn serve(
    perception: &Perception,
    names: &ServiceNames,
    options: &ServeOptions,
    stop: &AtomicBool,
) -> Result<(Stopped, ServeStats), PortError> {
    // iceoryx2's handler catches SIGINT/SIGTERM; `node.wait` then returns an error.
    let node = open_node("bdg-perception")?;
    let frames = Subscriber::<RgbdFrame>::for_topic(&node, names)?;
    let clouds = Publisher::<ObjectCloud>::for_topic(&node, names)?;
    eprintln!(
        "bdg-perception: '{}' -> '{}', segmenter {}, {} points, core {}",
        frames.service(),
        clouds.service(),
        perception.segmenter_name(),
        perception.config().downsample.target_points,
        options
            .core
            .map_or("unpinned".to_string(), |core| core.to_string()),
    );

    let mut stats = ServeStats::default();
    let mut seq = 0u64;
    let stopped = loop {
        if node.wait(options.poll).is_err() || stop.load(Ordering::Relaxed) {
            break Stopped::Stopped;
        }
        let frame = match frames.latest() {
            Ok(Some(frame)) => frame,
            Ok(None) => continue,
            Err(error) => {
                stats.port_error(error);
                continue;
            }
        };
        let started = Instant::now();
        let perceived = process(perception, &frame, options.max_frame_age_ms);
        drop(frame);
        seq += 1;
        let published = clouds.publish_in_place(|cloud| {
            cloud.header = Header::now(seq, source::PERCEPTION);
            fill_object_cloud(&perceived, cloud);
        });
        stats.record(perceived.status, started.elapsed());
        if let Err(error) = published {
            stats.port_error(error);
        }
        if options.max_frames.is_some_and(|max| stats.frames >= max) {
            break Stopped::MaxFrames;
        }
    };
    Ok((stopped, stats))
}
