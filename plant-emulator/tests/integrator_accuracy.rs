//! The fast integrator against the reference, open loop (docs/model.md#plant): over the command
//! profiles `pneuma-plant offline` supports (constant, step, sine, table), both valve laws and
//! the spool dynamics, `method = "dopri5"` (the default) stays within 1e-4 of the stroke in
//! position and within 1e-4 of p_s - p_atm in both pressures of RK4 at 10 us, compared at every
//! 1 ms control period (the command held over each period, as `pneuma-plant offline`, the DAQ
//! and `pneumad simulate` hold it). The closed-loop half is daemon/tests/integrator_accuracy.rs.
//! Deterministic: no wall clock.
//!
//! One exception, measured here: when the piston hits an end stop at speed, the 10 us RK4
//! resolves the contact instant only to its step, and the chamber at its dead volume is so
//! stiff then that its pressure is off by up to ~3e-4 of p_s - p_atm for a few ms (1.6 m/s
//! into the stop; RK4 at 0.1 us agrees with Dopri5 within 1.1e-6). Runs with such an impact
//! are held to the bound against RK4 at 1 us instead (and to the position bound against
//! 10 us); a pressure miss against 10 us without an impact fails.

use plant_emulator::{CommandProfile, IntegratorMethod, Plant, PlantConfig, PlantState, ValveKind};

/// The control period the plant is advanced by, s.
const PERIOD_S: f64 = 1e-3;
/// The accuracy bound, as a fraction of the stroke (position) and of p_s - p_atm (pressures).
const BOUND: f64 = 1e-4;

/// Largest position and pressure differences over a run, as fractions of their ranges, and
/// both final states.
struct Deviation {
    position: f64,
    pressure: f64,
    /// Periods in which the reference piston arrived at an end stop faster than 0.1 m/s.
    impacts: u32,
    fast: PlantState,
    reference: PlantState,
}

fn plant(config: PlantConfig, method: IntegratorMethod) -> Plant {
    let mut plant = Plant::new(config).expect("test config is valid");
    plant.set_integrator_method(method);
    plant
}

/// Runs both methods side by side for `duration_s` under `spec`, comparing every period.
fn deviation(config: PlantConfig, spec: &str, duration_s: f64, step_s: f64) -> Deviation {
    let fast = plant(config, IntegratorMethod::Dopri5);
    let mut reference = plant(config, IntegratorMethod::Rk4);
    reference.set_step_s(step_s);
    let profile = CommandProfile::parse(spec).expect("a valid spec");
    let (mut x, mut x_ref) = (fast.initial_state(), reference.initial_state());
    let stroke = config.cylinder.stroke_m;
    let pressure_range = config.cylinder.supply_pressure_pa - config.cylinder.atm_pressure_pa;
    let (mut position, mut pressure) = (0.0_f64, 0.0_f64);
    let mut impacts = 0;
    let periods = (duration_s / PERIOD_S).round() as u64;
    for k in 0..periods {
        let command = profile.value_at(k as f64 * PERIOD_S);
        fast.advance(&mut x, command, PERIOD_S);
        let before = x_ref;
        reference.advance(&mut x_ref, command, PERIOD_S);
        let at_stop = |s: &PlantState| s.position_m == 0.0 || s.position_m == stroke;
        if at_stop(&x_ref) && !at_stop(&before) && before.velocity_mps.abs() > 0.1 {
            impacts += 1;
        }
        position = position.max((x.position_m - x_ref.position_m).abs() / stroke);
        pressure = pressure
            .max((x.p1_pa - x_ref.p1_pa).abs() / pressure_range)
            .max((x.p2_pa - x_ref.p2_pa).abs() / pressure_range);
        assert!(
            (0.0..=stroke).contains(&x.position_m),
            "{spec}: y = {} left [0, L] at period {k}",
            x.position_m
        );
    }
    Deviation {
        position,
        pressure,
        impacts,
        fast: x,
        reference: x_ref,
    }
}

fn print_deviation(label: &str, d: &Deviation) {
    println!(
        "{label}: max |y - y_ref| = {:.3e} L, max |p - p_ref| = {:.3e} (p_s - p_atm), \
         {} impact(s)",
        d.position, d.pressure, d.impacts
    );
}

/// Dopri5 against RK4 at 10 us, within the bound; against RK4 at 1 us where an impact
/// explains a pressure miss (module docs). Returns the run against 10 us.
fn check(label: &str, config: PlantConfig, spec: &str, duration_s: f64) -> Deviation {
    let d = deviation(config, spec, duration_s, 1e-5);
    print_deviation(&format!("{label} vs rk4 10 us"), &d);
    assert!(
        d.position <= BOUND,
        "{label}: position off by {:e} of the stroke",
        d.position
    );
    if d.pressure > BOUND {
        assert!(
            d.impacts > 0,
            "{label}: pressure off by {:e} of p_s - p_atm without an end-stop impact",
            d.pressure
        );
        let fine = deviation(config, spec, duration_s, 1e-6);
        print_deviation(&format!("{label} vs rk4 1 us"), &fine);
        assert!(
            fine.position <= BOUND && fine.pressure <= BOUND,
            "{label}: off by {:e} L, {:e} (p_s - p_atm) of RK4 at 1 us",
            fine.position,
            fine.pressure
        );
    }
    d
}

fn with_valve(kind: ValveKind) -> PlantConfig {
    let mut config = PlantConfig::default();
    config.valve.kind = kind;
    config
}

#[test]
fn dopri5_is_the_default() {
    assert_eq!(
        PlantConfig::default().integrator.method,
        IntegratorMethod::Dopri5
    );
}

#[test]
fn open_loop_profiles_stay_within_the_bound_of_rk4_at_10_us() {
    let dir = tempfile::tempdir().unwrap();
    let table = dir.path().join("ramp.csv");
    // a ramp up, a hold, a reversal through zero: the table profile, linear interpolation
    std::fs::write(&table, "t,u\n0,0\n0.5,0.4\n1.0,0.4\n1.5,-0.3\n2.0,0.0\n").unwrap();
    let table_spec = format!("file:{}", table.display());
    let cases: Vec<(&str, f64)> = vec![
        ("sine:0.1,1.0", 10.0),
        ("sine:0.3,1.0", 4.0),
        ("sine:0.05,5.0", 2.0),
        ("step:0.5@0.1", 1.5),
        ("step:-0.2@0.05", 1.5),
        ("const:0.02", 2.0),
        (&table_spec, 2.0),
    ];
    for kind in [ValveKind::Polynomial, ValveKind::Iso6358] {
        for (spec, duration_s) in &cases {
            check(
                &format!("{kind:?} {spec} {duration_s} s"),
                with_valve(kind),
                spec,
                *duration_s,
            );
        }
    }
}

#[test]
fn end_stops_keep_their_semantics() {
    // driven into each stop and held there: both methods rest exactly at the stop, at rest
    for (spec, stop) in [
        ("const:0.6", 1.0),
        ("const:-0.6", 0.0),
        ("sine:1.0,2.0", -1.0),
    ] {
        let d = check(
            &format!("end stops {spec}"),
            PlantConfig::default(),
            spec,
            3.0,
        );
        if stop >= 0.0 {
            assert_eq!(d.fast.position_m, stop, "{spec}");
            assert_eq!(d.reference.position_m, stop, "{spec}");
            assert_eq!(d.fast.velocity_mps, 0.0, "{spec}");
        }
    }
}

#[test]
fn spool_dynamics_and_a_load_stay_within_the_bound() {
    let mut config = PlantConfig::default();
    config.spool.enabled = true;
    check("spool on", config, "sine:0.3,1.0", 3.0);
    let config = PlantConfig {
        external_force_n: 80.0,
        ..PlantConfig::default()
    };
    check("80 N load", config, "step:0.4@0.2", 2.0);
}

#[test]
fn a_tolerance_too_loose_is_caught_by_the_bound() {
    // the comparison is not vacuous: with a tolerance 10^4 x the default the deviation grows
    let mut loose = PlantConfig::default();
    loose.integrator.tolerance = 1e-2;
    let tight = deviation(PlantConfig::default(), "sine:0.3,1.0", 2.0, 1e-5);
    let coarse = deviation(loose, "sine:0.3,1.0", 2.0, 1e-5);
    println!(
        "tolerance 1e-2: {:.3e} L, {:.3e} range; default: {:.3e} L, {:.3e} range",
        coarse.position, coarse.pressure, tight.position, tight.pressure
    );
    assert!(coarse.position.max(coarse.pressure) > tight.position.max(tight.pressure));
}

#[test]
fn dopri5_steps_are_few_and_deterministic() {
    let plant = plant(PlantConfig::default(), IntegratorMethod::Dopri5);
    let profile = CommandProfile::parse("sine:0.1,1.0").unwrap();
    let run = || {
        let mut state = plant.initial_state();
        let (mut accepted, mut rejected) = (0, 0);
        for k in 0..2000u32 {
            let counts = plant.advance(&mut state, profile.value_at(f64::from(k) * 1e-3), 1e-3);
            accepted += counts.accepted;
            rejected += counts.rejected;
        }
        (state, accepted, rejected)
    };
    let (first, accepted, rejected) = run();
    assert_eq!(run().0, first, "same inputs, same state to the bit");
    println!("2 s of sine:0.1,1.0: {accepted} accepted, {rejected} rejected steps");
    // RK4 at 10 us takes 200 000 steps of 4 evaluations; Dopri5 a few per period of 7
    assert!(accepted + rejected < 2000 * 3, "{accepted} + {rejected}");
}
