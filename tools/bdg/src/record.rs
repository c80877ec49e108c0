//! `bdg record` (record a stack that is already running, in this process) and the launcher's
//! side of `bdg demo --record`: start `bdg-record` before the stack, wait until its subscribers
//! exist, stop it cleanly (SIGTERM, then wait while it finishes the file) at the end.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use bdg_model::sched::RtSetup;
use bdg_model::signal::install_stop_handler;
use bdg_record::cli::{recorder_options, RecordArgs as RecorderInputs};
use bdg_record::recorder::record;

use crate::config::StackConfig;
use crate::supervisor::binary_dir;

/// Options of `bdg record`.
#[derive(clap::Args, Debug, Clone)]
pub struct RecordArgs {
    /// Service prefix of the running stack (`bdg demo` prints it).
    #[arg(long)]
    pub prefix: String,
    /// The MCAP file to write.
    #[arg(long, value_name = "FILE.mcap")]
    pub out: PathBuf,
    /// Core to pin the recorder to (default: `[launch] record_core` of the configuration, else 0).
    #[arg(long, value_name = "N")]
    pub core: Option<usize>,
    /// The scene the simulator runs (kept in the metadata, drawn in 3D).
    #[arg(long, value_name = "FILE.toml")]
    pub scene: Option<PathBuf>,
    /// The stack configuration the stack runs with (kept in the metadata; replay uses it).
    #[arg(long, value_name = "FILE.toml")]
    pub config: Option<PathBuf>,
    /// A seed to note in the metadata.
    #[arg(long)]
    pub seed: Option<String>,
    /// The URDF bdg-rt plans with, if not the project's own.
    #[arg(long)]
    pub urdf: Option<PathBuf>,
}

/// Record until Ctrl-C (or SIGTERM), then finish the file.
pub fn run(args: &RecordArgs) -> Result<ExitCode> {
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let (config, _) = StackConfig::load(args.config.as_deref())?;
    let options = recorder_options(&RecorderInputs {
        prefix: Some(args.prefix.clone()),
        out: args.out.clone(),
        scene: args.scene.clone(),
        config: args.config.clone(),
        seed: args.seed.clone(),
        urdf: args.urdf.clone(),
    })?;
    let stop = install_stop_handler().context("cannot install the SIGINT/SIGTERM handler")?;
    let core = args.core.or(config.launch.record_core).unwrap_or(0);
    let placement = RtSetup {
        core: Some(core),
        ..RtSetup::NONE
    }
    .apply();
    for warning in &placement.warnings {
        eprintln!("bdg record: warning: {warning}");
    }
    let out = args.out.display().to_string();
    let report = record(options, stop, || {
        println!(
            "bdg record: recording '{}' to {out} ({}); Ctrl-C stops and finishes the file",
            args.prefix,
            placement.placement()
        );
    })?;
    println!(
        "bdg record: wrote {out}: {} messages, {:.1} MB, {} lost or dropped",
        report.written_messages,
        report.file_bytes as f64 / 1e6,
        report.stats.total_lost()
    );
    Ok(ExitCode::SUCCESS)
}

/// A `bdg-record` started by the launcher.
pub struct RecorderChild {
    child: Option<Child>,
    out: PathBuf,
    /// Passes the recorder's lines through; ends when it exits.
    lines: Option<std::thread::JoinHandle<()>>,
}

/// How long `bdg-record` may take to open its ports.
const READY_TIMEOUT: Duration = Duration::from_secs(30);
/// How long it may take to write what it holds and finish the file after SIGTERM.
const FINISH_TIMEOUT: Duration = Duration::from_secs(120);

impl RecorderChild {
    /// Start `bdg-record` for a launch: the stack's effective configuration written beside the
    /// processes' (`stack.toml` in `run_dir`) and named in the recording with the scene and URDF.
    pub fn start_for_stack(
        prefix: &str,
        out: &Path,
        config: &StackConfig,
        run_dir: &Path,
        scene: Option<&Path>,
        urdf: Option<&Path>,
    ) -> Result<Self> {
        let stack_config = run_dir.join("stack.toml");
        std::fs::write(&stack_config, config.stack_toml()?)
            .with_context(|| format!("cannot write {}", stack_config.display()))?;
        Self::start(
            prefix,
            out,
            config.launch.record_core.unwrap_or(0),
            Some(&stack_config),
            scene,
            urdf,
        )
    }

    /// Start `bdg-record` on `prefix` writing `out`, and return once its subscribers exist
    /// (it prints its ready line then). Its output lines are passed through.
    pub fn start(
        prefix: &str,
        out: &Path,
        core: usize,
        config: Option<&Path>,
        scene: Option<&Path>,
        urdf: Option<&Path>,
    ) -> Result<Self> {
        let binary = binary_dir()?.join("bdg-record");
        if !binary.exists() {
            bail!(
                "{} not found next to bdg: build the workspace first (cargo build --release --workspace)",
                binary.display()
            );
        }
        let mut command = Command::new(&binary);
        command
            .args(["--prefix", prefix, "--core", &core.to_string()])
            .arg("--out")
            .arg(out);
        for (flag, path) in [("--config", config), ("--scene", scene), ("--urdf", urdf)] {
            if let Some(path) = path {
                command.arg(flag).arg(path);
            }
        }
        let mut child = command
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .spawn()
            .with_context(|| format!("cannot start {}", binary.display()))?;
        let stdout = child.stdout.take().context("bdg-record has no stdout")?;
        let (ready_tx, ready_rx) = mpsc::channel();
        let lines = std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                println!("{line}");
                if line.starts_with("bdg-record: ready") {
                    let _ = ready_tx.send(());
                }
            }
        });
        let mut recorder = RecorderChild {
            child: Some(child),
            out: out.to_path_buf(),
            lines: Some(lines),
        };
        let started = Instant::now();
        loop {
            if ready_rx.recv_timeout(Duration::from_millis(50)).is_ok() {
                return Ok(recorder);
            }
            if let Some(child) = recorder.child.as_mut() {
                if let Ok(Some(status)) = child.try_wait() {
                    recorder.child = None;
                    bail!("bdg-record exited before it was ready ({status})");
                }
            }
            if started.elapsed() > READY_TIMEOUT {
                recorder.terminate(Duration::from_secs(3));
                bail!("bdg-record was not ready within {READY_TIMEOUT:?}");
            }
        }
    }

    /// SIGTERM, then wait up to `grace` (kill after that); the exit status if it exited.
    fn terminate(&mut self, grace: Duration) -> Option<std::process::ExitStatus> {
        let mut child = self.child.take()?;
        // SAFETY: kill(2) on our own child, not yet reaped.
        unsafe {
            libc::kill(child.id() as libc::pid_t, libc::SIGTERM);
        }
        let deadline = Instant::now() + grace;
        loop {
            match child.try_wait() {
                Ok(Some(status)) => return Some(status),
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                _ => {
                    eprintln!("bdg: bdg-record did not finish within {grace:?}; killing it");
                    let _ = child.kill();
                    let _ = child.wait();
                    return None;
                }
            }
        }
    }

    /// Stop the recorder and wait until the file is finished.
    pub fn stop(mut self) -> Result<()> {
        let exit = self.terminate(FINISH_TIMEOUT);
        // Its last lines (what it wrote) before ours.
        if let Some(lines) = self.lines.take() {
            let _ = lines.join();
        }
        match exit {
            Some(status) if status.success() => Ok(()),
            Some(status) => bail!(
                "bdg-record failed ({status}); {} may be incomplete (`bdg recover` restores it)",
                self.out.display()
            ),
            None => bail!(
                "bdg-record was killed; {} is incomplete (`bdg recover` restores it)",
                self.out.display()
            ),
        }
    }
}

impl Drop for RecorderChild {
    fn drop(&mut self) {
        self.terminate(FINISH_TIMEOUT);
    }
}
