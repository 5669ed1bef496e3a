//! The absolute-deadline periodic timer: `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` to
//! each deadline t_k = t_0 + k*T, wake-up latency measured as cyclictest measures it
//! (`now - t_k`, read right after the wake), and an overrun policy for a cycle whose work ran
//! past the next deadline. Nothing allocates after [`PeriodicTimer::new`].
//!
//! The deadline arithmetic is the pure function [`plan_deadline`]; [`PeriodicTimer`] is its
//! thin imperative shell around the clock.

use std::time::Duration;

use serde::{Deserialize, Serialize};

/// Nanoseconds per second.
const NS_PER_S: u64 = 1_000_000_000;

/// Longest period accepted by [`PeriodicTimer::new`] (one hour).
pub const MAX_PERIOD: Duration = Duration::from_secs(3600);

/// What the timer does when the work of a cycle ends after the next deadline (an overrun).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum OverrunPolicy {
    /// Skip the deadlines already missed and wait for the first one still ahead, counting the
    /// skipped periods; the grid t_0 + k*T is kept. This is what cyclictest does. (Default.)
    #[default]
    SkipMissed,
    /// Keep every deadline: the next waits return at once until the loop has caught up.
    CatchUp,
}

/// The deadline the next wait sleeps to, as decided by [`plan_deadline`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DeadlinePlan {
    /// CLOCK_MONOTONIC time to sleep to, ns.
    pub deadline_ns: u64,
    /// Deadlines skipped to get there (0 unless the policy is `SkipMissed` and we are late).
    pub skipped_periods: u64,
    /// The scheduled deadline had already passed when the wait began.
    pub overrun: bool,
}

/// Where to sleep to when the scheduled deadline is `scheduled_deadline_ns` and the clock reads
/// `now_ns` as the wait begins (all CLOCK_MONOTONIC ns; `period_ns` > 0).
///
/// Late means `now_ns > scheduled_deadline_ns` (cyclictest's `tsgreater(now, next)`). Late under
/// `SkipMissed`: the smallest `scheduled + m*period >= now`, `m` deadlines skipped. Late under
/// `CatchUp`: the scheduled deadline itself (the sleep returns at once).
pub fn plan_deadline(
    scheduled_deadline_ns: u64,
    now_ns: u64,
    period_ns: u64,
    policy: OverrunPolicy,
) -> DeadlinePlan {
    if now_ns <= scheduled_deadline_ns {
        return DeadlinePlan {
            deadline_ns: scheduled_deadline_ns,
            skipped_periods: 0,
            overrun: false,
        };
    }
    match policy {
        OverrunPolicy::CatchUp => DeadlinePlan {
            deadline_ns: scheduled_deadline_ns,
            skipped_periods: 0,
            overrun: true,
        },
        OverrunPolicy::SkipMissed => {
            let skipped_periods = (now_ns - scheduled_deadline_ns).div_ceil(period_ns);
            DeadlinePlan {
                deadline_ns: scheduled_deadline_ns + skipped_periods * period_ns,
                skipped_periods,
                overrun: true,
            }
        }
    }
}

/// Reads CLOCK_MONOTONIC, in ns.
pub fn monotonic_now_ns() -> u64 {
    let mut now = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid clock id and a valid out-pointer; CLOCK_MONOTONIC cannot fail on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut now) };
    now.tv_sec as u64 * NS_PER_S + now.tv_nsec as u64
}

/// Sleeps until CLOCK_MONOTONIC reads `deadline_ns` (absolute, `TIMER_ABSTIME`), restarting
/// after signals. Returns at once when the deadline has passed.
pub fn sleep_until_ns(deadline_ns: u64) -> Result<(), TimerError> {
    let deadline = libc::timespec {
        tv_sec: (deadline_ns / NS_PER_S) as libc::time_t,
        tv_nsec: (deadline_ns % NS_PER_S) as libc::c_long,
    };
    loop {
        // SAFETY: valid clock id and timespec; the remainder pointer may be null with ABSTIME.
        let code = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &deadline,
                std::ptr::null_mut(),
            )
        };
        match code {
            0 => return Ok(()),
            libc::EINTR => continue,
            other => return Err(TimerError::Sleep(other)),
        }
    }
}

/// Errors of the timer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum TimerError {
    /// The period is zero or longer than [`MAX_PERIOD`].
    #[error("period {0:?} must be above zero and at most one hour")]
    InvalidPeriod(Duration),
    /// clock_nanosleep returned this error code (not EINTR, which is retried).
    #[error("clock_nanosleep failed with error code {0}")]
    Sleep(i32),
}

/// One wake-up of [`PeriodicTimer::wait`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wake {
    /// Index of this wake, 0 for the first (cyclictest's cycle number).
    pub cycle: u64,
    /// The deadline t_k slept to, CLOCK_MONOTONIC ns.
    pub deadline_ns: u64,
    /// CLOCK_MONOTONIC read right after the wake, ns.
    pub woke_ns: u64,
    /// `woke_ns - deadline_ns`: the wake-up latency as cyclictest measures it, ns.
    pub wake_latency_ns: u64,
    /// The wait began after its scheduled deadline (the previous cycle's work overran).
    pub overrun: bool,
    /// Deadlines skipped before this wake (`SkipMissed` only).
    pub skipped_periods: u64,
}

/// A periodic timer on the grid t_k = t_0 + k*T of CLOCK_MONOTONIC.
#[derive(Debug, Clone)]
pub struct PeriodicTimer {
    /// Period T, ns.
    period_ns: u64,
    /// The next scheduled deadline, CLOCK_MONOTONIC ns.
    next_deadline_ns: u64,
    /// Wakes so far (the next wake's cycle number).
    cycles: u64,
    /// What to do on an overrun.
    policy: OverrunPolicy,
    /// Waits that began after their deadline.
    overruns: u64,
    /// Deadlines skipped in total (`SkipMissed`).
    skipped_periods: u64,
}

impl PeriodicTimer {
    /// A timer of period `period` whose first deadline is one period from now
    /// (as cyclictest starts: `next = now + interval`).
    pub fn new(period: Duration, policy: OverrunPolicy) -> Result<Self, TimerError> {
        let period_ns = Self::checked_period_ns(period)?;
        Ok(Self::starting_at(
            monotonic_now_ns() + period_ns,
            period_ns,
            policy,
        ))
    }

    /// A timer whose first deadline is `first_deadline_ns` (CLOCK_MONOTONIC ns), period
    /// `period_ns` (> 0; use [`PeriodicTimer::new`] for a checked `Duration`).
    pub fn starting_at(first_deadline_ns: u64, period_ns: u64, policy: OverrunPolicy) -> Self {
        PeriodicTimer {
            period_ns: period_ns.max(1),
            next_deadline_ns: first_deadline_ns,
            cycles: 0,
            policy,
            overruns: 0,
            skipped_periods: 0,
        }
    }

    fn checked_period_ns(period: Duration) -> Result<u64, TimerError> {
        if period.is_zero() || period > MAX_PERIOD {
            return Err(TimerError::InvalidPeriod(period));
        }
        Ok(period.as_nanos() as u64)
    }

    /// Sleeps to the next deadline (after applying the overrun policy), then measures the wake.
    pub fn wait(&mut self) -> Result<Wake, TimerError> {
        let plan = plan_deadline(
            self.next_deadline_ns,
            monotonic_now_ns(),
            self.period_ns,
            self.policy,
        );
        sleep_until_ns(plan.deadline_ns)?;
        let woke_ns = monotonic_now_ns();
        let wake = Wake {
            cycle: self.cycles,
            deadline_ns: plan.deadline_ns,
            woke_ns,
            wake_latency_ns: woke_ns.saturating_sub(plan.deadline_ns),
            overrun: plan.overrun,
            skipped_periods: plan.skipped_periods,
        };
        self.cycles += 1;
        self.overruns += u64::from(plan.overrun);
        self.skipped_periods += plan.skipped_periods;
        self.next_deadline_ns = plan.deadline_ns + self.period_ns;
        Ok(wake)
    }

    /// Period T, ns.
    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }
    /// The next scheduled deadline, CLOCK_MONOTONIC ns.
    pub fn next_deadline_ns(&self) -> u64 {
        self.next_deadline_ns
    }
    /// Wakes so far.
    pub fn cycles(&self) -> u64 {
        self.cycles
    }
    /// Waits that began after their deadline.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }
    /// Deadlines skipped in total under `SkipMissed`.
    pub fn skipped_periods(&self) -> u64 {
        self.skipped_periods
    }
    /// The overrun policy.
    pub fn policy(&self) -> OverrunPolicy {
        self.policy
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: u64 = 1_000_000;

    #[test]
    fn on_time_keeps_the_scheduled_deadline() {
        for policy in [OverrunPolicy::SkipMissed, OverrunPolicy::CatchUp] {
            let plan = plan_deadline(5 * T, 5 * T - 10, T, policy);
            assert_eq!(
                plan,
                DeadlinePlan {
                    deadline_ns: 5 * T,
                    skipped_periods: 0,
                    overrun: false
                }
            );
            // exactly at the deadline is not late (cyclictest's strict `now > next`)
            assert!(!plan_deadline(5 * T, 5 * T, T, policy).overrun);
        }
    }

    #[test]
    fn skip_missed_keeps_the_grid_and_counts_the_skipped_deadlines() {
        // 2.5 periods late: deadlines 5T, 6T, 7T are past, 8T is the first ahead.
        let plan = plan_deadline(5 * T, 7 * T + T / 2, T, OverrunPolicy::SkipMissed);
        assert_eq!(plan.deadline_ns, 8 * T);
        assert_eq!(plan.skipped_periods, 3);
        assert!(plan.overrun);
        // 1 ns late skips exactly one.
        let plan = plan_deadline(5 * T, 5 * T + 1, T, OverrunPolicy::SkipMissed);
        assert_eq!((plan.deadline_ns, plan.skipped_periods), (6 * T, 1));
        // landing exactly on a later deadline: that one is still usable.
        let plan = plan_deadline(5 * T, 7 * T, T, OverrunPolicy::SkipMissed);
        assert_eq!((plan.deadline_ns, plan.skipped_periods), (7 * T, 2));
    }

    #[test]
    fn catch_up_keeps_the_missed_deadline() {
        let plan = plan_deadline(5 * T, 9 * T, T, OverrunPolicy::CatchUp);
        assert_eq!(
            plan,
            DeadlinePlan {
                deadline_ns: 5 * T,
                skipped_periods: 0,
                overrun: true
            }
        );
    }

    #[test]
    fn invalid_periods_are_rejected() {
        assert_eq!(
            PeriodicTimer::new(Duration::ZERO, OverrunPolicy::SkipMissed).err(),
            Some(TimerError::InvalidPeriod(Duration::ZERO))
        );
        assert!(PeriodicTimer::new(Duration::from_secs(7200), OverrunPolicy::CatchUp).is_err());
    }

    #[test]
    fn policy_names_in_config_are_kebab_case() {
        let policy: OverrunPolicy = serde_json::from_str("\"catch-up\"").unwrap();
        assert_eq!(policy, OverrunPolicy::CatchUp);
        assert_eq!(
            serde_json::to_string(&OverrunPolicy::SkipMissed).unwrap(),
            "\"skip-missed\""
        );
    }
}
