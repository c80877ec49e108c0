//! `bdg bench --quick` end to end: the peer processes, bdg-rt (when built), cyclictest (when
//! installed: `apt-get install rt-tests`; `.ci/run` installs it and sets
//! `BDG_REQUIRE_CYCLICTEST=1`, which makes its absence a failure), the learned stack's frame →
//! first arm command in both shapes, the report and both figures. Behaviour only: no latency
//! figure is asserted (CI runs on a VM that stalls for tens of milliseconds); the frame → arm
//! command requests are checked for consistency from their raw stamps and seqs.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Section headings the report must carry, in order.
const SECTIONS: [&str; 8] = [
    "## Environment",
    "## 1. IPC one-way latency",
    "## 2. Executor loop lateness",
    "### 2b. Executor lateness while recording",
    "## 3. Cycle cost",
    "### 3b. End-to-end: JointState in, JointCommand out",
    "## 5. Frame → first arm command (learned pipeline)",
    "## Reproduce",
];

/// Whether the cyclictest column must be there: cyclictest is installed (found as the bench
/// finds it), or CI demands it. Without it the test says so loudly and checks the rest.
fn cyclictest_expected() -> bool {
    let found = bdg_benches::lateness::find_program("cyclictest");
    let required = std::env::var_os("BDG_REQUIRE_CYCLICTEST").is_some_and(|v| v == "1");
    match (&found, required) {
        (Some(path), _) => {
            println!("cyclictest: {} (its column is checked)", path.display());
            true
        }
        (None, true) => panic!(
            "BDG_REQUIRE_CYCLICTEST=1 but cyclictest is not installed: apt-get install rt-tests"
        ),
        (None, false) => {
            eprintln!(
                "NOTICE: cyclictest is not installed (Debian package rt-tests): the bench's \
                 cyclictest column is NOT checked by this run"
            );
            false
        }
    }
}

/// The last lines of each learned-stack log under `raw`, so that a failure shows why the
/// stack stopped (bdg-rt's reason for a Fault among them) and not only where its log was.
fn stack_log_tails(raw: &std::path::Path) -> String {
    const LINES: usize = 40;
    let mut logs: Vec<_> = std::fs::read_dir(raw)
        .map(|dir| dir.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    logs.retain(|path| {
        path.file_name()
            .and_then(|n| n.to_str())
            .is_some_and(|n| n.starts_with("grasp-latency-") && n.ends_with(".log"))
    });
    logs.sort();
    let mut tails = String::new();
    for path in logs {
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        let tail = bdg_benches::lateness::tail(&text, LINES);
        tails += &format!("--- last {LINES} lines of {}:\n{tail}\n", path.display());
    }
    tails
}

/// Cells of the report's table rows that start with `| {load} | {source} |`.
fn row_cells<'a>(report: &'a str, load: &str, source: &str) -> Option<Vec<&'a str>> {
    let start = format!("| {load} | {source} |");
    report
        .lines()
        .find(|line| line.starts_with(&start))
        .map(|line| {
            line.trim_matches('|')
                .split('|')
                .map(str::trim)
                .collect::<Vec<_>>()
        })
}

#[test]
fn quick_bench_writes_a_report_with_every_section_and_both_figures() {
    let with_cyclictest = cyclictest_expected();
    let out = std::env::temp_dir().join(format!("bdg-bench-quick-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    std::fs::create_dir_all(&out).expect("output folder");
    // Progress and warnings go to a log, shown only when something fails.
    let log_path = out.join("bench.log");
    let log = std::fs::File::create(&log_path).expect("log file");
    let mut child = Command::new(env!("CARGO_BIN_EXE_bdg"))
        .args(["bench", "--quick", "--out"])
        .arg(&out)
        .stdin(Stdio::null())
        .stdout(log.try_clone().expect("log file"))
        .stderr(log)
        .spawn()
        .expect("bdg starts");
    let deadline = Instant::now() + Duration::from_secs(180);
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            let log = std::fs::read_to_string(&log_path).unwrap_or_default();
            panic!("bdg bench --quick did not finish within 180 s:\n{log}");
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    let log = std::fs::read_to_string(&log_path).unwrap_or_default();
    let report = std::fs::read_to_string(out.join("report.md"))
        .unwrap_or_else(|_| panic!("report.md written:\n{log}"));
    // A failed request names the stack's log; CI keeps only this test's output, so the tail
    // of each of the stack's logs goes with the failure message.
    let log = format!("{log}\n{}", stack_log_tails(&out.join("raw")));
    assert!(status.success(), "bdg bench failed:\n{log}\n{report}");

    let mut from = 0;
    for section in SECTIONS {
        let at = report[from..]
            .find(section)
            .unwrap_or_else(|| panic!("missing or out of order: {section}\n{report}"));
        from += at + section.len();
    }
    for needle in [
        "- machine: ",
        "- kernel: ",
        "| iceoryx2 |",
        "| uds |",
        "Ratio UDS / iceoryx2",
        "Ratio bdg-rt / cyclictest",
        "SCHED_",
        "| Idle |",
    ] {
        assert!(report.contains(needle), "report lacks {needle:?}\n{report}");
    }
    if with_cyclictest {
        for load in ["idle", "hog"] {
            let cells = row_cells(&report, load, "cyclictest")
                .unwrap_or_else(|| panic!("no {load} cyclictest row\n{report}"));
            let samples: u64 = cells[2].parse().unwrap_or(0);
            assert!(
                samples > 0,
                "{load} cyclictest row has no samples: {cells:?}"
            );
            let ratio = report
                .lines()
                .skip_while(|line| !line.starts_with("Ratio bdg-rt / cyclictest"))
                .find(|line| line.starts_with(&format!("| {load} |")))
                .unwrap_or_else(|| panic!("no {load} ratio row\n{report}"));
            assert!(
                ratio.contains('×') && !ratio.contains('—'),
                "the {load} ratio has numbers: {ratio}"
            );
        }
    }
    // The recorder's row: the same loop measured without and with bdg-record, in this run.
    for condition in ["without bdg-record", "with bdg-record"] {
        let start = format!("| {condition} |");
        let line = report
            .lines()
            .find(|line| line.starts_with(&start))
            .unwrap_or_else(|| panic!("no {condition} row\n{report}"));
        let samples: u64 = line
            .split('|')
            .nth(2)
            .unwrap_or("")
            .trim()
            .parse()
            .unwrap_or(0);
        assert!(samples > 0, "the {condition} row has no samples: {line}");
    }
    let ratio = report
        .lines()
        .skip_while(|line| !line.starts_with("Ratio with / without the recorder"))
        .nth(4)
        .unwrap_or_else(|| panic!("no recorder ratio row\n{report}"));
    assert!(
        ratio.contains('×') && !ratio.contains('—'),
        "the recorder ratio has numbers: {ratio}"
    );
    check_grasp_latency(&report, &out.join("raw/grasp-latency.csv"), &log);
    for figure in ["latency.png", "lateness.png"] {
        let bytes = std::fs::read(out.join(figure)).unwrap_or_else(|_| panic!("{figure} written"));
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{figure} is a PNG");
    }
    let _ = std::fs::remove_dir_all(&out);
}

/// One CSV row of the frame → first arm command requests, by column name.
struct Row<'a> {
    names: &'a [&'a str],
    cells: Vec<&'a str>,
}

impl Row<'_> {
    fn text(&self, name: &str) -> &str {
        let at = self
            .names
            .iter()
            .position(|n| *n == name)
            .unwrap_or_else(|| panic!("no column {name}"));
        self.cells[at]
    }

    fn number(&self, name: &str) -> u64 {
        self.text(name)
            .parse()
            .unwrap_or_else(|_| panic!("{name} = {:?} is not a number", self.text(name)))
    }
}

/// Both shapes' rows are in the table with the target beside them, and every request the CSV
/// lists is consistent: its stages are non-negative and add up to its total, the set names the
/// cloud and the cloud the frame, the command is the first of the plan for that set, and each
/// request is newer in every seq than the one before (no cached answer).
fn check_grasp_latency(report: &str, csv: &std::path::Path, log: &str) {
    for shape in ["two processes", "one process"] {
        let line = report
            .lines()
            .find(|line| line.starts_with(&format!("| {shape} (")))
            .unwrap_or_else(|| panic!("no {shape} row in section 5\n{report}"));
        let cells: Vec<&str> = line.trim_matches('|').split('|').map(str::trim).collect();
        assert_eq!(cells[1], "2", "quick runs 2 requests per shape: {line}");
        for (at, cell) in cells.iter().enumerate().take(9).skip(2) {
            let ms: f64 = cell
                .parse()
                .unwrap_or_else(|_| panic!("cell {at} of {line} is a figure"));
            assert!(ms >= 0.0, "cell {at} of {line} is negative");
        }
        assert!(cells[9].contains("150 ms"), "the target beside it: {line}");
    }
    let text = std::fs::read_to_string(csv).unwrap_or_else(|_| panic!("{csv:?} written\n{log}"));
    let mut lines = text.lines();
    let names: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let rows: Vec<Row> = lines
        .map(|line| Row {
            names: &names,
            cells: line.split(',').collect(),
        })
        .collect();
    for shape in ["two-processes", "one-process"] {
        let rows: Vec<&Row> = rows.iter().filter(|r| r.text("shape") == shape).collect();
        assert_eq!(rows.len(), 3, "{shape}: the warm-up and 2 requests\n{text}");
        for (index, row) in rows.iter().enumerate() {
            assert_eq!(row.number("request"), index as u64, "{shape}: in order");
            let [capture, cloud, set, plan, command] =
                ["capture_ns", "cloud_ns", "set_ns", "plan_ns", "command_ns"]
                    .map(|n| row.number(n));
            assert!(
                capture <= cloud && cloud <= set && set <= plan && plan <= command,
                "{shape} request {index}: stamps out of order\n{text}"
            );
            let stages = (cloud - capture) + (set - cloud) + (command - set);
            assert!(stages <= command - capture, "stages exceed the total");
            assert_eq!(row.number("set_cloud_seq"), row.number("cloud_seq"));
            assert_eq!(row.number("cloud_frame_seq"), row.number("frame_seq"));
            assert_eq!(row.number("goal_seq"), row.number("set_seq"));
            // The plan is new (its first command follows the Idle hold) and the command
            // measured is its first that moves an arm.
            assert_eq!(row.text("plan_previous_state"), "Idle", "{shape} {index}");
            assert!(row.number("command_seq") >= row.number("plan_command_seq"));
            assert_eq!(row.text("command_state"), "Approach", "{shape} {index}");
            let step: f64 = row.text("arm_step_rad").parse().expect("arm step");
            assert!(step > 0.0, "{shape} request {index}: the arms did not move");
            if index > 0 {
                let before = rows[index - 1];
                for seq in ["frame_seq", "cloud_seq", "set_seq", "command_seq"] {
                    assert!(
                        row.number(seq) > before.number(seq),
                        "{shape} request {index}: {seq} not newer than the request before"
                    );
                }
            }
        }
    }
}
