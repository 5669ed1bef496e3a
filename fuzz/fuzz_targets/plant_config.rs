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
//!   [0, stroke] and the pressures positive. Findings 1-3 of docs/fuzzing.md (a huge external
//!   force, a bristle deflection far beyond F_s / sigma0, a plant too stiff for its integrator
//!   step) are fixed by validation, which now rejects such configs naming the key.
#![no_main]

use libfuzzer_sys::fuzz_target;
use plant_emulator::{Plant, PlantConfig};

/// Integrator steps run (each way) of a valid config.
const STEPS: usize = 20;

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
