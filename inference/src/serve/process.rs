//! The serving loop over the ports: newest executor status and newest cloud in, one `GraspSet`
//! per request out, loaned from shared memory and written in place.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use shm_schema::ports::{open_node, PortError, Publisher, Subscriber};
use shm_schema::{
    monotonic_now_ns, source, ExecutorStatus, GraspSet, GraspSetReason, Header, ObjectCloud,
    ServiceNames, Zeroable,
};

use super::gate::Gate;
use super::synthesis::{Answer, Synthesiser};

/// What the loop did.
#[derive(Debug, Default, Clone)]
pub struct ServeStats {
    /// Clouds answered.
    pub requests: u64,
    /// Sets published with at least one candidate flagged valid.
    pub valid_sets: u64,
    /// Sets published flagged invalid, by [`GraspSetReason`] wire value.
    pub flagged_sets: [u64; GraspSetReason::ALL.len()],
    /// Clouds received and not answered (executor busy or absent, set unanswered, not new).
    pub clouds_skipped: u64,
    /// Port errors (the first is printed, the rest counted).
    pub port_errors: u64,
    sample_total: Duration,
    sample_worst: Duration,
    rank_total: Duration,
    rank_worst: Duration,
}

impl ServeStats {
    fn record(&mut self, answer: &Answer) {
        self.requests += 1;
        match &answer.flagged {
            None => self.valid_sets += 1,
            Some((reason, _)) => self.flagged_sets[*reason as usize] += 1,
        }
        self.sample_total += answer.sample_time;
        self.sample_worst = self.sample_worst.max(answer.sample_time);
        self.rank_total += answer.rank_time;
        self.rank_worst = self.rank_worst.max(answer.rank_time);
    }

    fn port_error(&mut self, error: PortError) {
        self.port_errors += 1;
        if self.port_errors == 1 {
            eprintln!("bdg-inference: warning: {error} (further port errors are only counted)");
        }
    }

    /// One line: requests, sets by outcome, time per stage.
    pub fn summary(&self) -> String {
        let flagged: Vec<String> = GraspSetReason::ALL
            .iter()
            .zip(self.flagged_sets)
            .filter(|(_, n)| *n > 0)
            .map(|(reason, n)| format!("{reason:?} {n}"))
            .collect();
        let mean_ms = |total: Duration| {
            if self.requests > 0 {
                total.as_secs_f64() * 1e3 / self.requests as f64
            } else {
                0.0
            }
        };
        format!(
            "requests {}, valid sets {}, flagged sets {} [{}], clouds skipped {}, port errors {}; \
             sampling mean {:.1} ms, worst {:.1} ms; ranking mean {:.2} ms, worst {:.2} ms",
            self.requests,
            self.valid_sets,
            self.flagged_sets.iter().sum::<u64>(),
            flagged.join(", "),
            self.clouds_skipped,
            self.port_errors,
            mean_ms(self.sample_total),
            self.sample_worst.as_secs_f64() * 1e3,
            mean_ms(self.rank_total),
            self.rank_worst.as_secs_f64() * 1e3,
        )
    }
}

/// One line for the log about a published set.
fn describe(answer: &Answer, set_seq: u64, cloud: &ObjectCloud) -> String {
    let head = format!(
        "set {set_seq} for cloud {} ({} points)",
        cloud.header.seq, cloud.count
    );
    match &answer.flagged {
        Some((reason, detail)) => format!("{head}: flagged invalid, {reason:?}: {detail}"),
        None => {
            let rejected = answer
                .offered
                .iter()
                .find_map(|o| o.rejection.as_deref())
                .map_or(String::new(), |why| format!("; the best rejected: {why}"));
            format!(
                "{head}: {} sampled in {:.0} ms, {} refined copies, refined and ranked in {:.1} \
                 ms: {} accepted, best score {:.3}{}{rejected}",
                answer.sampled,
                answer.sample_time.as_secs_f64() * 1e3,
                answer.refined,
                answer.rank_time.as_secs_f64() * 1e3,
                answer.accepted(),
                answer.offered.first().map_or(f64::NAN, |o| o.score),
                if answer.offered.first().is_some_and(|o| o.refined) {
                    " (refined)"
                } else {
                    ""
                }
            )
        }
    }
}

/// Serve on this thread until SIGINT/SIGTERM or `stop`. Opens its own node (iceoryx2 ports
/// belong to one thread); `poll` is how often it looks for a new status or cloud.
pub fn run(
    names: &ServiceNames,
    synthesiser: &mut Synthesiser<'_>,
    gate: &mut Gate,
    poll: Duration,
    stop: &AtomicBool,
) -> Result<ServeStats, PortError> {
    let node = open_node("bdg-inference")?;
    let statuses = Subscriber::<ExecutorStatus>::for_topic(&node, names)?;
    let clouds = Subscriber::<ObjectCloud>::for_topic(&node, names)?;
    let sets = Publisher::<GraspSet>::for_topic(&node, names)?;
    eprintln!(
        "bdg-inference: '{}' + '{}' -> '{}'",
        clouds.service(),
        statuses.service(),
        sets.service()
    );
    let mut stats = ServeStats::default();
    let mut status = ExecutorStatus::zeroed();
    // The cloud is copied out of shared memory before synthesis (which takes a while), so the
    // loaned sample goes back at once.
    let mut cloud = Box::new(ObjectCloud::zeroed());
    let mut set_seq = 0u64;
    let mut last_flag = None;
    // The cloud in `cloud` came before any executor did and is offered again (Gate::
    // keep_until_executor).
    let mut held = false;
    loop {
        if node.wait(poll).is_err() || stop.load(Ordering::Relaxed) {
            break;
        }
        match statuses.latest_into(&mut status) {
            Ok(true) => gate.observe_status(&status),
            Ok(false) => {}
            Err(error) => stats.port_error(error),
        }
        let new_cloud = match clouds.latest_into(cloud.as_mut()) {
            Ok(new) => new,
            Err(error) => {
                stats.port_error(error);
                false
            }
        };
        if !new_cloud && !held {
            continue;
        }
        let now_ns = monotonic_now_ns();
        if gate.check(&cloud.header, now_ns).is_err() {
            stats.clouds_skipped += u64::from(new_cloud);
            held = gate.keep_until_executor(&cloud.header, now_ns);
            continue;
        }
        held = false;
        let answer = synthesiser.answer(&cloud);
        set_seq += 1;
        let header = Header::now(set_seq, source::INFERENCE);
        let published = sets.publish_in_place(|set| answer.fill(header, cloud.header.seq, set));
        gate.served(&cloud.header, set_seq);
        stats.record(&answer);
        if let Err(error) = published {
            stats.port_error(error);
        }
        // A stream of identically flagged clouds (no object in view at 15 Hz) logs once.
        let flag = answer.flagged.as_ref().map(|(reason, _)| *reason);
        if flag.is_none() || flag != last_flag {
            eprintln!("bdg-inference: {}", describe(&answer, set_seq, &cloud));
        }
        last_flag = flag;
    }
    Ok(stats)
}
