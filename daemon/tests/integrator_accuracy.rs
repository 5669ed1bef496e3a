//! The fast plant integrator against the reference, closed loop (docs/model.md#plant): every
//! built-in scenario of `pneumad simulate` run with `[plant.integrator] method = "dopri5"` (the
//! default) and with `"rk4"` (10 us) gives, at every control period, true positions within 1e-4
//! of the stroke and true pressures within 1e-4 of p_s - p_atm of each other, and the same
//! max tracking error after 2 s to 0.1 um. The open-loop half is
//! plant-emulator/tests/integrator_accuracy.rs. Deterministic: no wall clock.
//!
//! The estimated-mode scenarios quantize the pressures to 15.3 Pa: a difference of any size
//! can flip a count and the loop then follows another path. With `tolerance = 1e-6` that
//! moved `paper-prop-under50-estimated` by 1.01e-4 of p_s - p_atm; the default 1e-8 keeps
//! every scenario within 1e-8 (docs/model.md#plant).

use plant_emulator::IntegratorMethod;
use pneuma_daemon::{sim, SimulationFile};

/// The accuracy bound, as a fraction of the stroke (position) and of p_s - p_atm (pressures).
const BOUND: f64 = 1e-4;

/// Largest |y - y_ref| / L and |p - p_ref| / (p_s - p_atm) between two runs, per cycle.
fn deviation(
    file: &SimulationFile,
    a: &sim::SimulationResult,
    b: &sim::SimulationResult,
) -> (f64, f64) {
    assert_eq!(a.rows.len(), b.rows.len());
    let cylinder = &file.plant.cylinder;
    let pressure_range = cylinder.supply_pressure_pa - cylinder.atm_pressure_pa;
    let (mut position, mut pressure) = (0.0_f64, 0.0_f64);
    for (a, b) in a.rows.iter().zip(&b.rows) {
        position = position.max((a.true_position_m - b.true_position_m).abs());
        pressure = pressure
            .max((a.true_pressures_pa.0 - b.true_pressures_pa.0).abs())
            .max((a.true_pressures_pa.1 - b.true_pressures_pa.1).abs());
    }
    (position / cylinder.stroke_m, pressure / pressure_range)
}

/// The scenario run with the plant integrated by `method`.
fn run_with(file: &SimulationFile, name: &str, method: IntegratorMethod) -> sim::SimulationResult {
    let mut file = file.clone();
    file.plant.integrator.method = method;
    sim::run(&file, name).expect("runs")
}

#[test]
fn every_scenario_stays_within_the_bound_of_rk4_at_10_us() {
    for name in sim::PAPER_SCENARIOS {
        let file = sim::scenario(name).expect("a built-in scenario");
        assert_eq!(file.plant.integrator.method, IntegratorMethod::Dopri5);
        assert_eq!(file.plant.integrator.step_s, 1e-5);
        let fast = run_with(&file, name, IntegratorMethod::Dopri5);
        let reference = run_with(&file, name, IntegratorMethod::Rk4);
        let (position, pressure) = deviation(&file, &fast, &reference);
        println!(
            "{name} ({} cycles): max |y - y_ref| = {position:.3e} L, max |p - p_ref| = \
             {pressure:.3e} (p_s - p_atm); max |e| after 2 s {:.4} mm vs {:.4} mm",
            fast.rows.len(),
            fast.summary.max_abs_err_mm_after_2s,
            reference.summary.max_abs_err_mm_after_2s
        );
        assert!(position <= BOUND, "{name}: position off by {position:e} L");
        assert!(pressure <= BOUND, "{name}: pressure off by {pressure:e}");
        // the summary `pneumad simulate` prints, to its documented digits (0.1 um)
        assert_eq!(
            format!("{:.4}", fast.summary.max_abs_err_mm_after_2s),
            format!("{:.4}", reference.summary.max_abs_err_mm_after_2s),
            "{name}"
        );
    }
}
