//! The loop's clocks, both [`CycleClock`]s (docs/design.md#clocks): [`RtClock`], the
//! real-time one of `pneumad run` (CLOCK_MONOTONIC, absolute-deadline sleeps), and
//! [`SimulatedClock`], the simulated one of `pneumad simulate`, whose time jumps to each
//! deadline.

use std::time::Duration;

use pneuma_rt::monotonic_now_ns;
use pneuma_rt::timer::sleep_until_ns;

use crate::port::CycleClock;

/// The real-time clock of `pneumad run`: CLOCK_MONOTONIC, absolute-deadline sleep
/// (`clock_nanosleep`, TIMER_ABSTIME), loop time 0 = the first deadline.
#[derive(Debug, Clone, Copy)]
pub struct RtClock {
    /// CLOCK_MONOTONIC of loop time 0, ns.
    origin_ns: u64,
}

impl RtClock {
    /// A clock whose loop time 0 is `lead` from now.
    pub fn starting_in(lead: Duration) -> Self {
        Self {
            origin_ns: monotonic_now_ns() + lead.as_nanos() as u64,
        }
    }

    /// CLOCK_MONOTONIC of loop time 0, ns.
    pub fn origin_ns(&self) -> u64 {
        self.origin_ns
    }
}

impl CycleClock for RtClock {
    fn wait_until(&mut self, deadline_ns: u64) -> u64 {
        let absolute = self.origin_ns + deadline_ns;
        // EINTR is retried inside; another error cannot happen with a valid timespec, and if it
        // did the cycle would just start late (and show it as latency).
        let _ = sleep_until_ns(absolute);
        monotonic_now_ns().saturating_sub(absolute)
    }

    fn now_ns(&mut self) -> u64 {
        monotonic_now_ns().saturating_sub(self.origin_ns)
    }
}

/// A clock for simulated time: `wait_until` jumps to the deadline (latency 0), and time does
/// not move while a cycle computes.
#[derive(Debug, Clone, Copy, Default)]
pub struct SimulatedClock {
    now_ns: u64,
}

impl CycleClock for SimulatedClock {
    fn wait_until(&mut self, deadline_ns: u64) -> u64 {
        self.now_ns = self.now_ns.max(deadline_ns);
        self.now_ns - deadline_ns
    }

    fn now_ns(&mut self) -> u64 {
        self.now_ns
    }
}
