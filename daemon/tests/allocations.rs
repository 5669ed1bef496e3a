//! The simulated loop's cycle allocates nothing in steady state: a counting global allocator
//! (this test binary only) sees zero allocations over 10 000 cycles, and does see the one
//! allocation made on purpose.

#[global_allocator]
static GLOBAL: testkit::alloc::CountingAllocator = testkit::alloc::CountingAllocator;

use testkit::alloc::allocations_during as count_during;

#[test]
fn steady_state_cycles_do_not_allocate() {
    // one test function: the counter is global, parallel tests would disturb it
    for name in [
        "paper-prop-under50",
        "paper-vsc-over50-estimated",
        "paper-vsc-under50-noise2x-quiet",
    ] {
        let file = pneuma_daemon::sim::scenario(name).unwrap();
        let mut lp = pneuma_daemon::sim::build_loop(&file).unwrap();
        for _ in 0..500 {
            lp.run_cycle(); // start-up
        }
        let mut checksum = 0.0;
        let n = count_during(|| {
            for _ in 0..10_000 {
                let sample = lp.run_cycle();
                checksum += sample.command.command;
            }
        });
        assert!(checksum.is_finite());
        assert_eq!(n, 0, "{name}: {n} allocations in 10 000 cycles");
    }
    // sanity: the counter does count
    let n = count_during(|| {
        let v: Vec<u64> = std::hint::black_box(Vec::with_capacity(16));
        std::hint::black_box(&v);
    });
    assert!(n > 0, "the counting allocator saw nothing");
}
