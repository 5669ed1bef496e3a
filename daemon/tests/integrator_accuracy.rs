//! The fast plant integrator against the reference, closed loop (docs/model.md#plant): every
//! built-in scenario of `pneumad simulate` run with `[plant.integrator] method = "dopri5"` (the
//! default) and with `"rk4"` (10 us) gives, at every control period, true positions within 1e-4
//! of the stroke and true pressures within 1e-4 of p_s - p_atm of each other. The open-loop
//! half is plant-emulator/tests/integrator_accuracy.rs. Deterministic: no wall clock.

use plant_emulator::IntegratorMethod;
use pneuma_daemon::sim;

/// The accuracy bound, as a fraction of the stroke (position) and of p_s - p_atm (pressures).
const BOUND: f64 = 1e-4;

#[test]
fn every_scenario_stays_within_the_bound_of_rk4_at_10_us() {
    for name in sim::SCENARIOS {
        let fast_file = sim::scenario(name).expect("a built-in scenario");
        assert_eq!(fast_file.plant.integrator.method, IntegratorMethod::Dopri5);
        let mut reference_file = fast_file.clone();
        reference_file.plant.integrator.method = IntegratorMethod::Rk4;
        assert_eq!(reference_file.plant.integrator.step_s, 1e-5);
        let fast = sim::run(&fast_file, name).expect("runs");
        let reference = sim::run(&reference_file, name).expect("runs");
        assert_eq!(fast.rows.len(), reference.rows.len());
        let cylinder = &fast_file.plant.cylinder;
        let pressure_range = cylinder.supply_pressure_pa - cylinder.atm_pressure_pa;
        let (mut position, mut pressure) = (0.0_f64, 0.0_f64);
        for (a, b) in fast.rows.iter().zip(&reference.rows) {
            position = position.max((a.true_position_m - b.true_position_m).abs());
            pressure = pressure
                .max((a.true_pressures_pa.0 - b.true_pressures_pa.0).abs())
                .max((a.true_pressures_pa.1 - b.true_pressures_pa.1).abs());
        }
        let (position, pressure) = (position / cylinder.stroke_m, pressure / pressure_range);
        println!(
            "{name} ({} cycles): max |y - y_ref| = {position:.3e} L, max |p - p_ref| = \
             {pressure:.3e} (p_s - p_atm); max |e| after 2 s {:.4} mm vs {:.4} mm",
            fast.rows.len(),
            fast.summary.max_abs_err_mm_after_2s,
            reference.summary.max_abs_err_mm_after_2s
        );
        assert!(position <= BOUND, "{name}: position off by {position:e} L");
        assert!(pressure <= BOUND, "{name}: pressure off by {pressure:e}");
    }
}
