//! `bdg bench --quick` end to end: the peer processes, bdg-rt (when built), cyclictest (when
//! installed), the report and both figures. Behaviour only: no latency figure is asserted (CI
//! runs on a VM that stalls for tens of milliseconds).

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Section headings the report must carry, in order.
const SECTIONS: [&str; 6] = [
    "## Environment",
    "## 1. IPC one-way latency",
    "## 2. Executor loop lateness",
    "## 3. Cycle cost",
    "### 3b. End-to-end: JointState in, JointCommand out",
    "## Reproduce",
];

#[test]
fn quick_bench_writes_a_report_with_every_section_and_both_figures() {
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
    for figure in ["latency.png", "lateness.png"] {
        let bytes = std::fs::read(out.join(figure)).unwrap_or_else(|_| panic!("{figure} written"));
        assert!(bytes.starts_with(b"\x89PNG\r\n\x1a\n"), "{figure} is a PNG");
    }
    let _ = std::fs::remove_dir_all(&out);
}
