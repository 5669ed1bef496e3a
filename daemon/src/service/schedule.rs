//! When the service thread polls: at the drain phase of every loop period, and at least every
//! service interval (a pure function of the clock, so it is tested without one).

/// Where in each loop period the service thread drains the RT thread's ring, as a share of the
/// period: past the in-cycle sample deadline (`bus.tpdo_deadline_fraction`, 0.4 by default)
/// and the cycle's compute, so the cycle's sample is almost always there. A fixed 1 ms sleep
/// instead woke at any phase: the sample waited 0..1 ms plus the sleep's overshoot.
pub const DRAIN_PHASE: f64 = 0.5;

/// The next poll of the service thread after `now_ns` (CLOCK_MONOTONIC): the next drain phase
/// point `origin_ns + (k + DRAIN_PHASE) period_ns`, but no later than `interval_ns` from now
/// (commands and the watchdog are served at least that often, whatever the period).
pub fn next_poll_ns(origin_ns: u64, period_ns: u64, now_ns: u64, interval_ns: u64) -> u64 {
    let latest = now_ns.saturating_add(interval_ns);
    if period_ns == 0 {
        return latest;
    }
    let first_phase = origin_ns + (period_ns as f64 * DRAIN_PHASE) as u64;
    let next_phase = if now_ns < first_phase {
        first_phase
    } else {
        first_phase + ((now_ns - first_phase) / period_ns + 1) * period_ns
    };
    next_phase.min(latest)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_service_thread_polls_at_the_drain_phase_of_each_period() {
        // 1 ms period from 10 ms on; polls at 10.5, 11.5, ... ms
        let (origin, period, interval) = (10_000_000, 1_000_000, 1_000_000);
        assert_eq!(
            next_poll_ns(origin, period, 9_000_000, interval),
            10_000_000
        );
        assert_eq!(
            next_poll_ns(origin, period, 10_100_000, interval),
            10_500_000
        );
        assert_eq!(
            next_poll_ns(origin, period, 10_500_000, interval),
            11_500_000
        );
        assert_eq!(
            next_poll_ns(origin, period, 11_499_999, interval),
            11_500_000
        );
        // a 5 ms period: still every 1 ms at least, the phase point when it comes first
        let period = 5_000_000;
        assert_eq!(
            next_poll_ns(origin, period, 10_100_000, interval),
            11_100_000
        );
        assert_eq!(
            next_poll_ns(origin, period, 12_000_000, interval),
            12_500_000
        );
        // no period known: the interval
        assert_eq!(next_poll_ns(origin, 0, 12_000_000, interval), 13_000_000);
    }
}
