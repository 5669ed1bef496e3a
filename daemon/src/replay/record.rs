//! The recording side of replay: the RT thread's keyframe slots, the conversion of a cycle
//! into its `inputs` record and back, and the keyframe's encoding (docs/replay.md).
//!
//! The RT thread copies [`LoopState`] into a [`KeyframeSlot`] (plain data, no allocation);
//! the service thread encodes it (CBOR: exact floats, NaN included) with the run's config
//! (TOML) into a [`Keyframe`] and publishes it.

use shm_schema::replay::{self as wire, health};
use shm_schema::{Keyframe, LoopInput, SCHEMA_VERSION};

use crate::config::DaemonConfig;
use crate::control_loop::LoopState;
use crate::port::{CycleInputs, DaqHealth, OutputStatus, SampleFault};
use crate::rings::{KeyframeSlot, RingSample};
use pneumatics::Measurement;

/// Why a keyframe could not be made or read.
#[derive(Debug, thiserror::Error)]
pub enum KeyframeError {
    /// The loop state did not encode (a bug).
    #[error("encoding the loop state: {0}")]
    Encode(String),
    /// The loop state did not decode: another build's layout, or a corrupt log.
    #[error("decoding the loop state (recorded by another build of pneumad?): {0}")]
    Decode(String),
    /// The config text is not UTF-8 TOML of the daemon's schema.
    #[error("the keyframe's config: {0}")]
    Config(String),
    /// Too large for the service's payload.
    #[error(transparent)]
    TooLarge(#[from] wire::KeyframeTooLarge),
}

/// The loop state as CBOR.
pub fn encode_state(state: &LoopState) -> Result<Vec<u8>, KeyframeError> {
    let mut bytes = Vec::with_capacity(4096);
    ciborium::into_writer(state, &mut bytes).map_err(|e| KeyframeError::Encode(e.to_string()))?;
    Ok(bytes)
}

/// The loop state from CBOR.
pub fn decode_state(bytes: &[u8]) -> Result<LoopState, KeyframeError> {
    ciborium::from_reader(bytes).map_err(|e| KeyframeError::Decode(e.to_string()))
}

/// A keyframe of `slot` with the run's config (`config_toml`, from [`config_text`]).
pub fn keyframe(
    slot: &KeyframeSlot,
    origin_ns: u64,
    config_toml: &str,
) -> Result<Box<Keyframe>, KeyframeError> {
    let state = encode_state(&slot.state)?;
    Ok(Box::new(Keyframe::new(
        slot.sequence,
        slot.state.next_cycle(),
        origin_ns,
        config_toml.as_bytes(),
        &state,
    )?))
}

/// The config as the keyframes carry it (TOML; floats round-trip exactly).
pub fn config_text(config: &DaemonConfig) -> Result<String, KeyframeError> {
    toml::to_string(config).map_err(|e| KeyframeError::Config(e.to_string()))
}

/// The config a keyframe carries.
pub fn keyframe_config(keyframe_config_bytes: &[u8]) -> Result<DaemonConfig, KeyframeError> {
    let text = std::str::from_utf8(keyframe_config_bytes)
        .map_err(|e| KeyframeError::Config(e.to_string()))?;
    toml::from_str(text).map_err(|e| KeyframeError::Config(e.to_string()))
}

fn read_status(read: &Result<Measurement, SampleFault>) -> u32 {
    match read {
        Ok(_) => wire::READ_OK,
        Err(SampleFault::Timeout) => wire::READ_TIMEOUT,
        Err(SampleFault::Corrupt) => wire::READ_CORRUPT,
        Err(SampleFault::OutOfRange) => wire::READ_OUT_OF_RANGE,
    }
}

fn health_bits(inputs: &CycleInputs) -> u32 {
    let h = &inputs.health;
    let mut bits = 0;
    let mut set = |on: bool, bit: u32| {
        if on {
            bits |= bit;
        }
    };
    set(h.alive, health::ALIVE);
    set(h.heartbeat_lost, health::HEARTBEAT_LOST);
    set(h.bus_off, health::BUS_OFF);
    set(h.emergency_code.is_some(), health::EMERGENCY);
    set(h.emergency_active, health::EMERGENCY_ACTIVE);
    set(h.output_status.is_some(), health::OUTPUT_STATUS);
    set(
        h.output_status.is_some_and(|o| o.enabled),
        health::OUTPUT_ENABLED,
    );
    set(
        h.output_status.is_some_and(|o| o.safe_state),
        health::OUTPUT_SAFE_STATE,
    );
    set(h.foreign_rpdo, health::FOREIGN_RPDO);
    set(inputs.sample_time_ns.is_some(), health::SAMPLE_TIME);
    bits
}

/// The `inputs` record of one cycle from the RT thread.
pub fn loop_input(ring: &RingSample) -> LoopInput {
    let s = &ring.sample;
    let inputs = &s.inputs;
    let m = inputs.read.unwrap_or_default();
    LoopInput {
        schema_version: SCHEMA_VERSION,
        read_status: read_status(&inputs.read),
        sequence: ring.sequence,
        cycle: s.cycle,
        wake_latency_ns: s.wake_latency_ns,
        execution_ns: s.execution_ns,
        sample_time_ns: inputs.sample_time_ns.unwrap_or(0),
        health: health_bits(inputs),
        emergency_code: inputs.health.emergency_code.map_or(0, u32::from),
        position_m: m.position_m,
        pressure_1_pa: m.pressure_1_pa,
        pressure_2_pa: m.pressure_2_pa,
        supply_pressure_pa: m.supply_pressure_pa,
        command_count: ring.applied_count,
        reserved: 0,
        commands: ring.applied,
    }
}

/// An `inputs` record that does not describe a cycle.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("inputs record of cycle {cycle}: {reason}")]
pub struct BadInput {
    /// The record's loop cycle.
    pub cycle: u64,
    /// What is wrong.
    pub reason: String,
}

/// What a cycle took in, from its `inputs` record (the inverse of [`loop_input`]).
pub fn cycle_inputs(input: &LoopInput) -> Result<CycleInputs, BadInput> {
    let bad = |reason: String| BadInput {
        cycle: input.cycle,
        reason,
    };
    let read = match input.read_status {
        wire::READ_OK => Ok(Measurement {
            position_m: input.position_m,
            pressure_1_pa: input.pressure_1_pa,
            pressure_2_pa: input.pressure_2_pa,
            supply_pressure_pa: input.supply_pressure_pa,
            truth: None,
        }),
        wire::READ_TIMEOUT => Err(SampleFault::Timeout),
        wire::READ_CORRUPT => Err(SampleFault::Corrupt),
        wire::READ_OUT_OF_RANGE => Err(SampleFault::OutOfRange),
        other => return Err(bad(format!("unknown read_status {other}"))),
    };
    let bits = input.health;
    let on = |bit: u32| bits & bit != 0;
    let emergency_code = if on(health::EMERGENCY) {
        Some(u16::try_from(input.emergency_code).map_err(|_| {
            bad(format!(
                "emergency_code {} is not 16 bits",
                input.emergency_code
            ))
        })?)
    } else {
        None
    };
    Ok(CycleInputs {
        read,
        sample_time_ns: on(health::SAMPLE_TIME).then_some(input.sample_time_ns),
        health: DaqHealth {
            alive: on(health::ALIVE),
            heartbeat_lost: on(health::HEARTBEAT_LOST),
            bus_off: on(health::BUS_OFF),
            emergency_code,
            emergency_active: on(health::EMERGENCY_ACTIVE),
            output_status: on(health::OUTPUT_STATUS).then_some(OutputStatus {
                enabled: on(health::OUTPUT_ENABLED),
                safe_state: on(health::OUTPUT_SAFE_STATE),
            }),
            foreign_rpdo: on(health::FOREIGN_RPDO),
        },
    })
}

/// The service thread's end of the replay records: the keyframe ring from the RT thread and
/// the config text every keyframe carries.
pub struct ReplayTap {
    keyframes: rtrb::Consumer<KeyframeSlot>,
    config_toml: String,
    /// Keyframes not published (the first says why; ShmNode counts the published ones).
    failed: u64,
}

impl ReplayTap {
    /// A tap on `keyframes` for a run of `config`.
    pub fn new(
        keyframes: rtrb::Consumer<KeyframeSlot>,
        config: &DaemonConfig,
    ) -> Result<Self, KeyframeError> {
        Ok(Self {
            keyframes,
            config_toml: config_text(config)?,
            failed: 0,
        })
    }

    /// Encodes and publishes the keyframes waiting in the ring (never blocks).
    pub fn publish_keyframes(&mut self, shm: &mut shm_schema::ShmNode, origin_ns: u64) {
        while let Ok(slot) = self.keyframes.pop() {
            let result = keyframe(&slot, origin_ns, &self.config_toml)
                .map_err(|e| e.to_string())
                .and_then(|k| shm.publish_keyframe(&k).map_err(|e| e.to_string()));
            match result {
                Ok(()) => {}
                Err(error) => {
                    self.failed += 1;
                    // the first failure says why; the rest are counted
                    if self.failed == 1 {
                        tracing::warn!(%error, sequence = slot.sequence, "keyframe not published");
                    }
                }
            }
        }
    }
}
