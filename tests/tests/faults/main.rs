//! Fault injection across the real processes: `bdg-sim` (which applies `SimFault`s), `bdg-rt` and,
//! for one test, `bdg-perception`, each a separate process over iceoryx2 shared memory. The test
//! sends the scripted goal itself (`bdg_model::grasp::analytic_grasp` of the box the simulator
//! reports, as `bdg demo --scripted` does), injects one fault and checks what the executor and
//! the object do.
//!
//! Lock-step where it keeps the test meaningful and makes it fast; the wall clock (50 Hz) for
//! missing frames and crashed processes, because in lock-step a missing state means no executor
//! cycle at all (one lock-step test pins that down). Assertions are about behaviour — states,
//! reasons, cycle numbers, counts, identical commands — never about latency, because CI stalls
//! 40–130 ms now and then; the 50 Hz check counts cycles over seconds and allows 20 % lost.
//!
//! Each test writes its rows of the README's reliability table to
//! `target/reliability/<test>.md` (what it observed, with this run's numbers);
//! `the_readme_reliability_table_names_every_fault_test` checks the README names every fault
//! test. One module per kind of fault: stale robot state, corrupted values, the hands, the
//! slipping object, crashed processes.

use std::sync::{Mutex, MutexGuard};
use std::time::{Duration, Instant};

use bdg_tests::reliability::{self, Row};
use bdg_tests::{repo_root, Proc, Stack, StackOptions};
use shm_schema::{
    hand, sim_fault_target as target, CommandMode, ExecutorState, JointCommand, ReasonCode,
    SimFault, SimFaultKind, LEFT_HAND, RIGHT_HAND,
};

/// The stacks pin processes to the same two cores: one at a time.
static ONE_STACK_AT_A_TIME: Mutex<()> = Mutex::new(());

fn one_at_a_time() -> MutexGuard<'static, ()> {
    ONE_STACK_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn lock_step() -> StackOptions {
    StackOptions {
        lock_step: true,
        ..StackOptions::default()
    }
}

fn real_time() -> StackOptions {
    StackOptions::default()
}

/// " (retried N×: …)" when a wall-clock grasp needed retries after a machine stall.
fn retry_note(retries: u32) -> String {
    if retries > 0 {
        format!(" (retried {retries}×: a try faulted on a stale state after a stall)")
    } else {
        String::new()
    }
}

/// The last state the executor was in before entering Fault at `fault_cycle`.
fn stage_before_fault(stack: &Stack, fault_cycle: u64) -> ExecutorState {
    stack
        .statuses()
        .iter()
        .rev()
        .filter(|s| s.cycle < fault_cycle)
        .find_map(|s| ExecutorState::from_u32(s.state).filter(|st| *st != ExecutorState::Fault))
        .unwrap_or(ExecutorState::Idle)
}

/// The first executor cycle that got no new robot state before the fault at `fault_cycle`:
/// one after the cycle that first commanded from the last state it accepted (JointCommand's
/// `state_seq`). Returns (first stale cycle, last accepted state seq).
fn first_stale_cycle(stack: &Stack, fault_cycle: u64) -> (u64, u64) {
    let by_cycle = stack.commands_by_cycle();
    let last_seq = by_cycle
        .iter()
        .rev()
        .find(|(cycle, _)| *cycle <= fault_cycle)
        .map(|(_, c)| c.state_seq)
        .expect("a command up to the fault");
    let accepted_at = by_cycle
        .iter()
        .find(|(_, c)| c.state_seq == last_seq)
        .map(|(cycle, _)| *cycle)
        .expect("the command of the last accepted state");
    // The command of the cycle before must be there too (commands are kept 8 deep: a test
    // process stalled longer than that in lock-step would lose them), or the cycle is a guess.
    assert!(
        by_cycle
            .iter()
            .any(|(cycle, c)| *cycle + 1 == accepted_at && c.state_seq < last_seq),
        "the commands before cycle {accepted_at} were not all received: cannot attribute cycles"
    );
    (accepted_at + 1, last_seq)
}

/// What the commands around a fault at `fault_cycle` did: (every command from the fault on is
/// Hold, every one of them equals the last Position command, the worst step between consecutive
/// commands so far in step bounds, Hold commands seen).
fn hold_after_fault(stack: &Stack, fault_cycle: u64) -> (bool, bool, f64, usize) {
    let by_cycle = stack.commands_by_cycle();
    let last_safe: Option<JointCommand> = by_cycle
        .iter()
        .rev()
        .find(|(cycle, _)| *cycle < fault_cycle)
        .map(|(_, c)| *c);
    let after: Vec<&JointCommand> = by_cycle
        .iter()
        .filter(|(cycle, _)| *cycle >= fault_cycle)
        .map(|(_, c)| c)
        .collect();
    let all_hold = after.iter().all(|c| c.mode == CommandMode::Hold as u32);
    let held = last_safe.is_some_and(|safe| {
        safe.mode == CommandMode::Position as u32
            && after.iter().all(|c| c.position_rad == safe.position_rad)
    });
    (all_hold, held, stack.worst_command_step(0), after.len())
}

mod corrupted;
mod hands;
mod processes;
mod slip;
mod stale;

// ---------------------------------------------------------------------------------------------
// The README's table
// ---------------------------------------------------------------------------------------------

#[test]
fn the_readme_reliability_table_names_every_fault_test() {
    let readme = std::fs::read_to_string(repo_root().join("README.md")).expect("README.md");
    let in_readme = reliability::table_tests(&readme, "## Reliability");
    let this = "the_readme_reliability_table_names_every_fault_test";
    // Every module of this test target, read from the source tree, so a new one counts too.
    let dir = repo_root().join("tests/tests/faults");
    let mut sources: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .map(|entry| entry.path())
        .filter(|path| path.extension().is_some_and(|ext| ext == "rs"))
        .collect();
    sources.sort();
    assert!(
        sources.len() >= 6,
        "expected main.rs and the five fault modules in {}, found {sources:?}",
        dir.display()
    );
    let tests: Vec<String> = sources
        .iter()
        .flat_map(|path| {
            let source =
                std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            reliability::test_functions(&source)
        })
        .filter(|name| name != this)
        .collect();
    assert!(!tests.is_empty());
    for test in &tests {
        assert!(
            in_readme.contains(test),
            "README.md's ## Reliability table has no row for {test}"
        );
    }
    for test in &in_readme {
        assert!(
            tests.contains(test),
            "README.md's ## Reliability table names {test}, which is not a test of tests/tests/faults/"
        );
    }
    // Rows written by the fault tests of this or an earlier run.
    let mut written = 0;
    if let Ok(entries) = std::fs::read_dir(reliability::rows_dir()) {
        for entry in entries.flatten() {
            let text = std::fs::read_to_string(entry.path()).unwrap_or_default();
            for test in text.lines().filter_map(reliability::row_test) {
                assert!(
                    in_readme.contains(&test),
                    "{} has a row for {test}, which README.md's table lacks",
                    entry.path().display()
                );
                written += 1;
            }
        }
    }
    println!(
        "{} fault tests, {} README rows, {written} rows in {}",
        tests.len(),
        in_readme.len(),
        reliability::rows_dir().display()
    );
}
