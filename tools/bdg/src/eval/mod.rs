//! `bdg eval`: the paper's protocol in simulation through the real processes — held-out
//! objects, placements drawn from each object's range, independent trials, one row per
//! variant — with the failure taxonomy, a bar chart, resumable and shardable
//! (`bdg eval merge` joins the parts into the table an unsharded run gives).

mod folder;
mod plan;
mod report;
mod run;
pub mod variant;

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use bdg_model::signal::install_stop_handler;
use bdg_sim::Split;
use indicatif::{ProgressBar, ProgressStyle};

use crate::config::StackConfig;
use crate::dataset_generate::load_catalogue;
use crate::stack::checked_model;
use crate::trial::Criterion;
use folder::{adopt_records, read_records, Settings};
use plan::{PlannedTrial, Shard, TrialRecord};
use run::{run_trial, TrialContext};

/// `bdg eval` and `bdg eval merge`.
#[derive(clap::Args, Debug, Clone)]
#[command(args_conflicts_with_subcommands = true)]
pub struct EvalArgs {
    /// `merge`: join shards.
    #[command(subcommand)]
    pub command: Option<EvalCommand>,
    /// Options of an evaluation run.
    #[command(flatten)]
    pub run: RunArgs,
}

/// Subcommands of `bdg eval`.
#[derive(clap::Subcommand, Debug, Clone)]
pub enum EvalCommand {
    /// Join the folders of `--shard I/N` runs into one evaluation (the same table an
    /// unsharded run gives).
    Merge(MergeArgs),
}

/// Options of `bdg eval merge`.
#[derive(clap::Args, Debug, Clone)]
pub struct MergeArgs {
    /// The shards' evaluation folders.
    #[arg(required = true)]
    pub parts: Vec<PathBuf>,
    /// The merged folder.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Options of an evaluation run.
#[derive(clap::Args, Debug, Clone)]
pub struct RunArgs {
    /// The evaluation folder: trials.jsonl (one record per finished trial; a run into a
    /// folder that holds one resumes it), table.md, table.json, chart.png, logs/.
    #[arg(long, value_name = "DIR", default_value = "eval")]
    pub out: PathBuf,
    /// Object set in the catalogue format (default: objects/catalogue.toml as shipped).
    #[arg(long, value_name = "FILE")]
    pub objects: Option<PathBuf>,
    /// Which objects of the set: test (the held-out split), train or all.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// Only these objects of the split, comma-separated (each keeps its own placements and
    /// seeds, so its figures equal its columns of a run over the whole split).
    #[arg(long, value_delimiter = ',', value_name = "NAMES")]
    pub only: Vec<String>,
    /// Placements per object, drawn from its range.
    #[arg(long, default_value_t = 5)]
    pub placements: usize,
    /// Independent trials per placement (different sampling and camera-noise seeds).
    #[arg(long, default_value_t = 3)]
    pub trials: usize,
    /// Variants (rows) to run, comma-separated (default: all; `--list-variants` shows them).
    #[arg(long, value_delimiter = ',')]
    pub variants: Vec<String>,
    /// Print the variants and exit.
    #[arg(long)]
    pub list_variants: bool,
    /// Seed of the placements and of every trial's seeds.
    #[arg(long, default_value_t = 2026)]
    pub seed: u64,
    /// Trials run at once (each its own set of processes, unpinned when more than one).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Two objects, one placement, one trial, three variants (full, no_squeeze, no_planning).
    #[arg(long)]
    pub quick: bool,
    /// Keep an MCAP per trial in DIR: the failures (so each can be replayed), all with
    /// `--record-all`.
    #[arg(long, value_name = "DIR")]
    pub record: Option<PathBuf>,
    /// With --record: keep the successes' recordings too.
    #[arg(long)]
    pub record_all: bool,
    /// Render every camera frame of a trial. By default (and never with --record) bdg-sim
    /// renders frames only until the trial's goal, the first grasp set, has gone out: nothing
    /// reads the later ones, and they were most of a trial's wall time.
    #[arg(long)]
    pub every_frame: bool,
    /// Run only part I of N (0-based) of the trial list; join the parts with `bdg eval merge`.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// The checkpoint (default: `[inference] model`, else the shipped one).
    #[arg(long, value_name = "FILE.safetensors")]
    pub model: Option<PathBuf>,
    /// Stack configuration before each variant's switches (default: config/bdg.toml as
    /// shipped).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Give up on one trial after this much wall-clock time, s (its cause: timeout).
    #[arg(long, default_value_t = 300.0)]
    pub wall_timeout_s: f64,
}

/// Which builds ran `records`: each revision (short) with its count of trials, most first.
fn builds(records: &[TrialRecord]) -> Vec<(String, usize)> {
    let mut counts: Vec<(String, usize)> = Vec::new();
    for record in records {
        let name = match record.revision.as_str() {
            "" => "unrecorded".to_string(),
            revision => revision.chars().take(10).collect(),
        };
        match counts.iter_mut().find(|(known, _)| *known == name) {
            Some((_, count)) => *count += 1,
            None => counts.push((name, 1)),
        }
    }
    counts.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    counts
}

fn header(settings: &Settings, criterion: &Criterion, records: &[TrialRecord]) -> String {
    let built: Vec<String> = builds(records)
        .iter()
        .map(|(revision, count)| format!("{revision} ({count})"))
        .collect();
    format!(
        "bdg eval — seed {}, objects {} ({}), {} placements × {} trials each, model {}; success = \
         lifted ≥ {:.0} cm above rest and held {:.0} s (object within {:.0} cm and {:.0}° of where \
         it sat in the hands when the hold began) within {:.0} s of the goal, executor Done. \
         Trials by build revision: {}.",
        settings.seed,
        settings.objects.join(", "),
        settings.objects_file,
        settings.placements,
        settings.trials,
        settings.model,
        criterion.lift_m * 100.0,
        criterion.hold_s,
        criterion.max_drift_m * 100.0,
        criterion.max_rotation_deg,
        criterion.deadline_s,
        built.join(", ")
    )
}

/// Run `bdg eval` (or `bdg eval merge`).
pub fn run(args: &EvalArgs) -> Result<ExitCode> {
    match &args.command {
        Some(EvalCommand::Merge(merge_args)) => merge(merge_args),
        None => evaluate(&args.run),
    }
}

fn evaluate(args: &RunArgs) -> Result<ExitCode> {
    if args.list_variants {
        for variant in variant::VARIANTS {
            println!("{:<18} {}", variant.name, variant.about);
        }
        return Ok(ExitCode::SUCCESS);
    }
    let (config, config_name) = StackConfig::load(args.config.as_deref())?;
    let (catalogue, objects_file) = load_catalogue(args.objects.as_deref())?;
    let mut objects: Vec<_> = match args.split.as_str() {
        "test" => catalogue.split(Split::Test).into_iter().cloned().collect(),
        "train" => catalogue.split(Split::Train).into_iter().cloned().collect(),
        "all" => catalogue.objects().to_vec(),
        other => bail!("--split {other}: use test, train or all"),
    };
    if objects.is_empty() {
        bail!("{objects_file} has no object in split '{}'", args.split);
    }
    if !args.only.is_empty() {
        objects = keep_only(objects, &args.only)
            .with_context(|| format!("--only: {objects_file}, split '{}'", args.split))?;
    }
    let (mut placements, mut trials) = (args.placements, args.trials);
    let mut names = args.variants.clone();
    if args.quick {
        objects.truncate(2);
        placements = 1;
        trials = 1;
        if names.is_empty() {
            names = variant::QUICK_VARIANTS
                .iter()
                .map(|s| s.to_string())
                .collect();
        }
    }
    if placements == 0 || trials == 0 || args.jobs == 0 {
        bail!("--placements, --trials and --jobs must be at least 1");
    }
    let variants = variant::select(&names)?;
    let shard = match &args.shard {
        Some(text) => text.parse::<Shard>()?,
        None => Shard::WHOLE,
    };
    let model = checked_model(args.model.as_deref(), &config)?;
    for variant in &variants {
        // A variant's own checkpoint is checked before any trial starts, as the main one is.
        checked_model(Some(&variant.model(&model)), &config)?;
    }
    let settings = Settings {
        objects_file,
        objects: objects.iter().map(|o| o.name.clone()).collect(),
        variants: variants.iter().map(|v| v.name.to_string()).collect(),
        placements,
        trials,
        seed: args.seed,
        model: model.display().to_string(),
        config: config_name,
    };
    let all = plan::plan(&objects, &variants, placements, trials, args.seed);
    let mine: Vec<PlannedTrial> = all.iter().filter(|t| shard.has(t.index)).cloned().collect();

    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let settings_path = args.out.join("settings.json");
    if settings_path.exists() {
        let text = std::fs::read_to_string(&settings_path)
            .with_context(|| format!("cannot read {}", settings_path.display()))?;
        let earlier: Settings = serde_json::from_str(&text).with_context(|| {
            format!(
                "{} is not an evaluation's settings",
                settings_path.display()
            )
        })?;
        if let Some(what) = settings.differs_from(&earlier) {
            bail!(
                "{} holds an evaluation with other {what} ({}): use another --out",
                args.out.display(),
                settings_path.display()
            );
        }
    }
    let records_path = args.out.join("trials.jsonl");
    let adopted = adopt_records(&args.out, &all)?;
    std::fs::write(&settings_path, serde_json::to_string_pretty(&settings)?)
        .with_context(|| format!("cannot write {}", settings_path.display()))?;
    let mut records: Vec<TrialRecord> = adopted
        .into_iter()
        .filter(|r| mine.iter().any(|t| r.answers(t)))
        .collect();
    let todo: Vec<&PlannedTrial> = mine
        .iter()
        .filter(|t| !records.iter().any(|r| r.answers(t)))
        .collect();
    if let Some(dir) = &args.record {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    println!(
        "bdg eval: {} trials ({} objects × {placements} placements × {trials} trials × {} variants{}), {} already done, {} jobs → {}",
        mine.len(),
        objects.len(),
        variants.len(),
        if shard == Shard::WHOLE { String::new() } else { format!(", shard {}/{}", shard.index, shard.count) },
        records.len(),
        args.jobs,
        args.out.display()
    );

    let interrupted =
        install_stop_handler().context("cannot install the SIGINT/SIGTERM handler")?;
    let context = TrialContext {
        config: &config,
        model: &model,
        out: &args.out,
        record: args.record.as_deref().map(|dir| (dir, args.record_all)),
        wall_timeout: Duration::from_secs_f64(args.wall_timeout_s.max(1.0)),
        unpinned: args.jobs > 1,
        every_frame: args.every_frame,
        interrupted,
    };
    let bar = ProgressBar::new(todo.len() as u64);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} trials, ETA {eta} — {msg}",
        )
        .context("progress bar template")?
        .progress_chars("=> "),
    );
    let started = Instant::now();
    let next = AtomicUsize::new(0);
    let mut appended = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&records_path)
        .with_context(|| format!("cannot write {}", records_path.display()))?;
    let (sender, receiver) = mpsc::channel::<Result<TrialRecord>>();
    let mut first_error = None;
    let mut successes = 0;
    let mut finished = 0;
    std::thread::scope(|scope| {
        for _ in 0..args.jobs.min(todo.len()) {
            let sender = sender.clone();
            let (next, todo, context) = (&next, &todo, &context);
            scope.spawn(move || loop {
                if context.interrupted.load(Ordering::SeqCst) {
                    break;
                }
                let index = next.fetch_add(1, Ordering::SeqCst);
                let Some(trial) = todo.get(index) else { break };
                let result = run_trial(trial, context);
                let stop = result.is_err();
                if sender.send(result).is_err() || stop {
                    break;
                }
            });
        }
        drop(sender);
        for result in receiver {
            match result {
                Ok(record) => {
                    finished += 1;
                    successes += usize::from(record.success);
                    let line = format!(
                        "{} {} placement {} trial {}: {} ({:.0} s)",
                        record.variant,
                        record.object,
                        record.placement_index,
                        record.trial,
                        match record.cause {
                            None => "success".to_string(),
                            Some(cause) => format!("failed: {}", cause.name()),
                        },
                        record.wall_s
                    );
                    if bar.is_hidden() {
                        println!("bdg eval: {line}");
                    } else {
                        bar.println(&line);
                    }
                    bar.inc(1);
                    bar.set_message(format!("{successes} of {finished} succeeded"));
                    let written = serde_json::to_string(&record)
                        .map_err(anyhow::Error::from)
                        .and_then(|json| Ok(writeln!(appended, "{json}")?));
                    if let Err(error) = written {
                        first_error.get_or_insert(error);
                        context.interrupted.store(true, Ordering::SeqCst);
                    }
                    records.push(record);
                }
                Err(error) => {
                    first_error.get_or_insert(error);
                    // Let the other workers finish their trial, then stop.
                    next.store(usize::MAX / 2, Ordering::SeqCst);
                }
            }
        }
    });
    bar.finish_and_clear();
    let wall_s = started.elapsed().as_secs_f64();
    let criterion = Criterion::default();
    let table = report::table(&records);
    table.write(&args.out, &header(&settings, &criterion, &records))?;
    let built = builds(&records);
    if built.len() > 1 {
        println!(
            "bdg eval: warning: the table mixes trials of {} builds ({}); this one is {}",
            built.len(),
            built
                .iter()
                .map(|(revision, count)| format!("{revision}: {count}"))
                .collect::<Vec<_>>()
                .join(", "),
            bdg_record::GIT_REVISION
        );
    }
    print!("{}\n{}", table.markdown(), table.timing_markdown());
    let per_minute = if wall_s > 0.0 {
        finished as f64 * 60.0 / wall_s
    } else {
        0.0
    };
    println!(
        "bdg eval: {finished} trials run now in {wall_s:.0} s ({per_minute:.1} trials per minute with --jobs {}); {} of {} planned trials recorded in {}; table.md, table.json and chart.png beside it",
        args.jobs,
        records.len(),
        mine.len(),
        records_path.display()
    );
    if let Some(error) = first_error {
        return Err(error.context("bdg eval stopped (run the same command again to resume)"));
    }
    if records.len() < mine.len() {
        println!("bdg eval: stopped; run the same command again to resume");
        return Ok(ExitCode::from(130));
    }
    Ok(ExitCode::SUCCESS)
}

fn merge(args: &MergeArgs) -> Result<ExitCode> {
    let mut settings: Option<Settings> = None;
    let mut records: Vec<TrialRecord> = Vec::new();
    for part in &args.parts {
        let path = part.join("settings.json");
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!("cannot read {} (not an evaluation folder?)", path.display())
        })?;
        let these: Settings = serde_json::from_str(&text)
            .with_context(|| format!("{} is not an evaluation's settings", path.display()))?;
        match &settings {
            Some(first) if *first != these => bail!(
                "{} was run with other settings than {}: not parts of one evaluation",
                part.display(),
                args.parts[0].display()
            ),
            Some(_) => {}
            None => settings = Some(these),
        }
        for record in read_records(&part.join("trials.jsonl"))? {
            match records.iter().find(|r| r.index == record.index) {
                Some(same) if same.seed != record.seed || same.variant != record.variant => bail!(
                    "{}: trial {} differs from another part's trial of that index",
                    part.display(),
                    record.index
                ),
                Some(_) => {}
                None => records.push(record),
            }
        }
    }
    let Some(settings) = settings else {
        bail!("no part given");
    };
    records.sort_by_key(|r| r.index);
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    std::fs::write(
        args.out.join("settings.json"),
        serde_json::to_string_pretty(&settings)?,
    )?;
    let mut lines = String::new();
    for record in &records {
        lines.push_str(&serde_json::to_string(record)?);
        lines.push('\n');
    }
    std::fs::write(args.out.join("trials.jsonl"), lines)?;
    let table = report::table(&records);
    table.write(
        &args.out,
        &header(&settings, &Criterion::default(), &records),
    )?;
    print!("{}", table.markdown());
    println!(
        "bdg eval merge: {} trials from {} parts → {}",
        records.len(),
        args.parts.len(),
        args.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The objects named in `only`, in the set's order; an unknown or repeated name is an error.
fn keep_only(
    objects: Vec<bdg_sim::CatalogueObject>,
    only: &[String],
) -> Result<Vec<bdg_sim::CatalogueObject>> {
    for (i, name) in only.iter().enumerate() {
        if only[..i].contains(name) {
            bail!("{name} is named twice");
        }
        if !objects.iter().any(|o| &o.name == name) {
            let known: Vec<&str> = objects.iter().map(|o| o.name.as_str()).collect();
            bail!("no object {name} (there are: {})", known.join(", "));
        }
    }
    Ok(objects
        .into_iter()
        .filter(|o| only.contains(&o.name))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn held_out() -> Vec<bdg_sim::CatalogueObject> {
        let (catalogue, _) = load_catalogue(None).expect("the shipped catalogue");
        catalogue.split(Split::Test).into_iter().cloned().collect()
    }

    #[test]
    fn only_keeps_the_named_objects_in_the_sets_order_and_refuses_unknown_or_repeated_names() {
        let all = held_out();
        let kept = keep_only(all.clone(), &["box_3".into(), "storage_box".into()]).expect("kept");
        let names: Vec<&str> = kept.iter().map(|o| o.name.as_str()).collect();
        assert_eq!(names, ["storage_box", "box_3"]);
        // The plan of a kept object is the one it has in the whole split.
        let variants = variant::select(&["full".to_string()]).expect("full");
        let whole = plan::plan(&all, &variants, 5, 3, 2026);
        let part = plan::plan(&kept, &variants, 5, 3, 2026);
        for trial in &part {
            assert!(
                whole.iter().any(|w| w.object == trial.object
                    && w.placement_index == trial.placement_index
                    && w.placement == trial.placement
                    && w.trial == trial.trial
                    && w.seed == trial.seed),
                "{trial:?} is not in the whole split's plan"
            );
        }
        let unknown = keep_only(all.clone(), &["box_9".into()]).expect_err("unknown");
        assert!(unknown.to_string().contains("no object box_9"), "{unknown}");
        let twice = keep_only(all, &["box_3".into(), "box_3".into()]).expect_err("repeated");
        assert!(
            twice.to_string().contains("box_3 is named twice"),
            "{twice}"
        );
    }

    #[test]
    fn the_header_counts_the_trials_of_each_build_and_the_unrecorded_ones() {
        let all = held_out();
        let variants = variant::select(&["full".to_string()]).expect("full");
        let plan = plan::plan(&all[..1], &variants, 2, 2, 2026);
        let mut records: Vec<TrialRecord> = plan.iter().map(TrialRecord::of).collect();
        assert!(records
            .iter()
            .all(|r| r.revision == bdg_record::GIT_REVISION));
        records[0].revision = "aaaaaaaaaaaaaaaaaaaa".into();
        records[1].revision = "aaaaaaaaaaaaaaaaaaaa".into();
        records[2].revision = String::new();
        let this: String = bdg_record::GIT_REVISION.chars().take(10).collect();
        assert_eq!(
            builds(&records),
            [
                ("aaaaaaaaaa".to_string(), 2),
                (this.clone(), 1),
                ("unrecorded".to_string(), 1)
            ]
        );
        // A record written before revisions were kept reads as unrecorded.
        let mut json = serde_json::to_value(&records[3]).expect("json");
        json.as_object_mut().expect("object").remove("revision");
        let old: TrialRecord = serde_json::from_value(json).expect("an old record reads");
        assert!(old.revision.is_empty());
        let header = header(
            &Settings {
                objects_file: "objects/catalogue.toml".into(),
                objects: vec![all[0].name.clone()],
                variants: vec!["full".into()],
                placements: 2,
                trials: 2,
                seed: 2026,
                model: "m".into(),
                config: "c".into(),
            },
            &Criterion::default(),
            &records,
        );
        assert!(
            header.contains(&format!(
                "Trials by build revision: aaaaaaaaaa (2), {this} (1), unrecorded (1)."
            )),
            "{header}"
        );
    }
}
