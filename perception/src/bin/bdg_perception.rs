//! `bdg-perception`: subscribes the head camera's `RgbdFrame`s and publishes one `ObjectCloud`
//! per frame processed (newest frame first; frames that arrive while one is processed are
//! skipped), built in place in shared memory. A bad frame is reported in the cloud's status and
//! counted, never fatal. Runs until SIGINT/SIGTERM (or `--max-frames`) and prints a one-line
//! summary.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use clap::Parser;
use serde::Deserialize;

use bdg_perception::{check_fresh, fill_object_cloud, Perceived, Perception, PerceptionConfig};
use shm_schema::ports::{open_node, PortError, Publisher, Subscriber};
use shm_schema::{
    monotonic_now_ns, source, CloudStatus, Header, ObjectCloud, RgbdFrame, ServiceNames,
};

/// The perception process of the bimanual grasp stack.
#[derive(Debug, Parser)]
#[command(name = "bdg-perception", version, about)]
struct Args {
    /// TOML with a `[perception]` table (bdg_perception::PerceptionConfig); other tables are
    /// ignored.
    #[arg(long, value_name = "FILE.toml")]
    config: Option<PathBuf>,
    /// Service prefix (else $BDG_SERVICE_PREFIX, else "bdg").
    #[arg(long, value_name = "P")]
    prefix: Option<String>,
    /// Pin the process to this CPU core.
    #[arg(long, value_name = "N")]
    core: Option<usize>,
    /// Exit after this many frames (tests).
    #[arg(long, value_name = "N")]
    max_frames: Option<u64>,
    /// Frames older than this (CLOCK_MONOTONIC stamp) are answered with StaleFrame.
    #[arg(long, value_name = "MS")]
    max_frame_age_ms: Option<f64>,
    /// How often to look for a new frame, ms.
    #[arg(long, value_name = "MS", default_value_t = 1.0)]
    poll_ms: f64,
}

/// The part of the stack's TOML this process reads.
#[derive(Debug, Default, Deserialize)]
struct FileConfig {
    #[serde(default)]
    perception: PerceptionConfig,
}

/// Frames per outcome, and compute time.
#[derive(Debug, Default)]
struct Stats {
    frames: u64,
    by_status: [u64; 6],
    port_errors: u64,
    last_port_error: Option<PortError>,
    compute_total: Duration,
    compute_worst: Duration,
}

const STATUS_NAMES: [&str; 6] = [
    "valid",
    "no_object",
    "all_depth_invalid",
    "bad_intrinsics",
    "mask_too_small",
    "stale",
];

impl Stats {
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

    fn summary(&self) -> String {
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

fn load_config(path: Option<&PathBuf>) -> Result<PerceptionConfig> {
    let Some(path) = path else {
        return Ok(PerceptionConfig::default());
    };
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read the config {}", path.display()))?;
    let file: FileConfig = toml::from_str(&text)
        .with_context(|| format!("cannot parse [perception] in {}", path.display()))?;
    Ok(file.perception)
}

fn pin_to_core(core: usize) -> Result<()> {
    let ids = core_affinity::get_core_ids().context("cannot list the CPU cores")?;
    let Some(id) = ids.into_iter().find(|id| id.id == core) else {
        bail!("core {core} does not exist");
    };
    if !core_affinity::set_for_current(id) {
        bail!("cannot pin to core {core}");
    }
    Ok(())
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
            eprintln_rate_limited(frame.header.seq, &error);
            Perceived::failed(frame.header.seq, &error)
        }
    }
}

/// Log a failure when its kind changes from the previous failure's, so a stream of identical
/// bad frames at 15 Hz logs once.
fn eprintln_rate_limited(seq: u64, error: &bdg_perception::PerceptionError) {
    use std::sync::atomic::{AtomicU32, Ordering};
    static LAST: AtomicU32 = AtomicU32::new(u32::MAX);
    let status = error.cloud_status() as u32;
    if LAST.swap(status, Ordering::Relaxed) != status {
        eprintln!("bdg-perception: frame {seq}: {error}");
    }
}

fn main() -> Result<()> {
    let args = Args::parse();
    let config = load_config(args.config.as_ref())?;
    let perception = Perception::new(config).context("invalid [perception] config")?;
    let names = match &args.prefix {
        Some(prefix) => ServiceNames::new(prefix),
        None => ServiceNames::from_env(),
    }
    .context("invalid service prefix (letters, digits, '_', '-', '/'; at most 64)")?;
    if !(args.poll_ms > 0.0 && args.poll_ms <= 1000.0) {
        bail!("--poll-ms {} is outside (0, 1000]", args.poll_ms);
    }
    let poll = Duration::from_secs_f64(args.poll_ms * 1e-3);
    if let Some(core) = args.core {
        if let Err(error) = pin_to_core(core) {
            eprintln!("bdg-perception: warning: {error:#}; running unpinned");
        }
    }

    // iceoryx2's handler catches SIGINT/SIGTERM; `node.wait` then returns an error.
    let node = open_node("bdg-perception")?;
    let frames = Subscriber::<RgbdFrame>::for_topic(&node, &names)?;
    let clouds = Publisher::<ObjectCloud>::for_topic(&node, &names)?;
    eprintln!(
        "bdg-perception: '{}' -> '{}', segmenter {}, {} points, core {}",
        frames.service(),
        clouds.service(),
        perception.segmenter_name(),
        perception.config().downsample.target_points,
        args.core
            .map_or("unpinned".to_string(), |core| core.to_string()),
    );

    let mut stats = Stats::default();
    let mut seq = 0u64;
    let reason = loop {
        if node.wait(poll).is_err() {
            break "stopped";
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
        let perceived = process(&perception, &frame, args.max_frame_age_ms);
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
        if args.max_frames.is_some_and(|max| stats.frames >= max) {
            break "max frames";
        }
    };
    println!("bdg-perception: {reason}: {}", stats.summary());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stack_toml_is_read_for_its_perception_table_only() {
        let text = "[launch]\nrt_core = 1\n[executor]\nhold_s = 2.0\n\
                    [perception.downsample]\ntarget_points = 1024\n";
        let file: FileConfig = toml::from_str(text).expect("parses");
        assert_eq!(file.perception.downsample.target_points, 1024);
        let file: FileConfig = toml::from_str("[rt]\nlock_memory = true\n").expect("parses");
        assert_eq!(file.perception, PerceptionConfig::default());
    }
}
