//! How `bdg bench` starts the learned stack for its frame → first arm command row: `bdg
//! demo`'s own launch ([`crate::stack`]) in real time, in either shape of the pipeline.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use bdg_benches::grasp_latency::{RunningStack, Shape, StackStarter};

use crate::config::StackConfig;
use crate::stack::{self, checked_model, RunDir, StackOptions};
use crate::supervisor::Supervisor;

/// The configuration, model and sampler every launch of the row uses.
#[derive(Debug)]
pub struct DemoStacks {
    config: StackConfig,
    config_name: String,
    model: PathBuf,
    sampler: Option<String>,
}

impl DemoStacks {
    /// Check the configuration, the model and the sampler now, before the bench starts
    /// measuring anything.
    pub fn new(
        config: Option<&Path>,
        model: Option<&Path>,
        sampler: Option<String>,
    ) -> Result<Self> {
        let (config, config_name) = StackConfig::load(config)?;
        config.executor.validate()?;
        if let Some(sampler) = &sampler {
            sampler
                .parse::<bdg_inference::Sampler>()
                .context("bad --grasp-sampler")?;
        }
        let model = checked_model(model, &config).context("--grasp-model")?;
        Ok(DemoStacks {
            config,
            config_name,
            model,
            sampler,
        })
    }

    fn launch(&self, shape: Shape, prefix: &str, log: &Path) -> Result<Running> {
        let mut config = self.config.clone();
        config.launch.inference_with_perception = shape == Shape::OneProcess;
        let run_dir = RunDir::create(prefix, &config)?;
        let log = std::fs::File::create(log)
            .with_context(|| format!("cannot create {}", log.display()))?;
        let mut supervisor = Supervisor::for_bench(log);
        let options = StackOptions {
            prefix,
            scripted: false,
            model: Some(&self.model),
            sampler: self.sampler.as_deref(),
            scene: None,
            urdf: None,
            lock_step: false,
            frames_until_goal: false,
            no_perception: false,
            external_cloud: false,
        };
        for (binary, args) in stack::processes(&config, &options, &run_dir) {
            supervisor.spawn(binary, &args)?;
        }
        Ok(Running {
            supervisor,
            _run_dir: run_dir,
        })
    }
}

/// One launch; its processes stop (and its folder goes) when it is dropped.
struct Running {
    // Declared first: the processes stop before their configuration files are removed.
    supervisor: Supervisor,
    _run_dir: RunDir,
}

impl RunningStack for Running {
    fn exited(&mut self) -> Option<String> {
        self.supervisor
            .exited()
            .map(|(name, status)| format!("{name} exited unexpectedly ({status})"))
    }
}

impl StackStarter for DemoStacks {
    fn start(
        &self,
        shape: Shape,
        prefix: &str,
        log: &Path,
    ) -> Result<Box<dyn RunningStack>, String> {
        self.launch(shape, prefix, log)
            .map(|running| Box::new(running) as Box<dyn RunningStack>)
            .map_err(|error| format!("{error:#}"))
    }

    fn describe(&self) -> String {
        let inference = &self.config.inference;
        format!(
            "`bdg demo`'s launch, configuration {}, model `{}`, sampler {}, {} candidates",
            self.config_name,
            self.model.display(),
            self.sampler.as_deref().unwrap_or(&inference.sampler),
            inference.candidates
        )
    }
}
