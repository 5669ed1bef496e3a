//! The plant's step is allocation-free (it runs inside the daemon's real-time loop in
//! simulation, and in the emulator's sampling loop): counted with a wrapping global allocator.
//! Only the test's own thread is counted: libtest's main thread may allocate meanwhile (a
//! loaded run once counted 4 foreign allocations).

use plant_emulator::{CommandProfile, Plant, PlantConfig, SensorChannel, SensorFault, ValveKind};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct CountingAllocator;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Set on the thread under test (a const initialiser: reading it never allocates).
    static COUNTED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTED.try_with(|c| c.get()).unwrap_or(false) {
            ALLOCATIONS.fetch_add(1, Ordering::SeqCst);
        }
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc` above with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn advance_signals_profiles_samplers_and_sensors_do_not_allocate() {
    COUNTED.with(|c| c.set(true));
    for kind in [ValveKind::Polynomial, ValveKind::Iso6358] {
        let mut config = PlantConfig::default();
        config.valve.kind = kind;
        config.spool.enabled = true;
        config.sensors.pressure_noise_pa = 100.0;
        let plant = Plant::new(config).expect("valid");
        let profile = CommandProfile::parse("sine:0.8,2.0").expect("valid spec");
        let mut sensors = plant.sensor_model(5);
        sensors.set_fault(SensorChannel::P2, SensorFault::Dropout(0.5));
        let mut state = plant.initial_state();
        let mut checksum = 0.0;
        let table = CommandProfile::from_csv_text("0,0\n0.5,0.5\n1.5,-0.5\n").expect("valid table");

        let before = ALLOCATIONS.load(Ordering::SeqCst);
        for _ in 0..2000 {
            let u = profile.value_at(state.time_s);
            plant.advance(&mut state, u, 1e-3);
            let signals = plant.signals(&state, u);
            let counts = sensors.sample(&state, config.cylinder.supply_pressure_pa);
            checksum += signals.friction_n + f64::from(counts.p1);
        }
        for sampled in [&profile, &table] {
            let mut sampler = sampled.sampler(1e-5);
            for _ in 0..200_000 {
                checksum += sampler.next_value();
            }
        }
        let allocated = ALLOCATIONS.load(Ordering::SeqCst) - before;

        assert!(checksum.is_finite());
        assert_eq!(
            allocated, 0,
            "{kind:?}: {allocated} allocations in 2 s of simulation"
        );
    }
}
