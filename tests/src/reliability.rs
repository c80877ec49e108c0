//! The README's reliability table, produced by the fault tests: each test of
//! `tests/tests/faults/` writes its row(s) to `target/reliability/<test>.md` with what it
//! observed, and a test checks that the README's "## Reliability" table names exactly the fault
//! tests that exist, and every test that wrote rows, so the table cannot silently rot.
//!
//! A row is `| fault | expected | observed | `test` |`; the test name is the backticked last
//! column.

use std::path::{Path, PathBuf};

/// One row of the table.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Row {
    /// The injected fault.
    pub fault: String,
    /// The expected outcome.
    pub expected: String,
    /// What the run observed (numbers of this run).
    pub observed: String,
    /// The test function that proves it.
    pub test: String,
}

impl Row {
    /// A row (any `|` in the text becomes `/`, so the table stays a table).
    pub fn new(fault: &str, expected: &str, observed: impl Into<String>, test: &str) -> Self {
        let clean = |text: &str| text.replace('|', "/").replace('\n', " ");
        Row {
            fault: clean(fault),
            expected: clean(expected),
            observed: clean(&observed.into()),
            test: test.to_string(),
        }
    }

    /// The Markdown line.
    pub fn markdown(&self) -> String {
        format!(
            "| {} | {} | {} | `{}` |",
            self.fault, self.expected, self.observed, self.test
        )
    }
}

/// The cargo target directory of this test binary (`target/<profile>/deps/<test>` → `target`).
pub fn target_dir() -> PathBuf {
    let exe = std::env::current_exe().unwrap_or_default();
    exe.ancestors()
        .nth(3)
        .map(Path::to_path_buf)
        .unwrap_or_else(|| crate::repo_root().join("target"))
}

/// Where the rows go: `target/reliability/`.
pub fn rows_dir() -> PathBuf {
    target_dir().join("reliability")
}

/// Write `rows` (all of one test) to `target/reliability/<test>.md`, replacing an older run's.
pub fn write_rows(test: &str, rows: &[Row]) {
    let dir = rows_dir();
    std::fs::create_dir_all(&dir).expect("target/reliability");
    let text: String = rows.iter().map(|row| row.markdown() + "\n").collect();
    std::fs::write(dir.join(format!("{test}.md")), text).expect("write the reliability rows");
    for row in rows {
        println!("reliability: {}", row.markdown());
    }
}

/// The test name of a table row (its backticked last column), if the line is a row with one.
pub fn row_test(line: &str) -> Option<String> {
    let line = line.trim();
    if !line.starts_with('|') || !line.ends_with('|') {
        return None;
    }
    let last = line[..line.len() - 1].rsplit('|').next()?.trim();
    let name = last.strip_prefix('`')?.strip_suffix('`')?;
    (!name.is_empty() && name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'))
        .then(|| name.to_string())
}

/// The lines of the Markdown section headed `heading` (e.g. `## Reliability`), up to the next
/// heading of the same or a higher level.
pub fn section<'a>(markdown: &'a str, heading: &str) -> Vec<&'a str> {
    let level = heading.chars().take_while(|c| *c == '#').count();
    let mut lines = markdown.lines();
    if !lines.any(|line| line.trim() == heading) {
        return Vec::new();
    }
    lines
        .take_while(|line| {
            let hashes = line.chars().take_while(|c| *c == '#').count();
            !(hashes > 0 && hashes <= level && line.chars().nth(hashes) == Some(' '))
        })
        .collect()
}

/// Test names of the rows of the table in `heading`'s section.
pub fn table_tests(markdown: &str, heading: &str) -> Vec<String> {
    section(markdown, heading)
        .into_iter()
        .filter_map(row_test)
        .collect()
}

/// Names of the `#[test]` functions in a Rust source file.
pub fn test_functions(source: &str) -> Vec<String> {
    let mut names = Vec::new();
    let mut after_test_attribute = false;
    for line in source.lines() {
        let line = line.trim();
        if line == "#[test]" {
            after_test_attribute = true;
            continue;
        }
        if after_test_attribute {
            if let Some(rest) = line.strip_prefix("fn ") {
                let name: String = rest
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                    .collect();
                names.push(name);
                after_test_attribute = false;
            } else if !line.starts_with("#[") {
                after_test_attribute = false;
            }
        }
    }
    names
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_and_sections_end_at_the_next_heading() {
        let row = Row::new("a | b", "x", "y", "some_test");
        assert_eq!(row.markdown(), "| a / b | x | y | `some_test` |");
        assert_eq!(row_test(&row.markdown()).as_deref(), Some("some_test"));
        assert_eq!(row_test("| fault | expected | observed | test |"), None);
        let text = "# T\n## Reliability\n| a | `one` |\n### sub\n| b | `two` |\n## Next\n| c | `three` |\n";
        assert_eq!(table_tests(text, "## Reliability"), ["one", "two"]);
        let source = "#[test]\nfn first() {}\nfn helper() {}\n#[test]\n#[ignore]\nfn second() {}\n";
        assert_eq!(test_functions(source), ["first", "second"]);
    }
}
