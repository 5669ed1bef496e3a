//! The plant's step is allocation-free (it runs inside the daemon's real-time loop in
//! simulation, and in the emulator's sampling loop): counted with the test kit's counting global allocator.
//! Only the test's own thread is counted: libtest's main thread may allocate meanwhile (a
//! loaded run once counted 4 foreign allocations).

use plant_emulator::{CommandProfile, Plant, PlantConfig, SensorChannel, SensorFault, ValveKind};

#[global_allocator]
static GLOBAL: testkit::alloc::CountingAllocator = testkit::alloc::CountingAllocator;

#[test]
fn advance_signals_profiles_samplers_and_sensors_do_not_allocate() {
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

        let allocated = testkit::alloc::allocations_during(|| {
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
        });

        assert!(checksum.is_finite());
        assert_eq!(
            allocated, 0,
            "{kind:?}: {allocated} allocations in 2 s of simulation"
        );
    }
}
