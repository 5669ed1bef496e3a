//! One controller step (estimators + adaptation + mechanical and pneumatic laws + inversion),
//! in exact and estimated mode: `cargo bench -p pneumatics --bench controller_step`
//! (goal <= 1 us median). `step_prop_estimated_jittered_dt` feeds a different interval every
//! step (1 ms +- up to 50 us, as the measured SYNC times of `bus.sample_time = "sync-sent"`
//! do), so the observer and the filters re-discretize on every step.
//!
//! The parts beyond the paper (all off by default) are benched side by side with today's
//! step, each id the baseline's plus a suffix:
//! - `_friction`: `[adaptation.friction] enabled` alone (eqs. (P21)-(P22));
//! - `_adaptive`: `[adaptation.friction]` and `[adaptation.mass]` enabled (P21-P23);
//! - `_pressure_observer`: `[estimator] pressure_observer_bandwidth_rad_s = 50` alone (P17);
//! - `_acceleration_filter`: `[estimator] acceleration_filter_bandwidth_rad_s = 100` alone (P18);
//! - `_law_position`: `[estimator] law_position = "estimated"` alone (P19);
//! - `_quiet`: the quiet valve, all of them but the acceleration filter, with
//!   `observer_bandwidth_rad_s = 70` (as `apply_quiet_valve` in daemon/src/sim.rs sets them).

use criterion::{criterion_group, criterion_main, Criterion};
use pneumatics::{
    Controller, ControllerSettings, LawKind, LawPosition, Measurement, Trajectory, TrueSignals,
};

/// Which of the optional parts a bench switches on.
#[derive(Clone, Copy)]
enum Parts {
    /// None: today's step.
    Paper,
    Friction,
    /// Friction and mass adaptation.
    Adaptive,
    PressureObserver,
    AccelerationFilter,
    LawPosition,
    /// The quiet valve (daemon/src/sim.rs `apply_quiet_valve`), friction adaptation included.
    Quiet,
}

// the quiet valve's bandwidths (daemon/src/sim.rs `QUIET_*_RAD_S`) and the acceleration
// filter's (benched alone), rad/s
const QUIET_PRESSURE_OBSERVER_RAD_S: f64 = 50.0;
const QUIET_ACCELERATION_FILTER_RAD_S: f64 = 100.0;
const QUIET_OBSERVER_RAD_S: f64 = 70.0;

fn settings(law: LawKind, parts: Parts) -> ControllerSettings {
    let mut settings = ControllerSettings::default();
    settings.controller.law = law;
    let estimator = &mut settings.estimator;
    let friction = &mut settings.adaptation.friction;
    match parts {
        Parts::Paper => {}
        Parts::Friction => friction.enabled = true,
        Parts::Adaptive => {
            friction.enabled = true;
            settings.adaptation.mass.enabled = true;
        }
        Parts::PressureObserver => {
            estimator.pressure_observer_bandwidth_rad_s = QUIET_PRESSURE_OBSERVER_RAD_S;
        }
        Parts::AccelerationFilter => {
            estimator.acceleration_filter_bandwidth_rad_s = QUIET_ACCELERATION_FILTER_RAD_S;
        }
        Parts::LawPosition => estimator.law_position = LawPosition::Estimated,
        Parts::Quiet => {
            estimator.pressure_observer_bandwidth_rad_s = QUIET_PRESSURE_OBSERVER_RAD_S;
            estimator.observer_bandwidth_rad_s = QUIET_OBSERVER_RAD_S;
            estimator.law_position = LawPosition::Estimated;
            friction.enabled = true;
        }
    }
    settings
}

fn bench_step(c: &mut Criterion) {
    use LawKind::{Proportional as Prop, VariableStructure as Vsc};
    let trajectory = Trajectory::paper_sine();
    // each new variant right after its baseline, so both are measured under the same load
    for (name, law, exact, jitter, parts) in [
        ("step_prop_exact", Prop, true, false, Parts::Paper),
        (
            "step_prop_exact_friction",
            Prop,
            true,
            false,
            Parts::Friction,
        ),
        (
            "step_prop_exact_adaptive",
            Prop,
            true,
            false,
            Parts::Adaptive,
        ),
        ("step_vsc_exact", Vsc, true, false, Parts::Paper),
        ("step_prop_estimated", Prop, false, false, Parts::Paper),
        (
            "step_prop_estimated_pressure_observer",
            Prop,
            false,
            false,
            Parts::PressureObserver,
        ),
        (
            "step_prop_estimated_acceleration_filter",
            Prop,
            false,
            false,
            Parts::AccelerationFilter,
        ),
        (
            "step_prop_estimated_law_position",
            Prop,
            false,
            false,
            Parts::LawPosition,
        ),
        (
            "step_prop_estimated_friction",
            Prop,
            false,
            false,
            Parts::Friction,
        ),
        (
            "step_prop_estimated_quiet",
            Prop,
            false,
            false,
            Parts::Quiet,
        ),
        (
            "step_prop_estimated_jittered_dt",
            Prop,
            false,
            true,
            Parts::Paper,
        ),
        (
            "step_prop_estimated_quiet_jittered_dt",
            Prop,
            false,
            true,
            Parts::Quiet,
        ),
        ("step_vsc_estimated", Vsc, false, false, Parts::Paper),
        ("step_vsc_estimated_quiet", Vsc, false, false, Parts::Quiet),
    ] {
        let mut controller =
            Controller::new(settings(law, parts), 1e-3).expect("the bench settings are valid");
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
