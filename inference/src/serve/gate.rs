//! When a cloud is a request to answer: the executor is there (its status fresh) and Idle, the
//! last set it was sent has been answered, and the cloud is newer than the last one served.
//! Pure: the process feeds it statuses and cloud headers with the time.

use shm_schema::{check_age, ExecutorState, ExecutorStatus, Header};

/// Why a cloud is not answered now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Waiting {
    /// No executor status yet, or none for longer than allowed (ms since its stamp).
    NoExecutor {
        /// Age of the newest status, ms (None: none yet).
        age_ms: Option<f64>,
    },
    /// The executor is running a grasp (or faulted): only Idle takes a goal.
    Busy(ExecutorState),
    /// The last set published has not been answered by the executor yet.
    AwaitingResponse {
        /// Its seq.
        set_seq: u64,
    },
    /// The cloud is not newer than the last one served.
    NotNew {
        /// Its seq.
        seq: u64,
    },
}

/// A set published and not yet answered.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Awaiting {
    set_seq: u64,
    cycle: u64,
    rejected_goals: u64,
}

/// The newest status, as the gate needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Seen {
    stamp_ns: u64,
    state: Option<ExecutorState>,
    cycle: u64,
    rejected_goals: u64,
}

/// The request gate of one serving process.
#[derive(Debug, Clone)]
pub struct Gate {
    max_status_age_ms: f64,
    response_cycles: u64,
    status: Option<Seen>,
    awaiting: Option<Awaiting>,
    /// (seq, stamp) of the last cloud served.
    last_cloud: Option<(u64, u64)>,
}

impl Gate {
    /// A gate that takes a status older than `max_status_age_ms` for no executor, and waits at
    /// most `response_cycles` executor cycles for the answer to a published set.
    pub fn new(max_status_age_ms: f64, response_cycles: u64) -> Self {
        Gate {
            max_status_age_ms,
            response_cycles,
            status: None,
            awaiting: None,
            last_cloud: None,
        }
    }

    /// Take a new executor status.
    pub fn observe_status(&mut self, status: &ExecutorStatus) {
        let seen = Seen {
            stamp_ns: status.header.stamp_ns,
            state: ExecutorState::from_u32(status.state),
            cycle: status.cycle,
            rejected_goals: status.rejected_goals,
        };
        if let Some(awaiting) = self.awaiting {
            let answered = seen.cycle > awaiting.cycle
                && (seen.state != Some(ExecutorState::Idle)
                    || seen.rejected_goals > awaiting.rejected_goals
                    || seen.cycle >= awaiting.cycle.saturating_add(self.response_cycles));
            // A cycle count that went back is a restarted executor: the set is lost with it.
            let restarted = seen.cycle < awaiting.cycle;
            if answered || restarted {
                self.awaiting = None;
            }
        }
        self.status = Some(seen);
    }

    /// Whether the cloud with `header` is to be answered now (`now_ns`: CLOCK_MONOTONIC).
    pub fn check(&self, header: &Header, now_ns: u64) -> Result<(), Waiting> {
        let Some(status) = self.status else {
            return Err(Waiting::NoExecutor { age_ms: None });
        };
        if check_age(status.stamp_ns, now_ns, self.max_status_age_ms).is_err() {
            let age_ms = now_ns.saturating_sub(status.stamp_ns) as f64 * 1e-6;
            return Err(Waiting::NoExecutor {
                age_ms: Some(age_ms),
            });
        }
        match status.state {
            Some(ExecutorState::Idle) => {}
            Some(state) => return Err(Waiting::Busy(state)),
            None => return Err(Waiting::Busy(ExecutorState::Fault)),
        }
        if let Some(awaiting) = self.awaiting {
            return Err(Waiting::AwaitingResponse {
                set_seq: awaiting.set_seq,
            });
        }
        if let Some((seq, stamp_ns)) = self.last_cloud {
            // Newer by seq; or a lower seq stamped later: perception restarted its count.
            let newer = header.seq > seq || (header.seq < seq && header.stamp_ns > stamp_ns);
            if !newer {
                return Err(Waiting::NotNew { seq: header.seq });
            }
        }
        Ok(())
    }

    /// Whether a cloud not answered now is to be offered again: only while no executor has
    /// been seen at all (the stack still starting) and while the cloud is younger than a status
    /// may be. Otherwise the first frame's cloud is lost to a start-up race, and which cloud a
    /// lock-step trial answers depends on process timing rather than on its seed.
    pub fn keep_until_executor(&self, header: &Header, now_ns: u64) -> bool {
        self.status.is_none() && check_age(header.stamp_ns, now_ns, self.max_status_age_ms).is_ok()
    }

    /// The cloud with `header` was answered by the set with `set_seq`: wait for the executor.
    pub fn served(&mut self, header: &Header, set_seq: u64) {
        self.last_cloud = Some((header.seq, header.stamp_ns));
        let (cycle, rejected_goals) = self.status.map_or((0, 0), |s| (s.cycle, s.rejected_goals));
        self.awaiting = Some(Awaiting {
            set_seq,
            cycle,
            rejected_goals,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_schema::Zeroable;

    const MS: u64 = 1_000_000;

    fn status(state: ExecutorState, cycle: u64, rejected: u64, stamp_ms: u64) -> ExecutorStatus {
        let mut status = ExecutorStatus::zeroed();
        status.state = state as u32;
        status.cycle = cycle;
        status.rejected_goals = rejected;
        status.header.stamp_ns = stamp_ms * MS;
        status
    }

    fn cloud(seq: u64, stamp_ms: u64) -> Header {
        Header {
            seq,
            stamp_ns: stamp_ms * MS,
            ..Header::default()
        }
    }

    #[test]
    fn a_cloud_from_before_the_first_executor_is_kept_while_young() {
        let mut gate = Gate::new(500.0, 50);
        assert!(gate.keep_until_executor(&cloud(1, 1000), 1100 * MS));
        assert!(
            !gate.keep_until_executor(&cloud(1, 1000), 1600 * MS),
            "too old"
        );
        gate.observe_status(&status(ExecutorState::Idle, 1, 0, 1100));
        assert_eq!(gate.check(&cloud(1, 1000), 1150 * MS), Ok(()));
        // Once an executor was seen, a cloud it is too busy for is not kept.
        gate.observe_status(&status(ExecutorState::Approach, 2, 0, 1150));
        assert!(!gate.keep_until_executor(&cloud(2, 1160), 1170 * MS));
    }

    #[test]
    fn only_a_fresh_idle_executor_is_served() {
        let mut gate = Gate::new(500.0, 50);
        assert_eq!(
            gate.check(&cloud(1, 100), 100 * MS),
            Err(Waiting::NoExecutor { age_ms: None })
        );
        gate.observe_status(&status(ExecutorState::Approach, 10, 0, 100));
        assert_eq!(
            gate.check(&cloud(1, 100), 100 * MS),
            Err(Waiting::Busy(ExecutorState::Approach))
        );
        gate.observe_status(&status(ExecutorState::Idle, 11, 0, 120));
        assert_eq!(gate.check(&cloud(1, 100), 130 * MS), Ok(()));
        // The same status 0.6 s later: the executor is gone.
        assert!(matches!(
            gate.check(&cloud(1, 100), 720 * MS),
            Err(Waiting::NoExecutor { age_ms: Some(age) }) if (age - 600.0).abs() < 1e-6
        ));
    }

    #[test]
    fn one_set_per_cloud_and_none_until_the_executor_answers() {
        let mut gate = Gate::new(500.0, 50);
        gate.observe_status(&status(ExecutorState::Idle, 10, 0, 100));
        assert_eq!(gate.check(&cloud(3, 100), 100 * MS), Ok(()));
        gate.served(&cloud(3, 100), 1);
        gate.observe_status(&status(ExecutorState::Idle, 10, 0, 110));
        assert_eq!(
            gate.check(&cloud(4, 110), 110 * MS),
            Err(Waiting::AwaitingResponse { set_seq: 1 })
        );
        // The executor refused it (a rejection counted): the next new cloud is served, the
        // same one is not.
        gate.observe_status(&status(ExecutorState::Idle, 11, 1, 120));
        assert_eq!(
            gate.check(&cloud(3, 100), 120 * MS),
            Err(Waiting::NotNew { seq: 3 })
        );
        assert_eq!(gate.check(&cloud(4, 110), 120 * MS), Ok(()));
        gate.served(&cloud(4, 110), 2);
        // Taken: the executor leaves Idle; back in Idle later, the next cloud is served.
        gate.observe_status(&status(ExecutorState::Approach, 12, 1, 130));
        assert_eq!(
            gate.check(&cloud(5, 130), 130 * MS),
            Err(Waiting::Busy(ExecutorState::Approach))
        );
        gate.observe_status(&status(ExecutorState::Idle, 400, 1, 900));
        assert_eq!(gate.check(&cloud(5, 890), 900 * MS), Ok(()));
    }

    #[test]
    fn an_unanswered_set_is_given_up_after_its_cycles_and_a_restarted_peer_is_followed() {
        let mut gate = Gate::new(500.0, 5);
        gate.observe_status(&status(ExecutorState::Idle, 10, 0, 100));
        gate.served(&cloud(8, 100), 1);
        gate.observe_status(&status(ExecutorState::Idle, 14, 0, 180));
        assert!(gate.check(&cloud(9, 180), 180 * MS).is_err());
        gate.observe_status(&status(ExecutorState::Idle, 15, 0, 200));
        assert_eq!(gate.check(&cloud(9, 200), 200 * MS), Ok(()));
        gate.served(&cloud(9, 200), 2);
        // The executor restarted (its cycles start again): the set died with it.
        gate.observe_status(&status(ExecutorState::Idle, 2, 0, 220));
        // Perception restarted too: seq 1, stamped after the last cloud served.
        assert_eq!(gate.check(&cloud(1, 215), 220 * MS), Ok(()));
        assert_eq!(
            gate.check(&cloud(1, 150), 220 * MS),
            Err(Waiting::NotNew { seq: 1 })
        );
    }
}
