//! `bdg dataset generate --quick` and `bdg dataset build`, as CI runs them: three objects of
//! different kinds, two placements each. Every kept trial passed the paper's test and the
//! executor said Done, its recording exists and builds into a pair; the same generation split
//! into two shards and merged is identical (manifest and every recording) to the unsharded
//! one; a run that lost its last placement (killed) resumes only that one and ends identical;
//! the held-out objects are never in the training split; a bad shard or catalogue is one line.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use bdg_dataset::generate::UNITS_DONE_FILE;
use bdg_dataset::manifest::{Manifest, Split};
use bdg_dataset::pairs::Pairs;
use bdg_sim::catalogue::Catalogue;
use bdg_tests::{repo_root, run_bdg};

fn scratch(tag: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("bdg-generate-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn bdg(args: &[&str]) -> (Option<i32>, String, String) {
    let run = run_bdg(args, Duration::from_secs(600));
    (run.code, run.stdout, run.stderr)
}

fn generate(out: &Path, extra: &[&str]) -> String {
    let out = out.to_str().expect("utf-8 path");
    let mut args = vec!["dataset", "generate", "--quick", "--out", out];
    args.extend_from_slice(extra);
    let (code, stdout, stderr) = bdg(&args);
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    stdout
}

/// Every file of the dataset folder but the bookkeeping, by relative path → bytes.
fn contents(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    fn walk(root: &Path, dir: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for entry in std::fs::read_dir(dir).expect("readable").flatten() {
            let path = entry.path();
            if path.is_dir() {
                walk(root, &path, out);
            } else {
                let relative = path
                    .strip_prefix(root)
                    .expect("inside")
                    .display()
                    .to_string();
                if relative != UNITS_DONE_FILE && relative != "report.md" {
                    out.insert(relative, std::fs::read(&path).expect("readable"));
                }
            }
        }
    }
    let mut out = BTreeMap::new();
    walk(dir, dir, &mut out);
    out
}

#[test]
fn quick_generation_is_judged_deterministic_shardable_resumable_and_builds() {
    let whole = scratch("whole");
    generate(&whole, &["--jobs", "2"]);
    let manifest = Manifest::load(&Manifest::path_in(&whole)).expect("manifest");
    let kinds: std::collections::BTreeSet<&str> =
        manifest.trials.iter().map(|t| t.kind.as_str()).collect();
    assert_eq!(kinds.len(), 3, "three kinds: {kinds:?}");
    let placements: std::collections::BTreeSet<String> = manifest
        .trials
        .iter()
        .map(|t| t.id.rsplit_once('/').expect("id").0.to_string())
        .collect();
    assert!(placements.len() <= 6);
    let kept: Vec<_> = manifest.kept().collect();
    assert!(!kept.is_empty(), "nothing kept");
    for trial in &manifest.trials {
        if trial.is_kept() {
            assert!(trial.outcome.success && trial.outcome.executor_state == "Done");
            assert!(
                trial.outcome.max_lift_m.is_some_and(|m| m >= 0.05),
                "{trial:?}"
            );
            assert!(trial.outcome.held_s.is_some_and(|s| s >= 2.0), "{trial:?}");
            let file = whole.join(trial.file.as_deref().expect("file"));
            assert!(file.exists(), "{}", file.display());
        } else {
            // A trial not kept has no recording left behind.
            assert!(trial.file.is_none());
        }
    }
    let recordings = contents(&whole)
        .keys()
        .filter(|k| k.ends_with(".mcap"))
        .count();
    assert_eq!(recordings, kept.len(), "one recording per kept trial");

    // Shards 0/2 and 1/2, merged: the same dataset, byte for byte.
    let (part0, part1, merged) = (scratch("part0"), scratch("part1"), scratch("merged"));
    generate(&part0, &["--jobs", "1", "--shard", "0/2"]);
    generate(&part1, &["--jobs", "1", "--shard", "1/2"]);
    let parts0 = Manifest::load(&Manifest::path_in(&part0)).expect("part 0");
    let parts1 = Manifest::load(&Manifest::path_in(&part1)).expect("part 1");
    assert!(!parts0.trials.is_empty() && !parts1.trials.is_empty());
    let (code, stdout, stderr) = bdg(&[
        "dataset",
        "merge",
        part0.to_str().expect("utf-8"),
        part1.to_str().expect("utf-8"),
        "--out",
        merged.to_str().expect("utf-8"),
    ]);
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    let (whole_files, merged_files) = (contents(&whole), contents(&merged));
    assert_eq!(
        whole_files.keys().collect::<Vec<_>>(),
        merged_files.keys().collect::<Vec<_>>()
    );
    for (name, bytes) in &whole_files {
        assert!(
            bytes == &merged_files[name],
            "{name} differs after the merge"
        );
    }
    // Merging the same part twice is refused: the shards would overlap.
    let again = scratch("again");
    let (code, _, stderr) = bdg(&[
        "dataset",
        "merge",
        part0.to_str().expect("utf-8"),
        part0.to_str().expect("utf-8"),
        "--out",
        again.to_str().expect("utf-8"),
    ]);
    assert_eq!(code, Some(2));
    assert!(stderr.contains("shards overlap"), "{stderr}");

    // A run killed before its last placement was saved: only that one runs again.
    let last_unit = placements.iter().next_back().expect("a placement").clone();
    let mut cut = manifest.clone();
    cut.trials
        .retain(|t| !t.id.starts_with(&format!("{last_unit}/")));
    cut.save(&Manifest::path_in(&whole)).expect("saved");
    let done_path = whole.join(UNITS_DONE_FILE);
    let done = std::fs::read_to_string(&done_path).expect("units done");
    let kept_lines: String = done
        .lines()
        .filter(|line| *line != format!("{last_unit}/"))
        .map(|line| format!("{line}\n"))
        .collect();
    std::fs::write(&done_path, kept_lines).expect("written");
    let stdout = generate(&whole, &["--jobs", "2"]);
    assert!(
        stdout.contains("(1 placements run now, 5 resumed"),
        "{stdout}"
    );
    assert!(contents(&whole) == whole_files, "the resumed run differs");

    // Built into pairs, one per kept trial; the held-out objects are the test split only.
    let (code, stdout, stderr) = bdg(&["dataset", "build", whole.to_str().expect("utf-8")]);
    assert_eq!(code, Some(0), "{stdout}{stderr}");
    let pairs = Pairs::load(&whole.join("pairs.safetensors")).expect("pairs");
    assert_eq!(pairs.len(), kept.len());
    let catalogue =
        Catalogue::load(&repo_root().join("objects/catalogue.toml")).expect("the catalogue");
    for trial in &manifest.trials {
        let object = catalogue.get(&trial.object).expect("a catalogue object");
        let held_out = object.split == bdg_sim::catalogue::Split::Test;
        assert_eq!(trial.split == Split::Test, held_out, "{}", trial.id);
    }

    // Bad input: one line, nothing written.
    let bad = scratch("bad");
    let (code, _, stderr) = bdg(&[
        "dataset",
        "generate",
        "--quick",
        "--shard",
        "2/2",
        "--out",
        bad.to_str().expect("utf-8"),
    ]);
    assert_eq!(code, Some(2));
    assert!(stderr.contains("--shard \"2/2\""), "{stderr}");
    assert!(!bad.exists());
    for dir in [whole, part0, part1, merged, again] {
        let _ = std::fs::remove_dir_all(dir);
    }
}
