//! The stack's processes and their arguments, built once from a [`StackConfig`] and the
//! demo's options: `bdg demo` and `bdg bench`'s frame → arm command row start exactly the
//! same bdg-sim, bdg-rt, bdg-perception and bdg-inference.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::config::StackConfig;

/// What a launch varies beyond the configuration.
#[derive(Debug, Clone, Copy)]
pub struct StackOptions<'a> {
    /// Service prefix of every process.
    pub prefix: &'a str,
    /// The launcher's analytic grasp from the simulator's object: no bdg-inference.
    pub scripted: bool,
    /// The checkpoint bdg-inference loads (`--model`); None: none passed, as for
    /// `[inference] synthesis = "analytic"`, which loads no model ([`learned_model`]).
    pub model: Option<&'a Path>,
    /// The learned pipeline's sampler (None: `[inference] sampler`).
    pub sampler: Option<&'a str>,
    /// Scene for the simulator (None: its built-in box).
    pub scene: Option<&'a Path>,
    /// Vendor URDF for bdg-rt and the ranking (None: the project's model).
    pub urdf: Option<&'a Path>,
    /// Simulator and executor in lock-step.
    pub lock_step: bool,
    /// Lock-step: bdg-sim renders camera frames only until the first grasp set has gone out
    /// (`--frames-until-goal`), for a trial whose goal is that set and that records nothing.
    pub frames_until_goal: bool,
    /// Scripted only: no bdg-perception.
    pub no_perception: bool,
    /// Learned: the object cloud comes from the launcher (full observation), so no
    /// perception runs, alone or inside bdg-inference.
    pub external_cloud: bool,
}

/// The per-launch folder holding the TOML each process reads; removed on drop.
#[derive(Debug)]
pub struct RunDir {
    path: PathBuf,
    rt: PathBuf,
    perception: PathBuf,
    inference: PathBuf,
}

impl RunDir {
    /// Create `$TMPDIR/{name}` and write bdg-rt's, bdg-perception's and bdg-inference's
    /// configuration into it (the effective one: `--disable` and the launcher's overrides in).
    pub fn create(name: &str, config: &StackConfig) -> Result<Self> {
        let path = std::env::temp_dir().join(name);
        std::fs::create_dir_all(&path)
            .with_context(|| format!("cannot create {}", path.display()))?;
        let write = |file: &str, text: String| -> Result<PathBuf> {
            let file = path.join(file);
            std::fs::write(&file, text)
                .with_context(|| format!("cannot write {}", file.display()))?;
            Ok(file)
        };
        Ok(RunDir {
            rt: write("rt.toml", config.rt_toml()?)?,
            perception: write("perception.toml", config.perception_toml()?)?,
            inference: write("inference.toml", config.inference_toml()?)?,
            path,
        })
    }

    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// bdg-rt's TOML in it.
    pub fn rt_path(&self) -> &Path {
        &self.rt
    }

    /// bdg-perception's TOML in it.
    pub fn perception_path(&self) -> &Path {
        &self.perception
    }

    /// bdg-inference's TOML in it.
    pub fn inference_path(&self) -> &Path {
        &self.inference
    }
}

impl Drop for RunDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.path);
    }
}

/// Every process of the stack in start order (bdg-sim, bdg-rt, then the grasp pipeline), with
/// its arguments.
pub fn processes(
    config: &StackConfig,
    options: &StackOptions,
    run_dir: &RunDir,
) -> Vec<(&'static str, Vec<String>)> {
    let launch = &config.launch;
    let prefix = options.prefix.to_string();
    let mut sim_args = vec!["--prefix".to_string(), prefix.clone()];
    let mut rt_args = vec![
        "--prefix".to_string(),
        prefix,
        "--config".to_string(),
        run_dir.rt.display().to_string(),
    ];
    if let Some(core) = launch.sim_core {
        sim_args.extend(["--core".to_string(), core.to_string()]);
    }
    if let Some(core) = launch.camera_core {
        sim_args.extend(["--camera-core".to_string(), core.to_string()]);
    }
    if let Some(priority) = launch.sim_fifo_priority {
        sim_args.extend(["--fifo-priority".to_string(), priority.to_string()]);
    }
    if let Some(core) = launch.rt_core {
        rt_args.extend(["--core".to_string(), core.to_string()]);
    }
    if let Some(scene) = options.scene {
        sim_args.extend(["--scene".to_string(), scene.display().to_string()]);
    }
    if let Some(urdf) = options.urdf {
        rt_args.extend(["--urdf".to_string(), urdf.display().to_string()]);
    }
    if options.lock_step {
        // Every lock-step launch is a trial that sends a goal (scripted or learned): the world
        // waits for it, so a trial is the same on a loaded machine.
        sim_args.extend(["--lock-step".to_string(), "--wait-for-goal".to_string()]);
        if options.frames_until_goal {
            sim_args.push("--frames-until-goal".to_string());
        }
        rt_args.push("--lock-step".to_string());
    }
    let mut all = vec![("bdg-sim", sim_args), ("bdg-rt", rt_args)];
    all.extend(pipeline(config, options, run_dir));
    all
}

/// The processes of the grasp pipeline besides bdg-sim and bdg-rt: bdg-perception alone
/// (scripted, unless `no_perception`), or bdg-perception and bdg-inference, or bdg-inference
/// with perception inside (`[launch] inference_with_perception`); `bdg up` starts the same.
pub(crate) fn pipeline(
    config: &StackConfig,
    options: &StackOptions,
    run_dir: &RunDir,
) -> Vec<(&'static str, Vec<String>)> {
    let launch = &config.launch;
    let mut perception_args = vec![
        "--prefix".to_string(),
        options.prefix.to_string(),
        "--config".to_string(),
        run_dir.perception.display().to_string(),
    ];
    if let Some(core) = launch.perception_core {
        perception_args.extend(["--core".to_string(), core.to_string()]);
    }
    if options.scripted {
        return if options.no_perception {
            Vec::new()
        } else {
            vec![("bdg-perception", perception_args)]
        };
    }
    // The synthesis (ddpm or the analytic baseline) reaches bdg-inference in its TOML.
    let mut inference_args = vec![
        "--prefix".to_string(),
        options.prefix.to_string(),
        "--config".to_string(),
        run_dir.inference.display().to_string(),
    ];
    if let Some(model) = options.model {
        inference_args.extend(["--model".to_string(), model.display().to_string()]);
    }
    if let Some(sampler) = options.sampler {
        inference_args.extend(["--sampler".to_string(), sampler.to_string()]);
    }
    if let Some(core) = launch.inference_core {
        inference_args.extend(["--core".to_string(), core.to_string()]);
    }
    if let Some(urdf) = options.urdf {
        inference_args.extend(["--urdf".to_string(), urdf.display().to_string()]);
    }
    if options.external_cloud {
        vec![("bdg-inference", inference_args)]
    } else if launch.inference_with_perception {
        inference_args.push("--perception".to_string());
        if let Some(core) = launch.perception_core {
            inference_args.extend(["--perception-core".to_string(), core.to_string()]);
        }
        vec![("bdg-inference", inference_args)]
    } else {
        vec![
            ("bdg-perception", perception_args),
            ("bdg-inference", inference_args),
        ]
    }
}

/// The checkpoint bdg-inference needs for `config`'s synthesis: none for the analytic and
/// single-hand baselines (which load no model; an explicit one is refused rather than silently unused),
/// else [`checked_model`]'s.
pub fn learned_model(explicit: Option<&Path>, config: &StackConfig) -> Result<Option<PathBuf>> {
    let synthesis = config.inference.synthesis;
    if synthesis.needs_model() {
        return checked_model(explicit, config).map(Some);
    }
    match explicit {
        Some(path) => anyhow::bail!(
            "--model {}: synthesis {synthesis} (a baseline without DDPM) uses no checkpoint",
            path.display()
        ),
        None => Ok(None),
    }
}

/// The checkpoint the learned pipeline will run (`explicit`, else `[inference] model`, else
/// the shipped one), checked now (its JSON read and validated) so that a missing or bad model
/// stops the launch before any process starts.
pub fn checked_model(explicit: Option<&Path>, config: &StackConfig) -> Result<PathBuf> {
    let path = explicit
        .map(Path::to_path_buf)
        .or_else(|| config.inference.model.clone())
        .unwrap_or_else(bdg_inference::serve::shipped_model_path);
    bdg_inference::checkpoint::load_meta(&path).with_context(|| {
        format!(
            "model {}: the learned pipeline needs a checkpoint (give one with --model \
             FILE.safetensors, or run `bdg demo --scripted`)",
            path.display()
        )
    })?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;
    use bdg_inference::serve::Synthesis;

    #[test]
    fn the_analytic_synthesis_starts_bdg_inference_without_a_model_and_says_so_in_its_toml() {
        let (mut config, _) = StackConfig::load(None).expect("shipped");
        config.inference.synthesis = Synthesis::Analytic;
        assert_eq!(learned_model(None, &config).expect("no model needed"), None);
        let error = learned_model(Some(Path::new("m.safetensors")), &config).expect_err("unused");
        assert!(
            format!("{error:#}").contains("uses no checkpoint"),
            "{error:#}"
        );
        let run_dir = RunDir::create(&format!("bdg-stack-test-{}", std::process::id()), &config)
            .expect("dir");
        let options = StackOptions {
            prefix: "bdg-stack-test",
            scripted: false,
            model: None,
            sampler: None,
            scene: None,
            urdf: None,
            lock_step: true,
            frames_until_goal: false,
            no_perception: false,
            external_cloud: false,
        };
        let processes = processes(&config, &options, &run_dir);
        let (_, inference) = processes
            .iter()
            .find(|(name, _)| *name == "bdg-inference")
            .expect("bdg-inference starts");
        assert!(
            !inference.iter().any(|arg| arg == "--model"),
            "{inference:?}"
        );
        let text = std::fs::read_to_string(&run_dir.inference).expect("inference.toml");
        assert!(text.contains("synthesis = \"analytic\""), "{text}");
        // Scripted: no bdg-inference whatever the synthesis.
        let scripted = StackOptions {
            scripted: true,
            ..options
        };
        let names: Vec<&str> = super::processes(&config, &scripted, &run_dir)
            .iter()
            .map(|(name, _)| *name)
            .collect();
        assert!(!names.contains(&"bdg-inference"), "{names:?}");
    }

    #[test]
    fn frames_stop_after_the_goal_only_when_asked_and_only_in_lock_step() {
        let (config, _) = StackConfig::load(None).expect("shipped");
        let run_dir = RunDir::create(&format!("bdg-stack-frames-{}", std::process::id()), &config)
            .expect("dir");
        let sim_args = |lock_step: bool, frames_until_goal: bool| -> Vec<String> {
            let options = StackOptions {
                prefix: "bdg-stack-frames",
                scripted: false,
                model: None,
                sampler: None,
                scene: None,
                urdf: None,
                lock_step,
                frames_until_goal,
                no_perception: false,
                external_cloud: false,
            };
            processes(&config, &options, &run_dir)
                .into_iter()
                .find(|(name, _)| *name == "bdg-sim")
                .expect("bdg-sim starts")
                .1
        };
        let flag = "--frames-until-goal".to_string();
        assert!(sim_args(true, true).contains(&flag));
        assert!(!sim_args(true, false).contains(&flag));
        // bdg-sim refuses the flag without --wait-for-goal, which only lock-step passes.
        assert!(!sim_args(false, true).contains(&flag));
    }
}
