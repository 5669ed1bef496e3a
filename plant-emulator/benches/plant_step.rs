//! Cost of the plant: one RK4 integrator step, one second of simulated time (100 000 steps at
//! the default 10 us), for both valve laws, moving at speed under a sine command; and the
//! 10 s offline runs of `pneuma-plant offline --command sine:{0.1,0.3},1.0 --duration 10`
//! (command held per 1 ms, CSV rows formatted into a sink) with both integrators, `dopri5`
//! and the reference `rk4`, whose times give `realtime_factor = 10 s / time`.
//! Run: `cargo bench -p plant-emulator --bench plant_step`.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use plant_emulator::{
    run_offline, CommandProfile, IntegratorMethod, Plant, PlantConfig, ValveKind,
};

fn plant(kind: ValveKind) -> Plant {
    let mut config = PlantConfig::default();
    config.valve.kind = kind;
    match Plant::new(config) {
        Ok(plant) => plant,
        Err(e) => panic!("default config must be valid: {e}"),
    }
}

fn bench_plant(c: &mut Criterion) {
    for (name, kind) in [
        ("polynomial", ValveKind::Polynomial),
        ("iso6358", ValveKind::Iso6358),
    ] {
        let plant = plant(kind);
        // a state in motion (friction in the sliding regime, both chambers flowing)
        let mut moving = plant.initial_state();
        plant.advance(&mut moving, 0.4, 0.05);
        c.bench_function(&format!("step/{name}"), |b| {
            let mut state = moving;
            b.iter(|| {
                plant.step(black_box(&mut state), black_box(0.4));
                if state.position_m >= 0.95 {
                    state = moving;
                }
            })
        });
        let profile = CommandProfile::Sine {
            amplitude: 0.3,
            frequency_hz: 1.0,
        };
        let mut group = c.benchmark_group(format!("one_second/{name}"));
        group.sample_size(10);
        group.bench_function("sine_0.3_1hz", |b| {
            b.iter(|| {
                let mut state = plant.initial_state();
                let h = plant.step_s();
                for k in 0..100_000u32 {
                    let u = profile.value_at(f64::from(k) * h);
                    plant.step(&mut state, u);
                }
                black_box(state)
            })
        });
        group.finish();
    }
    let mut group = c.benchmark_group("offline_10s");
    group.sample_size(10);
    for method in [IntegratorMethod::Dopri5, IntegratorMethod::Rk4] {
        let mut plant = plant(ValveKind::Polynomial);
        plant.set_integrator_method(method);
        for (name, amplitude) in [("sine_0.1_1hz", 0.1), ("sine_0.3_1hz", 0.3)] {
            let profile = CommandProfile::Sine {
                amplitude,
                frequency_hz: 1.0,
            };
            group.bench_function(format!("{}/{name}_csv_every_1ms", method.name()), |b| {
                b.iter(|| {
                    run_offline(&plant, &profile, 10.0, 1e-3, 1, &mut std::io::sink())
                        .map(black_box)
                })
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench_plant);
criterion_main!(benches);
