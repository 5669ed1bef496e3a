//! One controller step (estimators + adaptation + mechanical and pneumatic laws + inversion),
//! in exact and estimated mode: `cargo bench -p pneumatics --bench controller_step`
//! (goal <= 1 us median). `step_prop_estimated_jittered_dt` feeds a different interval every
//! step (1 ms +- up to 50 us, as the measured SYNC times of `bus.sample_time = "sync-sent"`
//! do), so the observer and the filters re-discretize on every step.

use criterion::{criterion_group, criterion_main, Criterion};
use pneumatics::{Controller, ControllerSettings, LawKind, Measurement, Trajectory, TrueSignals};

fn bench_step(c: &mut Criterion) {
    let trajectory = Trajectory::paper_sine();
    for (name, law, exact, jitter) in [
        ("step_prop_exact", LawKind::Proportional, true, false),
        ("step_vsc_exact", LawKind::VariableStructure, true, false),
        ("step_prop_estimated", LawKind::Proportional, false, false),
        (
            "step_prop_estimated_jittered_dt",
            LawKind::Proportional,
            false,
            true,
        ),
    ] {
        let mut settings = ControllerSettings::default();
        settings.controller.law = law;
        let mut controller = Controller::new(settings, 1e-3).expect("default settings are valid");
        let mut k: u64 = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                // a synthetic, slowly moving state so every branch is exercised
                let t = (k % 10_000) as f64 * 1e-3;
                k += 1;
                let (s, co) = (2.0 * t).sin_cos();
                let m = Measurement {
                    position_m: 0.5 + 0.44 * s,
                    pressure_1_pa: 4.0e5 + 1.0e5 * co,
                    pressure_2_pa: 4.0e5 - 0.8e5 * co,
                    supply_pressure_pa: 7.0e5,
                    truth: exact.then_some(TrueSignals {
                        velocity_mps: 0.88 * co,
                        acceleration_mps2: -1.76 * s,
                        flow_1_kgps: 0.004 * co,
                        flow_2_kgps: -0.004 * co,
                    }),
                };
                // a deterministic +-50 us pattern, never the same twice in a row
                let dt_s = if jitter {
                    1e-3 + 1e-6 * ((k.wrapping_mul(7919) % 101) as f64 - 50.0)
                } else {
                    1e-3
                };
                let out = controller.step(&m, &trajectory.sample(t), dt_s);
                std::hint::black_box(out.command)
            })
        });
    }
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
