//! The simulated loop's cycle allocates nothing in steady state: a counting global allocator
//! (this test binary only) sees zero allocations over 10 000 cycles, and does see the one
//! allocation made on purpose.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

struct CountingAllocator;

static COUNTING: AtomicBool = AtomicBool::new(false);
static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if COUNTING.load(Ordering::Relaxed) {
            ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn count_during(f: impl FnOnce()) -> u64 {
    ALLOCATIONS.store(0, Ordering::SeqCst);
    COUNTING.store(true, Ordering::SeqCst);
    f();
    COUNTING.store(false, Ordering::SeqCst);
    ALLOCATIONS.load(Ordering::SeqCst)
}

#[test]
fn steady_state_cycles_do_not_allocate() {
    // one test function: the counter is global, parallel tests would disturb it
    for name in ["paper-prop-under50", "paper-vsc-over50-estimated"] {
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
