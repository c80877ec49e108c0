//! Absolute-deadline periodic timer on CLOCK_MONOTONIC.
//!
//! Deadlines are `first + k·period`, never "now + period": a late wake-up does not shift every
//! following cycle, so the loop keeps its phase (and its phase relation to the robot) for hours.

use core::time::Duration;

use shm_schema::monotonic_now_ns;

/// One wake-up of [`PeriodicTimer::wait_next`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wake {
    /// The absolute deadline this wake-up served, CLOCK_MONOTONIC ns.
    pub deadline_ns: u64,
    /// When the thread actually ran again, CLOCK_MONOTONIC ns.
    pub woke_ns: u64,
    /// `woke_ns - deadline_ns` (never negative with an absolute sleep; kept signed so a clock
    /// anomaly shows instead of wrapping).
    pub lateness_ns: i64,
    /// Deadlines after `deadline_ns` that had already passed on waking and were skipped (no burst
    /// of catch-up cycles). Each counts as a deadline miss.
    pub missed_periods: u64,
}

/// Sleeps until absolute deadlines spaced by a fixed period, with `clock_nanosleep(TIMER_ABSTIME)`.
/// Never busy-polls.
#[derive(Debug, Clone)]
pub struct PeriodicTimer {
    period_ns: u64,
    next_deadline_ns: u64,
}

impl PeriodicTimer {
    /// A timer whose first deadline is one period from now.
    pub fn new(period: Duration) -> Self {
        let period_ns = duration_ns(period).max(1);
        Self::starting_at(monotonic_now_ns().saturating_add(period_ns), period)
    }

    /// A timer whose first deadline is `first_deadline_ns` (CLOCK_MONOTONIC), e.g. to align
    /// several loops on one phase.
    pub fn starting_at(first_deadline_ns: u64, period: Duration) -> Self {
        PeriodicTimer {
            period_ns: duration_ns(period).max(1),
            next_deadline_ns: first_deadline_ns,
        }
    }

    /// The period, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// The deadline the next [`PeriodicTimer::wait_next`] sleeps until, CLOCK_MONOTONIC ns.
    pub fn next_deadline_ns(&self) -> u64 {
        self.next_deadline_ns
    }

    /// Sleep until the next deadline (retrying on EINTR: the deadline is absolute, so a signal
    /// costs nothing), then advance it. If the thread woke a period or more late, the deadlines
    /// already passed are skipped and reported in [`Wake::missed_periods`].
    pub fn wait_next(&mut self) -> Wake {
        let deadline_ns = self.next_deadline_ns;
        sleep_until_ns(deadline_ns);
        let woke_ns = monotonic_now_ns();
        let late_ns = woke_ns.saturating_sub(deadline_ns);
        let missed_periods = late_ns / self.period_ns;
        self.next_deadline_ns = deadline_ns.saturating_add(
            self.period_ns
                .saturating_mul(missed_periods.saturating_add(1)),
        );
        Wake {
            deadline_ns,
            woke_ns,
            lateness_ns: woke_ns as i64 - deadline_ns as i64,
            missed_periods,
        }
    }
}

fn duration_ns(duration: Duration) -> u64 {
    u64::try_from(duration.as_nanos()).unwrap_or(u64::MAX)
}

/// Sleep until `deadline_ns` on CLOCK_MONOTONIC; returns at once if it has passed. Retries on
/// EINTR.
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remaining-time pointer may be null with
        // TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        // clock_nanosleep returns the error number itself (it does not set errno).
        if rc != libc::EINTR {
            return;
        }
    }
}

/// Sleep for `duration` (relative), used where a loop must back off instead of spinning.
pub fn sleep_for(duration: Duration) {
    sleep_until_ns(monotonic_now_ns().saturating_add(duration_ns(duration)));
}
