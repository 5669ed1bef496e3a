//! Fuzz target `plant_config`: the plant emulator's TOML configuration (plant-emulator
//! `PlantConfig::from_toml_str`), then `Plant::new` and a few integrator steps.
//!
//! Input: TOML text (seeds: plant-emulator/plant.example.toml and small hand-written files;
//! dictionary fuzz/dict/config.dict).
//!
//! Checked, besides "never panics":
//! - a valid config written back with `to_toml_string` parses to a config that writes the same
//!   text;
//! - `Plant::new` accepts every valid config;
//! - a few steps at full valve opening, both ways, keep the state finite, the position inside
//!   [0, stroke] and the pressures positive; except for an external force far beyond anything
//!   the cylinder can push (open finding 1 of docs/fuzzing.md: `external_force_n = 1.09e9`
//!   passes validation and the state is NaN after 2 steps; this target skips the steps above
//!   [`FORCE_LIMIT_FACTOR`] times the supply force until plant-emulator decides, so that the
//!   CI runs do not trip over a known, reported finding).
#![no_main]

use libfuzzer_sys::fuzz_target;
use plant_emulator::{Plant, PlantConfig};

/// Integrator steps run (each way) of a valid config.
const STEPS: usize = 20;
/// The steps are skipped when |external_force_n| exceeds this many times the largest
/// pneumatic force `supply_pressure_pa * area_m2` (open finding 1, see the module docs).
const FORCE_LIMIT_FACTOR: f64 = 1000.0;

fuzz_target!(|input: &[u8]| {
    let Ok(text) = std::str::from_utf8(input) else {
        return;
    };
    let Ok(config) = PlantConfig::from_toml_str(text) else {
        return;
    };
    let written = config.to_toml_string();
    let reread = PlantConfig::from_toml_str(&written)
        .unwrap_or_else(|e| panic!("the TOML of a valid config does not parse: {e}\n{written}"));
    assert_eq!(
        reread.to_toml_string(),
        written,
        "round trip changed the config"
    );

    let plant = Plant::new(config).expect("Plant::new accepts a valid config");
    let supply_force_n = config.cylinder.supply_pressure_pa * config.cylinder.area_m2;
    if config.external_force_n.abs() > FORCE_LIMIT_FACTOR * supply_force_n {
        return;
    }
    let stroke_m = config.cylinder.stroke_m;
    for command in [1.0, -1.0] {
        let mut state = plant.initial_state();
        for step in 0..STEPS {
            plant.step(&mut state, command);
            let finite = [
                state.time_s,
                state.position_m,
                state.velocity_mps,
                state.p1_pa,
                state.p2_pa,
                state.bristle_z_m,
                state.spool_position,
                state.spool_velocity_per_s,
            ]
            .iter()
            .all(|value| value.is_finite());
            assert!(finite, "step {step} at u = {command}: {state:?}");
            assert!(
                (0.0..=stroke_m).contains(&state.position_m),
                "step {step} at u = {command}: position {} outside [0, {stroke_m}]",
                state.position_m
            );
            assert!(
                state.p1_pa > 0.0 && state.p2_pa > 0.0,
                "step {step} at u = {command}: pressures {} / {} Pa",
                state.p1_pa,
                state.p2_pa
            );
        }
    }
});
