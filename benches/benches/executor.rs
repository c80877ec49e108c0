//! Compute cost of one `Executor::step` in each state of a grasp, on one pinned core: what a
//! stage costs the 20 ms cycle. Each state is timed from a snapshot taken at its second cycle
//! of an in-process episode against the kinematic fake robot (`bdg_benches::rig`), so every
//! timed step does that state's ordinary per-cycle work (IK, squeeze checks, finger loop...).
//!
//! `cargo bench -p bdg_benches --bench executor` (criterion's report per state, then one whole
//! episode).

use std::hint::black_box;
use std::time::Duration;

use bdg_benches::rig::{self, run_episode};
use criterion::{BatchSize, Criterion};

fn pin_to_one_core() -> String {
    match core_affinity::get_core_ids().and_then(|ids| ids.last().copied()) {
        Some(id) if core_affinity::set_for_current(id) => format!("pinned to core {}", id.id),
        _ => "unpinned".to_string(),
    }
}

fn main() {
    let core = pin_to_one_core();
    let model = rig::model().expect("the project's robot model");
    let goal = rig::goal(&model).expect("the scripted grasp is reachable");
    let snapshots = rig::snapshots(&model, &goal).expect("an episode");

    let mut criterion = Criterion::default()
        .sample_size(50)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .configure_from_args();
    {
        let mut group = criterion.benchmark_group("executor_step");
        for (state, snapshot) in &snapshots {
            group.bench_function(state.name(), |b| {
                b.iter_batched_ref(
                    || snapshot.clone(),
                    |rig| black_box(rig.step(None)),
                    BatchSize::SmallInput,
                )
            });
        }
        group.finish();
    }
    {
        let mut group = criterion.benchmark_group("executor_episode");
        group.sample_size(10);
        group.bench_function("idle_to_done", |b| {
            b.iter(|| run_episode(&model, &goal, |rig, grasp| rig.step(grasp)).expect("episode"))
        });
        group.finish();
    }
    criterion.final_summary();
    println!("\nexecutor step per state, {core}; `bdg bench` reports p50/p99/p99.9/max of the same steps");
}
