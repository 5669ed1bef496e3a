//! The physics of the plant, checked against what eqs. (1)-(3) and LuGre imply
//! (docs/model.md#plant, #friction): invariants of the chamber equations, equilibrium, symmetry, end stops,
//! stick-slip, spool dynamics, and convergence of the integrator.

use plant_emulator::{
    run_offline, CommandProfile, EndStop, IntegratorMethod, Plant, PlantConfig, PlantState,
    ValveKind,
};

fn plant(config: PlantConfig) -> Plant {
    Plant::new(config).expect("test config is valid")
}

fn with_valve(kind: ValveKind) -> PlantConfig {
    let mut config = PlantConfig::default();
    config.valve.kind = kind;
    config
}

const BOTH_VALVES: [ValveKind; 2] = [ValveKind::Polynomial, ValveKind::Iso6358];

/// Valve closed and the piston moved by an external force: each chamber is a closed adiabatic
/// volume, so eqs. (2)-(3) with q = 0 give p_i V_i^r = const.
#[test]
fn closed_valve_keeps_p_v_to_the_r_constant_while_a_force_moves_the_piston() {
    for force_n in [60.0, -60.0] {
        let config = PlantConfig {
            external_force_n: force_n,
            ..Default::default()
        };
        let plant = plant(config);
        let cyl = config.cylinder;
        let invariant = |s: &PlantState| {
            let (v1, v2) = cyl.volumes(s.position_m);
            (
                s.p1_pa * v1.powf(cyl.heat_ratio),
                s.p2_pa * v2.powf(cyl.heat_ratio),
            )
        };
        let mut state = plant.initial_state();
        let (start1, start2) = invariant(&state);
        let mut travel: f64 = 0.0;
        for _ in 0..500 {
            plant.advance(&mut state, 0.0, 1e-3);
            travel = travel.max((state.position_m - 0.5).abs());
            let (now1, now2) = invariant(&state);
            assert!(
                (now1 / start1 - 1.0).abs() < 1e-3,
                "chamber 1 at t = {}",
                state.time_s
            );
            assert!(
                (now2 / start2 - 1.0).abs() < 1e-3,
                "chamber 2 at t = {}",
                state.time_s
            );
        }
        // the piston really moved (against the gas springs), in the force's direction
        assert!(travel > 0.01, "travel {travel} m");
        assert!((state.position_m - 0.5) * -force_n > 0.0);
    }
}

/// Piston held and the valve open: eqs. (2)-(3) reduce to p_i_dot = r R T q_i / V_i, so the
/// integrated mass flow equals V_i (change of p_i) / (r R T).
#[test]
fn held_piston_integrated_flow_matches_the_pressure_change() {
    for kind in BOTH_VALVES {
        for command in [0.6, -0.6, 0.2] {
            let config = with_valve(kind);
            let mut plant = plant(config);
            plant.set_piston_locked(true);
            let cyl = config.cylinder;
            let mut state = plant.initial_state();
            let start = state;
            let (mut mass1, mut mass2) = (0.0, 0.0);
            let h = plant.step_s();
            let mut before = plant.signals(&state, command);
            for _ in 0..5000 {
                plant.step(&mut state, command);
                let after = plant.signals(&state, command);
                // trapezoidal integral of the true flows
                mass1 += 0.5 * h * (before.q1_kgps + after.q1_kgps);
                mass2 += 0.5 * h * (before.q2_kgps + after.q2_kgps);
                before = after;
            }
            assert_eq!(state.position_m, start.position_m);
            assert_eq!(state.velocity_mps, 0.0);
            let (v1, v2) = cyl.volumes(state.position_m);
            let from_pressure1 = v1 * (state.p1_pa - start.p1_pa) / cyl.rrt();
            let from_pressure2 = v2 * (state.p2_pa - start.p2_pa) / cyl.rrt();
            // the pressures changed substantially (not a vacuous comparison)
            assert!(
                (state.p1_pa - start.p1_pa).abs() > 2e4,
                "{kind:?} u {command}"
            );
            assert!(
                (mass1 / from_pressure1 - 1.0).abs() < 5e-3,
                "{kind:?} u {command}: {mass1} vs {from_pressure1}"
            );
            assert!(
                (mass2 / from_pressure2 - 1.0).abs() < 5e-3,
                "{kind:?} u {command}: {mass2} vs {from_pressure2}"
            );
        }
    }
}

#[test]
fn nothing_moves_at_u_zero_in_equilibrium() {
    for kind in BOTH_VALVES {
        let plant = plant(with_valve(kind));
        let start = plant.initial_state();
        let mut state = start;
        plant.advance(&mut state, 0.0, 1.0);
        assert_eq!(
            state,
            PlantState {
                time_s: state.time_s,
                ..start
            },
            "{kind:?}"
        );
        assert!((state.time_s - 1.0).abs() < 1e-9);
        let signals = plant.signals(&state, 0.0);
        assert_eq!(signals.acceleration_mps2, 0.0);
        assert_eq!((signals.q1_kgps, signals.q2_kgps), (0.0, 0.0));
    }
}

/// With equal dead volumes and mirror-symmetric flow maxima, the command -u(t) from the
/// middle of the stroke gives the mirror image of the motion under u(t).
#[test]
fn mirrored_command_gives_mirrored_motion_on_a_symmetric_cylinder() {
    for kind in BOTH_VALVES {
        let mut config = with_valve(kind);
        config.cylinder.dead_volume_2_m3 = config.cylinder.dead_volume_1_m3;
        config.valve.q2_fill_kgps = config.valve.q1_fill_kgps;
        config.valve.q2_exh_kgps = config.valve.q1_exh_kgps;
        config.valve.c2_fill_m3_per_s_pa = config.valve.c1_fill_m3_per_s_pa;
        config.valve.c2_exh_m3_per_s_pa = config.valve.c1_exh_m3_per_s_pa;
        let plant = plant(config);
        let half = 0.5 * config.cylinder.stroke_m;
        let profile = CommandProfile::parse("sine:0.4,1.5").unwrap();
        let (mut a, mut b) = (plant.initial_state(), plant.initial_state());
        let mut largest_excursion: f64 = 0.0;
        for k in 0..150_000u32 {
            let u = profile.value_at(f64::from(k) * plant.step_s());
            plant.step(&mut a, u);
            plant.step(&mut b, -u);
            largest_excursion = largest_excursion.max((a.position_m - half).abs());
            if k % 1000 == 0 {
                assert!(
                    ((a.position_m - half) + (b.position_m - half)).abs() < 1e-6,
                    "{kind:?} t = {}",
                    a.time_s
                );
                assert!((a.velocity_mps + b.velocity_mps).abs() < 1e-5);
                assert!((a.p1_pa - b.p2_pa).abs() < 1.0 && (a.p2_pa - b.p1_pa).abs() < 1.0);
                assert!((a.bristle_z_m + b.bristle_z_m).abs() < 1e-9);
            }
        }
        assert!(
            largest_excursion > 0.1,
            "{kind:?}: moved only {largest_excursion} m"
        );
    }
}

/// Full command drives the piston into the end stop, which holds it there: never beyond,
/// no bounce, velocity zero.
#[test]
fn end_stops_hold_the_piston_inside_the_stroke() {
    for kind in BOTH_VALVES {
        for (command, end) in [(1.0, 1.0), (-1.0, 0.0)] {
            let plant = plant(with_valve(kind));
            let mut state = plant.initial_state();
            let mut arrived_at = None;
            for k in 0..300_000u32 {
                plant.step(&mut state, command);
                assert!(
                    (0.0..=1.0).contains(&state.position_m),
                    "{kind:?} left the stroke: {}",
                    state.position_m
                );
                if arrived_at.is_none() && state.position_m == end {
                    arrived_at = Some(k);
                }
                if arrived_at.is_some() {
                    assert_eq!(
                        state.position_m, end,
                        "{kind:?} u {command}: bounced off the stop"
                    );
                    assert_eq!(state.velocity_mps, 0.0);
                }
            }
            assert!(
                arrived_at.is_some(),
                "{kind:?} u {command}: never reached the stop"
            );
            let expected_stop = if end == 0.0 {
                EndStop::Lower
            } else {
                EndStop::Upper
            };
            let signals = plant.signals(&state, command);
            assert_eq!(signals.end_stop, expected_stop);
            assert_eq!(signals.acceleration_mps2, 0.0);
            // the pushing chamber reaches supply, the other exhausts towards atmosphere
            let (push, other) = if command > 0.0 {
                (state.p1_pa, state.p2_pa)
            } else {
                (state.p2_pa, state.p1_pa)
            };
            assert!(push > 6.9e5 && other < 1.1e5, "{kind:?}: {push} {other}");
        }
    }
}

/// Reversing the command at the stop makes the piston leave it again (the stop holds only
/// against forces into it).
#[test]
fn piston_leaves_the_stop_when_the_force_reverses() {
    let plant = plant(PlantConfig::default());
    let mut state = plant.initial_state();
    plant.advance(&mut state, 1.0, 2.0);
    assert_eq!(state.position_m, 1.0);
    plant.advance(&mut state, -1.0, 0.5);
    assert!(state.position_m < 0.9, "{}", state.position_m);
}

/// A slowly filling chamber against static friction: the piston alternately sticks (only
/// LuGre's presliding creep, while the pressure force builds up to the breakaway force F_s)
/// and slips (friction falls towards F_c on the Stribeck curve, the piston jumps, the gas
/// spring relaxes, it sticks again) - stick-slip.
#[test]
fn lugre_shows_stick_slip_at_a_small_command() {
    let config = PlantConfig::default();
    let plant = plant(config);
    let friction = config.friction;
    let mut state = plant.initial_state();
    let (mut slips, mut slipping) = (0, false);
    let (mut stuck_ms, mut peak_pressure_force, mut least_slip_friction) = (0, 0.0_f64, f64::MAX);
    for _ in 0..5000 {
        plant.advance(&mut state, 0.005, 1e-3);
        let speed = state.velocity_mps.abs();
        let pressure_force = config.cylinder.area_m2 * (state.p1_pa - state.p2_pa);
        peak_pressure_force = peak_pressure_force.max(pressure_force);
        if !slipping && speed > 0.02 {
            slipping = true;
            slips += 1;
        } else if slipping && speed < 2e-3 {
            slipping = false;
        }
        if slipping {
            least_slip_friction = least_slip_friction.min(plant.signals(&state, 0.005).friction_n);
        }
        if speed < 2e-3 {
            stuck_ms += 1;
        }
    }
    // the steady sliding speed for this flow would be about 0.03 m/s; instead it jumps
    assert!(slips >= 5, "only {slips} slip phases in 5 s");
    assert!(stuck_ms > 2500, "stuck for only {stuck_ms} ms of 5000");
    // it breaks away near the static level and slides near the Coulomb level
    assert!(
        (0.9 * friction.static_n..1.05 * friction.static_n).contains(&peak_pressure_force),
        "breakaway at {peak_pressure_force} N"
    );
    assert!(
        least_slip_friction < 0.8 * friction.static_n,
        "{least_slip_friction}"
    );
}

/// Static friction holds the piston while the pressure force is below F_s; without friction
/// the same command moves it at once.
#[test]
fn static_friction_delays_the_start() {
    let travel_after = |enabled| {
        let mut config = PlantConfig::default();
        config.friction.enabled = enabled;
        let plant = plant(config);
        let mut state = plant.initial_state();
        plant.advance(&mut state, 0.005, 0.2);
        state.position_m - 0.5
    };
    let with_friction = travel_after(true);
    let without = travel_after(false);
    assert!(
        with_friction.abs() < 1e-4,
        "moved {with_friction} m against static friction"
    );
    assert!(without > 2e-3, "moved only {without} m without friction");
}

#[test]
fn spool_dynamics_follow_a_second_order_lag() {
    let mut config = PlantConfig::default();
    config.spool.enabled = true;
    let plant = plant(config);
    let mut state = plant.initial_state();
    let (mut peak, mut at_5ms) = (0.0_f64, 0.0);
    for k in 1..=5000 {
        plant.step(&mut state, 0.5);
        peak = peak.max(state.spool_position);
        if k == 500 {
            at_5ms = state.spool_position;
        }
    }
    // zeta = 0.7: overshoot exp(-pi zeta / sqrt(1 - zeta^2)) = 4.6 %
    let overshoot = peak / 0.5 - 1.0;
    assert!((overshoot - 0.046).abs() < 0.003, "overshoot {overshoot}");
    // 100 Hz: after 5 ms (half a period) it is on its way, not there
    assert!(at_5ms > 0.3 && at_5ms < 0.56, "{at_5ms}");
    assert!((state.spool_position - 0.5).abs() < 1e-3);
    assert!((plant.signals(&state, 0.5).valve_opening - state.spool_position).abs() < 1e-12);
}

/// The runs of the convergence test: y and p1 after `duration_s` of `spec` at a step.
fn final_state(config: PlantConfig, spec: &str, duration_s: f64, step_s: f64) -> PlantState {
    let mut plant = plant(config);
    plant.set_integrator_method(IntegratorMethod::Rk4);
    plant.set_step_s(step_s);
    let profile = CommandProfile::parse(spec).unwrap();
    run_offline(
        &plant,
        &profile,
        duration_s,
        1e-3,
        u64::MAX,
        &mut std::io::sink(),
    )
    .expect("a sink does not fail")
    .final_state
}

/// The integrator's accuracy (docs/model.md#plant): y and p1 after 2 s of `sine:0.3,1.0` at the default step agree with a step 10x
/// smaller within 0.1 % of their ranges (L, and p_s - p_atm).
#[test]
fn default_step_converges_within_a_tenth_percent_of_range() {
    for kind in BOTH_VALVES {
        let config = with_valve(kind);
        let coarse = final_state(config, "sine:0.3,1.0", 2.0, 1e-5);
        let fine = final_state(config, "sine:0.3,1.0", 2.0, 1e-6);
        let position_range = config.cylinder.stroke_m;
        let pressure_range = config.cylinder.supply_pressure_pa - config.cylinder.atm_pressure_pa;
        let y_error = (coarse.position_m - fine.position_m).abs() / position_range;
        let p1_error = (coarse.p1_pa - fine.p1_pa).abs() / pressure_range;
        assert!(y_error < 1e-3, "{kind:?}: y differs by {y_error} of range");
        assert!(
            p1_error < 1e-3,
            "{kind:?}: p1 differs by {p1_error} of range"
        );
        // the run went somewhere (not a comparison of two resting states)
        assert!((fine.position_m - 0.5).abs() > 1e-3 || fine.velocity_mps.abs() > 0.05);
    }
}

/// The stiffness guard: a coarse step (up to the 1 ms limit) is sub-stepped where the bristle,
/// chamber or mechanical dynamics are faster, so it stays stable and close to the fine run.
#[test]
fn coarse_steps_stay_stable_through_sub_stepping() {
    let config = PlantConfig::default();
    let fine = final_state(config, "sine:0.5,2.0", 1.0, 1e-5);
    for step_s in [1e-4, 1e-3] {
        let coarse = final_state(config, "sine:0.5,2.0", 1.0, step_s);
        assert!(coarse.p1_pa.is_finite() && coarse.bristle_z_m.abs() < 1e-3);
        assert!(
            (coarse.position_m - fine.position_m).abs() < 0.01,
            "step {step_s}: y {} vs {}",
            coarse.position_m,
            fine.position_m
        );
        assert!(
            (coarse.p1_pa - fine.p1_pa).abs() < 0.01 * 6e5,
            "step {step_s}: p1 {} vs {}",
            coarse.p1_pa,
            fine.p1_pa
        );
    }
}

#[test]
fn runs_are_deterministic() {
    let config = with_valve(ValveKind::Iso6358);
    let a = final_state(config, "sine:0.7,3.0", 0.5, 1e-5);
    let b = final_state(config, "sine:0.7,3.0", 0.5, 1e-5);
    assert_eq!(a, b);
}

/// The reported acceleration is the derivative of the velocity (what "exact" mode reads).
#[test]
fn signals_are_the_state_derivatives() {
    let plant = plant(PlantConfig::default());
    let mut state = plant.initial_state();
    plant.advance(&mut state, 0.4, 0.05);
    let h = plant.step_s();
    let signals = plant.signals(&state, 0.4);
    let mut next = state;
    plant.step(&mut next, 0.4);
    let dv = (next.velocity_mps - state.velocity_mps) / h;
    let dp1 = (next.p1_pa - state.p1_pa) / h;
    assert!(
        (dv - signals.acceleration_mps2).abs() < 0.01 * signals.acceleration_mps2.abs().max(1.0)
    );
    assert!((dp1 - signals.p1_rate_pa_per_s).abs() < 0.01 * signals.p1_rate_pa_per_s.abs());
    assert!(signals.q1_kgps > 0.0 && signals.q2_kgps < 0.0);
    let (q1, q2) = pneumatics::model::mass_flows(&signals.regressors, &signals.flow_maxima);
    assert!((q1 - signals.q1_kgps).abs() < 1e-15 && (q2 - signals.q2_kgps).abs() < 1e-15);
}

/// The ISO valve is a different plant: same order of motion, not the same numbers.
#[test]
fn iso_valve_differs_from_the_polynomial_model() {
    let poly = final_state(with_valve(ValveKind::Polynomial), "step:0.5@0.0", 0.2, 1e-5);
    let iso = final_state(with_valve(ValveKind::Iso6358), "step:0.5@0.0", 0.2, 1e-5);
    let (dy_poly, dy_iso) = (poly.position_m - 0.5, iso.position_m - 0.5);
    assert!(dy_poly > 0.02 && dy_iso > 0.02, "{dy_poly} {dy_iso}");
    assert!((dy_poly / dy_iso - 1.0).abs() < 0.5);
    assert!((poly.p1_pa - iso.p1_pa).abs() > 1e3);
}
