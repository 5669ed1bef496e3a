//! The timer and the histogram allocate nothing after construction: 10 000 timer waits, each
//! recorded into a histogram (and its percentiles read), under a counting global allocator.

use std::time::Duration;

use pneuma_rt::{measure_wake_latency, LatencyHistogram, OverrunPolicy, PeriodicTimer};

#[global_allocator]
static GLOBAL: testkit::alloc::CountingAllocator = testkit::alloc::CountingAllocator;

use testkit::alloc::allocations_during;

#[test]
fn the_counting_allocator_sees_allocations() {
    // Guards the test below against a counter that never counts.
    let allocations = allocations_during(|| {
        let boxed = std::hint::black_box(Box::new([0u8; 64]));
        drop(boxed);
    });
    assert_eq!(allocations, 1);
}

#[test]
fn ten_thousand_waits_and_records_allocate_nothing() {
    const WAITS: u64 = 10_000;
    let mut histogram = LatencyHistogram::new(1000, 32).unwrap();
    // A short period keeps the test quick; overruns on a busy machine are fine here.
    let mut timer =
        PeriodicTimer::new(Duration::from_micros(20), OverrunPolicy::SkipMissed).unwrap();
    let mut percentile_sum = 0u64;
    let allocations = allocations_during(|| {
        let counts = measure_wake_latency(&mut timer, &mut histogram, WAITS).unwrap();
        assert_eq!(counts.cycles, WAITS);
        // Overflows too: records past the bound keep their cycle numbers without allocating.
        for cycle in 0..100 {
            histogram.record(WAITS + cycle, 5_000_000);
        }
        percentile_sum += histogram.percentile_us(0.99).unwrap_or(0);
        percentile_sum += histogram.percentile_us(0.999).unwrap_or(0);
    });
    assert_eq!(allocations, 0, "allocations in the timer/histogram path");
    assert_eq!(histogram.sample_count(), WAITS + 100);
    assert!(histogram.overflow_count() >= 100);
    assert_eq!(histogram.overflow_cycles().len(), 32);
    std::hint::black_box(percentile_sum);
}
