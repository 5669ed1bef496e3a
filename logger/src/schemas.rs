//! JSON schemas of the three MCAP channels (encoding `jsonschema`, messages `json`), which
//! Foxglove and the `mcap` CLI understand. The field lists match the serde form of the payloads
//! in `shm-schema`; a test keeps them in sync.

use serde_json::{json, Value};

fn number(description: &str) -> Value {
    json!({ "type": "number", "description": description })
}

fn integer(description: &str) -> Value {
    json!({ "type": "integer", "description": description })
}

fn array_of_numbers(description: &str, len: usize) -> Value {
    json!({ "type": "array", "items": { "type": "number" }, "minItems": len, "maxItems": len, "description": description })
}

/// Schema name of the state channel.
pub const STATE_SCHEMA_NAME: &str = "pneuma.StateSample.v1";
/// Schema name of the diagnostics channel.
pub const DIAGNOSTICS_SCHEMA_NAME: &str = "pneuma.Diagnostics.v1";
/// Schema name of the events channel.
pub const EVENTS_SCHEMA_NAME: &str = "pneuma.EventRecord.v1";

/// JSON schema of `shm_schema::StateSample`.
pub fn state_schema() -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": STATE_SCHEMA_NAME,
        "description": "One control cycle of pneumad. SI units: m, m/s, Pa absolute, kg/s, s, ns.",
        "type": "object",
        "properties": {
            "schema_version": integer("payload schema version"),
            "machine_state": integer("0 Boot, 1 PreOperational, 2 Ready, 3 Running, 4 Fault"),
            "cycle": integer("cycle number, consecutive"),
            "monotonic_ns": integer("CLOCK_MONOTONIC of the sample [ns]"),
            "t_s": number("controller time [s]"),
            "fault_flags": integer("bitmask: 1 sensor_timeout, 2 e2e_error, 4 heartbeat_lost, 8 position_limit, 16 pressure_limit, 32 following_error, 64 overruns, 128 bus_off, 256 daq_emergency, 512 internal, 1024 daq_not_following, 2048 second_master, 4096 stall, 8192 supply_pressure"),
            "law": integer("1 proportional (eq. 14), 2 variable structure (eqs. 15-16)"),
            "y_d": number("desired position [m]"),
            "y_d_dot": number("desired velocity [m/s]"),
            "y": number("measured position [m]"),
            "y_dot": number("estimated velocity [m/s]"),
            "y_ddot": number("estimated acceleration [m/s^2]"),
            "p1": number("chamber 1 pressure [Pa]"),
            "p2": number("chamber 2 pressure [Pa]"),
            "p_supply": number("supply pressure [Pa]"),
            "p_delta": number("p1 - p2 [Pa]"),
            "p_delta_d": number("desired p_Delta [Pa]"),
            "tracking_error": number("y - y_d [m]"),
            "s": number("velocity error measure s, eq. 13 [m/s]"),
            "u_hat": number("desired pneumatic control u_hat [Pa/s]"),
            "u": number("normalized valve command [-1, 1]"),
            "q_hat": array_of_numbers("Q_hat [Q1_fill, Q1_exh, Q2_fill, Q2_exh] [kg/s]", 4),
            "wake_latency_ns": integer("wake-up latency [ns]"),
            "exec_time_ns": integer("cycle execution time [ns]"),
            "missed_samples": integer("cumulative cycles without valid sensor data"),
            "overruns": integer("cumulative skipped periods"),
            "saturated": integer("1 when |u| saturated"),
            "adaptation_on": integer("1 when the adaptation is on")
        }
    })
}

/// JSON schema of `shm_schema::Diagnostics`.
pub fn diagnostics_schema() -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": DIAGNOSTICS_SCHEMA_NAME,
        "description": "pneumad loop and bus statistics, cumulative since start.",
        "type": "object",
        "properties": {
            "schema_version": integer("payload schema version"),
            "realtime": integer("1 with RT scheduling and locked memory"),
            "adaptation_on": integer("1 when the adaptation is on"),
            "cycle": integer("cycle number"),
            "monotonic_ns": integer("CLOCK_MONOTONIC [ns]"),
            "t_s": number("controller time [s]"),
            "period_ns": integer("control period [ns]"),
            "latency_samples": integer("latency samples"),
            "latency_min_ns": integer("min wake-up latency [ns]"),
            "latency_avg_ns": integer("mean wake-up latency [ns]"),
            "latency_sum_ns": integer("sum of wake-up latencies [ns]"),
            "latency_max_ns": integer("max wake-up latency [ns]"),
            "latency_histogram": { "type": "array", "items": { "type": "integer" }, "description": "1 us buckets, cyclictest-compatible" },
            "latency_overflow": integer("latencies >= 1000 us"),
            "exec_time_avg_ns": integer("mean execution time [ns]"),
            "exec_time_max_ns": integer("max execution time [ns]"),
            "overruns": integer("skipped periods"),
            "missed_samples": integer("cycles without valid sensor data"),
            "can_tx_frames": integer("CAN frames sent"),
            "can_rx_frames": integer("CAN frames received"),
            "can_tx_errors": integer("CAN transmit failures"),
            "can_bus_off": integer("bus-off events"),
            "e2e_crc_errors": integer("CRC-8 errors"),
            "e2e_counter_errors": integer("counter errors"),
            "e2e_length_errors": integer("length errors"),
            "e2e_timeouts": integer("missing frames"),
            "state_samples_discarded": integer("state deliveries discarded by full subscriber buffers"),
            "q_hat": array_of_numbers("Q_hat [kg/s]", 4),
            "adaptation_p_diag": array_of_numbers("adaptation gain P diagonal", 4),
            "exec_time_samples": integer("execution-time samples in the histogram"),
            "exec_time_sum_ns": integer("sum of the execution times [ns]"),
            "exec_time_histogram": { "type": "array", "items": { "type": "integer" }, "description": "execution time, 1 us buckets" },
            "exec_time_overflow": integer("execution times >= 1000 us"),
            "gains": array_of_numbers("controller gains [kp 1/s, kd N s/m, lambda 1/s, k Pa/s, phi Pa], or a gain ramp's end", 5)
        }
    })
}

/// Schema name of the loop-inputs channel.
pub const INPUTS_SCHEMA_NAME: &str = "pneuma.LoopInput.v1";
/// Schema name of the keyframes channel.
pub const KEYFRAME_SCHEMA_NAME: &str = "pneuma.Keyframe.v1";

/// JSON schema of `shm_schema::LoopInput`.
pub fn inputs_schema() -> Value {
    let command = json!({
        "type": "object",
        "description": "a command applied after the cycle",
        "properties": {
            "reject_code": integer("0 applied, else the RejectReason code"),
            "reserved": integer("0"),
            "request": { "type": "object", "description": "the CommandRequest as sent (kind, arg_code, values)" }
        }
    });
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": INPUTS_SCHEMA_NAME,
        "description": "What pneumad's loop took in during one cycle (the DAQ's sample as decoded, its health, the clock) and the commands applied after it: enough to replay the loop (docs/replay.md).",
        "type": "object",
        "properties": {
            "schema_version": integer("payload schema version"),
            "read_status": integer("0 sample good, 1 timeout, 2 corrupt, 3 out of range"),
            "sequence": integer("executed cycles before this one (the state sample's cycle)"),
            "cycle": integer("loop cycle k (deadline k T)"),
            "wake_latency_ns": integer("wake-up latency [ns]"),
            "execution_ns": integer("cycle execution time [ns]"),
            "sample_time_ns": integer("the DAQ's sample time [ns] (health bit 512)"),
            "health": integer("bits: 1 alive, 2 heartbeat_lost, 4 bus_off, 8 emcy this cycle, 16 daq error active, 32 output status seen, 64 output enabled, 128 output safe state, 256 foreign RPDO1, 512 sample time given"),
            "emergency_code": integer("EMCY error code this cycle (health bit 8)"),
            "position_m": number("position as decoded [m]"),
            "pressure_1_pa": number("chamber 1 pressure [Pa]"),
            "pressure_2_pa": number("chamber 2 pressure [Pa]"),
            "supply_pressure_pa": number("supply pressure [Pa]"),
            "command_count": integer("commands applied after the cycle"),
            "reserved": integer("0"),
            "commands": { "type": "array", "items": command, "description": "the first command_count are used" }
        }
    })
}

/// JSON schema of `shm_schema::KeyframeMessage`.
pub fn keyframe_schema() -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": KEYFRAME_SCHEMA_NAME,
        "description": "pneumad's loop state between two cycles and the run's config: a replay starts here (docs/replay.md).",
        "type": "object",
        "properties": {
            "schema_version": integer("payload schema version"),
            "sequence": integer("executed cycles before the state"),
            "next_cycle": integer("the loop cycle the state runs next"),
            "origin_ns": integer("CLOCK_MONOTONIC of loop time 0 [ns]"),
            "encoding": integer("1: state_hex is CBOR"),
            "config_toml": { "type": "string", "description": "the run's config" },
            "state_hex": { "type": "string", "description": "the loop state, CBOR, hex" }
        }
    })
}

/// JSON schema of `shm_schema::EventRecord`.
pub fn events_schema() -> Value {
    json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": EVENTS_SCHEMA_NAME,
        "description": "pneumad events: state changes, faults, command outcomes.",
        "type": "object",
        "properties": {
            "schema_version": integer("payload schema version"),
            "kind": integer("1 state_change, 2 fault_raised, 3 fault_cleared, 4 command_accepted, 5 command_rejected, 6 info"),
            "sequence": integer("event number, consecutive"),
            "cycle": integer("cycle number"),
            "monotonic_ns": integer("CLOCK_MONOTONIC [ns]"),
            "t_s": number("controller time [s]"),
            "code": integer("kind-specific code"),
            "detail": integer("kind-specific detail"),
            "text": { "type": "string", "description": "description" }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_schema::{Diagnostics, EventRecord, Keyframe, KeyframeMessage, LoopInput, StateSample};

    fn keys(value: &Value) -> Vec<String> {
        let mut keys: Vec<String> = value.as_object().unwrap().keys().cloned().collect();
        keys.sort();
        keys
    }

    #[test]
    fn schemas_list_exactly_the_serialized_fields() {
        let pairs = [
            (
                state_schema(),
                serde_json::to_value(StateSample::default()).unwrap(),
            ),
            (
                diagnostics_schema(),
                serde_json::to_value(Diagnostics::default()).unwrap(),
            ),
            (
                events_schema(),
                serde_json::to_value(EventRecord::default()).unwrap(),
            ),
            (
                inputs_schema(),
                serde_json::to_value(LoopInput::default()).unwrap(),
            ),
            (
                keyframe_schema(),
                serde_json::to_value(KeyframeMessage::of(
                    &Keyframe::new(0, 0, 0, b"", b"").unwrap(),
                ))
                .unwrap(),
            ),
        ];
        for (schema, message) in pairs {
            assert_eq!(
                keys(&schema["properties"]),
                keys(&message),
                "{}",
                schema["title"]
            );
        }
    }

    /// The panel ids under a layout tree node (a leaf is a panel id).
    fn leaves(node: &Value, out: &mut Vec<String>) {
        match node {
            Value::String(id) => out.push(id.clone()),
            Value::Object(split) => {
                leaves(&split["first"], out);
                leaves(&split["second"], out);
            }
            other => panic!("not a layout node: {other}"),
        }
    }

    #[test]
    fn the_foxglove_layout_plots_fields_of_the_logs_schemas() {
        let layout: Value = serde_json::from_str(include_str!("../foxglove-layout.json")).unwrap();
        let configs = layout["configById"].as_object().unwrap();
        let mut panels = Vec::new();
        leaves(&layout["layout"], &mut panels);
        panels.sort();
        let mut ids: Vec<String> = configs.keys().cloned().collect();
        ids.sort();
        assert_eq!(
            panels, ids,
            "every panel in the tree has a config and vice versa"
        );
        let topics = [
            (crate::state_topic("axis0"), state_schema()),
            (crate::diagnostics_topic("axis0"), diagnostics_schema()),
        ];
        let mut checked = 0;
        for (id, config) in configs {
            for path in config["paths"].as_array().into_iter().flatten() {
                let path = path["value"].as_str().unwrap();
                let (schema, field) = topics
                    .iter()
                    .find_map(|(topic, schema)| {
                        path.strip_prefix(&format!("{topic}.")).map(|f| (schema, f))
                    })
                    .unwrap_or_else(|| panic!("{id}: {path} is on no pneuma topic"));
                let field = field.split('[').next().unwrap();
                assert!(
                    schema["properties"].get(field).is_some(),
                    "{id}: {path}: no field {field} in {}",
                    schema["title"]
                );
                checked += 1;
            }
        }
        assert!(checked >= 12, "{checked} paths");
        assert_eq!(
            configs["RawMessages!events"]["topicPath"],
            crate::events_topic("axis0")
        );
    }
}
