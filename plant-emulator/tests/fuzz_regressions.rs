//! Inputs found by the `plant_config` fuzz target (fuzz/, docs/fuzzing.md), kept as tests;
//! "Finding N" is the numbered finding of docs/fuzzing.md.
//!
//! The property: a config that `PlantConfig::from_toml_str` accepts gives a plant whose state
//! stays finite, inside the stroke and at positive pressures over a few steps at full opening.
//! A finding is fixed when the config is rejected (naming its key) or the plant stays sane.

use plant_emulator::{Plant, PlantConfig};

/// A seed of the fuzz target's corpus (`fuzz/corpus/plant_config/NAME`), as text.
fn corpus_seed(name: &str) -> String {
    let path = format!(
        "{}/../fuzz/corpus/plant_config/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// Accepted-or-sane: `Ok(())` if the config is rejected or 20 steps each way stay sane.
fn rejected_or_sane(text: &str) -> Result<(), String> {
    let Ok(config) = PlantConfig::from_toml_str(text) else {
        return Ok(());
    };
    let plant = Plant::new(config).map_err(|e| format!("valid config, Plant::new fails: {e}"))?;
    for command in [1.0, -1.0] {
        let mut state = plant.initial_state();
        for step in 0..20 {
            plant.step(&mut state, command);
            let sane = [
                state.position_m,
                state.velocity_mps,
                state.p1_pa,
                state.p2_pa,
                state.bristle_z_m,
            ]
            .iter()
            .all(|value| value.is_finite())
                && (0.0..=config.cylinder.stroke_m).contains(&state.position_m)
                && state.p1_pa > 0.0
                && state.p2_pa > 0.0;
            if !sane {
                return Err(format!("step {step} at u = {command}: {state:?}"));
            }
        }
    }
    Ok(())
}

/// Realistic external forces (up to 1000 times the supply force p_s A, about 293 N with the
/// defaults) are fine: the fuzz target checks this range on every run.
#[test]
fn large_but_bounded_external_forces_keep_the_state_sane() {
    for force_n in [-2.9e5, -1.0e4, 0.0, 1.0e4, 2.9e5] {
        let text = format!("external_force_n = {force_n:e}\n");
        rejected_or_sane(&text).unwrap_or_else(|e| panic!("{text}: {e}"));
    }
}

/// Finding 1 (fuzz/artifacts/plant_config/crash-2c556a60…, 2026-12-13): an external force of
/// 1.09e9 N was finite, so validation accepted it, and the state was NaN after 2 steps. Fixed:
/// `PlantConfig::problems` bounds |external_force_n| by 10x the stall force A (p_s - p_atm).
#[test]
fn huge_external_force_is_rejected_or_stays_finite() {
    rejected_or_sane("external_force_n = 1088888000.0\n").unwrap();
}

/// Just inside the external-force bound (10x the stall force, about 2.5 kN by default), the
/// integration stays finite and inside the stroke.
#[test]
fn external_force_at_the_bound_stays_finite() {
    let config = PlantConfig::default();
    let bound = 10.0
        * config.cylinder.area_m2
        * (config.cylinder.supply_pressure_pa - config.cylinder.atm_pressure_pa);
    rejected_or_sane(&format!("external_force_n = {:.1}\n", 0.999 * bound)).unwrap();
    rejected_or_sane(&format!("external_force_n = {:.1}\n", -0.999 * bound)).unwrap();
    assert!(
        PlantConfig::from_toml_str(&format!("external_force_n = {:.1}\n", 1.01 * bound)).is_err()
    );
}

/// Initial bristle deflections up to 1000 times the LuGre steady-state bound F_s / sigma0
/// (1.5e-4 m with the defaults) are fine: the fuzz target checks this range on every run.
#[test]
fn bristle_deflections_within_1000_times_the_steady_state_bound_keep_the_state_sane() {
    for z_m in [-0.15, -1.5e-4, 0.0, 1.5e-4, 0.15] {
        let text = format!("[initial]\nbristle_z_m = {z_m:e}\n");
        rejected_or_sane(&text).unwrap_or_else(|e| panic!("{text}: {e}"));
    }
}

/// Finding 2 (fuzz/artifacts/plant_config/crash-99f5375c…, 2026-12-14): an initial bristle
/// deflection of 5.4 m (36 000 times F_s / sigma0) was accepted and the state was NaN after 2
/// steps. Fixed: `PlantConfig::problems` bounds |initial.bristle_z_m| by F_s / sigma0.
#[test]
fn huge_initial_bristle_deflection_is_rejected_or_stays_finite() {
    rejected_or_sane("[initial]\nbristle_z_m = 5.4\n").unwrap();
}

/// Finding 3 (the CI run of 2026-12-14, fuzz/artifacts/plant_config/crash-d38e8af9…): a LuGre
/// bristle damping `friction.sigma1_ns_per_m = 8.9e56` was finite and positive, so accepted;
/// the plant's damping rate needed 1.2e52 sub-steps of the 10 us step (capped at 1000) and the
/// state was NaN at the first step. Fixed: `PlantConfig::problems` rejects a plant that needs
/// more than the cap at rest, naming the parameter behind the fastest rate.
#[test]
fn a_plant_too_stiff_for_the_integrator_is_rejected_naming_the_parameter() {
    let text = "[friction]\nsigma1_ns_per_m = 888888888888888888888888888888888888888888888888888888300.0\n";
    rejected_or_sane(text).unwrap();
    let error = PlantConfig::from_toml_str(text).unwrap_err().to_string();
    assert!(error.contains("friction.sigma1_ns_per_m"), "{error}");
    assert!(error.contains("integrator.step_s"), "{error}");
    for (text, field) in [
        (
            "[friction]\nsigma0_n_per_m = 1e40\n",
            "friction.sigma0_n_per_m",
        ),
        (
            "[spool]\nenabled = true\nnatural_frequency_hz = 1e12\n",
            "spool.natural_frequency_hz",
        ),
    ] {
        let error = PlantConfig::from_toml_str(text).unwrap_err().to_string();
        assert!(error.contains(field), "{text}: {error}");
    }
    // the reference plant at the coarsest step allowed (1 ms) is still accepted
    PlantConfig::from_toml_str("[integrator]\nstep_s = 1e-3\n").unwrap();
}

/// Finding 4 (the CI run of 2026-12-14 03:30, crash-20bc2e23…): `initial.velocity_mps =
/// 400650` was finite, so accepted, and the state was NaN at the first step (the stiffness
/// check of finding 3 looked at the plant at rest). Fixed: |initial.velocity_mps| <= 20 m/s
/// (since finding 6), naming the key.
#[test]
fn a_huge_initial_velocity_is_rejected_naming_the_key() {
    let text = "[initial]\nposition_m = 0.5\nvelocity_mps = 400650.0\n";
    rejected_or_sane(text).unwrap();
    let error = PlantConfig::from_toml_str(text).unwrap_err().to_string();
    assert!(error.contains("initial.velocity_mps"), "{error}");
    rejected_or_sane(&corpus_seed("finding-4-huge-initial-velocity.toml")).unwrap();
    // a fast but physical start is still accepted
    PlantConfig::from_toml_str("[initial]\nvelocity_mps = 3.0\n").unwrap();
}

/// Finding 5 (a 90 s local run of 2026-12-14, crash-5ff17f7f…): `initial.p1_pa = 3.2e118`
/// was positive and finite, so accepted; NaN at the first step. Fixed: initial chamber
/// pressures are at most 10 x `cylinder.supply_pressure_pa`, naming the key.
#[test]
fn a_huge_initial_pressure_is_rejected_naming_the_key() {
    let text = "[initial]\np1_pa = 3.2e118\n";
    let error = PlantConfig::from_toml_str(text).unwrap_err().to_string();
    assert!(error.contains("initial.p1_pa"), "{error}");
    rejected_or_sane(&corpus_seed("finding-5-huge-initial-pressure.toml")).unwrap();
    // at the bound (10 x the supply) the integration stays sane
    rejected_or_sane("[initial]\np1_pa = 6.0e6\np2_pa = 1.0e5\n").unwrap();
}

/// Finding 6 (a 120 s local run of 2026-12-14, crash-1bfb15e8…): `cylinder.heat_ratio = 85.9`
/// with `initial.velocity_mps = 1638`. Fixed: r in [1, 5/3] (pneumatics' `CylinderParams`),
/// initial speed at most 20 m/s, each naming its key.
#[test]
fn an_unphysical_heat_ratio_or_initial_speed_is_rejected_naming_the_key() {
    for (text, key) in [
        ("[cylinder]\nheat_ratio = 85.9\n", "heat_ratio"),
        ("[initial]\nvelocity_mps = 1638\n", "initial.velocity_mps"),
    ] {
        let error = PlantConfig::from_toml_str(text).unwrap_err().to_string();
        assert!(error.contains(key), "{text}: {error}");
    }
    rejected_or_sane(&corpus_seed("finding-6-heat-ratio-and-speed.toml")).unwrap();
}
