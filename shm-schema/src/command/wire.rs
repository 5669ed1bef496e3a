//! The request on the wire: command kind codes, the fixed 72-byte [`CommandRequest`] and its
//! bytes, and decoding it into a typed [`Command`] (or a [`DecodeError`]).
//!
//! Layout v2 (schema version 2): v1's 48 bytes grew by the client's deadline (`deadline_ns`,
//! CLOCK_MONOTONIC, shared by all processes of a host) and two more numbers, for the atomic
//! gain set [`CommandKind::SetGains`] (five gains in one request).

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

use super::{AdaptationMode, Command, GainKey, GainSet, RejectReason, Rejection};
use crate::names::SCHEMA_VERSION;
use crate::state::ControlLaw;

/// Wire code of a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u32)]
pub enum CommandKind {
    /// Start control (Ready -> Running).
    Arm = 1,
    /// Stop control, valve to the safe command (Running -> Ready).
    Disarm = 2,
    /// Clear latched faults (Fault -> Ready).
    Reset = 3,
    /// Select the pneumatic law; `arg_code` = [`ControlLaw`] code.
    SetLaw = 4,
    /// y_d = offset + amplitude*sin(omega*t); `values` = [amplitude m, omega rad/s, offset m].
    TrajectorySine = 5,
    /// Smooth point-to-point move; `values` = [target m, duration s, unused].
    TrajectoryMove = 6,
    /// Set one controller gain; `arg_code` = [`GainKey`] code, `values[0]` = value.
    SetGain = 7,
    /// Adaptation on/off/reset; `arg_code` = [`AdaptationMode`] code.
    Adaptation = 8,
    /// Set several gains as one atomic set: `arg_code` = bit mask, bit `code - 1` for each
    /// [`GainKey`] in the set; `values[code - 1]` = its value.
    SetGains = 9,
}

impl CommandKind {
    /// Every kind, in code order.
    pub const ALL: [Self; 9] = [
        Self::Arm,
        Self::Disarm,
        Self::Reset,
        Self::SetLaw,
        Self::TrajectorySine,
        Self::TrajectoryMove,
        Self::SetGain,
        Self::Adaptation,
        Self::SetGains,
    ];

    /// The kind with wire code `code`, if any.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|kind| *kind as u32 == code)
    }

    /// Short name, e.g. `arm`, `set_gain`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Arm => "arm",
            Self::Disarm => "disarm",
            Self::Reset => "reset",
            Self::SetLaw => "set_law",
            Self::TrajectorySine => "trajectory_sine",
            Self::TrajectoryMove => "trajectory_move",
            Self::SetGain => "set_gain",
            Self::Adaptation => "adaptation",
            Self::SetGains => "set_gains",
        }
    }
}

impl Command {
    /// The wire kind.
    pub fn kind(&self) -> CommandKind {
        match self {
            Self::Arm => CommandKind::Arm,
            Self::Disarm => CommandKind::Disarm,
            Self::Reset => CommandKind::Reset,
            Self::SetLaw(_) => CommandKind::SetLaw,
            Self::TrajectorySine { .. } => CommandKind::TrajectorySine,
            Self::TrajectoryMove { .. } => CommandKind::TrajectoryMove,
            Self::SetGain { .. } => CommandKind::SetGain,
            Self::Adaptation(_) => CommandKind::Adaptation,
            Self::SetGains(_) => CommandKind::SetGains,
        }
    }

    /// The wire form of this command with `request_id`, without a deadline (`deadline_ns` 0:
    /// the daemon applies its default expiry; [`CommandRequest::with_deadline`] sets one).
    pub fn to_request(&self, request_id: u64) -> CommandRequest {
        let (arg_code, values) = match *self {
            Self::Arm | Self::Disarm | Self::Reset => (0, [0.0; REQUEST_VALUES]),
            Self::SetLaw(law) => (law as u32, [0.0; REQUEST_VALUES]),
            Self::TrajectorySine {
                amplitude_m,
                omega_rad_s,
                offset_m,
            } => (0, [amplitude_m, omega_rad_s, offset_m, 0.0, 0.0]),
            Self::TrajectoryMove { to_m, time_s } => (0, [to_m, time_s, 0.0, 0.0, 0.0]),
            Self::SetGain { key, value } => (key as u32, [value, 0.0, 0.0, 0.0, 0.0]),
            Self::Adaptation(mode) => (mode as u32, [0.0; REQUEST_VALUES]),
            Self::SetGains(set) => (set.mask(), set.wire_values()),
        };
        CommandRequest {
            schema_version: SCHEMA_VERSION,
            kind: self.kind() as u32,
            request_id,
            arg_code,
            reserved: 0,
            deadline_ns: 0,
            values,
        }
    }
}

/// Why a [`CommandRequest`] could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("request is {got} bytes, expected {expected}")]
    WrongLength { got: usize, expected: usize },
    #[error("request has schema version {got}, this daemon speaks {expected}")]
    SchemaMismatch { got: u32, expected: u32 },
    #[error("unknown command kind {0}")]
    UnknownCommand(u32),
    #[error("unknown control law code {0}")]
    UnknownLaw(u32),
    #[error("unknown gain key code {0}")]
    UnknownGain(u32),
    #[error("unknown adaptation mode code {0}")]
    UnknownAdaptationMode(u32),
    #[error("gain set mask 0x{0:X} names no gain or an unknown one")]
    BadGainMask(u32),
}

impl DecodeError {
    /// The matching rejection, to answer the client with.
    pub fn rejection(&self) -> Rejection {
        let reason = match self {
            Self::WrongLength { .. } => RejectReason::Malformed,
            Self::SchemaMismatch { .. } => RejectReason::SchemaMismatch,
            Self::UnknownCommand(_) => RejectReason::UnknownCommand,
            Self::UnknownLaw(_) => RejectReason::UnknownLaw,
            Self::UnknownGain(_) => RejectReason::UnknownGain,
            Self::UnknownAdaptationMode(_) => RejectReason::UnknownAdaptationMode,
            Self::BadGainMask(_) => RejectReason::UnknownGain,
        };
        Rejection::new(reason, &self.to_string())
    }
}

/// Numbers in a request.
pub const REQUEST_VALUES: usize = 5;

/// A command request on the wire (72 bytes, native byte order as everything in shared memory).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("pneuma.CommandRequest.v2")]
pub struct CommandRequest {
    /// [`SCHEMA_VERSION`] of the client.
    pub schema_version: u32,
    /// [`CommandKind`] code.
    pub kind: u32,
    /// Client-chosen id, echoed in the response.
    pub request_id: u64,
    /// Kind-specific code: [`ControlLaw`], [`GainKey`] or [`AdaptationMode`] (else 0).
    pub arg_code: u32,
    /// Always 0.
    pub reserved: u32,
    /// The client's deadline, CLOCK_MONOTONIC ns (the clock all processes of a host share):
    /// the daemon drops the request, never applies it, once this has passed. 0: none given,
    /// the daemon's default expiry from receipt applies.
    pub deadline_ns: u64,
    /// Kind-specific numbers in SI units (see [`CommandKind`]).
    pub values: [f64; REQUEST_VALUES],
}

/// Size of a [`CommandRequest`] on the wire [bytes].
pub const COMMAND_REQUEST_SIZE: usize = std::mem::size_of::<CommandRequest>();

impl CommandRequest {
    /// All zeros (no command: kind 0 decodes to none).
    pub const EMPTY: Self = Self {
        schema_version: 0,
        kind: 0,
        request_id: 0,
        arg_code: 0,
        reserved: 0,
        deadline_ns: 0,
        values: [0.0; REQUEST_VALUES],
    };

    /// Reads a request from `bytes` laid out as the `#[repr(C)]` struct in native byte order.
    /// Never panics; only the length is checked here, the content by [`Self::decode`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, DecodeError> {
        if bytes.len() != COMMAND_REQUEST_SIZE {
            return Err(DecodeError::WrongLength {
                got: bytes.len(),
                expected: COMMAND_REQUEST_SIZE,
            });
        }
        let u32_at = |at: usize| {
            let mut word = [0u8; 4];
            word.copy_from_slice(&bytes[at..at + 4]);
            u32::from_ne_bytes(word)
        };
        let u64_at = |at: usize| {
            let mut word = [0u8; 8];
            word.copy_from_slice(&bytes[at..at + 8]);
            u64::from_ne_bytes(word)
        };
        Ok(Self {
            schema_version: u32_at(0),
            kind: u32_at(4),
            request_id: u64_at(8),
            arg_code: u32_at(16),
            reserved: u32_at(20),
            deadline_ns: u64_at(24),
            values: std::array::from_fn(|index| f64::from_bits(u64_at(32 + 8 * index))),
        })
    }

    /// This request with the client's deadline `deadline_ns` (CLOCK_MONOTONIC).
    pub fn with_deadline(mut self, deadline_ns: u64) -> Self {
        self.deadline_ns = deadline_ns;
        self
    }

    /// The bytes [`Self::from_bytes`] reads.
    pub fn to_bytes(&self) -> [u8; COMMAND_REQUEST_SIZE] {
        let mut bytes = [0u8; COMMAND_REQUEST_SIZE];
        bytes[0..4].copy_from_slice(&self.schema_version.to_ne_bytes());
        bytes[4..8].copy_from_slice(&self.kind.to_ne_bytes());
        bytes[8..16].copy_from_slice(&self.request_id.to_ne_bytes());
        bytes[16..20].copy_from_slice(&self.arg_code.to_ne_bytes());
        bytes[20..24].copy_from_slice(&self.reserved.to_ne_bytes());
        bytes[24..32].copy_from_slice(&self.deadline_ns.to_ne_bytes());
        for (index, value) in self.values.iter().enumerate() {
            let at = 32 + 8 * index;
            bytes[at..at + 8].copy_from_slice(&value.to_bits().to_ne_bytes());
        }
        bytes
    }

    /// The typed command, after checking the schema version and every code.
    pub fn decode(&self) -> Result<Command, DecodeError> {
        if self.schema_version != SCHEMA_VERSION {
            return Err(DecodeError::SchemaMismatch {
                got: self.schema_version,
                expected: SCHEMA_VERSION,
            });
        }
        let kind =
            CommandKind::from_code(self.kind).ok_or(DecodeError::UnknownCommand(self.kind))?;
        let [a, b, c, _, _] = self.values;
        Ok(match kind {
            CommandKind::Arm => Command::Arm,
            CommandKind::Disarm => Command::Disarm,
            CommandKind::Reset => Command::Reset,
            CommandKind::SetLaw => Command::SetLaw(
                ControlLaw::from_code(self.arg_code)
                    .ok_or(DecodeError::UnknownLaw(self.arg_code))?,
            ),
            CommandKind::TrajectorySine => Command::TrajectorySine {
                amplitude_m: a,
                omega_rad_s: b,
                offset_m: c,
            },
            CommandKind::TrajectoryMove => Command::TrajectoryMove { to_m: a, time_s: b },
            CommandKind::SetGain => Command::SetGain {
                key: GainKey::from_code(self.arg_code)
                    .ok_or(DecodeError::UnknownGain(self.arg_code))?,
                value: a,
            },
            CommandKind::Adaptation => Command::Adaptation(
                AdaptationMode::from_code(self.arg_code)
                    .ok_or(DecodeError::UnknownAdaptationMode(self.arg_code))?,
            ),
            CommandKind::SetGains => Command::SetGains(
                GainSet::from_wire(self.arg_code, &self.values)
                    .ok_or(DecodeError::BadGainMask(self.arg_code))?,
            ),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn every_command() -> Vec<Command> {
        vec![
            Command::Arm,
            Command::Disarm,
            Command::Reset,
            Command::SetLaw(ControlLaw::VariableStructure),
            Command::TrajectorySine {
                amplitude_m: 0.45,
                omega_rad_s: 2.0,
                offset_m: 0.5,
            },
            Command::TrajectoryMove {
                to_m: 0.3,
                time_s: 1.5,
            },
            Command::SetGain {
                key: GainKey::Lambda,
                value: 30.0,
            },
            Command::Adaptation(AdaptationMode::Reset),
            Command::SetGains(
                GainSet::default()
                    .with(GainKey::Kp, 50.0)
                    .with(GainKey::Phi, 1e6),
            ),
        ]
    }

    #[test]
    fn every_command_round_trips_through_bytes() {
        for (id, command) in every_command().into_iter().enumerate() {
            let request = command.to_request(id as u64);
            let back = CommandRequest::from_bytes(&request.to_bytes()).unwrap();
            assert_eq!(back, request);
            assert_eq!(back.decode(), Ok(command));
        }
    }

    #[test]
    fn wire_size_is_fixed() {
        assert_eq!(COMMAND_REQUEST_SIZE, 72);
        assert_eq!(
            CommandRequest::from_bytes(&[0; 48]),
            Err(DecodeError::WrongLength {
                got: 48,
                expected: 72
            })
        );
    }

    #[test]
    fn a_gain_set_needs_known_keys() {
        let mut request =
            Command::SetGains(GainSet::default().with(GainKey::Kd, 5.0)).to_request(1);
        assert_eq!(request.arg_code, 1 << 1);
        request.arg_code = 0;
        assert_eq!(request.decode(), Err(DecodeError::BadGainMask(0)));
        request.arg_code = 1 << 7;
        assert_eq!(request.decode(), Err(DecodeError::BadGainMask(1 << 7)));
    }

    #[test]
    fn unknown_codes_are_refused() {
        let mut request = Command::SetLaw(ControlLaw::Proportional).to_request(1);
        request.arg_code = 9;
        assert_eq!(request.decode(), Err(DecodeError::UnknownLaw(9)));
        assert_eq!(
            request.decode().unwrap_err().rejection().reason,
            RejectReason::UnknownLaw
        );
        request.kind = 42;
        assert_eq!(request.decode(), Err(DecodeError::UnknownCommand(42)));
        request.schema_version = SCHEMA_VERSION + 1;
        assert!(matches!(
            request.decode(),
            Err(DecodeError::SchemaMismatch { .. })
        ));
    }
}
