//! Real-time support for pneuma's loops (the daemon's RT thread, the emulator): Linux plumbing,
//! no control maths.
//!
//! - [`config::RtConfig`] + [`setup::apply`]: mlockall, stack prefault, SCHED_FIFO (through the
//!   `thread-priority` crate) and CPU affinity for the calling thread, each step logged; a
//!   refusal by the OS is a loud warning and `RtReport::realtime == false`, or an error when
//!   `require_realtime` is set.
//! - [`timer::PeriodicTimer`]: absolute-deadline sleep (`clock_nanosleep`, CLOCK_MONOTONIC,
//!   TIMER_ABSTIME), wake-up latency measured as cyclictest does, overrun policy.
//! - [`histogram::LatencyHistogram`]: preallocated 1 us buckets, overflows and their cycle
//!   numbers, percentiles, cyclictest's `-h` output format; [`cyclictest`] reads that format.
//!
//! - [`bus_load`]: bit counts of CAN frames with worst-case bit stuffing, the bus load of one
//!   control cycle of the DAQ protocol and the loop rate at which the bus saturates.
//!
//! Nothing in the timer or the histogram allocates after construction. The `pneuma-latency`
//! binary (src/bin) is a cyclictest-like measuring tool built on these, with a side-by-side
//! comparison against cyclictest itself.

pub mod bus_load;
pub mod config;
pub mod cyclictest;
pub mod histogram;
pub mod setup;
pub mod timer;

pub use config::{RtConfig, RtConfigError};
pub use cyclictest::{parse_cyclictest_histogram, CyclictestParseError};
pub use histogram::{HistogramError, LatencyHistogram, LatencySummary};
pub use setup::{apply, RtReport, RtSetupError};
pub use timer::{monotonic_now_ns, plan_deadline, OverrunPolicy, PeriodicTimer, TimerError, Wake};

/// Counts of one [`measure_wake_latency`] run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct LatencyLoopCounts {
    /// Wakes measured.
    pub cycles: u64,
    /// Waits that began after their deadline.
    pub overruns: u64,
    /// Deadlines skipped (`OverrunPolicy::SkipMissed`).
    pub skipped_periods: u64,
}

/// cyclictest's measuring loop: `loops` wakes of `timer`, each wake-up latency recorded into
/// `histogram` under its cycle number. Allocation-free.
pub fn measure_wake_latency(
    timer: &mut PeriodicTimer,
    histogram: &mut LatencyHistogram,
    loops: u64,
) -> Result<LatencyLoopCounts, TimerError> {
    let mut counts = LatencyLoopCounts {
        cycles: 0,
        overruns: 0,
        skipped_periods: 0,
    };
    for _ in 0..loops {
        let wake = timer.wait()?;
        histogram.record(wake.cycle, wake.wake_latency_ns);
        counts.cycles += 1;
        counts.overruns += u64::from(wake.overrun);
        counts.skipped_periods += wake.skipped_periods;
    }
    Ok(counts)
}
