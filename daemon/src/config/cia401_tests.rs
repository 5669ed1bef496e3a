//! `[cia401]`, `[scaling.valve]` and `bus.profile`: defaults valid, each bad value refused
//! naming its key.

use super::*;
use crate::config::ConfigError;

/// A valid CiA 401 config (the example file's scaling).
fn cia401() -> DaemonConfig {
    let text = include_str!("../../pneumad.cia401.example.toml");
    let (config, problems) = DaemonConfig::parse_run_file(text).expect("example parses");
    assert!(problems.is_empty(), "{problems:?}");
    config
}

fn fields(config: &DaemonConfig) -> Vec<String> {
    config
        .problems()
        .iter()
        .filter_map(ConfigError::field)
        .map(str::to_string)
        .collect()
}

fn refused(edit: impl Fn(&mut DaemonConfig), field: &str) {
    let mut config = cia401();
    edit(&mut config);
    assert_eq!(fields(&config), [field], "{:?}", config.problems());
}

#[test]
fn the_example_is_valid_and_matches_the_emulators_defaults() {
    let config = cia401();
    assert_eq!(config.bus.profile, BusProfile::Cia401);
    assert_eq!(config.bus.node_id.get(), 0x10);
    assert_eq!(config.cia401, Cia401Config::default());
    assert_eq!(config.scaling.valve, ValveScaling::default());
    assert_eq!(config.cia401.heartbeat_timeout_ms(), 150);
    assert_eq!(config.cia401_valve_error_value(), 16384);
    assert_eq!(config.scaling.position.raw, [0, 32767]);
    assert_eq!(config.scaling.p1.physical, [0.0, 1.0e6]);
}

#[test]
fn the_profile_defaults_to_pneuma_and_cia401_keys_are_then_unchecked() {
    let config = DaemonConfig::from_toml_str("").unwrap();
    assert_eq!(config.bus.profile, BusProfile::Pneuma);
    // the pneuma scaling (u16 raw) would be refused for a CiA 401 module
    let text = "[bus]\nprofile = \"cia401\"\n";
    let error = DaemonConfig::from_toml_str(text).unwrap_err();
    assert_eq!(error.field(), Some("scaling.position.raw"), "{error}");
    let error = DaemonConfig::from_toml_str("[bus]\nprofile = \"canopen\"\n").unwrap_err();
    assert!(error.to_string().contains("canopen"), "{error}");
}

#[test]
fn the_heartbeat_bounds_keep_the_master_loss_reaction_bounded() {
    let c = |f: fn(&mut Cia401Config)| move |d: &mut DaemonConfig| f(&mut d.cia401);
    refused(
        c(|c| c.master_node_id = NodeId::new(0x10).unwrap()),
        "cia401.master_node_id",
    );
    refused(
        c(|c| c.master_heartbeat_ms = 0),
        "cia401.master_heartbeat_ms",
    );
    refused(
        c(|c| c.module_consumer_heartbeat_ms = 39),
        "cia401.module_consumer_heartbeat_ms",
    );
    refused(
        c(|c| c.module_consumer_heartbeat_ms = 1001),
        "cia401.module_consumer_heartbeat_ms",
    );
    refused(
        c(|c| c.module_heartbeat_ms = 5),
        "cia401.module_heartbeat_ms",
    );
    refused(
        c(|c| c.heartbeat_timeout_ms = Some(50)),
        "cia401.heartbeat_timeout_ms",
    );
    // at their ends
    let mut config = cia401();
    config.cia401.module_consumer_heartbeat_ms = 40;
    config.cia401.heartbeat_timeout_ms = Some(51);
    assert!(fields(&config).is_empty());
    config.cia401.module_consumer_heartbeat_ms = 1000;
    assert!(fields(&config).is_empty());
    // the heartbeat goes out from the write phase: not faster than the loop
    let mut config = cia401();
    config.loop_.period_us = 5000;
    config.cia401.master_heartbeat_ms = 4;
    assert_eq!(fields(&config), ["cia401.master_heartbeat_ms"]);
}

#[test]
fn an_error_behaviour_that_leaves_the_output_driven_is_refused() {
    refused(|d| d.cia401.error_behaviour = 1, "cia401.error_behaviour");
    refused(|d| d.cia401.error_behaviour = 3, "cia401.error_behaviour");
    let mut config = cia401();
    config.cia401.error_behaviour = 2;
    assert!(fields(&config).is_empty());
}

#[test]
fn the_error_value_must_be_the_closed_centre() {
    refused(
        |d| d.cia401.valve_error_value = Some(0),
        "cia401.valve_error_value",
    );
    refused(
        |d| d.cia401.valve_error_value = Some(16384 + 164),
        "cia401.valve_error_value",
    );
    let mut config = cia401();
    config.cia401.valve_error_value = Some(16384 + 163);
    assert!(fields(&config).is_empty());
    assert_eq!(config.cia401_valve_error_value(), 16547);
}

#[test]
fn pdo_numbers_types_and_sub_indices_are_checked() {
    refused(|d| d.cia401.tpdo = 0, "cia401.tpdo");
    refused(|d| d.cia401.rpdo = 513, "cia401.rpdo");
    refused(
        |d| d.cia401.tpdo_transmission_type = 0,
        "cia401.tpdo_transmission_type",
    );
    refused(
        |d| d.cia401.tpdo_transmission_type = 254,
        "cia401.tpdo_transmission_type",
    );
    // every 4th SYNC: 3 samples missed in a row, the default tolerance
    let mut config = cia401();
    config.cia401.tpdo_transmission_type = 3;
    assert!(fields(&config).is_empty());
    config.cia401.tpdo_transmission_type = 4;
    assert_eq!(fields(&config), ["cia401.tpdo_transmission_type"]);
    refused(
        |d| d.cia401.rpdo_transmission_type = 241,
        "cia401.rpdo_transmission_type",
    );
    refused(|d| d.cia401.inputs.p2 = 1, "cia401.inputs.p2");
    refused(|d| d.cia401.inputs.supply = 0, "cia401.inputs.supply");
    refused(|d| d.cia401.valve_output = 255, "cia401.valve_output");
    refused(|d| d.cia401.sdo_timeout_ms = 5, "cia401.sdo_timeout_ms");
    refused(|d| d.cia401.boot_timeout_ms = 50, "cia401.boot_timeout_ms");
}

#[test]
fn the_valve_scaling_is_checked_and_clamps() {
    refused(
        |d| d.scaling.valve.half_range = 0,
        "scaling.valve.half_range",
    );
    refused(|d| d.scaling.valve.max = 40000, "scaling.valve.max");
    refused(|d| d.scaling.valve.min = 32767, "scaling.valve.min");
    refused(|d| d.scaling.valve.centre = -5, "scaling.valve.centre");
    let valve = ValveScaling::default();
    assert_eq!(valve.to_raw(0.0), 16384);
    assert_eq!(valve.to_raw(1.0), 32767);
    assert_eq!(valve.to_raw(-1.0), 1);
    assert_eq!(valve.to_raw(-3.0), 1);
    assert_eq!(valve.to_raw(f64::NAN), 16384);
    let narrow = ValveScaling {
        min: 10000,
        max: 20000,
        ..valve
    };
    assert_eq!((narrow.to_raw(-1.0), narrow.to_raw(1.0)), (10000, 20000));
}
