//! The `inputs` and `keyframes` services: what a replay needs beyond `state`
//! (docs/replay.md). Per cycle a [`LoopInput`] carries what the loop took in from outside
//! (the DAQ's sample as decoded, its health, the clock's wake-up and execution time) and the
//! operator commands applied after the cycle; now and then a [`Keyframe`] carries the loop's
//! whole state between two cycles, with the config of the run, so that a log that starts
//! mid-run (a logger attaches late) still replays from its first keyframe.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

use crate::command::CommandRequest;
use crate::names::SCHEMA_VERSION;

/// Commands a [`LoopInput`] carries: the loop applies at most this many after one cycle
/// (the rest wait for the next cycles).
pub const COMMANDS_PER_CYCLE: usize = 2;

/// Bytes of a [`Keyframe`]'s payload (the config's TOML and the encoded loop state).
pub const KEYFRAME_BYTES: usize = 16 * 1024;

/// [`LoopInput::read_status`]: the sample was good.
pub const READ_OK: u32 = 0;
/// [`LoopInput::read_status`]: no sample before the in-cycle deadline.
pub const READ_TIMEOUT: u32 = 1;
/// [`LoopInput::read_status`]: a sample failed its checks (CRC, counter, length).
pub const READ_CORRUPT: u32 = 2;
/// [`LoopInput::read_status`]: a reading out of its physical range.
pub const READ_OUT_OF_RANGE: u32 = 3;

/// Bits of [`LoopInput::health`]: the DAQ's health as the loop saw it in the cycle.
pub mod health {
    /// The DAQ is alive and operational.
    pub const ALIVE: u32 = 1 << 0;
    /// Its heartbeat was lost.
    pub const HEARTBEAT_LOST: u32 = 1 << 1;
    /// The CAN controller is bus-off.
    pub const BUS_OFF: u32 = 1 << 2;
    /// An EMCY arrived in this cycle ([`super::LoopInput::emergency_code`]).
    pub const EMERGENCY: u32 = 1 << 3;
    /// A DAQ error reported by EMCY is active.
    pub const EMERGENCY_ACTIVE: u32 = 1 << 4;
    /// This cycle had a TPDO2 output status (the next two bits).
    pub const OUTPUT_STATUS: u32 = 1 << 5;
    /// ... its `enabled` bit.
    pub const OUTPUT_ENABLED: u32 = 1 << 6;
    /// ... its `safe_state` bit.
    pub const OUTPUT_SAFE_STATE: u32 = 1 << 7;
    /// An RPDO1 this daemon did not send was on the bus.
    pub const FOREIGN_RPDO: u32 = 1 << 8;
    /// The DAQ reported a sample time ([`super::LoopInput::sample_time_ns`]).
    pub const SAMPLE_TIME: u32 = 1 << 9;
}

/// An operator command the loop took after a cycle, with its outcome.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("pneuma.AppliedCommand.v1")]
pub struct AppliedCommand {
    /// `crate::RejectReason` code of the outcome: 0 applied.
    pub reject_code: u32,
    /// Always 0.
    pub reserved: u32,
    /// The request as the client sent it (exact bits).
    pub request: CommandRequest,
}

/// What the loop took in during one cycle, and the commands it applied after it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("pneuma.LoopInput.v1")]
pub struct LoopInput {
    /// [`SCHEMA_VERSION`] of the writer.
    pub schema_version: u32,
    /// [`READ_OK`], [`READ_TIMEOUT`], [`READ_CORRUPT`] or [`READ_OUT_OF_RANGE`].
    pub read_status: u32,
    /// Executed cycles before this one (the `state` sample's `cycle`).
    pub sequence: u64,
    /// The loop's cycle number k (deadline k T; skips the deadlines skipped after an overrun).
    pub cycle: u64,
    /// Wake-up latency, ns (the clock's answer to the wait).
    pub wake_latency_ns: u64,
    /// Execution time of the cycle body, ns (the clock at the cycle's end, less the wake-up).
    pub execution_ns: u64,
    /// The DAQ's sample time, ns on its own base (with [`health::SAMPLE_TIME`]).
    pub sample_time_ns: u64,
    /// [`health`] bits.
    pub health: u32,
    /// The EMCY error code of this cycle (with [`health::EMERGENCY`]).
    pub emergency_code: u32,
    /// The sample as decoded, SI (with [`READ_OK`]): position, m.
    pub position_m: f64,
    /// Chamber 1 pressure, Pa absolute.
    pub pressure_1_pa: f64,
    /// Chamber 2 pressure, Pa absolute.
    pub pressure_2_pa: f64,
    /// Supply pressure, Pa absolute.
    pub supply_pressure_pa: f64,
    /// Commands applied after this cycle (the first `command_count` of `commands`).
    pub command_count: u32,
    /// Always 0.
    pub reserved: u32,
    /// The commands, in the order applied.
    pub commands: [AppliedCommand; COMMANDS_PER_CYCLE],
}

impl AppliedCommand {
    /// An empty slot.
    pub const EMPTY: Self = Self {
        reject_code: 0,
        reserved: 0,
        request: CommandRequest::EMPTY,
    };
}

impl Default for LoopInput {
    fn default() -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            read_status: READ_TIMEOUT,
            sequence: 0,
            cycle: 0,
            wake_latency_ns: 0,
            execution_ns: 0,
            sample_time_ns: 0,
            health: 0,
            emergency_code: 0,
            position_m: 0.0,
            pressure_1_pa: 0.0,
            pressure_2_pa: 0.0,
            supply_pressure_pa: 0.0,
            command_count: 0,
            reserved: 0,
            commands: [AppliedCommand::EMPTY; COMMANDS_PER_CYCLE],
        }
    }
}

impl LoopInput {
    /// The commands applied after this cycle.
    pub fn applied(&self) -> &[AppliedCommand] {
        &self.commands[..(self.command_count as usize).min(COMMANDS_PER_CYCLE)]
    }
}

/// [`Keyframe::encoding`]: the loop state is CBOR (exact floats, NaN included).
pub const KEYFRAME_CBOR: u32 = 1;

/// The loop's state between two cycles and the run's config: a replay starts here.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("pneuma.Keyframe.v1")]
pub struct Keyframe {
    /// [`SCHEMA_VERSION`] of the writer.
    pub schema_version: u32,
    /// [`KEYFRAME_CBOR`].
    pub encoding: u32,
    /// Executed cycles before the state (the next `state` sample's `cycle`).
    pub sequence: u64,
    /// The loop cycle the state runs next.
    pub next_cycle: u64,
    /// CLOCK_MONOTONIC of loop time 0, ns (a `state` sample's `monotonic_ns` is this plus
    /// `cycle` T).
    pub origin_ns: u64,
    /// Bytes of the config's TOML at the start of `bytes`.
    pub config_len: u32,
    /// Bytes of the encoded loop state after it.
    pub state_len: u32,
    /// The config's TOML, then the loop state.
    pub bytes: [u8; KEYFRAME_BYTES],
}

/// A keyframe's parts did not fit into [`KEYFRAME_BYTES`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("a keyframe holds {KEYFRAME_BYTES} bytes; the config ({config} bytes) and the loop state ({state} bytes) do not fit")]
pub struct KeyframeTooLarge {
    /// Config bytes.
    pub config: usize,
    /// State bytes.
    pub state: usize,
}

impl Keyframe {
    /// A keyframe of `config` (TOML) and `state` (encoded loop state).
    pub fn new(
        sequence: u64,
        next_cycle: u64,
        origin_ns: u64,
        config: &[u8],
        state: &[u8],
    ) -> Result<Self, KeyframeTooLarge> {
        if config.len() + state.len() > KEYFRAME_BYTES {
            return Err(KeyframeTooLarge {
                config: config.len(),
                state: state.len(),
            });
        }
        let mut bytes = [0u8; KEYFRAME_BYTES];
        bytes[..config.len()].copy_from_slice(config);
        bytes[config.len()..config.len() + state.len()].copy_from_slice(state);
        Ok(Self {
            schema_version: SCHEMA_VERSION,
            encoding: KEYFRAME_CBOR,
            sequence,
            next_cycle,
            origin_ns,
            config_len: config.len() as u32,
            state_len: state.len() as u32,
            bytes,
        })
    }

    /// The config's TOML bytes (empty when the lengths are corrupt).
    pub fn config(&self) -> &[u8] {
        self.bytes.get(..self.config_len as usize).unwrap_or(&[])
    }

    /// The encoded loop state (empty when the lengths are corrupt).
    pub fn state(&self) -> &[u8] {
        let start = self.config_len as usize;
        self.bytes
            .get(start..start + self.state_len as usize)
            .unwrap_or(&[])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_keyframe_keeps_its_parts_and_refuses_what_does_not_fit() {
        let keyframe = Keyframe::new(3, 4, 5, b"a = 1", &[1, 2, 3]).unwrap();
        assert_eq!(keyframe.config(), b"a = 1");
        assert_eq!(keyframe.state(), &[1, 2, 3]);
        assert_eq!(
            (keyframe.sequence, keyframe.next_cycle, keyframe.origin_ns),
            (3, 4, 5)
        );
        let big = vec![0u8; KEYFRAME_BYTES];
        assert_eq!(
            Keyframe::new(0, 0, 0, &big, &[1]).unwrap_err(),
            KeyframeTooLarge {
                config: KEYFRAME_BYTES,
                state: 1
            }
        );
    }

    #[test]
    fn only_the_counted_commands_are_applied() {
        let mut input = LoopInput::default();
        assert!(input.applied().is_empty());
        input.command_count = 1;
        assert_eq!(input.applied().len(), 1);
        input.command_count = 99;
        assert_eq!(input.applied().len(), COMMANDS_PER_CYCLE);
    }
}

/// A [`Keyframe`] as a log (MCAP, JSON) stores it: the config as text, the state as hex.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct KeyframeMessage {
    /// [`SCHEMA_VERSION`] of the writer.
    pub schema_version: u32,
    /// Executed cycles before the state.
    pub sequence: u64,
    /// The loop cycle the state runs next.
    pub next_cycle: u64,
    /// CLOCK_MONOTONIC of loop time 0, ns.
    pub origin_ns: u64,
    /// [`KEYFRAME_CBOR`].
    pub encoding: u32,
    /// The run's config (TOML).
    pub config_toml: String,
    /// The loop state, CBOR, as lowercase hex.
    pub state_hex: String,
}

impl KeyframeMessage {
    /// The log form of `keyframe` (a config that is not UTF-8 is kept lossily).
    pub fn of(keyframe: &Keyframe) -> Self {
        use std::fmt::Write as _;
        let state = keyframe.state();
        let mut state_hex = String::with_capacity(state.len() * 2);
        for byte in state {
            let _ = write!(state_hex, "{byte:02x}");
        }
        Self {
            schema_version: keyframe.schema_version,
            sequence: keyframe.sequence,
            next_cycle: keyframe.next_cycle,
            origin_ns: keyframe.origin_ns,
            encoding: keyframe.encoding,
            config_toml: String::from_utf8_lossy(keyframe.config()).into_owned(),
            state_hex,
        }
    }

    /// The encoded loop state; `None` when `state_hex` is not hex.
    pub fn state_bytes(&self) -> Option<Vec<u8>> {
        let hex = self.state_hex.as_bytes();
        if !hex.len().is_multiple_of(2) {
            return None;
        }
        hex.chunks(2)
            .map(|pair| {
                let text = std::str::from_utf8(pair).ok()?;
                u8::from_str_radix(text, 16).ok()
            })
            .collect()
    }
}

#[cfg(test)]
mod message_tests {
    use super::*;

    #[test]
    fn a_keyframe_message_keeps_the_state_bytes() {
        let keyframe = Keyframe::new(1, 2, 3, b"x = 1\n", &[0, 0xab, 0xff]).unwrap();
        let message = KeyframeMessage::of(&keyframe);
        assert_eq!(message.state_hex, "00abff");
        assert_eq!(message.config_toml, "x = 1\n");
        assert_eq!(message.state_bytes(), Some(vec![0, 0xab, 0xff]));
        let bad = KeyframeMessage {
            state_hex: "0g".into(),
            ..message
        };
        assert_eq!(bad.state_bytes(), None);
    }
}
